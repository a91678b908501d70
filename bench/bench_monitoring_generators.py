"""What each monitoring robot's generator offers association: at held-out starts, how often some of its candidates
watch each box, under the reconstruction's path term and the exemplar prior's bandwidth.

The measure behind the monitoring preset's `generator_path_weight` and `generator_neighbours`
(`iail_models.protocol_job`). IAIL can only imitate "watch the red box" with a learner whose candidates include such a
motion; the Drone watches the red box in 10% of its episodes and the Wheeled Biped the blue one in 10%, so those rare
modes are what the protocol's distribution-mismatch pairs need. For each robot, the world's datasets at the preset's
300 episodes, a held-out set drawn with another seed, generators trained side by side (path weight 0, the paper's
per-step error, and 3), each sampled at several bandwidths (the prior's neighbours are read at sampling time, so
one training serves them all), and every candidate executed in the world:

- task: share of candidates watching some box;
- blue / red: share watching each box;
- any / >= 8: share of held-out starts where at least one / eight of the K candidates watch that box (the preset's
  team rule asks 8 passing; the agent-to-agent protocols need one);
- posterior: the decoded posterior mean of each held-out expert trajectory watches the expert's box.

`python bench/bench_monitoring_generators.py [episodes] [candidates]` (defaults 300 and 256, the protocol's).
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.intent import INTENT_METADATA_KEY
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

HELD_OUT = 100
PATH_WEIGHTS = (0.0, 3.0)
NEIGHBOURS = (4, 16, 64)
BOXES = ("blue_box", "red_box")


def _targets(outcomes) -> np.ndarray:
    return np.array([o.target if o.is_task and o.target else "" for o in outcomes])


def main(episodes: int = 300, candidates: int = 256) -> None:
    torch.set_num_threads(1)
    world = load_world("monitoring")
    robots = list(world.file.robots)
    with tempfile.TemporaryDirectory() as tmp:
        data, held = Path(tmp) / "data", Path(tmp) / "heldout"
        generate_datasets(world, episodes, 0, data, robots=robots)
        generate_datasets(world, HELD_OUT, 777, held, robots=robots)
        print(f"{episodes} episodes per robot, {HELD_OUT} held-out starts, {candidates} candidates each")
        header = f"{'robot':15s} {'path':>4s} {'nb':>3s} {'task':>5s}"
        for box in BOXES:
            header += f" {box[:-4] + ' share':>10s} {'any':>4s} {'>=8':>4s}"
        print(header + f" {'posterior':>9s} train s")
        for robot in robots:
            traj, test = load_trajectories(data / robot), load_trajectories(held / robot)
            n, k = len(test), candidates
            executor = WorldExecutor(world, robot)
            metadata = [test.metadata[i] for i in range(n) for _ in range(k)]
            starts = np.repeat(test.states, k, axis=0)
            expert = np.array([test.metadata[i][INTENT_METADATA_KEY].get("target") or "" for i in range(n)])
            for weight in PATH_WEIGHTS:
                start = time.perf_counter()
                generator = train_generator(traj, GeneratorTrainConfig(seed=0, path_weight=weight)).model
                seconds = time.perf_counter() - start
                decoded = np.asarray(generator.reconstruct(test.states, test.actions), dtype=np.float32)
                posterior = np.mean(_targets(executor(test.metadata, test.states, decoded)) == expert)
                for neighbours in NEIGHBOURS:
                    generator.config = replace(generator.config, neighbours=neighbours)
                    actions = np.asarray(generator.sample(test.states, k, seed=0), dtype=np.float32)
                    flat = actions.reshape(n * k, test.horizon, test.action_dim)
                    watched = _targets(executor(metadata, starts, flat)).reshape(n, k)
                    row = f"{robot:15s} {weight:4.0f} {neighbours:3d} {np.mean(watched != ''):5.0%}"
                    for box in BOXES:
                        hits = watched == box
                        row += f" {hits.mean():10.1%} {hits.any(1).mean():4.0%} {(hits.sum(1) >= 8).mean():4.0%}"
                    print(row + f" {posterior:9.0%} {seconds:7.0f}", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 300, int(args[1]) if len(args) > 1 else 256)
