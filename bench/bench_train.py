"""Training speed: joint intention steps/s at batch 256 with cached text embeddings (goal >= 150 on 2 CPU cores),
both losses and 1 vs 2 torch threads side by side, and generator steps/s for the seven team robots."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import torch

from iail_data.robot_spec import list_robot_specs
from iail_data.trajectory import load_trajectories
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from tests.goal_datasets import write_goal_dataset

WARMUP, STEPS, BATCH = 20, 200, 256


def _team_datasets(tmp: Path) -> list[Path]:
    robots = [s.name for s in list_robot_specs() if s.world == "team"]
    return [write_goal_dataset(tmp / r, r, 30, seed=i) for i, r in enumerate(robots)]


def _intention_rate(corpus, loss: str, threads: int) -> float:
    torch.set_num_threads(threads)
    cfg = IntentionTrainConfig(steps=WARMUP + STEPS, batch_size=BATCH, loss=loss, checkpoint_every=10**9)
    marks: dict[int, float] = {}
    train_intention(corpus, cfg, on_step=lambda step, _loss: marks.__setitem__(step, time.perf_counter()))
    return STEPS / (marks[WARMUP + STEPS] - marks[WARMUP])


def _generator_rate(root: Path, threads: int, steps: int = 200) -> float:
    torch.set_num_threads(threads)
    traj = load_trajectories(root)
    marks: dict[int, float] = {}
    cfg = GeneratorTrainConfig(steps=steps + WARMUP, checkpoint_every=10**9)
    train_generator(traj, cfg, on_step=lambda step, _loss: marks.__setitem__(step, time.perf_counter()))
    return steps / (marks[steps + WARMUP] - marks[WARMUP])


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        roots = _team_datasets(Path(tmp))
        corpus = build_corpus([load_labelled_dataset(r) for r in roots], holdout_fraction=0.1, seed=0)
        rows = sum(len(r) for r in corpus.train.values())
        print(f"machine load average (1 min) {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print(f"intention space: {len(corpus.robots)} robots, {rows} training rows, batch {BATCH}, cached text")
        for loss in ("improved", "paper"):
            rates = {t: _intention_rate(corpus, loss, t) for t in (1, 2)}
            verdict = "met" if max(rates.values()) >= 150 else "NOT met"
            print(f"  loss={loss:8s} 1 thread {rates[1]:7.1f} steps/s   2 threads {rates[2]:7.1f} steps/s   "
                  f"2/1 ratio {rates[2] / rates[1]:.2f}   goal >= 150: {verdict}")  # fmt: skip
        gen_rates = [_generator_rate(r, 1) for r in roots]
        default = GeneratorTrainConfig()
        total = sum(default.steps / r for r in gen_rates)
        lo, hi = min(gen_rates), max(gen_rates)
        print(f"generators (batch {default.batch_size}, 1 thread): {lo:.0f}-{hi:.0f} steps/s; "
              f"all {len(roots)} at the default {default.steps} steps: {total:.0f} s")  # fmt: skip
        intention_default = IntentionTrainConfig()
        best = _intention_rate(corpus, "improved", 1)
        print(f"intention space at the default {intention_default.steps} steps: {intention_default.steps / best:.0f} s")


if __name__ == "__main__":
    main()
