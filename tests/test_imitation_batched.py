"""Stacked evaluation of many robots' networks gives exactly what each robot's own model computes."""

from __future__ import annotations

import numpy as np
import torch

from iail_data.robot_spec import get_robot_spec
from iail_data.trajectory import Normalizer
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.batched import build_groups
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.thresholds import Thresholds
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig


def _robot(name: str, seed: int):
    spec = get_robot_spec(name)
    s, h, a = spec.state_dim + spec.context_dim, spec.horizon, spec.action_dim
    rng = np.random.default_rng(seed)
    norm = Normalizer(rng.normal(size=s), rng.uniform(0.5, 2, s), rng.normal(size=a), rng.uniform(0.5, 2, a))
    torch.manual_seed(seed)
    gen = Generator(GeneratorConfig(name, s, h, a), norm).eval()
    enc = MotionEncoder(MotionEncoderConfig(name, s, h, a, embed_dim=32), norm).eval()
    return gen, enc, s


def test_groups_match_each_models_own_forward():
    gens, encs, dims = {}, {}, {}
    # Two tellos with different weights share one group; pepper has its own shapes.
    for i, (name, body) in enumerate([("tello_a", "tello"), ("tello_b", "tello"), ("pepper", "pepper")]):
        gen, enc, s = _robot(body, seed=i)
        gens[name], encs[name], dims[name] = gen, enc, s
    groups = build_groups(gens, encs)
    assert sorted(len(g.robots) for g in groups) == [1, 2]
    torch.manual_seed(5)
    for group in groups:
        states = torch.randn(len(group.robots), dims[group.robots[0]])
        z = torch.randn(len(group.robots), 7, group.latent_dim)
        actions = group.sample(states, z)
        emb = group.encode(states, actions)
        for i, robot in enumerate(group.robots):
            g = gens[robot]
            with torch.no_grad():
                expected = g.decode(g.normalize(states[i : i + 1]).expand(7, -1), z[i]) * g.action_std + g.action_mean
            torch.testing.assert_close(actions[i], expected, rtol=1e-5, atol=1e-5)
            torch.testing.assert_close(emb[i], encs[robot].encode(states[i : i + 1].expand(7, -1), expected),
                                       rtol=1e-5, atol=1e-5)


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
    demo = Demonstration("cuboat", np.zeros(spec.state_dim, np.float32),
                         np.ones((spec.horizon, spec.action_dim), np.float32))
    a = imitator.step(demo, states, candidates=64, seed=3)
    b = imitator.step(demo, states, candidates=64, seed=3)
    assert a.decision.robot == b.decision.robot and a.decision.candidate == b.decision.candidate
    np.testing.assert_array_equal(a.actions, b.actions)
    assert set(a.candidates) == {"cuboat", "diablo"} and a.candidates["diablo"].shape == (64, 20, 3)
    assert a.decision.passing == {"cuboat": 64, "diablo": 64}  # thresholds that pass everything
    best = max((c for cs in a.decision.top.values() for c in cs), key=lambda c: c.v)
    assert (best.robot, best.index) == (a.decision.robot, a.decision.candidate)
    c = imitator.step(demo, states, candidates=64, seed=4)
    assert not np.array_equal(c.candidates["cuboat"], a.candidates["cuboat"])
