"""The generator: per-state mode proportions of its prior samples, units, seeds, and its files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.trajectory import load_trajectories
from iail_models.generator import Generator
from iail_models.model_files import ModelFileError
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from tests.goal_datasets import nearest_goal, write_split_dataset


@pytest.fixture(scope="module")
def split_run(tmp_path_factory):
    """The monitoring drone's 90/10 case: from one state, 90% of the expert episodes go north, 10% go east."""
    torch.set_num_threads(1)
    root = write_split_dataset(tmp_path_factory.mktemp("split") / "drone", "monitor_drone", 200, "north", "east", 0.1)
    traj = load_trajectories(root)
    run = train_generator(traj, GeneratorTrainConfig(steps=1500, batch_size=128, beta_kl=1.0, latent_dim=8))
    return traj, run


def test_prior_samples_keep_the_minority_mode(split_run):
    traj, run = split_run
    samples = run.model.sample(traj.states[:1], 2000, seed=1)
    goals = nearest_goal(traj.states[0, :2], samples[0])
    share_east = goals.count("east") / len(goals)
    share_north = goals.count("north") / len(goals)
    assert share_north + share_east > 0.98  # nothing but the two demonstrated intents
    assert 0.05 <= share_east <= 0.15, share_east  # the dataset's 10% within 5 points


def test_samples_are_in_dataset_units_and_seeded(split_run):
    traj, run = split_run
    gen = run.model
    a = gen.sample(traj.states[:3], 4, seed=7)
    assert isinstance(a, np.ndarray) and a.shape == (3, 4, traj.horizon, traj.action_dim)
    assert np.array_equal(a, gen.sample(traj.states[:3], 4, seed=7))
    assert not np.array_equal(a, gen.sample(traj.states[:3], 4, seed=8))
    # Unnormalised: the mean of many samples is near the dataset's mean action, not near zero.
    mean = gen.sample(traj.states[:1], 500, seed=0).reshape(-1, traj.action_dim).mean(0)
    assert np.allclose(mean, traj.actions.reshape(-1, traj.action_dim).mean(0), atol=0.03)
    t = gen.sample(torch.as_tensor(traj.states[:2]), 2, generator=torch.Generator().manual_seed(7))
    assert isinstance(t, torch.Tensor) and torch.equal(t, torch.as_tensor(gen.sample(traj.states[:2], 2, seed=7)))
    recon = gen.reconstruct(traj.states[:5], traj.actions[:5])
    assert recon.shape == traj.actions[:5].shape
    assert np.abs(recon - traj.actions[:5]).mean() < np.abs(traj.actions[:5] - traj.actions.mean(0)).mean()


def test_save_load_round_trip_and_shape_errors(split_run, tmp_path):
    traj, run = split_run
    folder = run.model.save(tmp_path / "gen")
    loaded = Generator.load(folder)
    assert np.array_equal(loaded.sample(traj.states[:2], 3, seed=2), run.model.sample(traj.states[:2], 3, seed=2))
    with pytest.raises(ModelFileError, match=r"states must be \(N, 10\)"):
        loaded.sample(np.zeros((1, 4)), 1, seed=0)
    (folder / "config.json").write_text('{"kind": "iail-intention-bundle"}')
    with pytest.raises(ModelFileError, match="field 'kind'"):
        Generator.load(folder)
