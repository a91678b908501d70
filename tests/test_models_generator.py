"""The generator: per-state mode proportions of its prior samples, units, seeds, and its files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.dataset_writer import write_episodes
from iail_data.robot_spec import get_robot_spec
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.sim.perception import ITEM_SLOT_WIDTH
from iail_data.trajectory import load_trajectories
from iail_models.generator import Generator, GeneratorConfig
from iail_models.item_selection import item_slot_columns
from iail_models.model_files import ModelFileError
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from tests.goal_datasets import goal_episode, nearest_goal, write_split_dataset


@pytest.fixture(scope="module", params=["exemplar", "standard"])
def split_run(request, tmp_path_factory):
    """The monitoring drone's 90/10 case: from one state, 90% of the expert episodes go north, 10% go east; under
    both priors (the exemplar mixture, the default, and the paper's N(0, I))."""
    torch.set_num_threads(1)
    root = write_split_dataset(tmp_path_factory.mktemp("split") / "drone", "monitor_drone", 200, "north", "east", 0.1)
    traj = load_trajectories(root)
    config = GeneratorTrainConfig(steps=1500, batch_size=128, beta_kl=1.0, latent_dim=8, prior=request.param)
    run = train_generator(traj, config)
    assert run.model.config.prior == request.param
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


@pytest.fixture(scope="module")
def two_region_run(tmp_path_factory):
    """Starts near (-2, 0) always go north, starts near (+2, 0) always go east: what z means depends on where."""
    torch.set_num_threads(1)
    spec = get_robot_spec("monitor_drone")
    rng = np.random.default_rng(3)
    episodes = []
    for i in range(160):
        x = -2.0 if i % 2 == 0 else 2.0
        start = np.array([x, 0.0]) + rng.uniform(-0.3, 0.3, 2)
        episodes.append(goal_episode(spec, rng, "north" if x < 0 else "east", start))
    root = tmp_path_factory.mktemp("regions") / "drone"
    write_episodes(spec, episodes, root)
    traj = load_trajectories(root)
    return traj, train_generator(traj, GeneratorTrainConfig(steps=800, batch_size=80, prior="exemplar")).model


def test_exemplar_prior_draws_from_the_episodes_that_started_nearby(two_region_run):
    traj, gen = two_region_run
    assert gen.config.exemplars == len(traj) and gen.exemplar_states.shape == (len(traj), traj.state_dim)
    for x, wanted in ((-2.0, "north"), (2.0, "east")):
        state = traj.states[:1].copy()
        state[0, :2] = (x + 0.1, 0.05)  # a start no episode had
        with torch.no_grad():
            s_n = gen.normalize(torch.as_tensor(state))
            z = gen.latents(s_n, 400, torch.Generator().manual_seed(0))[0]
            d2 = torch.cdist(s_n, gen.exemplar_states).square()[0]
        # The mixture's mass sits on the episodes of this start region: z lies near their posterior means.
        near = gen.exemplar_mu[d2 < d2.median()]
        far = gen.exemplar_mu[d2 >= d2.median()]
        assert torch.cdist(z, near).min(1).values.mean() < torch.cdist(z, far).min(1).values.mean()
        goals = nearest_goal(state[0, :2], gen.sample(state, 200, seed=2)[0])
        assert goals.count(wanted) / len(goals) > 0.9, (wanted, goals.count(wanted))


def test_exemplars_survive_save_and_load_and_old_files_mean_the_standard_prior(two_region_run, tmp_path):
    traj, gen = two_region_run
    folder = gen.save(tmp_path / "gen")
    loaded = Generator.load(folder)
    assert loaded.config.prior == "exemplar" and loaded.config.exemplars == len(traj)
    assert np.array_equal(loaded.sample(traj.states[:3], 5, seed=4), gen.sample(traj.states[:3], 5, seed=4))
    # A config written before the exemplar prior existed has no prior key: it loads as the paper's N(0, I).
    config = GeneratorConfig.from_dict({"robot": "r", "state_dim": 2, "horizon": 4, "action_dim": 2})
    assert config.prior == "standard" and config.exemplars == 0
    with pytest.raises(ModelFileError, match="prior must be one of"):
        GeneratorConfig(robot="r", state_dim=2, horizon=4, action_dim=2, prior="gaussian-mixture")


def test_path_term_adds_the_running_sums_error_and_old_files_have_none(tmp_path):
    """The reconstruction with `path_weight` w is the per-step squared error plus w / H times the squared error of
    the running sums, computed here by hand; w = 0 (and a file written before the key existed) is the paper's."""
    torch.manual_seed(0)
    h, a = 5, 3
    plain = Generator(GeneratorConfig(robot="r", state_dim=2, horizon=h, action_dim=a))
    weighted = Generator(GeneratorConfig(robot="r", state_dim=2, horizon=h, action_dim=a, path_weight=2.0))
    weighted.load_state_dict(plain.state_dict())
    states, actions = torch.randn(7, 2), torch.randn(7, h, a)
    noise = torch.randn(7, plain.config.latent_dim)

    mu, logvar = plain.posterior(states, actions)  # unit normaliser: normalised units are the dataset's
    error = (plain.decode(states, mu + noise * torch.exp(0.5 * logvar)) - actions).detach().numpy()
    per_step = (error**2).sum(axis=(1, 2)).mean()
    running = (np.cumsum(error, axis=1) ** 2).sum(axis=(1, 2)).mean() / h

    with torch.no_grad():
        base, with_path = plain.elbo_terms(states, actions, noise), weighted.elbo_terms(states, actions, noise)
    assert float(base["recon"]) == pytest.approx(per_step, rel=1e-5)
    assert float(with_path["recon"]) == pytest.approx(per_step + 2.0 * running, rel=1e-5)
    assert float(with_path["kl"]) == pytest.approx(float(base["kl"]), rel=1e-6)

    loaded = Generator.load(weighted.save(tmp_path / "gen"))
    assert loaded.config.path_weight == 2.0
    assert GeneratorConfig.from_dict({"robot": "r", "state_dim": 2, "horizon": 4, "action_dim": 2}).path_weight == 0
    with pytest.raises(ModelFileError, match="path_weight must be a number >= 0, got -1"):
        GeneratorConfig(robot="r", state_dim=2, horizon=4, action_dim=2, path_weight=-1)
    with pytest.raises(ModelFileError, match="generator training: path_weight must be"):
        GeneratorTrainConfig(path_weight=float("nan"))


def test_item_slot_columns_read_the_simulated_item_block():
    body = ["q0", "q1", "grip"]
    assert item_slot_columns(body + [f"items_{i}" for i in range(2 * ITEM_SLOT_WIDTH)] + ["held_item_0"]) == (
        3,
        2,
        ITEM_SLOT_WIDTH,
    )
    assert item_slot_columns(body) is None
    assert item_slot_columns(body + [f"items_{i}" for i in range(ITEM_SLOT_WIDTH + 1)]) is None  # not whole slots
    assert item_slot_columns(["items_0", "q0"] + [f"items_{i}" for i in range(1, ITEM_SLOT_WIDTH)]) is None


def test_item_selecting_decoder_reads_the_weighted_slots_and_survives_save_and_load(tmp_path):
    """On a small picking-world dataset: the decoder's extra input is the attention-weighted sum of the state's item
    slots, the file keeps the block, and a dataset without items is refused with one line naming it."""
    torch.set_num_threads(1)
    generate_datasets(load_world("picking"), 12, 0, tmp_path / "data", robots=["ur5_left"])
    traj = load_trajectories(tmp_path / "data" / "ur5_left")
    run = train_generator(traj, GeneratorTrainConfig(steps=20, select_items=True, prior="standard"))
    gen = run.model
    first, slots, width = gen.config.item_slots
    assert (first, width) == (7, ITEM_SLOT_WIDTH) and traj.state_names[first] == "items_0"

    s_n = gen.normalize(torch.as_tensor(traj.states[:5]))
    z = torch.randn(5, gen.config.latent_dim)
    with torch.no_grad():
        weights = gen.selector.weights(s_n, z)
        block = s_n[:, first : first + slots * width].reshape(5, slots, width)
        assert torch.allclose(weights.sum(1), torch.ones(5))
        assert torch.allclose(gen.selector(s_n, z), (weights[..., None] * block).sum(1), atol=1e-6)

    loaded = Generator.load(gen.save(tmp_path / "gen"))
    assert loaded.config.item_slots == gen.config.item_slots
    assert np.array_equal(loaded.sample(traj.states[:3], 4, seed=2), gen.sample(traj.states[:3], 4, seed=2))
    with pytest.raises(ModelFileError, match="item_slots .* is not"):
        GeneratorConfig(robot="r", state_dim=20, horizon=4, action_dim=2, item_slots=(7, 4, ITEM_SLOT_WIDTH))

    drone = load_trajectories(write_split_dataset(tmp_path / "drone", "monitor_drone", 20, "north", "east", 0.1))
    with pytest.raises(ModelFileError, match=r"drone: select_items needs an item block in the state"):
        train_generator(drone, GeneratorTrainConfig(steps=1, select_items=True))
