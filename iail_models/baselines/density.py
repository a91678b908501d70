"""Density-based baseline: an unsupervised correspondence between two robots' skill latent spaces (no labels).

The skill spaces are the latent spaces of the two robots' own motion generators (the IAIL generator VAEs: the
encoder q(z | s, a) and decoder p(a | s, z) are exactly IAIL's). Two translators, forward F: z_demonstrator ->
z_learner and reverse G: z_learner -> z_demonstrator (MLPs of the generator's width and depth), are trained on the
two robots' unpaired datasets with

    L = w_cycle * (|G(F(z_d)) - z_d|^2 + |F(G(z_l)) - z_l|^2)          cycle consistency, both directions
      + w_match * (MMD^2(F(z_d), z_l) + MMD^2(G(z_l), z_d))            distribution matching, both directions

where z_d, z_l are posterior means of each robot's own trajectories and MMD uses a sum of RBF kernels over several
bandwidths. The translated codes are pushed onto the target robot's code distribution (the "density" the baseline is
named after); nothing tells it which codes mean the same task. At inference the demonstration is encoded with the
demonstrator's encoder, translated by F, and decoded with the learner's decoder at the learner's own state. It never
stays inactive.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from iail_data.errors import IailError
from iail_models.generator import Generator
from iail_models.imitation.imitator import Demonstration
from iail_models.model_files import CONFIG_FILE, WEIGHTS_FILE, load_weights, read_model_config
from iail_models.nets import mlp
from iail_models.tensors import as_tensor
from iail_models.threads import single_thread

DENSITY_KIND = "iail-density-baseline"


@dataclass(frozen=True)
class DensityConfig:
    steps: int = 1500
    batch_size: int = 256
    learning_rate: float = 1e-3
    cycle_weight: float = 1.0
    match_weight: float = 1.0
    width: int = 128
    layers: int = 3
    bandwidths: tuple[float, ...] = (0.25, 1.0, 4.0)
    seed: int = 0


def mmd2(x: torch.Tensor, y: torch.Tensor, bandwidths: tuple[float, ...]) -> torch.Tensor:
    """The (biased) squared maximum mean discrepancy between two samples under a sum of RBF kernels."""
    xy = torch.cat([x, y], dim=0)
    d2 = torch.cdist(xy, xy).pow(2)
    k = sum(torch.exp(-d2 / (2.0 * b * b)) for b in bandwidths)
    n = x.shape[0]
    return k[:n, :n].mean() + k[n:, n:].mean() - 2.0 * k[:n, n:].mean()


@torch.no_grad()
def posterior_means(
    generator: Generator, states: np.ndarray | torch.Tensor, actions: np.ndarray | torch.Tensor
) -> torch.Tensor:
    """The skill code of each trajectory: the mean of the generator's q(z | s, a)."""
    s_n, a_n = generator.normalize(as_tensor(states), as_tensor(actions))
    return generator.posterior(s_n, a_n)[0]


class DensityBaseline(nn.Module):
    """Demonstrator's encoder -> forward translator -> learner's decoder at the learner's state."""

    def __init__(self, demonstrator: Generator, learner: Generator, config: DensityConfig = DensityConfig()):
        super().__init__()
        self.config = config
        self.demonstrator = demonstrator
        self.learner = learner
        zd, zl = demonstrator.config.latent_dim, learner.config.latent_dim
        self.forward_net = mlp(zd, zl, config.width, config.layers)
        self.reverse_net = mlp(zl, zd, config.width, config.layers)

    @property
    def robots(self) -> tuple[str, str]:
        return self.demonstrator.config.robot, self.learner.config.robot

    def reversed(self) -> DensityBaseline:
        """The same trained correspondence used the other way round (learner demonstrates, demonstrator learns)."""
        other = DensityBaseline.__new__(DensityBaseline)
        nn.Module.__init__(other)
        other.config, other.demonstrator, other.learner = self.config, self.learner, self.demonstrator
        other.forward_net, other.reverse_net = self.reverse_net, self.forward_net
        return other.eval()

    def loss(self, z_d: torch.Tensor, z_l: torch.Tensor) -> dict[str, torch.Tensor]:
        fwd, rev = self.forward_net(z_d), self.reverse_net(z_l)
        cycle = ((self.reverse_net(fwd) - z_d) ** 2).sum(1).mean() + ((self.forward_net(rev) - z_l) ** 2).sum(1).mean()
        match = mmd2(fwd, z_l, self.config.bandwidths) + mmd2(rev, z_d, self.config.bandwidths)
        return {
            "loss": self.config.cycle_weight * cycle + self.config.match_weight * match,
            "cycle": cycle,
            "match": match,
        }

    @torch.no_grad()
    def act_batch(self, demo_states, demo_actions, learner_states) -> np.ndarray:
        """(B, S_d), (B, H_d, A_d), (B, S_l) -> (B, H_l, A_l) learner actions in its dataset's units."""
        z_l = self.forward_net(posterior_means(self.demonstrator, demo_states, demo_actions))
        g = self.learner
        s_n = g.normalize(as_tensor(learner_states))
        return (g.decode(s_n, z_l) * g.action_std + g.action_mean).numpy()

    def act(self, demo: Demonstration, learner_state: np.ndarray) -> np.ndarray:
        """One demonstration, one learner state -> the learner's (H, A) actions."""
        if demo.robot is not None and demo.robot != self.robots[0]:
            raise IailError(f"density baseline {self.robots[0]} -> {self.robots[1]}: demonstration is by {demo.robot}")
        if demo.actions is None:
            raise IailError("the density baseline imitates trajectories, not text instructions")
        return self.act_batch(
            np.asarray(demo.state)[None], np.asarray(demo.actions)[None], np.asarray(learner_state)[None]
        )[0]

    def save(self, directory: Path | str) -> Path:
        """The translators' weights and config; the two generators are saved (and registered) on their own."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {f"forward.{k}": v for k, v in self.forward_net.state_dict().items()}
        tensors |= {f"reverse.{k}": v for k, v in self.reverse_net.state_dict().items()}
        save_file({k: v.detach().contiguous() for k, v in tensors.items()}, str(directory / WEIGHTS_FILE))
        config = {
            "kind": DENSITY_KIND,
            "demonstrator": self.robots[0],
            "learner": self.robots[1],
            "config": asdict(self.config),
        }
        (directory / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))
        return directory

    @classmethod
    def load(cls, directory: Path | str, demonstrator: Generator, learner: Generator) -> DensityBaseline:
        directory = Path(directory)
        raw = read_model_config(directory, DENSITY_KIND)
        if (raw.get("demonstrator"), raw.get("learner")) != (demonstrator.config.robot, learner.config.robot):
            raise IailError(
                f"{directory}: translates {raw.get('demonstrator')} -> {raw.get('learner')}, not "
                f"{demonstrator.config.robot} -> {learner.config.robot}"
            )
        cfg = dict(raw["config"])
        cfg["bandwidths"] = tuple(cfg.get("bandwidths", DensityConfig.bandwidths))
        model = cls(demonstrator, learner, DensityConfig(**cfg))
        load_weights(model.forward_net, directory / WEIGHTS_FILE, prefix="forward.")
        load_weights(model.reverse_net, directory / WEIGHTS_FILE, prefix="reverse.")
        return model.eval()


def train_density_baseline(
    demonstrator: Generator,
    learner: Generator,
    demonstrator_data: tuple[np.ndarray, np.ndarray],
    learner_data: tuple[np.ndarray, np.ndarray],
    config: DensityConfig = DensityConfig(),
) -> DensityBaseline:
    """Fit the two translators on unpaired (states, actions) of each robot; deterministic for `config.seed`."""
    z_d = posterior_means(demonstrator, *demonstrator_data)
    z_l = posterior_means(learner, *learner_data)
    if z_d.shape[0] < 2 or z_l.shape[0] < 2:
        raise IailError(
            f"density baseline: need at least 2 trajectories per robot, got {z_d.shape[0]} and {z_l.shape[0]}"
        )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        model = DensityBaseline(demonstrator, learner, config)
    for p in [*model.demonstrator.parameters(), *model.learner.parameters()]:
        p.requires_grad_(False)  # the generators stay as trained; only the translators learn
    params = [*model.forward_net.parameters(), *model.reverse_net.parameters()]
    opt = torch.optim.Adam(params, lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    b = config.batch_size
    model.train()
    with single_thread():
        for _ in range(config.steps):
            i = torch.from_numpy(rng.integers(0, z_d.shape[0], size=min(b, z_d.shape[0])))
            j = torch.from_numpy(rng.integers(0, z_l.shape[0], size=min(b, z_l.shape[0])))
            loss = model.loss(z_d[i], z_l[j])["loss"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return model.eval()
