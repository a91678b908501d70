"""Cost of one association step (sampling, encoding, scoring, selection) against the machine's own matmul rate.

Timing does not depend on what the weights have learned, so the networks are the real Generator and MotionEncoder
classes at the real robots' sizes with their initial weights; model loading is excluded as the issue asks.
"""

from __future__ import annotations

import copy
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iail_data.intent import Intent
from iail_data.robot_spec import get_robot_spec
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.dynamics import DynamicsConfig, pose_columns
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.association import MOST_PASSING
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.intent_check import IntentCheck, known_intents
from iail_models.imitation.thresholds import Thresholds
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig
from iail_models.reach_geometry import reach_geometry_of

TEAM = ["cuboat", "single_arm", "pepper", "diablo"]
EMBED = 64
EXEMPLARS = 600


def _models(robot: str, spec_of: str | None = None):
    spec = get_robot_spec(spec_of or robot)
    s = spec.state_dim + spec.context_dim
    torch.manual_seed(0)
    gen = Generator(GeneratorConfig(robot, s, spec.horizon, spec.action_dim)).eval()
    # The default exemplar prior, with as many stored episodes as the quickstart trains on (its cost is part of a step).
    rng = np.random.default_rng(0)
    gen.set_exemplars(
        rng.normal(size=(EXEMPLARS, s)).astype(np.float32),
        rng.normal(size=(EXEMPLARS, spec.horizon, spec.action_dim)).astype(np.float32),
    )
    enc = MotionEncoder(MotionEncoderConfig(robot, s, spec.horizon, spec.action_dim, embed_dim=EMBED)).eval()
    return gen, enc, s


def _with_rollout(encoder: MotionEncoder, reach: bool = False, body_frame: bool = False) -> MotionEncoder:
    """The same robot's encoder reading rollout features of a dynamics model of the reference size (weights random:
    the timing does not depend on them); the body is the spec's robot state, without the context. With `reach`, the
    robots with a hand and perceived items also read the hand-to-item distances (`iail_models.reach_geometry`); with
    `body_frame` the mobile bases' models learn their increments in the body frame (`DynamicsConfig.pose`)."""
    cfg = encoder.config
    spec = get_robot_spec(cfg.robot)
    names = list(spec.state.names)
    angles = (min(2, spec.state_dim - 1),)
    pose = pose_columns(names, angles) if body_frame else ()
    dynamics = DynamicsConfig(spec.state_dim, cfg.action_dim, angles, pose=pose)
    geometry = reach_geometry_of(list(spec.state.names) + spec.context_names, spec.state_dim) if reach else None
    torch.manual_seed(1)
    return MotionEncoder(dataclasses.replace(cfg, dynamics=dynamics, reach=geometry)).eval()


def _text_encoder(texts):
    rng = np.random.default_rng(len(texts))
    v = torch.as_tensor(rng.normal(size=(len(texts), EMBED)), dtype=torch.float32)
    return v / v.norm(dim=1, keepdim=True)


def _imitator(robots: list[str], spec_of: dict[str, str] | None = None):
    gens, encs, states = {}, {}, {}
    for r in robots:
        gen, enc, s = _models(r, (spec_of or {}).get(r))
        gens[r], encs[r], states[r] = gen, enc, np.zeros(s, np.float32)
    return Imitator(gens, encs, _text_encoder, "unknown", Thresholds()), states


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times)


def _matmul_gflops() -> float:
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    a @ b
    t = time.perf_counter()
    reps = 5
    for _ in range(reps):
        a @ b
    return reps * 2 * 2048**3 / (time.perf_counter() - t) / 1e9


def _network_flops_per_candidate(imitator: Imitator, robot: str) -> float:
    flops = 0
    for module in (imitator.generators[robot].decoder, imitator.motion_encoders[robot].net):
        flops += sum(2 * m.in_features * m.out_features for m in module.modules() if isinstance(m, nn.Linear))
    return flops


def main() -> None:
    torch.set_num_threads(2)
    demo_spec = get_robot_spec("tello")
    demo = Demonstration(
        robot="cuboat",
        state=np.zeros(get_robot_spec("cuboat").state_dim, np.float32),
        actions=np.zeros((demo_spec.horizon, get_robot_spec("cuboat").action_dim), np.float32),
    )
    imitator, states = _imitator(TEAM)
    target = imitator.embed_demonstration(demo)

    result = imitator.step(target, states, candidates=256)
    split = {k: [] for k in ("sampling", "encoding", "scoring", "total")}
    for i in range(50):
        r = imitator.step(target, states, candidates=256, seed=i)
        for k in split:
            split[k].append(r.timings_ms[k])
    med = {k: statistics.median(v) for k, v in split.items()}
    print(f"one step, 4 learners x 256 candidates: median {med['total']:.2f} ms (goal <= 5 ms)")
    print(
        f"  sampling {med['sampling']:.2f} ms, encoding {med['encoding']:.2f} ms, scoring+selection "
        f"{med['scoring']:.2f} ms; decision: {result.decision.robot or 'inactive'}"
    )

    paper_prior = {r: copy.deepcopy(g) for r, g in imitator.generators.items()}
    for g in paper_prior.values():
        g.config = dataclasses.replace(g.config, prior="standard")

    def step_ms(generators, encoders) -> float:
        """The median over 50 steps of an imitator with these networks, on the same demonstration and states."""
        other = Imitator(generators, encoders, _text_encoder, "unknown", Thresholds())
        return statistics.median(
            other.step(target, states, candidates=256, seed=i).timings_ms["total"] for i in range(50)
        )

    paper_ms = step_ms(paper_prior, imitator.motion_encoders)
    print(
        f"  the same step with the paper's N(0, I) prior: {paper_ms:.2f} ms; the exemplar prior costs "
        f"{med['total'] - paper_ms:+.2f} ms ({med['total'] / paper_ms:.2f}x)"
    )
    rollout_ms = step_ms(imitator.generators, {r: _with_rollout(e) for r, e in imitator.motion_encoders.items()})
    print(
        f"  the same step with rollout-feature encoders (`--rollout`, a dynamics model per robot): {rollout_ms:.2f} ms "
        f"({rollout_ms / med['total']:.2f}x the default)"
    )
    reaching = {r: _with_rollout(e, reach=True) for r, e in imitator.motion_encoders.items()}
    reach_ms = step_ms(imitator.generators, reaching)
    print(
        f"  and with reach features too (`--reach-features`: Single-Arm's and Pepper's hand-to-item distances): "
        f"{reach_ms:.2f} ms ({reach_ms / rollout_ms:.2f}x the rollout step)"
    )
    turning = {r: _with_rollout(e, reach=True, body_frame=True) for r, e in imitator.motion_encoders.items()}
    reach_again_ms = step_ms(imitator.generators, reaching)  # measured again beside it: the machine drifts
    body_ms = step_ms(imitator.generators, turning)
    print(
        f"  and with the mobile bases' dynamics in their own frame (`--dynamics-body-frame`): {body_ms:.2f} ms "
        f"({body_ms / reach_again_ms:.2f}x the reach step, {reach_again_ms:.2f} ms in the same run)"
    )

    # The intent check reads every candidate against the labels of the intents a calibrated bundle stores: those of
    # its held-out data, here the quickstart's held-out size (40 episodes per robot) drawn afresh.
    with tempfile.TemporaryDirectory() as tmp:
        world = load_world("team")
        generate_datasets(world, 40, 7, Path(tmp))
        intents = known_intents(m for root in sorted(Path(tmp).iterdir()) for m in load_trajectories(root).metadata)
    check = IntentCheck([Intent.from_dict(d) for d in intents], _text_encoder)
    checked = Imitator(imitator.generators, imitator.motion_encoders, _text_encoder, "unknown", Thresholds())
    checked.intent_check = check
    for k in (256, 4096):
        plain_ms = _median_ms(lambda k=k: imitator.step(target, states, candidates=k), 10 if k > 256 else 50)
        check_ms = _median_ms(lambda k=k: checked.step(target, states, candidates=k), 10 if k > 256 else 50)
        print(
            f"  the same step with the intent check ({len(intents)} intents, {check._texts.shape[0]} labels), "
            f"K={k}: {check_ms:.2f} ms against {plain_ms:.2f} ms ({check_ms / plain_ms:.2f}x)"
        )

    # The large preset's minimum of passing candidates and allocation by the most passing: thresholds that pass every
    # candidate here, so that both rules do their work, against the paper's rules at the same thresholds.
    everyone = Thresholds(valid=-10.0, aligned=0.0)
    paper_rules = Imitator(imitator.generators, imitator.motion_encoders, _text_encoder, "unknown", everyone)
    preset_rules = Imitator(
        imitator.generators, imitator.motion_encoders, _text_encoder, "unknown", everyone, min_passing=8,
        allocation=MOST_PASSING,
    )  # fmt: skip
    for k in (256, 4096):
        repeats = 10 if k > 256 else 50
        paper_ms = _median_ms(lambda k=k: paper_rules.step(target, states, candidates=k), repeats)
        preset_ms = _median_ms(lambda k=k: preset_rules.step(target, states, candidates=k), repeats)
        print(
            f"  the same step with --min-passing 8 --allocation most-passing, K={k}: {preset_ms:.2f} ms against "
            f"{paper_ms:.2f} ms with the paper's rules ({preset_ms / paper_ms:.2f}x)"
        )

    print("growth with K (4 learners):")
    for k in (16, 64, 256, 1024, 4096):
        ms = _median_ms(lambda k=k: imitator.step(target, states, candidates=k), 10)
        print(f"  K={k:5d}: {ms:8.2f} ms")

    print("growth with robots (K=256; copies of the four learners' bodies):")
    for n in (4, 16, 64, 256, 1000):
        names = [f"robot{i}" for i in range(n)]
        big, big_states = _imitator(names, {name: TEAM[i % 4] for i, name in enumerate(names)})
        ms = _median_ms(lambda b=big, s=big_states: b.step(target, s, candidates=256), 3 if n >= 256 else 5)
        goal = "  (goal <= 1000 ms)" if n == 1000 else ""
        print(f"  {n:5d} robots: {ms:9.1f} ms{goal}")

    peak = _matmul_gflops()
    flops = sum(_network_flops_per_candidate(imitator, r) for r in TEAM)
    for k in (256, 4096, 16384):
        ms = _median_ms(lambda k=k: imitator.step(target, states, candidates=k), 5)
        rate = flops * k / (ms / 1e3) / 1e9
        print(
            f"  K={k:5d}: networks' {rate:6.1f} GFLOP/s = {100 * rate / peak:5.1f}% of the machine's "
            f"{peak:.0f} GFLOP/s dense 2048x2048 float32 matmul (goal >= 30% at large batches)"
        )


if __name__ == "__main__":
    main()
