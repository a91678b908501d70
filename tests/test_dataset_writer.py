"""Our dataset writer: lerobot's own classes read back exactly what we wrote; writes are atomic; appends work."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from iail_data.dataset_writer import DatasetWriteError, Episode, TrajectoryDatasetWriter, write_episodes
from iail_data.episode_metadata import read_episode_metadata
from iail_data.lerobot_io import LeRobotDataset, LeRobotDatasetMetadata
from iail_data.robot_spec import get_robot_spec


def make_episodes(spec, count: int, seed: int = 0, length: int | None = None) -> list[Episode]:
    rng = np.random.default_rng(seed)
    episodes = []
    for i in range(count):
        n = length or int(rng.integers(15, 30))
        ctx = rng.normal(size=(n, spec.context_dim)).astype(np.float32) if spec.context_dim else None
        episodes.append(
            Episode(
                state=rng.normal(size=(n, spec.state_dim)).astype(np.float32),
                action=rng.normal(size=(n, spec.action_dim)).astype(np.float32),
                context=ctx,
                task=f"pick up item {i % 3}",
                metadata={"intent": {"phase": "picking"}, "n": i},
            )
        )
    return episodes


def test_lerobot_reads_back_every_value(tmp_path):
    spec = get_robot_spec("single_arm")  # has context, so all three vector features are exercised
    episodes = make_episodes(spec, 6)
    root = tmp_path / "single_arm"
    summary = write_episodes(spec, episodes, root)
    assert summary.total_episodes == 6 and summary.frames_written == sum(e.length for e in episodes)

    meta = LeRobotDatasetMetadata("local/single_arm", root=root)
    assert meta.robot_type == "single_arm" and meta.fps == spec.fps
    assert meta.features["observation.state"]["names"] == list(spec.state.names)
    assert tuple(meta.features["observation.environment_state"]["shape"]) == (spec.context_dim,)

    ds = LeRobotDataset("local/single_arm", root=root)
    assert len(ds) == summary.total_frames
    i = 0
    for e_idx, ep in enumerate(episodes):
        for f in range(ep.length):
            item = ds[i]
            assert int(item["episode_index"]) == e_idx and int(item["frame_index"]) == f
            np.testing.assert_array_equal(item["observation.state"].numpy(), ep.state[f])
            np.testing.assert_array_equal(item["action"].numpy(), ep.action[f])
            np.testing.assert_array_equal(item["observation.environment_state"].numpy(), ep.context[f])
            assert item["task"] == ep.task
            assert float(item["timestamp"]) == pytest.approx(f / spec.fps)
            i += 1
    assert [r["n"] for r in read_episode_metadata(root)] == list(range(6))


def _lerobot_plain_loop(spec, episodes, root: Path) -> None:
    ds = LeRobotDataset.create(
        repo_id="local/plain",
        fps=spec.fps,
        features=spec.lerobot_features(),
        root=root,
        robot_type=spec.name,
        use_videos=False,
    )
    for ep in episodes:
        for f in range(ep.length):
            frame = {"observation.state": ep.state[f], "action": ep.action[f], "task": ep.task}
            if ep.context is not None:
                frame["observation.environment_state"] = ep.context[f]
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()


def test_same_dataset_as_lerobots_own_writer(tmp_path):
    """Same values, same info.json, same stats and same episode table as lerobot's add_frame/save_episode loop."""
    spec = get_robot_spec("pepper")
    episodes = make_episodes(spec, 5, seed=3)
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    write_episodes(spec, episodes, ours)
    _lerobot_plain_loop(spec, episodes, theirs)

    info_ours = json.loads((ours / "meta/info.json").read_text())
    info_theirs = json.loads((theirs / "meta/info.json").read_text())
    assert info_ours == info_theirs

    stats_ours = json.loads((ours / "meta/stats.json").read_text())
    stats_theirs = json.loads((theirs / "meta/stats.json").read_text())
    assert stats_ours.keys() == stats_theirs.keys()
    for key in stats_ours:
        for stat in stats_ours[key]:
            np.testing.assert_allclose(stats_ours[key][stat], stats_theirs[key][stat], rtol=1e-6, atol=1e-9)

    ep_ours = pd.read_parquet(ours / "meta/episodes/chunk-000/file-000.parquet")
    ep_theirs = pd.read_parquet(theirs / "meta/episodes/chunk-000/file-000.parquet")
    assert list(ep_ours.columns) == list(ep_theirs.columns)
    for col in ["episode_index", "length", "dataset_from_index", "dataset_to_index", "data/file_index"]:
        assert ep_ours[col].tolist() == ep_theirs[col].tolist()

    data_ours = pd.read_parquet(ours / "data/chunk-000/file-000.parquet")
    data_theirs = pd.read_parquet(theirs / "data/chunk-000/file-000.parquet")
    assert list(data_ours.columns) == list(data_theirs.columns)
    for col in data_ours.columns:
        np.testing.assert_array_equal(np.stack(data_ours[col].to_numpy()), np.stack(data_theirs[col].to_numpy()))
    assert pd.read_parquet(ours / "meta/tasks.parquet").equals(pd.read_parquet(theirs / "meta/tasks.parquet"))


def test_append_adds_episodes_and_keeps_the_old_ones(tmp_path):
    spec = get_robot_spec("tello")
    first, second = make_episodes(spec, 3, seed=1), make_episodes(spec, 2, seed=2)
    root = tmp_path / "tello"
    write_episodes(spec, first, root)
    summary = write_episodes(spec, second, root, append=True)
    assert summary.episodes_written == 2 and summary.total_episodes == 5

    ds = LeRobotDataset("local/tello", root=root)
    assert ds.meta.total_episodes == 5 and len(ds) == sum(e.length for e in first + second)
    start = sum(e.length for e in first)
    np.testing.assert_array_equal(ds[start]["observation.state"].numpy(), second[0].state[0])
    np.testing.assert_array_equal(ds[0]["action"].numpy(), first[0].action[0])
    assert [r["episode_index"] for r in read_episode_metadata(root)] == [0, 1, 2, 3, 4]


class Boom(RuntimeError):
    pass


def test_interrupted_write_leaves_no_dataset(tmp_path):
    spec = get_robot_spec("tello")
    root = tmp_path / "tello"
    with pytest.raises(Boom), TrajectoryDatasetWriter(spec, root) as writer:
        for i, ep in enumerate(make_episodes(spec, 4)):
            if i == 2:
                raise Boom("power cut half-way")
            writer.add_episode(ep)
    assert not root.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary directory left behind either


def test_interrupted_append_keeps_the_previous_dataset(tmp_path):
    spec = get_robot_spec("tello")
    root = tmp_path / "tello"
    write_episodes(spec, make_episodes(spec, 3), root)
    before = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    with pytest.raises(Boom), TrajectoryDatasetWriter(spec, root, append=True) as writer:
        writer.add_episode(make_episodes(spec, 1, seed=9)[0])
        raise Boom("interrupted")
    after = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tello"]


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        (lambda e: Episode(e.state[:, :2], e.action, e.task), "state has shape"),
        (lambda e: Episode(e.state, e.action, "  "), "task"),
        (lambda e: Episode(np.where(np.eye(*e.state.shape) > 0, np.nan, e.state), e.action, e.task), "non-finite"),
        (lambda e: Episode(e.state, e.action, e.task, metadata={"x": object()}), "JSON"),
    ],
    ids=["wrong-width", "empty-task", "nan", "metadata-not-json"],
)
def test_bad_episode_is_rejected_and_nothing_is_written(tmp_path, broken, message):
    spec = get_robot_spec("tello")
    good = make_episodes(spec, 2)
    root = tmp_path / "tello"
    with pytest.raises(DatasetWriteError, match=message):
        write_episodes(spec, [good[0], broken(good[1])], root)
    assert not root.exists()


def test_refuses_to_overwrite_without_append(tmp_path):
    spec = get_robot_spec("tello")
    root = tmp_path / "tello"
    write_episodes(spec, make_episodes(spec, 1), root)
    with pytest.raises(DatasetWriteError, match="already exists"):
        write_episodes(spec, make_episodes(spec, 1), root)


def test_append_with_another_robot_is_refused(tmp_path):
    root = tmp_path / "data"
    write_episodes(get_robot_spec("tello"), make_episodes(get_robot_spec("tello"), 1), root)
    spark = get_robot_spec("spark")
    with pytest.raises(DatasetWriteError, match="holds robot 'tello'"):
        write_episodes(spark, make_episodes(spark, 1), root, append=True)
    shutil.rmtree(root)


def test_append_to_an_annotated_dataset_leaves_new_episodes_unlabelled(tmp_path):
    from iail_data.annotation import read_episode_labels
    from iail_data.annotation.store import Label, write_annotation_set

    spec = get_robot_spec("tello")
    root = tmp_path / "tello"
    write_episodes(spec, make_episodes(spec, 2), root)
    labels = {
        i: [Label(text=f"fly to M{i + 1}", level=0, source="human", annotator="t", created_at="now")] for i in range(2)
    }
    write_annotation_set(root, labels, note="first")
    write_episodes(spec, make_episodes(spec, 1, seed=5), root, append=True)
    ds = LeRobotDataset("local/tello", root=root)
    assert ds.meta.total_episodes == 3
    last = ds[len(ds) - 1]
    assert int(last["episode_index"]) == 2
    assert [lab.text for lab in read_episode_labels(root)[0]] == ["fly to M1"]
