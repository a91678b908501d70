"""Training speed: joint intention steps/s at batch 256 with cached text embeddings (goal >= 150 on 2 CPU cores),
both losses and 1 vs 2 torch threads side by side, and generator steps/s for the seven team robots.

The intention rate is measured on two corpora: the team world's simulated datasets labelled by the automatic
annotator (the quickstart's kind of data: 3-5 labels per episode with rephrasings, so a batch holds a couple of
hundred distinct texts), and small goal datasets with a handful of texts (the loss's columns are few there, so the
step is cheaper; kept for comparison with earlier runs)."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import torch

from iail_data.annotation.auto import auto_annotate
from iail_data.robot_spec import list_robot_specs
from iail_data.sim.generate import generate_datasets
from iail_data.trajectory import load_trajectories
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from tests.goal_datasets import write_goal_dataset

WARMUP, STEPS, BATCH = 20, 200, 256
TEAM_EPISODES = 150  # per robot: enough rows that a batch's texts are as varied as the quickstart's


def _team_datasets(tmp: Path) -> list[Path]:
    robots = [s.name for s in list_robot_specs() if s.world == "team"]
    return [write_goal_dataset(tmp / r, r, 30, seed=i) for i, r in enumerate(robots)]


def _team_world_datasets(tmp: Path) -> list[Path]:
    roots = [r.root for r in generate_datasets("team", TEAM_EPISODES, 0, tmp / "team").robots]
    for root in roots:
        auto_annotate(root, seed=0)
    return roots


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


def _intention_rates(name: str, roots: list[Path]):
    corpus = build_corpus([load_labelled_dataset(r) for r in roots], holdout_fraction=0.1, seed=0)
    rows = sum(len(r) for r in corpus.train.values())
    print(f"intention space on {name}: {len(corpus.robots)} robots, {rows} training rows, "
          f"{len(corpus.vocabulary)} texts, batch {BATCH}, cached text")  # fmt: skip
    for loss in ("improved", "paper"):
        rates = {t: _intention_rate(corpus, loss, t) for t in (1, 2)}
        verdict = "met" if max(rates.values()) >= 150 else "NOT met"
        print(f"  loss={loss:8s} 1 thread {rates[1]:7.1f} steps/s   2 threads {rates[2]:7.1f} steps/s   "
              f"2/1 ratio {rates[2] / rates[1]:.2f}   goal >= 150: {verdict}")  # fmt: skip
    return corpus


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        print(f"machine load average (1 min) {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        team = _team_world_datasets(Path(tmp))
        corpus = _intention_rates(f"the team world's auto-annotated datasets ({TEAM_EPISODES} episodes each)", team)
        roots = _team_datasets(Path(tmp))
        _intention_rates("goal datasets (few texts)", roots)
        gen_rates = [_generator_rate(r, 1) for r in roots]
        default = GeneratorTrainConfig()
        total = sum(default.steps / r for r in gen_rates)
        lo, hi = min(gen_rates), max(gen_rates)
        print(f"generators (batch {default.batch_size}, 1 thread): {lo:.0f}-{hi:.0f} steps/s; "
              f"all {len(roots)} at the default {default.steps} steps: {total:.0f} s")  # fmt: skip
        intention_default = IntentionTrainConfig()
        best = _intention_rate(corpus, "improved", 1)
        print(f"intention space at the default {intention_default.steps} steps (team-world labels, 1 thread): "
              f"{intention_default.steps / best:.0f} s")  # fmt: skip


if __name__ == "__main__":
    main()
