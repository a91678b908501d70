"""How precisely a generator reproduces what it was shown, with and without the reconstruction's path term.

The measure behind `GeneratorConfig.path_weight` (`iail_models.generator`). For each robot of the team world (Pepper
and Diablo by default, the two whose generators lose the team's steps), expert datasets and a held-out set drawn with
another seed; then generators trained side by side on the same data and seed, one per setting, and scored on the
held-out start states:

- posterior: the decoded posterior mean of each held-out expert trajectory achieves the expert's exact intent (how
  precise the decoder is once z is right);
- prior task / prior intent: of 16 prior samples per held-out start, the share achieving any task / the expert's exact
  intent (what association has to choose from).

Settings: path weight 0 (the paper's per-step error only), 3, and 3 with beta_KL 3. Side by side in one run, so the
ratios hold on a loaded machine. `python bench/bench_generator_path.py [robots] [episodes] [steps]` (defaults:
pepper,diablo 2400 6000; the README's figures are at the large quickstart's 9,600 episodes and 12,000 steps).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import torch

from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.evaluation.generator_quality import generator_quality
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

HELD_OUT, SAMPLES_PER_STATE, WIDTH = 200, 16, 256
SETTINGS = {
    "path 0": dict(path_weight=0.0),
    "path 3": dict(path_weight=3.0),
    "path 3, beta 3": dict(path_weight=3.0, beta_kl=3.0),
}


def main(robots: list[str] | None = None, episodes: int = 2400, steps: int = 6000) -> None:
    torch.set_num_threads(1)
    robots = robots or ["pepper", "diablo"]
    world = load_world("team")
    with tempfile.TemporaryDirectory() as tmp:
        data, held = Path(tmp) / "data", Path(tmp) / "heldout"
        generate_datasets(world, episodes, 0, data, robots=robots)
        generate_datasets(world, HELD_OUT, 777, held, robots=robots)
        print(f"{episodes} episodes per robot, {steps} steps, width {WIDTH}; {HELD_OUT} held-out starts")
        print(f"{'robot':10s} {'setting':16s} {'posterior':>9s} {'prior task':>10s} {'prior intent':>12s} train s")
        for robot in robots:
            traj = load_trajectories(data / robot)
            for name, extra in SETTINGS.items():
                config = GeneratorTrainConfig(steps=steps, seed=0, width=WIDTH, lr_schedule="cosine", **extra)
                start = time.perf_counter()
                generator = train_generator(traj, config).model
                seconds = time.perf_counter() - start
                q = generator_quality(generator, held / robot, world, SAMPLES_PER_STATE, limit=HELD_OUT)
                posterior = q.posterior_rate
                print(
                    f"{robot:10s} {name:16s} {posterior:9.0%} {q.task_rate:10.0%} {q.expert_intent_rate:12.0%} "
                    f"{seconds:8.0f}",
                    flush=True,
                )


if __name__ == "__main__":
    args = sys.argv[1:]
    main(
        args[0].split(",") if args else None,
        int(args[1]) if len(args) > 1 else 2400,
        int(args[2]) if len(args) > 2 else 6000,
    )
