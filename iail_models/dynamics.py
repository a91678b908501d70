"""A robot's learned one-step dynamics, s_{t+1} = s_t + f(s_t, a_t), and the state rollouts it predicts for an action
sequence: what a motion encoder reads besides the actions (`MotionEncoderConfig.dynamics`).

Why: whether a candidate achieves a task depends on where the body ends up, and a motion encoder given only the start
state and the commands has to learn the body's integration of them from labels alone; `bench/bench_encoder_inputs.py`
measures that (success-vs-failure AUC 0.68 with the commands only, 0.89 with rollouts of this model, 0.91 with the
simulator's). The model learns from the expert episodes' recorded state transitions (and, as an option, from the
executed "unknown" samples' runs: `IntentionTrainConfig.dynamics_from_samples`), so it needs no simulator.

Angles (state columns that wrap at +-pi) enter as sin/cos and their increments are wrapped; a rollout is clamped to
the range of states seen in training widened by 10%, so that a long sequence of unusual commands cannot run away.

A mobile base's position increments can be learned in its own frame (`DynamicsConfig.pose`): a unicycle's step is
(v dt, 0) turned by its heading, and in the body frame it no longer depends on the heading at all. Learned in the
world frame, the net must multiply the speed by the heading's sine and cosine, which a small MLP does only roughly:
Pepper's rollout put the base 4-5 cm and 1-3 degrees off after a drive to a table, and with its arm's half metre the
hand 7-8 cm off where it closes, against a grasp radius of 6 cm (docs/lab-notebook.md, "Stop 52").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from iail_models.nets import mlp
from iail_models.training.schedule import check_lr_schedule, learning_rate_schedule


@dataclass(frozen=True)
class DynamicsConfig:
    body_dim: int  # the robot's own state (observation.state), without the perceived context
    action_dim: int
    angles: tuple[int, ...] = ()  # body columns that are angles wrapped to [-pi, pi]
    # A mobile base's (x, y, theta) columns, whose (x, y) increments are learned in the body frame at theta (see the
    # module's docstring); () for a fixed base, or for a model that learns them in the world frame (before stop 52).
    pose: tuple[int, ...] = ()
    # Narrower than the encoders: a rollout runs the model once per action for every candidate of every imitation
    # step (bench_imitation, learners one at a time: 69 ms per 4 x 256 step at width 128, 45 ms at 48, against 4.4 ms
    # without rollouts; stacked, as batched imitation now runs them, 20 ms at 48).
    width: int = 48
    layers: int = 3
    steps: int = 3000  # training steps (batch 512) when fitted
    # The fit's learning rate (`iail_models.training.schedule`): `constant`, or `cosine`, annealed over the steps so
    # that the model does not end on one noisy step of Adam (a heading rate off by a tenth of a degree per step is
    # degrees after a drive).
    lr_schedule: str = "constant"

    @property
    def feature_dim(self) -> int:
        return self.body_dim + len(self.angles)  # each angle becomes sin and cos

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DynamicsConfig:
        known = set(cls.__dataclass_fields__)
        values = {k: v for k, v in data.items() if k in known}
        values["angles"] = tuple(values.get("angles", ()))
        values["pose"] = tuple(values.get("pose", ()))
        return cls(**values)

    def __post_init__(self) -> None:
        check_lr_schedule(self.lr_schedule, "dynamics")
        if self.pose and (len(self.pose) != 3 or self.pose[2] not in self.angles):
            raise ValueError(f"dynamics: pose must be (x, y, theta) columns with theta an angle, got {self.pose}")

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "angles": list(self.angles), "pose": list(self.pose)}


# How far past +-pi a recorded angle may lie: sensor noise is added after the recorder wraps (3.1445 was seen).
ANGLE_SLACK = 0.05


# A column's start values "cover the circle" when no arc between them is wider than CIRCLE_GAP and the arc across
# +-pi is no wider than twice the widest other one: a heading that starts anywhere continues across +-pi at the
# density it has elsewhere. Only start values count: a position sweeping [-3.0, 3.16] m on the way to goals at +-3
# covers the circle's range as densely as a heading does.
CIRCLE_GAP = math.pi / 4


def angle_columns(states: np.ndarray) -> tuple[int, ...]:
    """Columns of recorded state sequences (E, T, B) that stay within [-pi, pi] and either jump by more than pi between
    two frames or start anywhere on the circle: headings and joint angles wrapped by the recorder. (A wrap alone is not
    enough: a few hundred short episodes may never cross +-pi although their headings start anywhere.) Positions
    whose start values spread evenly over [-pi, pi] would pass too; telling them apart would need names or units."""
    flat = states.reshape(-1, states.shape[-1])
    jumps = np.abs(np.diff(states, axis=1)).reshape(-1, states.shape[-1])
    within = (np.abs(flat) <= math.pi + ANGLE_SLACK).all(axis=0)
    starts = np.sort(states[:, 0], axis=0)
    inner_gap = np.diff(starts, axis=0).max(axis=0, initial=0.0)
    wrap_gap = 2 * math.pi - (starts[-1] - starts[0])
    circle = (np.maximum(inner_gap, wrap_gap) < CIRCLE_GAP) & (wrap_gap <= 2 * inner_gap)
    wraps = ((jumps > math.pi).any(axis=0) | circle) & within
    return tuple(int(i) for i in np.flatnonzero(wraps))


# The names a mobile base's heading goes by in a state (the team world's bases "theta", its boat "heading"). A drone's
# "yaw" is left out on purpose: its velocity commands are in the world frame, where a body frame would hide them.
HEADINGS = ("theta", "heading")


def pose_columns(state_names: list[str], angles: tuple[int, ...]) -> tuple[int, ...]:
    """(x, y, heading) column indices when the state has them and the heading is an angle column, else ()."""
    names = list(state_names)
    heading = next((names.index(h) for h in HEADINGS if h in names), None)
    if heading is None or heading not in angles or "x" not in names or "y" not in names:
        return ()
    return (names.index("x"), names.index("y"), heading)


def _wrap(x: torch.Tensor) -> torch.Tensor:
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi


def turned(increment: torch.Tensor, pose: tuple[int, ...], theta: torch.Tensor, sign: float = 1.0) -> torch.Tensor:
    """`increment` (..., B) with its (x, y) columns (`pose`'s first two) turned by `sign` * theta (...,): from the body
    frame into the world's (sign 1) or back (-1). Unchanged without a pose."""
    if not pose:
        return increment
    ix, iy = pose[0], pose[1]
    c, s = torch.cos(theta), sign * torch.sin(theta)
    dx, dy = increment[..., ix], increment[..., iy]
    out = increment.clone()
    out[..., ix], out[..., iy] = c * dx - s * dy, s * dx + c * dy
    return out


class ForwardModel(nn.Module):
    def __init__(self, config: DynamicsConfig):
        super().__init__()
        self.config = config
        f, a, b = config.feature_dim, config.action_dim, config.body_dim
        self.net = mlp(f + a, b, config.width, config.layers)
        for name, size in (("feature", f), ("action", a), ("delta", b)):
            self.register_buffer(f"{name}_mean", torch.zeros(size))
            self.register_buffer(f"{name}_std", torch.ones(size))
        self.register_buffer("low", torch.full((b,), -math.inf))
        self.register_buffer("high", torch.full((b,), math.inf))
        self.requires_grad_(False)

    def features(self, s: torch.Tensor) -> torch.Tensor:
        """(..., B) -> (..., B + angles): angles as sin and cos."""
        if not self.config.angles:
            return s
        angles = s[..., list(self.config.angles)]
        plain = [i for i in range(self.config.body_dim) if i not in self.config.angles]
        return torch.cat([s[..., plain], torch.sin(angles), torch.cos(angles)], dim=-1)

    def step(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        x = torch.cat(
            [(self.features(s) - self.feature_mean) / self.feature_std, (a - self.action_mean) / self.action_std], -1
        )
        increment = self.net(x) * self.delta_std + self.delta_mean
        return self._settle(s + self._into_world(s, increment))

    def _into_world(self, s: torch.Tensor, increment: torch.Tensor) -> torch.Tensor:
        """The net's increment from state s, in the state's own (world) frame."""
        return turned(increment, self.config.pose, s[..., self.config.pose[2]]) if self.config.pose else increment

    def _settle(self, s: torch.Tensor) -> torch.Tensor:
        """A freshly predicted state (changed in place) made valid: its angles wrapped, everything clamped."""
        if self.config.angles:
            s[..., list(self.config.angles)] = _wrap(s[..., list(self.config.angles)])
        return torch.clamp(s, *self.bounds())

    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The clamp range of a predicted state: the range seen in training widened by 10%."""
        span = self.high - self.low
        return self.low - 0.1 * span, self.high + 0.1 * span

    def normalized_features(self, states: torch.Tensor) -> torch.Tensor:
        """What the motion encoder reads of a predicted state (..., B): its features, normalised."""
        return (self.features(states) - self.feature_mean) / self.feature_std

    def folded(self) -> FoldedLayers:
        """The network with its input normalisations folded into the first layer (split into the features' and the
        action's weights) and the increment's un-normalisation into the last; needs at least two layers."""
        linears = [m for m in self.net if isinstance(m, nn.Linear)]
        if len(linears) < 2:
            raise ValueError("folding a dynamics model needs at least two layers")
        first, last = linears[0], linears[-1]
        fdim = self.config.feature_dim
        w_f = first.weight[:, :fdim] / self.feature_std
        w_a = first.weight[:, fdim:] / self.action_std
        return FoldedLayers(
            features=w_f,
            actions=w_a,
            bias=first.bias - w_f @ self.feature_mean - w_a @ self.action_mean,
            middle=[(m.weight, m.bias) for m in linears[1:-1]],
            out=last.weight * self.delta_std[:, None],
            out_bias=last.bias * self.delta_std + self.delta_mean,
        )

    def rollout(self, start: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """start (N, B), actions (N, H, A), both in the dataset's units -> states (N, H + 1, B).

        The same maths as `step` repeated, on the folded layers and with every action's share of the first layer
        computed in one matmul up front: a step is then a handful of small ops, which is what a rollout per
        candidate per imitation step can afford."""
        if self.config.layers < 2:
            states = [start]
            for t in range(actions.shape[1]):
                states.append(self.step(states[-1], actions[:, t]))
            return torch.stack(states, dim=1)
        layers = self.folded()
        per_action = torch.matmul(actions, layers.actions.T) + layers.bias  # (N, H, hidden)
        x = start
        states = [x]
        for t in range(actions.shape[1]):
            h = torch.addmm(per_action[:, t], self.features(x), layers.features.T)
            for w, b in layers.middle:
                h = F.linear(F.silu(h), w, b)
            x = self._settle(x + self._into_world(x, torch.addmm(layers.out_bias, F.silu(h), layers.out.T)))
            states.append(x)
        return torch.stack(states, dim=1)


@dataclass
class FoldedLayers:
    """`ForwardModel.folded()`: raw-unit weights, so that s_{t+1} = s_t + out(silu(... first(s_t, a_t))) directly."""

    features: torch.Tensor  # (hidden, F): on ForwardModel.features(s), unnormalised
    actions: torch.Tensor  # (hidden, A): on a, unnormalised
    bias: torch.Tensor  # (hidden,)
    middle: list[tuple[torch.Tensor, torch.Tensor]]
    out: torch.Tensor  # (B, hidden): gives the increment in the state's units
    out_bias: torch.Tensor  # (B,)


@dataclass
class FitReport:
    steps: int
    final_loss: float  # mean squared error of the normalised increments, last 100 steps
    transitions: int
    angles: tuple[int, ...] = field(default_factory=tuple)


def fit_forward_model(
    states: np.ndarray, actions: np.ndarray, config: DynamicsConfig | None = None, seed: int = 0
) -> tuple[ForwardModel, FitReport]:
    """Learn the one-step model from recorded episodes: states (E, T, B) and the actions (E, T, A) taken at them
    (transition t: states[:, t], actions[:, t] -> states[:, t + 1])."""
    states = np.asarray(states, dtype=np.float32)
    actions = np.asarray(actions, dtype=np.float32)
    if states.ndim != 3 or actions.ndim != 3 or states.shape[:2] != actions.shape[:2] or states.shape[1] < 2:
        raise ValueError(
            f"dynamics: want states (E, T, B) and actions (E, T, A) with T >= 2, got {states.shape}, {actions.shape}"
        )
    if config is None:
        config = DynamicsConfig(states.shape[2], actions.shape[2], angle_columns(states))
    model = ForwardModel(config)
    b = config.body_dim
    s0 = torch.as_tensor(states[:, :-1].reshape(-1, b))
    delta = torch.as_tensor(states[:, 1:].reshape(-1, b)) - s0
    angles = list(config.angles)
    delta[:, angles] = _wrap(delta[:, angles])
    if config.pose:  # into the body frame at the step's start (`DynamicsConfig.pose`)
        delta = turned(delta, config.pose, s0[:, config.pose[2]], sign=-1.0)
    u = torch.as_tensor(actions[:, :-1].reshape(-1, config.action_dim))
    f = model.features(s0)
    every = torch.as_tensor(states.reshape(-1, b))
    with torch.no_grad():
        for name, x in (("feature", f), ("action", u), ("delta", delta)):
            getattr(model, f"{name}_mean").copy_(x.mean(0))
            getattr(model, f"{name}_std").copy_(x.std(0) + 1e-6)
        model.low.copy_(every.min(0).values)
        model.high.copy_(every.max(0).values)
    x = torch.cat([(f - model.feature_mean) / model.feature_std, (u - model.action_mean) / model.action_std], 1)
    y = (delta - model.delta_mean) / model.delta_std
    gen = torch.Generator().manual_seed(seed)
    recent: list[float] = []
    # Its own random stream: fitting must not move the caller's (the encoders' initial weights come after it).
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        model.net.requires_grad_(True)
        model.net.apply(lambda m: m.reset_parameters() if isinstance(m, nn.Linear) else None)
        opt = torch.optim.Adam(model.net.parameters(), 1e-3)
        schedule = learning_rate_schedule(opt, config.lr_schedule, config.steps)
        for _ in range(config.steps):
            j = torch.randint(0, x.shape[0], (min(512, x.shape[0]),), generator=gen)
            loss = ((model.net(x[j]) - y[j]) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            schedule.step()
            recent = (recent + [float(loss.detach())])[-100:]
    model.requires_grad_(False)
    model.eval()
    return model, FitReport(
        config.steps, float(np.mean(recent)) if recent else math.nan, int(x.shape[0]), config.angles
    )
