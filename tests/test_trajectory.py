"""The trajectory tensor (s, a): first state + context, actions resampled to the horizon, stats from the dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.robot_spec import get_robot_spec
from iail_data.trajectory import TrajectoryError, load_trajectories, resample_sequence
from tests.test_dataset_writer import make_episodes


def test_states_and_actions_come_from_the_episodes(tmp_path):
    spec = get_robot_spec("single_arm")
    episodes = make_episodes(spec, 5, length=spec.horizon)
    root = tmp_path / "single_arm"
    write_episodes(spec, episodes, root)
    traj = load_trajectories(root)
    assert traj.robot == "single_arm" and len(traj) == 5
    assert traj.states.shape == (5, spec.state_dim + spec.context_dim)
    assert traj.actions.shape == (5, spec.horizon, spec.action_dim)
    for i, ep in enumerate(episodes):
        np.testing.assert_array_equal(traj.states[i], np.concatenate([ep.state[0], ep.context[0]]))
        np.testing.assert_array_equal(traj.actions[i], ep.action)  # same length: unchanged
    assert traj.tasks == [ep.task for ep in episodes]
    assert [m["n"] for m in traj.metadata] == list(range(5))
    assert traj.state_names[: spec.state_dim] == list(spec.state.names)


def test_what_the_loader_reads_equals_what_lerobots_own_classes_read(tmp_path):
    """The loader reads `meta/` and the data files with pyarrow rather than through LeRobotDatasetMetadata (why:
    `iail_data.trajectory._open_meta`); lerobot's classes must read the same episodes, tasks, frames and stats."""
    from iail_data.lerobot_io import LeRobotDataset

    spec = get_robot_spec("pepper")
    episodes = make_episodes(spec, 6, length=spec.horizon)
    for i, ep in enumerate(episodes):
        ep.task = f"task {i % 3}"
    root = tmp_path / "pepper"
    write_episodes(spec, episodes, root)
    traj = load_trajectories(root)
    dataset = LeRobotDataset("local/pepper", root=root)
    rows = dataset.meta.episodes
    assert traj.episode_index.tolist() == list(rows["episode_index"])
    assert traj.tasks == [tasks[0] for tasks in rows["tasks"]]
    for i, start in enumerate(rows["dataset_from_index"]):
        frame = dataset[int(start)]
        np.testing.assert_array_equal(traj.states[i, : spec.state_dim], frame["observation.state"].numpy())
        np.testing.assert_array_equal(traj.actions[i, 0], frame["action"].numpy())
    stats = dataset.meta.stats
    np.testing.assert_allclose(traj.normalizer.action_mean, stats["action"]["mean"], rtol=1e-6)
    np.testing.assert_allclose(
        traj.normalizer.state_mean[: spec.state_dim], stats["observation.state"]["mean"], rtol=1e-6
    )


def test_normaliser_uses_the_datasets_own_stats(tmp_path):
    spec = get_robot_spec("tello")
    root = tmp_path / "tello"
    write_episodes(spec, make_episodes(spec, 4), root)
    stats = json.loads((root / "meta/stats.json").read_text())
    norm = load_trajectories(root).normalizer
    np.testing.assert_allclose(norm.state_mean, stats["observation.state"]["mean"], rtol=1e-6)
    np.testing.assert_allclose(norm.action_std, stats["action"]["std"], rtol=1e-6)
    a = np.ones((3, spec.action_dim), np.float32)
    np.testing.assert_allclose(norm.unnormalize_action(norm.action(a)), a, rtol=1e-5)


def test_resampling_keeps_end_points_and_interpolates():
    seq = np.stack([np.arange(11, dtype=np.float32), np.arange(11, dtype=np.float32) ** 2], axis=1)
    out = resample_sequence(seq, 21)
    assert out.shape == (21, 2)
    np.testing.assert_allclose(out[0], seq[0])
    np.testing.assert_allclose(out[-1], seq[-1])
    np.testing.assert_allclose(out[:, 0], np.linspace(0, 10, 21), atol=1e-5)
    assert resample_sequence(seq[:1], 4).shape == (4, 2)


def test_longer_episodes_are_resampled_to_the_spec_horizon(tmp_path):
    spec = get_robot_spec("tello")
    n = 3 * spec.horizon
    ramp = np.linspace(0, 1, n, dtype=np.float32)[:, None].repeat(spec.action_dim, 1)
    ep = Episode(state=np.zeros((n, spec.state_dim), np.float32), action=ramp, task="fly")
    root = tmp_path / "tello"
    write_episodes(spec, [ep], root)
    traj = load_trajectories(root)
    assert traj.horizon == spec.horizon
    np.testing.assert_allclose(traj.actions[0, :, 0], np.linspace(0, 1, spec.horizon), atol=1e-5)


def test_not_a_dataset(tmp_path):
    with pytest.raises(TrajectoryError, match="not a LeRobot dataset"):
        load_trajectories(tmp_path)
