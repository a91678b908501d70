"""Why a generator's prior samples miss where its posterior decodes hit, and the decoder that fixes part of it.

A study of a design choice, on one UR5 arm of the picking world: 3,000 expert episodes (four items at random places
on its table), a held-out set drawn with another seed, generators trained with the reconstruction's path term
(`GeneratorConfig.path_weight` = 3). Measured at the held-out starts:

- the product's decoder (an MLP over state and z): the posterior mean of each held-out pick decodes into a motion
  that picks the expert's item almost always, but its prior samples achieve a pick about 1% of the time, at any
  beta_KL: z codes *where* the item is (a continuous point), not *which* one, so a z drawn from any prior names a
  point where no item lies;
- the item-selecting decoder (`--select-items`, `iail_models.item_selection`), which attends from z over the
  state's item slots and reads the selected slot's features beside the state and z: with beta_KL high enough that
  z can carry little more than the choice, the prior samples pick far more often.

`python bench/bench_item_selecting_decoder.py [episodes] [steps]` (defaults 3000 3000; about 3 min here).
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

ROBOT, HELD_OUT, SAMPLES_PER_STATE = "ur5_left", 100, 16


def main(episodes: int = 3000, steps: int = 3000) -> None:
    torch.set_num_threads(1)
    world = load_world("picking")
    with tempfile.TemporaryDirectory() as tmp:
        data, held = Path(tmp) / "data", Path(tmp) / "heldout"
        generate_datasets(world, episodes, 0, data, robots=[ROBOT])
        generate_datasets(world, HELD_OUT, 777, held, robots=[ROBOT])
        traj = load_trajectories(data / ROBOT)
        print(f"{ROBOT}: {episodes} episodes, {steps} steps, path weight 3, N(0, I) prior; {HELD_OUT} held-out starts")
        print(f"{'decoder':16s} {'beta_KL':>7s} {'KL':>6s} {'posterior':>9s} {'prior: a pick':>13s} {'the item':>8s} s")
        for selecting in (False, True):
            for beta in (1.0, 10.0, 30.0):
                config = GeneratorTrainConfig(
                    steps=steps, seed=0, path_weight=3.0, beta_kl=beta, prior="standard", select_items=selecting
                )
                start = time.perf_counter()
                generator = train_generator(traj, config).model
                seconds = time.perf_counter() - start
                with torch.no_grad():
                    s_n, a_n = generator.normalize(torch.as_tensor(traj.states), torch.as_tensor(traj.actions))
                    mu, logvar = generator.posterior(s_n, a_n)
                    kl = float((0.5 * (mu**2 + logvar.exp() - 1.0 - logvar)).sum(1).mean())
                q = generator_quality(generator, held / ROBOT, world, SAMPLES_PER_STATE, limit=HELD_OUT)
                print(
                    f"{'item-selecting' if selecting else 'MLP (product)':16s} {beta:7.0f} {kl:6.1f} "
                    f"{q.posterior_rate:9.0%} {q.task_rate:13.0%} "
                    f"{q.expert_intent_rate:8.0%} {seconds:.0f}",
                    flush=True,
                )


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 3000, int(args[1]) if len(args) > 1 else 3000)
