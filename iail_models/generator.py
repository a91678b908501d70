"""The per-robot motion generator p_theta(a | s, z): a state-conditioned VAE trained with the beta-KL ELBO of Eq. 1.

Two priors to sample z from. `standard` is the paper's N(0, I). `exemplar` is the conditional form of the Exemplar
VAE's prior (Norouzi et al., NeurIPS 2020): a mixture of the training episodes' posteriors q(z | s_n, a_n), weighted
by how close each episode's start state s_n is to the query state. Measured on held-out team-world states, the
encoder's z is state-relative (it codes "this way from here" as much as "that goal"), so a z drawn from N(0, I) or
from a far-away episode's posterior decodes into a motion that achieves nothing far more often than a z from a
nearby episode's posterior: the share of prior samples achieving a task went 0.29 -> 0.58 (Tello) and 0.32 -> 0.70
(Cuboat) at 300 episodes, 0.39 -> 0.93 (Cuboat) and 0.75 -> 0.85 (Single-Arm) at 3,000. The mixture keeps every
demonstrated mode in its proportion near that state (no mode is dropped, as a fitted mixture prior did).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from iail_data.trajectory import Normalizer
from iail_models.angle_features import with_angle_features
from iail_models.item_selection import ItemSelector
from iail_models.model_files import CONFIG_FILE, WEIGHTS_FILE, ModelFileError, load_weights, read_model_config
from iail_models.nets import mlp
from iail_models.tensors import as_tensor, like_input, torch_generator

GENERATOR_KIND = "iail-generator"
PRIORS = ("standard", "exemplar")
# The exemplar kernel's weight is exp(-KERNEL_SHARPNESS * (d / h)^2), h the distance to the k-th nearest start state.
# Measured share of held-out prior samples achieving a task (Tello, Cuboat; 300 episodes): k = 8 with a plain Gaussian
# (sharpness 0.5) 0.41, 0.49; k = 4 with sharpness 2 0.51, 0.71; the hard 4 nearest 0.57, 0.76. The hard cut-off is a
# little better but a kernel keeps rare modes when every start state is alike (the 90/10 test: then d ~ h for all).
KERNEL_SHARPNESS = 2.0
# Which state columns the exemplar kernel measures the distance over: `state`, all of them, or `body`, the robot's own
# (observation.state; the perceived context, environment_state, left out). Why `body`: z is state-relative, so what
# makes an episode's z decode well from here is that it started from the same pose; the context's many columns (the
# carried item's looks, the partners' spots) otherwise pick the neighbours. Diablo, holding a spray can at the
# I2 handover spot, drew only episodes that had delivered to D2 and never offered D1 (0 of 4,096 candidates); over
# its own 5 columns it offered D1 in 4-10% (docs/lab-notebook.md, "Stop 46").
PRIOR_KERNELS = ("state", "body")


def check_prior(prior: str, where: str) -> None:
    """One line naming the bad prior, for a model file's config and a training config alike."""
    if prior not in PRIORS:
        raise ModelFileError(f"{where}: prior must be one of {PRIORS}, got {prior!r}")


def check_path_weight(weight: float, where: str) -> None:
    if not (isinstance(weight, int | float) and math.isfinite(weight) and weight >= 0):
        raise ModelFileError(f"{where}: path_weight must be a number >= 0, got {weight!r}")


@dataclass(frozen=True)
class GeneratorConfig:
    """Sizes come from the robot's dataset; the rest are the VAE's hyperparameters."""

    robot: str
    state_dim: int
    horizon: int
    action_dim: int
    latent_dim: int = 8
    width: int = 128
    layers: int = 3
    beta_kl: float = 1.0
    # Weight of the path term of the reconstruction (`Generator.elbo_terms`); a file without the key was written
    # before it existed, with the per-step error alone.
    path_weight: float = 0.0
    prior: str = "standard"  # a file without the key was written before the exemplar prior existed
    exemplars: int = 0  # training episodes stored for the exemplar prior
    neighbours: int = 4  # the exemplar prior's bandwidth: the distance to this many nearest start states
    # The exemplar kernel's distance over the first this many state columns, the robot's own body (observation.state,
    # which comes first in a state); 0: over every column, what a file without the key was made with. `PRIOR_KERNELS`.
    kernel_columns: int = 0
    # State columns that are angles, read as sin and cos as well (`iail_models.angle_features`); a file without the
    # key was written before they were.
    angles: tuple[int, ...] = ()
    # (first column, slots, slot width) of the state's item block for a decoder that selects one item
    # (`iail_models.item_selection`); empty: the plain MLP decoder (and a file written before the option existed).
    item_slots: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        check_prior(self.prior, f"generator for {self.robot!r}")
        if self.item_slots and (
            len(self.item_slots) != 3
            or min(self.item_slots) < 0
            or self.item_slots[0] + self.item_slots[1] * self.item_slots[2] > self.state_dim
        ):
            raise ModelFileError(
                f"generator for {self.robot!r}: item_slots {list(self.item_slots)} is not (first column, slots, "
                f"width) within its {self.state_dim} states"
            )
        check_path_weight(self.path_weight, f"generator for {self.robot!r}")
        if not 0 <= self.kernel_columns <= self.state_dim:
            raise ModelFileError(
                f"generator for {self.robot!r}: kernel_columns must be 0 (every column) to {self.state_dim}, "
                f"got {self.kernel_columns}"
            )
        bad = [c for c in self.angles if not 0 <= c < self.state_dim]
        if bad:
            raise ModelFileError(
                f"generator for {self.robot!r}: angle columns {bad} outside its {self.state_dim} states"
            )

    @property
    def state_feature_dim(self) -> int:
        return self.state_dim + 2 * len(self.angles)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GeneratorConfig:
        known = set(cls.__dataclass_fields__)
        values = {k: v for k, v in data.items() if k in known}
        values["angles"] = tuple(values.get("angles", ()))
        values["item_slots"] = tuple(values.get("item_slots", ()))
        return cls(**values)


class Generator(nn.Module):
    """q(z | s, a) and p(a | s, z) as MLPs over normalised inputs; the dataset's normaliser travels as buffers.

    Public methods take and return the dataset's own units; normalisation happens inside.
    """

    def __init__(self, config: GeneratorConfig, normalizer: Normalizer | None = None):
        super().__init__()
        self.config = config
        s, h, a, z = config.state_dim, config.horizon, config.action_dim, config.latent_dim
        f = config.state_feature_dim
        self.encoder = mlp(f + h * a, 2 * z, config.width, config.layers)
        self.selector = ItemSelector(z, *config.item_slots) if config.item_slots else None
        chosen = config.item_slots[2] if config.item_slots else 0
        self.decoder = mlp(f + chosen + z, h * a, config.width, config.layers)
        norm = normalizer or Normalizer(np.zeros(s), np.ones(s), np.zeros(a), np.ones(a))
        self.register_buffer("state_mean", as_tensor(norm.state_mean).reshape(s))
        self.register_buffer("state_std", as_tensor(norm.state_std).reshape(s))
        self.register_buffer("action_mean", as_tensor(norm.action_mean).reshape(a))
        self.register_buffer("action_std", as_tensor(norm.action_std).reshape(a))
        # The exemplar prior's mixture: normalised start states and posterior means / standard deviations.
        e = config.exemplars
        self.register_buffer("exemplar_states", torch.zeros(e, s))
        self.register_buffer("exemplar_mu", torch.zeros(e, z))
        self.register_buffer("exemplar_sd", torch.ones(e, z))

    # -- the maths on normalised tensors ------------------------------------------------------------------------------
    def normalize(self, states: torch.Tensor, actions: torch.Tensor | None = None):
        s = (states - self.state_mean) / self.state_std
        if actions is None:
            return s
        return s, (actions - self.action_mean) / self.action_std

    def state_features(self, s_n: torch.Tensor) -> torch.Tensor:
        """What both networks read of a normalised state: itself, then sin and cos of its angles."""
        angles = list(self.config.angles)
        return with_angle_features(s_n, s_n[:, angles] * self.state_std[angles] + self.state_mean[angles])

    def posterior(self, s_n: torch.Tensor, a_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-variance of q(z | s, a)."""
        out = self.encoder(torch.cat([self.state_features(s_n), a_n.flatten(1)], dim=1))
        mu, logvar = out.chunk(2, dim=1)
        return mu, logvar.clamp(-10.0, 10.0)

    def decode(self, s_n: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The mean of p(a | s, z) in normalised units, shaped (N, H, A)."""
        inputs = [self.state_features(s_n), z]
        if self.selector is not None:
            inputs.insert(1, self.selector(s_n, z))
        out = self.decoder(torch.cat(inputs, dim=1))
        return out.reshape(-1, self.config.horizon, self.config.action_dim)

    def elbo_terms(self, states: torch.Tensor, actions: torch.Tensor, noise: torch.Tensor) -> dict[str, torch.Tensor]:
        """Eq. 1 per batch: reconstruction plus beta_KL * KL(q || N(0, I)), both averaged over the batch. `noise` is
        the reparameterisation's epsilon.

        The reconstruction is a Gaussian's -log p up to a constant: the summed squared error of every step, plus
        `path_weight` times the summed squared error of the commands' running sums (over the horizon's length, so
        that both terms weigh alike). That is still Eq. 1, with a decoder whose precision matrix is I + w C^T C / H
        (C the running-sum operator) instead of I. Why: the commands are velocities, and where a body ends up is
        their integral; per-step errors that each cost little add up to a miss. Measured on Pepper's held-out picks
        (team world, 9,600 episodes, width 256, 12,000 steps): at the grasp, the posterior mean's hand lay a median
        7.9 cm from the expert's with weight 3, 11.1 cm without, and picked the same item 44% against 23% of the
        time. The prior's samples gain little (`bench/bench_generator_path.py`; docs/lab-notebook.md, "Scale"), so it
        is off by default.
        """
        s_n, a_n = self.normalize(states, actions)
        mu, logvar = self.posterior(s_n, a_n)
        z = mu + noise * torch.exp(0.5 * logvar)
        error = self.decode(s_n, z) - a_n
        recon = (error**2).flatten(1).sum(1).mean()
        if self.config.path_weight > 0:
            path = (error.cumsum(dim=1) ** 2).flatten(1).sum(1).mean() / self.config.horizon
            recon = recon + self.config.path_weight * path
        kl = (0.5 * (mu**2 + logvar.exp() - 1.0 - logvar)).sum(1).mean()
        return {"loss": recon + self.config.beta_kl * kl, "recon": recon, "kl": kl}

    def forward(self, states: torch.Tensor, actions: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        return self.elbo_terms(states, actions, noise)["loss"]

    @torch.no_grad()
    def set_exemplars(self, states: torch.Tensor | np.ndarray, actions: torch.Tensor | np.ndarray) -> None:
        """Store the training episodes' posteriors as the exemplar prior's mixture (after training)."""
        s_n, a_n = self.normalize(as_tensor(states, self.state_mean.device), as_tensor(actions, self.state_mean.device))
        mu, logvar = self.posterior(s_n, a_n)
        self.exemplar_states, self.exemplar_mu, self.exemplar_sd = s_n, mu, torch.exp(0.5 * logvar)
        self.config = replace(self.config, prior="exemplar", exemplars=int(s_n.shape[0]))

    def prior_description(self) -> str:
        """Where z is drawn from, in a few words, for reports: the paper's N(0, I), or the exemplar mixture with its
        bandwidth, its episode count and the columns its kernel measures."""
        c = self.config
        if c.prior == "standard":
            return "N(0, I)"
        columns = f"its own {c.kernel_columns} columns" if c.kernel_columns else f"all {c.state_dim} columns"
        return f"exemplar: {c.neighbours} nearest of {c.exemplars:,} starts, over {columns}"

    @torch.no_grad()
    def latents(self, s_n: torch.Tensor, n: int, gen: torch.Generator | None = None) -> torch.Tensor:
        """n draws of z from the prior at each normalised state: (N, S) -> (N, n, Z)."""
        count, zd = s_n.shape[0], self.config.latent_dim
        eps = torch.randn(count, n, zd, generator=gen).to(s_n.device)
        if self.config.prior == "standard":
            return eps
        if self.config.exemplars == 0:
            raise ModelFileError(f"generator for {self.config.robot!r}: exemplar prior without exemplars")
        c = self.config.kernel_columns or s_n.shape[1]
        d2 = torch.cdist(s_n[:, :c], self.exemplar_states[:, :c]).square()  # (N, E)
        k = min(self.config.neighbours, d2.shape[1])
        # Adaptive bandwidth: a kernel as wide as the k-th nearest start state, so sparse regions of the state space
        # still draw from several episodes and dense ones stay local.
        h2 = d2.kthvalue(k, dim=1, keepdim=True).values.clamp_min(1e-6)
        weights = torch.softmax(-KERNEL_SHARPNESS * d2 / h2, dim=1)
        pick = torch.multinomial(weights.cpu(), n, replacement=True, generator=gen).to(s_n.device)  # (N, n)
        return self.exemplar_mu[pick] + self.exemplar_sd[pick] * eps

    # -- what other parts of the toolkit call -------------------------------------------------------------------------
    @torch.no_grad()
    def sample(
        self,
        states: torch.Tensor | np.ndarray,
        n: int,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor | np.ndarray:
        """n action sequences per state with z from the prior: (N, S) -> (N, n, H, A) in the dataset's units."""
        s = as_tensor(states, self.state_mean.device)
        if s.ndim != 2 or s.shape[1] != self.config.state_dim:
            raise ModelFileError(
                f"generator for {self.config.robot!r}: states must be (N, {self.config.state_dim}), "
                f"got {tuple(s.shape)}"
            )
        gen = torch_generator(seed, generator)
        count = s.shape[0]
        s_n = self.normalize(s)
        z = self.latents(s_n, n, gen).reshape(count * n, self.config.latent_dim)
        a = self.decode(s_n.repeat_interleave(n, dim=0), z) * self.action_std + self.action_mean
        return like_input(a.reshape(count, n, self.config.horizon, self.config.action_dim), states)

    @torch.no_grad()
    def reconstruct(self, states: torch.Tensor | np.ndarray, actions: torch.Tensor | np.ndarray):
        """Decode the posterior mean of each (s, a): (N, S), (N, H, A) -> (N, H, A) in the dataset's units."""
        s, a = as_tensor(states), as_tensor(actions)
        s_n, a_n = self.normalize(s, a)
        mu, _ = self.posterior(s_n, a_n)
        return like_input(self.decode(s_n, mu) * self.action_std + self.action_mean, states)

    # -- files ---------------------------------------------------------------------------------------------------
    def save(self, directory: Path | str, extra: dict[str, Any] | None = None) -> Path:
        """Write model.safetensors + config.json into `directory` (the caller makes it atomic)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        save_file(tensors, str(directory / WEIGHTS_FILE))
        config = {"kind": GENERATOR_KIND, "generator": asdict(self.config), **(extra or {})}
        (directory / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))
        return directory

    @classmethod
    def load(cls, directory: Path | str) -> Generator:
        """Read a folder written by `save`; JSON and safetensors only, so nothing in it can execute."""
        directory = Path(directory)
        config = read_model_config(directory, GENERATOR_KIND)
        model = cls(GeneratorConfig.from_dict(config["generator"]))
        load_weights(model, directory / WEIGHTS_FILE)
        model.eval()
        return model
