"""The per-robot motion encoder f_psi: a trajectory (s, a) to a unit vector in the shared intention space."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from iail_data.trajectory import Normalizer
from iail_models.angle_features import with_angle_features
from iail_models.dynamics import DynamicsConfig, ForwardModel
from iail_models.item_reading import READ_WIDTH, ItemReader
from iail_models.model_files import ModelFileError
from iail_models.nets import mlp
from iail_models.reach_geometry import ReachGeometry
from iail_models.tensors import as_tensor, like_input

ACTION_STATS = ("per_dim", "per_step")
# A step's std is kept at least this share of its dimension's std over all steps: a step where every training row
# does nearly the same would otherwise scale a candidate's small deviation there into a huge input.
STEP_STD_FLOOR = 0.1


def per_step_action_stats(actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std (H, A) of actions (N, H, A) at each step, the std floored (STEP_STD_FLOOR, and 1e-6).

    Why per step: what tells a generated motion that grasps from one that misses lies in small differences at a few
    steps (where the jaws close), which one std per joint over the whole horizon flattens. On a UR5 of the picking
    world, a classifier of grasp against miss on its executed "unknown" samples ranked the candidates of one start
    with AUC 0.87 on per-step inputs against 0.73 on per-dimension ones (docs/lab-notebook.md, "Stop 41"). The stats
    cover the samples too: the experts' alone are so narrow at some steps that the same classifier fell to 0.59."""
    a = torch.as_tensor(actions, dtype=torch.float32)
    per_dim = a.reshape(-1, a.shape[-1]).std(0)
    std = torch.maximum(a.std(0), STEP_STD_FLOOR * per_dim).clamp_min(1e-6)
    return a.mean(0), std


def with_per_step_action_stats(normalizer: Normalizer, actions: torch.Tensor | np.ndarray) -> Normalizer:
    """`normalizer` with its action mean and std replaced by `per_step_action_stats(actions)`, (H, A) each: what a
    motion encoder with `action_stats="per_step"` is built with."""
    mean, std = per_step_action_stats(torch.as_tensor(actions))
    return replace(normalizer, action_mean=mean.numpy(), action_std=std.numpy())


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
    # With a learned dynamics model the encoder also reads the states it predicts for the actions (rollout
    # features, `iail_models.dynamics`); None: start state and actions only, as in the paper.
    dynamics: DynamicsConfig | None = None
    # State columns that are angles, read as sin and cos as well (`iail_models.angle_features`); a file without the
    # key was written before they were.
    angles: tuple[int, ...] = ()
    # How the actions are normalised (ACTION_STATS): `per_dim`, one mean and std per action dimension (the expert
    # dataset's; what a file without the key was made with), or `per_step`, one per step and dimension over the
    # training rows, experts and "unknown" samples alike (`per_step_action_stats`).
    action_stats: str = "per_dim"
    # (first column, slots, slot width) of the state's item block when the encoder reads which item its motion goes
    # for (`iail_models.item_reading`); (): a flat MLP over (s, a) alone.
    item_slots: tuple[int, ...] = ()
    # Where the rollout puts the effectors against the perceived items (`iail_models.reach_geometry`), read after
    # the rollout features; needs `dynamics`. None: not read (what a file without the key was made with).
    reach: ReachGeometry | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MotionEncoderConfig:
        known = set(cls.__dataclass_fields__)
        values = {k: v for k, v in data.items() if k in known}
        if isinstance(values.get("dynamics"), dict):
            values["dynamics"] = DynamicsConfig.from_dict(values["dynamics"])
        values["angles"] = tuple(values.get("angles", ()))
        values["item_slots"] = tuple(values.get("item_slots", ()))
        if isinstance(values.get("reach"), dict):
            values["reach"] = ReachGeometry.from_dict(values["reach"])
        return cls(**values)

    def __post_init__(self) -> None:
        if self.action_stats not in ACTION_STATS:
            raise ModelFileError(
                f"motion encoder {self.robot!r}: action_stats must be one of {', '.join(ACTION_STATS)}, "
                f"got {self.action_stats!r}"
            )
        if self.reach is not None and (self.dynamics is None or self.dynamics.body_dim < self.reach.body_columns):
            raise ModelFileError(
                f"motion encoder {self.robot!r}: reach features need a dynamics rollout of the body's first "
                f"{self.reach.body_columns} columns"
            )

    @property
    def net_input_dim(self) -> int:
        """What the MLP reads: the input, and the item reading beside it when there is one."""
        return self.input_dim + (READ_WIDTH if self.item_slots else 0)

    @property
    def action_stats_shape(self) -> tuple[int, ...]:
        return (self.horizon, self.action_dim) if self.action_stats == "per_step" else (self.action_dim,)

    @property
    def state_feature_dim(self) -> int:
        return self.state_dim + 2 * len(self.angles)

    @property
    def rollout_dim(self) -> int:
        """Width of the rollout features: the predicted states' features after each of the horizon's actions, and
        the reach features after them when there are any."""
        if self.dynamics is None:
            return 0
        return self.horizon * (self.dynamics.feature_dim + (self.reach.width if self.reach is not None else 0))

    @property
    def input_dim(self) -> int:
        return self.state_feature_dim + self.horizon * self.action_dim + self.rollout_dim


def encoder_inputs(
    config: MotionEncoderConfig,
    stats: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
    dynamics: ForwardModel | None,
    states: torch.Tensor,
    actions: torch.Tensor,
) -> torch.Tensor:
    """A motion encoder's input (N, input_dim) from states (N, S) and actions (N, H, A) in the dataset's units:
    normalised s, sin and cos of its angles, flat normalised a, and the dynamics model's predicted states (no
    gradient: the model is fitted before the encoder and stays fixed) with the reach features after them (`reach`).
    `stats`: state mean, std, action mean, std."""
    state_mean, state_std, action_mean, action_std = stats
    s_n = with_angle_features((states - state_mean) / state_std, states[:, list(config.angles)])
    parts = [s_n, ((actions - action_mean) / action_std).flatten(1)]
    if dynamics is not None:
        with torch.no_grad():
            parts.append(rollout_inputs(config, dynamics, states, actions))
    return torch.cat(parts, dim=1)


def rollout_inputs(config: MotionEncoderConfig, dynamics: ForwardModel, states, actions) -> torch.Tensor:
    """(N, rollout_dim): the predicted states' normalised features, flat, then the reach features; from the full
    start states (N, S) and actions (N, H, A)."""
    future = dynamics.rollout(states[:, : dynamics.config.body_dim], actions)[:, 1:]
    return rollout_block(config, dynamics, states, future)


def rollout_block(config: MotionEncoderConfig, dynamics: ForwardModel, states, future) -> torch.Tensor:
    """The same from a rollout already made: `future` (N, H, body) the predicted states after each action."""
    flat = dynamics.normalized_features(future).flatten(1)
    if config.reach is None:
        return flat
    return torch.cat([flat, config.reach.features(states, future)], dim=1)


def _action_stat(values, shape: tuple[int, ...]) -> torch.Tensor:
    """Action stats in the config's shape, (A,) or (H, A); one value per dimension is repeated over the steps."""
    t = as_tensor(values)
    return (t.reshape(shape[-1]).expand(shape) if t.numel() == shape[-1] else t.reshape(shape)).clone()


class MotionEncoder(nn.Module):
    """Normalised initial state and flattened normalised action sequence through an MLP, then L2-normalised.

    A flat MLP rather than a temporal convolution: the sequences are short (the spec's horizon, 20 steps) and the
    flat MLP is what the reference experiment used; it keeps one joint training step well under the bench budget.
    """

    def __init__(self, config: MotionEncoderConfig, normalizer: Normalizer | None = None):
        super().__init__()
        self.config = config
        s, a = config.state_dim, config.action_dim
        self.reader = ItemReader(config.input_dim, *config.item_slots) if config.item_slots else None
        self.net = mlp(config.net_input_dim, config.embed_dim, config.width, config.layers)
        self.dynamics = ForwardModel(config.dynamics) if config.dynamics is not None else None
        norm = normalizer or Normalizer(np.zeros(s), np.ones(s), np.zeros(a), np.ones(a))
        self.register_buffer("state_mean", as_tensor(norm.state_mean).reshape(s))
        self.register_buffer("state_std", as_tensor(norm.state_std).reshape(s))
        shape = config.action_stats_shape
        self.register_buffer("action_mean", _action_stat(norm.action_mean, shape))
        self.register_buffer("action_std", _action_stat(norm.action_std, shape))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(N, S) and (N, H, A) in the dataset's units -> (N, D) unit vectors, differentiable."""
        return F.normalize(self.net(self.with_reading(self.inputs(states, actions))), dim=-1)

    def with_reading(self, x: torch.Tensor) -> torch.Tensor:
        """The MLP's input (N, net_input_dim): the encoder input with the item reading beside it, if any."""
        return x if self.reader is None else torch.cat([x, self.reader(x)], dim=1)

    def inputs(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The network's input (N, input_dim); see `encoder_inputs`."""
        stats = (self.state_mean, self.state_std, self.action_mean, self.action_std)
        return encoder_inputs(self.config, stats, self.dynamics, states, actions)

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
