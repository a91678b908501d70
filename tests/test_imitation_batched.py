"""Stacked evaluation of many robots' networks gives exactly what each robot's own model computes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from iail_data.robot_spec import get_robot_spec
from iail_data.trajectory import Normalizer
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.batched import build_groups
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.thresholds import Thresholds
from iail_models.model_files import ModelFileError
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig


def _robot(name: str, seed: int, angles: tuple[int, ...] = (), item_slots: tuple[int, ...] = ()):
    spec = get_robot_spec(name)
    s, h, a = spec.state_dim + spec.context_dim, spec.horizon, spec.action_dim
    rng = np.random.default_rng(seed)
    norm = Normalizer(rng.normal(size=s), rng.uniform(0.5, 2, s), rng.normal(size=a), rng.uniform(0.5, 2, a))
    torch.manual_seed(seed)
    gen = Generator(GeneratorConfig(name, s, h, a, angles=angles, item_slots=item_slots), norm).eval()
    enc = MotionEncoder(MotionEncoderConfig(name, s, h, a, embed_dim=32, angles=angles), norm).eval()
    return gen, enc, s


@pytest.mark.parametrize("merge", [True, False], ids=["padded", "exact-shape"])
def test_groups_match_each_models_own_forward(merge):
    gens, encs, dims = {}, {}, {}
    # Two tellos with different weights and angle columns; Pepper and the dual arm have other state, action and
    # horizon sizes (and the dual arm no angles): each robot's sin/cos weights must land on its own columns.
    # Pepper's decoder selects one of its item slots (`--select-items`): the slot its z chose must reach its own
    # columns of the first layer, and the others must read nothing there.
    bodies = [
        ("tello_a", "tello", (3,), ()),
        ("tello_b", "tello", (1, 3), ()),
        ("pepper", "pepper", (2,), (8, 3, 10)),
        ("dual_arm", "dual_arm", (), ()),
    ]
    for i, (name, body, angles, slots) in enumerate(bodies):
        gen, enc, s = _robot(body, seed=i, angles=angles, item_slots=slots)
        gens[name], encs[name], dims[name] = gen, enc, s
    groups = build_groups(gens, encs, merge=merge)
    # Padded, the four bodies share one group; exact-shape, only the two tellos do.
    assert sorted(len(g.robots) for g in groups) == ([4] if merge else [1, 1, 2])
    torch.manual_seed(5)
    for group in groups:
        own = [torch.randn(dims[r]) for r in group.robots]
        states = group.stack_states(own)
        z = torch.randn(len(group.robots), 7, group.latent_dim)
        actions = group.sample(states, z)
        emb = group.encode(states, actions)
        for i, robot in enumerate(group.robots):
            g = gens[robot]
            s = own[i][None].expand(7, -1)
            with torch.no_grad():
                expected = g.decode(g.normalize(s), z[i]) * g.action_std + g.action_mean
            torch.testing.assert_close(group.actions_of(i, actions), expected, rtol=1e-5, atol=1e-5)
            torch.testing.assert_close(emb[i], encs[robot].encode(s, expected), rtol=1e-5, atol=1e-5)


def test_imitator_step_is_deterministic_and_explained():
    gens, encs, states = {}, {}, {}
    for i, name in enumerate(["cuboat", "diablo"]):
        gen, enc, s = _robot(name, seed=10 + i)
        gens[name], encs[name], states[name] = gen, enc, np.zeros(s, np.float32)

    def texts(batch):
        v = torch.ones(len(batch), 32)
        v[:, 0] = -5.0  # "unknown" far from everything the random encoders produce on average
        return v / v.norm(dim=1, keepdim=True)

    imitator = Imitator(gens, encs, texts, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    spec = get_robot_spec("cuboat")
    demo = Demonstration(
        "cuboat", np.zeros(spec.state_dim, np.float32), np.ones((spec.horizon, spec.action_dim), np.float32)
    )
    a = imitator.step(demo, states, candidates=64, seed=3)
    b = imitator.step(demo, states, candidates=64, seed=3)
    assert a.decision.robot == b.decision.robot and a.decision.candidate == b.decision.candidate
    np.testing.assert_array_equal(a.actions, b.actions)
    assert set(a.candidates) == {"cuboat", "diablo"}
    assert a.candidates["diablo"].shape == (64, get_robot_spec("diablo").horizon, 3)
    assert a.decision.passing == {"cuboat": 64, "diablo": 64}  # thresholds that pass everything
    best = max((c for cs in a.decision.top.values() for c in cs), key=lambda c: c.v)
    assert (best.robot, best.index) == (a.decision.robot, a.decision.candidate)
    c = imitator.step(demo, states, candidates=64, seed=4)
    assert not np.array_equal(c.candidates["cuboat"], a.candidates["cuboat"])


def test_step_many_equals_one_decision_per_row():
    """The protocols' batched path makes the same choice as Eqs. 8-10 applied to each run alone."""
    from iail_models.imitation.association import associate

    gen, enc, s = _robot("monitor_drone", seed=4)

    def texts(batch):
        return torch.nn.functional.normalize(torch.ones(len(batch), 32), dim=1)

    imitator = Imitator(
        {"monitor_drone": gen}, {"monitor_drone": enc}, texts, "unknown", Thresholds(valid=-2.4, aligned=1.2)
    )
    rng = np.random.default_rng(0)
    states = rng.normal(size=(6, s)).astype(np.float32)
    demos = torch.nn.functional.normalize(torch.as_tensor(rng.normal(size=(6, 32)), dtype=torch.float32), dim=1)
    batch = imitator.step_many("monitor_drone", states, demos, candidates=32, seed=2)
    with torch.no_grad():
        actions = gen.sample(torch.as_tensor(states), 32, seed=2)
    for i in range(6):
        emb = enc.encode(torch.as_tensor(states[i : i + 1]).expand(32, -1), actions[i])
        one = associate({"monitor_drone": emb}, demos[i], imitator.unknown, imitator.thresholds)
        assert batch.decisions.chosen[i] == (-1 if one.inactive else one.candidate)
        if not one.inactive:
            np.testing.assert_allclose(batch.actions[i], actions[i, one.candidate].numpy(), rtol=1e-6)
        else:
            assert np.isnan(batch.actions[i]).all()
    assert 0 < batch.inactive.sum() < 6  # the thresholds leave some runs inactive and some not


def _with_exemplars(gen: Generator, count: int, seed: int) -> Generator:
    rng = np.random.default_rng(seed)
    c = gen.config
    gen.set_exemplars(
        rng.normal(size=(count, c.state_dim)).astype(np.float32),
        rng.normal(size=(count, c.horizon, c.action_dim)).astype(np.float32),
    )
    return gen


def test_group_prior_draws_each_robot_from_its_own_prior():
    """A padded group of an exemplar Tello (30 episodes), an exemplar Pepper (50) and a Cuboat on N(0, I)."""
    gens, encs, dims = {}, {}, {}
    for i, (name, count) in enumerate([("tello", 30), ("pepper", 50), ("cuboat", 0)]):
        gen, enc, s = _robot(name, seed=20 + i)
        gens[name], encs[name], dims[name] = (_with_exemplars(gen, count, i) if count else gen), enc, s
    # A group of one draws exactly what the generator's own `latents` draws from the same stream.
    (single,) = build_groups({"tello": gens["tello"]}, {"tello": encs["tello"]})
    state = torch.randn(dims["tello"])
    z_group = single.latents(single.stack_states([state]), 64, torch.Generator().manual_seed(3))
    z_own = gens["tello"].latents(gens["tello"].normalize(state[None]), 64, torch.Generator().manual_seed(3))
    torch.testing.assert_close(z_group, z_own, rtol=1e-5, atol=1e-5)

    for robot in ("tello", "pepper"):
        gens[robot].exemplar_sd.fill_(1e-6)  # z is then exactly one of the robot's own posterior means
    (group,) = build_groups(gens, encs, merge=True)
    states = group.stack_states([torch.randn(dims[r]) for r in group.robots])
    z = group.latents(states, 500, torch.Generator().manual_seed(4))
    for i, robot in enumerate(group.robots):
        if robot == "cuboat":
            assert abs(float(z[i].mean())) < 0.1 and abs(float(z[i].std()) - 1) < 0.1
            continue
        own = torch.cdist(z[i], gens[robot].exemplar_mu).min(1).values
        assert float(own.max()) < 1e-2, robot  # never a padded row, never another robot's exemplar


def test_body_kernel_draws_from_the_episodes_that_started_from_the_same_pose():
    """Pepper's exemplars: 20 that started from the query's own pose with another context (what it perceives), 20
    from another pose with the query's context. Over every column the second kind is nearer; over the body's, the
    first. Its group draws exactly what its own `latents` draws with either kernel."""
    gen, enc, s = _robot("pepper", seed=7)
    body = get_robot_spec("pepper").state_dim
    _with_exemplars(gen, 40, seed=8)
    rng = np.random.default_rng(9)
    states = np.zeros((40, s), dtype=np.float32)
    states[:20, body:] = 4.0 * rng.normal(size=(20, s - body))
    states[20:, :body] = 3.0
    states += 0.1 * rng.normal(size=states.shape).astype(np.float32)
    gen.exemplar_states.copy_(torch.as_tensor(states))
    gen.exemplar_mu.zero_()
    gen.exemplar_mu[:20, 0], gen.exemplar_mu[20:, 0] = 1.0, -1.0  # z[0] says which kind was drawn
    gen.exemplar_sd.fill_(1e-6)
    query = gen.state_mean.clone()  # normalised, the origin: the first kind's pose, the second kind's context
    drawn = {}
    for kernel, columns in (("state", 0), ("body", body)):
        gen.config = replace(gen.config, kernel_columns=columns)
        z_own = gen.latents(gen.normalize(query[None]), 200, torch.Generator().manual_seed(1))
        (group,) = build_groups({"pepper": gen}, {"pepper": enc})
        z_group = group.latents(group.stack_states([query]), 200, torch.Generator().manual_seed(1))
        torch.testing.assert_close(z_group, z_own, rtol=1e-5, atol=1e-5)
        drawn[kernel] = float((z_own[0, :, 0] > 0).float().mean())
    assert drawn == {"state": 0.0, "body": 1.0}
    assert gen.prior_description() == "exemplar: 4 nearest of 40 starts, over its own 8 columns"
    with pytest.raises(ModelFileError, match="kernel_columns must be 0 .every column. to 45, got 46"):
        replace(gen.config, kernel_columns=46)


def _with_dynamics(name: str, seed: int, reach: bool = False, body_frame: bool = False):
    """A robot whose encoder reads rollout features of a (randomly initialised) dynamics model and, with `reach`,
    the distances from its hand to the items (`iail_models.reach_geometry`, the camera turned and shifted); with
    `body_frame` the model's (x, y, theta) increments are the body frame's (`DynamicsConfig.pose`)."""
    from iail_models.dynamics import DynamicsConfig, ForwardModel
    from iail_models.reach_geometry import reach_geometry_of

    gen, enc, s = _robot(name, seed)
    spec = get_robot_spec(name)
    geometry = None
    if reach:
        geometry = reach_geometry_of(list(spec.state.names) + spec.context_names, spec.state_dim)
        geometry = replace(geometry, camera=(0.9, -0.3, 0.0, 0.3, 0.9, 0.0, 0.0, 0.0, 0.95, 0.1, -0.2, 1.2))
    cfg = MotionEncoderConfig(
        name,
        s,
        spec.horizon,
        spec.action_dim,
        embed_dim=32,
        dynamics=(
            DynamicsConfig(spec.state_dim, spec.action_dim, (2,), pose=(0, 1, 2))
            if body_frame
            else DynamicsConfig(spec.state_dim, spec.action_dim, (0,))
        ),
        reach=geometry,
    )
    torch.manual_seed(seed + 100)
    norm = Normalizer(enc.state_mean.numpy(), enc.state_std.numpy(), enc.action_mean.numpy(), enc.action_std.numpy())
    enc = MotionEncoder(cfg, norm).eval()
    ForwardModel(cfg.dynamics)  # the same construction the encoder used: its weights stay the random ones
    return gen, enc, s


@pytest.mark.parametrize("merge", [True, False], ids=["padded", "exact-shape"])
def test_groups_with_rollout_encoders_match_each_models_own_forward(merge):
    gens, encs, dims = {}, {}, {}
    # Pepper and Cuboat read rollouts, the dual arm does not: one padded group holds both kinds. Pepper also reads
    # the distances from its hand to the items, and its model learns the base's increments in the body frame.
    for i, (name, rollout) in enumerate([("pepper", True), ("cuboat", True), ("dual_arm", False)]):
        pepper = name == "pepper"
        if rollout:
            gen, enc, s = _with_dynamics(name, seed=20 + i, reach=pepper, body_frame=pepper)
        else:
            gen, enc, s = _robot(name, 20 + i)
        assert (enc.config.reach is not None) == pepper
        assert bool(enc.config.dynamics and enc.config.dynamics.pose) == pepper
        gens[name], encs[name], dims[name] = gen, enc, s
    groups = build_groups(gens, encs, merge=merge)
    torch.manual_seed(6)
    for group in groups:
        own = [torch.randn(dims[r]) for r in group.robots]
        states = group.stack_states(own)
        actions = group.sample(states, torch.randn(len(group.robots), 5, group.latent_dim))
        emb = group.encode(states, actions)
        for i, robot in enumerate(group.robots):
            s = own[i][None].expand(5, -1)
            expected = encs[robot].encode(s, group.actions_of(i, actions))
            torch.testing.assert_close(emb[i], expected, rtol=1e-5, atol=1e-5)
