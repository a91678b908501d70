"""Seconds per method for the full monitoring + picking protocols (500 runs x 3 seeds on all 25 pairs: 37,500 runs
per method), every method in one batched pass, against the issue's goal of 2 minutes per method on this CPU.

Models: each robot's generator trained here (the project's trainer, 300 steps on 200 expert runs); motion encoders at
the reference size (3 x 128, 64-d) with what `iail protocol`'s presets give them: per-step action stats, a
learned-dynamics rollout of the reference size (weights random: the timing does not depend on them) and, for the
UR5 arms, the item reading; baselines trained here (300 steps). IAIL's thresholds are set so that every
decision acts, the slowest case (every run executed). The three seeds reuse one trained set: the protocol's cost does
not depend on the weights' values. Demonstrations are generated once per world and shared by all methods, as
`iail eval` does; each method's time is that shared cost plus its own inference plus its share of the batched
executions.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from iail_data.robot_spec import get_robot_spec
from iail_data.sim.describe import describe_intent
from iail_data.sim.loader import load_world
from iail_data.trajectory import Normalizer, Trajectories
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.baselines.density import DensityConfig, train_density_baseline
from iail_models.baselines.description import DescriptionBaseline, DescriptionConfig, train_language_policy
from iail_models.bundle import IntentionBundle
from iail_models.dynamics import DynamicsConfig
from iail_models.evaluation import paper_numbers as pn
from iail_models.evaluation.protocols import ProtocolConfig, SeedModels, demonstrations, run_world_protocol
from iail_models.evaluation.scores import METHODS
from iail_models.imitation.imitator import Imitator
from iail_models.imitation.thresholds import Thresholds
from iail_models.item_selection import item_slot_columns
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig, with_per_step_action_stats
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

RUNS, SEEDS, TRAIN_RUNS, TRAIN_STEPS, GOAL_S = 500, 3, 200, 300, 120.0


def _trajectories(robot: str, demos) -> Trajectories:
    a = demos.actions.reshape(-1, demos.actions.shape[-1])
    norm = Normalizer(demos.states.mean(0), demos.states.std(0) + 1e-3, a.mean(0), a.std(0) + 1e-3)
    n = demos.states.shape[0]
    return Trajectories(
        robot=robot,
        root=Path("."),
        states=demos.states,
        actions=demos.actions,
        episode_index=np.arange(n),
        tasks=[describe_intent(i) for i in demos.intents],
        metadata=[{} for _ in range(n)],
        normalizer=norm,
        state_names=[f"s{i}" for i in range(demos.states.shape[1])],
        action_names=[f"a{i}" for i in range(demos.actions.shape[2])],
    )


def _preset_encoder(robot: str, t: Trajectories) -> MotionEncoder:
    """The robot's motion encoder as `ProtocolSettings.for_world` trains it (the weights aside)."""
    spec = get_robot_spec(robot)
    slots = item_slot_columns(list(spec.state.names) + spec.context_names)
    config = MotionEncoderConfig(
        robot=robot,
        state_dim=t.state_dim,
        horizon=t.horizon,
        action_dim=t.action_dim,
        action_stats="per_step",
        item_slots=slots or (),
        dynamics=DynamicsConfig(spec.state_dim, t.action_dim, ()),
    )
    torch.manual_seed(1)
    return MotionEncoder(config, with_per_step_action_stats(t.normalizer, t.actions)).eval()


def _models(world, pairs) -> tuple[list[SeedModels], float]:
    start = time.perf_counter()
    train = {r: demonstrations(world, r, TRAIN_RUNS, seed=7) for r in world.robots}
    trajs = {r: _trajectories(r, d) for r, d in train.items()}
    gens = {
        r: train_generator(t, GeneratorTrainConfig(steps=TRAIN_STEPS, checkpoint_every=10**9)).model.eval()
        for r, t in trajs.items()
    }
    texts = sorted({t for tr in trajs.values() for t in tr.tasks})
    annotation = AnnotationEncoder(AnnotationEncoderConfig())
    annotation.load_cache(
        texts + ["unknown"], torch.randn(len(texts) + 1, 384, generator=torch.Generator().manual_seed(0))
    )
    encoders = {r: _preset_encoder(r, t) for r, t in trajs.items()}
    bundle = IntentionBundle(encoders, annotation.eval(), vocabulary=texts)
    imitator = Imitator(gens, encoders, bundle.encode_text, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    density = {}
    for d, le in sorted({tuple(sorted(p)) for p in pairs}):
        fit = train_density_baseline(
            gens[d],
            gens[le],
            (trajs[d].states, trajs[d].actions),
            (trajs[le].states, trajs[le].actions),
            DensityConfig(steps=TRAIN_STEPS),
        )
        density[pn.Pair(d, le)], density[pn.Pair(le, d)] = fit, fit if d == le else fit.reversed()
    description = {}
    for r, t in trajs.items():
        policy = train_language_policy(
            r,
            t.states,
            t.actions,
            [[x] for x in t.tasks],
            bundle.encode_text,
            t.normalizer,
            DescriptionConfig(steps=TRAIN_STEPS),
        )
        description[r] = DescriptionBaseline(bundle, texts, policy)
    models = [SeedModels(seed=s, imitator=imitator, density=density, description=description) for s in range(SEEDS)]
    return models, time.perf_counter() - start


def main() -> None:
    # One intra-op thread: on this shared 2-core machine two threads contend with the other engineers' processes and
    # ran the baselines' training 20x slower (see iail_models/baselines/threads.py).
    torch.set_num_threads(1)
    per_method = dict.fromkeys(METHODS, 0.0)
    total_wall = 0.0
    for kind, pairs in (("monitoring", pn.MONITOR_PAIRS), ("picking", pn.PICKING_PAIRS)):
        world = load_world(kind)
        models, setup = _models(world, pairs)
        timings: dict[str, float] = {}
        start = time.perf_counter()
        scores = run_world_protocol(world, pairs, models, ProtocolConfig(runs=RUNS), timings=timings)
        wall = time.perf_counter() - start
        total_wall += wall
        runs = len(pairs) * RUNS * SEEDS
        print(
            f"{kind}: {len(pairs)} pairs x {RUNS} runs x {SEEDS} seeds = {runs} runs per method; "
            f"model setup {setup:.1f} s (not counted); protocol wall {wall:.1f} s for all methods"
        )
        print(f"  demonstrations (shared): {timings.get('demonstrations', 0):.1f} s")
        for m in METHODS:
            own = timings.get(f"act:{m}", 0.0) + timings.get(f"execute:{m}", 0.0)
            per_method[m] += own + timings.get("demonstrations", 0.0)
            mean = np.mean([scores.get(m, p).scores.mean() for p in pairs])
            print(
                f"  {m:12s} inference {timings.get(f'act:{m}', 0):6.1f} s, execution share "
                f"{timings.get(f'execute:{m}', 0):6.1f} s, mean score {mean:+.3f}"
            )
    print(f"all three methods in one pass: {total_wall:.1f} s for {3 * 25 * RUNS * SEEDS} runs")
    for m in METHODS:
        print(
            f"{m:12s} {per_method[m]:6.1f} s for 37,500 runs (goal < {GOAL_S:.0f} s): ratio to goal "
            f"{per_method[m] / GOAL_S:.2f}"
        )


if __name__ == "__main__":
    main()
