"""The per-robot motion encoder f_psi: a trajectory (s, a) to a unit vector in the shared intention space."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from iail_data.trajectory import Normalizer
from iail_models.model_files import ModelFileError
from iail_models.nets import mlp
from iail_models.tensors import as_tensor, like_input


@dataclass(frozen=True)
class MotionEncoderConfig:
    """Input sizes from the robot's dataset; `embed_dim` is the intention space's (shared by all encoders)."""

    robot: str
    state_dim: int
    horizon: int
    action_dim: int
    embed_dim: int = 64
    width: int = 128
    layers: int = 3

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MotionEncoderConfig:
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})


class MotionEncoder(nn.Module):
    """Normalised initial state and flattened normalised action sequence through an MLP, then L2-normalised.

    A flat MLP rather than a temporal convolution: the sequences are short (the spec's horizon, 20 steps) and the
    flat MLP is what the reference experiment used; it keeps one joint training step well under the bench budget.
    """

    def __init__(self, config: MotionEncoderConfig, normalizer: Normalizer | None = None):
        super().__init__()
        self.config = config
        s, h, a = config.state_dim, config.horizon, config.action_dim
        self.net = mlp(s + h * a, config.embed_dim, config.width, config.layers)
        norm = normalizer or Normalizer(np.zeros(s), np.ones(s), np.zeros(a), np.ones(a))
        self.register_buffer("state_mean", as_tensor(norm.state_mean).reshape(s))
        self.register_buffer("state_std", as_tensor(norm.state_std).reshape(s))
        self.register_buffer("action_mean", as_tensor(norm.action_mean).reshape(a))
        self.register_buffer("action_std", as_tensor(norm.action_std).reshape(a))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(N, S) and (N, H, A) in the dataset's units -> (N, D) unit vectors, differentiable."""
        s_n = (states - self.state_mean) / self.state_std
        a_n = (actions - self.action_mean) / self.action_std
        return F.normalize(self.net(torch.cat([s_n, a_n.flatten(1)], dim=1)), dim=-1)

    @torch.no_grad()
    def encode(self, states: torch.Tensor | np.ndarray, actions: torch.Tensor | np.ndarray):
        """Unit vectors [N, D] for trajectories given as states [N, S] and actions [N, H, A] (dataset units)."""
        s, a = as_tensor(states), as_tensor(actions)
        cfg = self.config
        if s.ndim != 2 or s.shape[1] != cfg.state_dim:
            raise ModelFileError(
                f"motion encoder {cfg.robot!r}: states must be (N, {cfg.state_dim}), got {tuple(s.shape)}"
            )
        if a.ndim != 3 or a.shape[1:] != (cfg.horizon, cfg.action_dim):
            raise ModelFileError(
                f"motion encoder {cfg.robot!r}: actions must be (N, {cfg.horizon}, {cfg.action_dim}), "
                f"got {tuple(a.shape)}"
            )
        return like_input(self.forward(s, a), states)
