"""Why a generator's prior samples miss where its posterior decodes hit, and a decoder that fixes part of it.

A study of a design choice, on one UR5 arm of the picking world: 3,000 expert episodes (four items at random places
on its table), a held-out set drawn with another seed, generators trained with the reconstruction's path term
(`GeneratorConfig.path_weight` = 3). Measured at the held-out starts:

- the product's decoder (an MLP over state and z): the posterior mean of each held-out pick decodes into a motion
  that picks the expert's item almost always, but its prior samples achieve a pick about 1% of the time, at any
  beta_KL: z codes *where* the item is (a continuous point), not *which* one, so a z drawn from any prior names a
  point where no item lies;
- a decoder that selects one perceived item slot by attention from z and reads the selected slot's features beside
  the state and z (local to this study): with beta_KL high enough that z can carry little more than the choice, the
  prior samples pick far more often.

`python bench/bench_item_selecting_decoder.py [episodes] [steps]` (defaults 3000 3000; about 3 min here).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.evaluation.generator_quality import generator_quality
from iail_models.generator import Generator
from iail_models.nets import mlp
from iail_models.training import generator_training
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

ROBOT, HELD_OUT, SAMPLES_PER_STATE = "ur5_left", 100, 16
# The picking world's state: 6 joints and the grip, then four item slots of (x, y, yaw, appearance[6], present).
BODY, SLOTS, SLOT_WIDTH = 7, 4, 10
KEY_WIDTH, SHARPNESS = 32, 4.0


class ItemSelectingGenerator(Generator):
    """The same VAE with a decoder that attends from z over the item slots and also reads the selected slot."""

    def __init__(self, config, normalizer=None):
        super().__init__(config, normalizer)
        self.key = mlp(SLOT_WIDTH, KEY_WIDTH, 64, 2)
        self.query = nn.Linear(config.latent_dim, KEY_WIDTH)
        inputs = config.state_feature_dim + SLOT_WIDTH + config.latent_dim
        self.decoder = mlp(inputs, config.horizon * config.action_dim, config.width, config.layers)

    def decode(self, s_n: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        slots = s_n[:, BODY : BODY + SLOTS * SLOT_WIDTH].reshape(-1, SLOTS, SLOT_WIDTH)
        scores = (self.key(slots) * self.query(z)[:, None, :]).sum(-1) * SHARPNESS / KEY_WIDTH**0.5
        chosen = (torch.softmax(scores, dim=1)[..., None] * slots).sum(1)
        out = self.decoder(torch.cat([self.state_features(s_n), chosen, z], dim=1))
        return out.reshape(-1, self.config.horizon, self.config.action_dim)


def train(traj, config: GeneratorTrainConfig, selecting: bool) -> Generator:
    """The product's training loop; for the selecting decoder its model builder is swapped for this study's."""
    if not selecting:
        return train_generator(traj, config).model
    product_builder = generator_training.build_generator

    def build(traj_, config_):
        plain = product_builder(traj_, config_)
        torch.manual_seed(config_.seed)
        model = ItemSelectingGenerator(plain.config)
        buffers = {k: v for k, v in plain.state_dict().items() if k.startswith(("state_", "action_", "exemplar_"))}
        model.load_state_dict(buffers, strict=False)  # the normaliser; the networks start fresh
        return model

    generator_training.build_generator = build
    try:
        return train_generator(traj, config).model
    finally:
        generator_training.build_generator = product_builder


def posterior_intent_rate(generator, heldout, world) -> float:
    decoded = np.asarray(generator.reconstruct(heldout.states, heldout.actions), dtype=float)
    achieved = WorldExecutor(world, ROBOT)(heldout.metadata, heldout.states, decoded)
    wanted = [Intent.from_dict(md[INTENT_METADATA_KEY]) for md in heldout.metadata]
    return float(np.mean([a == w for a, w in zip(achieved, wanted, strict=True)]))


def main(episodes: int = 3000, steps: int = 3000) -> None:
    torch.set_num_threads(1)
    world = load_world("picking")
    with tempfile.TemporaryDirectory() as tmp:
        data, held = Path(tmp) / "data", Path(tmp) / "heldout"
        generate_datasets(world, episodes, 0, data, robots=[ROBOT])
        generate_datasets(world, HELD_OUT, 777, held, robots=[ROBOT])
        traj, heldout = load_trajectories(data / ROBOT), load_trajectories(held / ROBOT)
        print(f"{ROBOT}: {episodes} episodes, {steps} steps, path weight 3, N(0, I) prior; {HELD_OUT} held-out starts")
        print(f"{'decoder':16s} {'beta_KL':>7s} {'KL':>6s} {'posterior':>9s} {'prior: a pick':>13s} {'the item':>8s} s")
        for selecting in (False, True):
            for beta in (1.0, 10.0, 30.0):
                config = GeneratorTrainConfig(steps=steps, seed=0, path_weight=3.0, beta_kl=beta, prior="standard")
                start = time.perf_counter()
                generator = train(traj, config, selecting)
                seconds = time.perf_counter() - start
                with torch.no_grad():
                    s_n, a_n = generator.normalize(torch.as_tensor(traj.states), torch.as_tensor(traj.actions))
                    mu, logvar = generator.posterior(s_n, a_n)
                    kl = float((0.5 * (mu**2 + logvar.exp() - 1.0 - logvar)).sum(1).mean())
                q = generator_quality(generator, held / ROBOT, world, SAMPLES_PER_STATE, limit=HELD_OUT)
                print(
                    f"{'item-selecting' if selecting else 'MLP (product)':16s} {beta:7.0f} {kl:6.1f} "
                    f"{posterior_intent_rate(generator, heldout, world):9.0%} {q.task_rate:13.0%} "
                    f"{q.expert_intent_rate:8.0%} {seconds:.0f}",
                    flush=True,
                )


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 3000, int(args[1]) if len(args) > 1 else 3000)
