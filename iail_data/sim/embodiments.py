"""Embodiments: each body's state/action layout and its kinematic dynamics with limits, vectorised over a batch."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from iail_data.errors import IailError
from iail_data.sim.geometry import wrap_angle


class EmbodimentError(IailError):
    """A world file gives an embodiment an unknown kind or a parameter it does not have."""


def _grip_step(grip: np.ndarray, rate_cmd: np.ndarray, rate: float, dt: float) -> np.ndarray:
    return np.clip(grip + np.clip(rate_cmd, -rate, rate) * dt, 0.0, 1.0)


@dataclass(frozen=True)
class Embodiment(ABC):
    """Base: a state layout, an action layout and `step`. Passive state entries (a load flag) are kept as they are."""

    kind: ClassVar[str] = ""
    state_names: ClassVar[tuple[str, ...]] = ()
    action_names: ClassVar[tuple[str, ...]] = ()
    # What a tracking driver corrects: (state index, action index) pairs where the state integrates the command (an
    # end effector, a joint, a head's pitch, a gripper), the state indices that are angles, and whether the first three
    # states and two commands are a unicycle base (x, y, theta; v, omega), which has its own law (`unicycle_tracking`).
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ()
    angle_states: ClassVar[tuple[int, ...]] = ()
    unicycle_base: ClassVar[bool] = False

    @abstractmethod
    def integrate(self, state: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
        """Next states (B, ds) from states (B, ds) under commands (B, da) already within the limits."""

    def saturate(self, action: np.ndarray) -> np.ndarray:
        """Commands clipped to the limits, as a robot's driver passes them on (and as the datasets record them)."""
        limits = self.action_limits()
        return np.clip(action, -limits, limits)

    def step(self, state: np.ndarray, action: np.ndarray, dt: float) -> np.ndarray:
        """Next states (B, ds) under commands (B, da) held for dt seconds; commands beyond the limits saturate."""
        limits = self.action_limits()
        return self.integrate(state, np.clip(action, -limits, limits), dt)

    @abstractmethod
    def action_limits(self) -> np.ndarray:
        """(action_dim,) symmetric bounds on every command; actions beyond are saturated by `step`."""

    def track(
        self, measured: np.ndarray, reference: np.ndarray, planned: np.ndarray, dt: float, gain: float
    ) -> np.ndarray:
        """Commands (B, da) of a driver tracking a plan: the planned commands plus feedback that closes `gain` of the
        error between the sensed states (B, ds) and the plan's reference states (B, ds) in one step."""
        command = self.saturate(np.asarray(planned, dtype=float))
        error = reference - measured
        if self.angle_states:
            error[:, self.angle_states] = wrap_angle(error[:, self.angle_states])
        if self.tracked:
            states, commands = zip(*self.tracked, strict=True)
            command[:, commands] += gain * error[:, states] / dt
        if self.unicycle_base:
            command[:, 0], command[:, 1] = unicycle_tracking(
                measured, reference, command[:, 0], command[:, 1], dt, gain
            )
        return command

    def rollout(
        self,
        state0: np.ndarray,
        actions: np.ndarray,
        dt: float,
        noise: np.ndarray | None = None,
        tracking_gain: float = 0.0,
        sense: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> np.ndarray:
        """States (B, H+1, ds) from start states (B, ds) under actions (B, H, da); `noise` is added to commands.

        With a tracking gain, a driver tracks the states the actions reach without noise (`track`), from the states
        `sense` reports (the true ones when it is None). Without noise there is nothing to correct: open loop."""
        b, h, _ = actions.shape
        out = np.empty((b, h + 1, state0.shape[-1]))
        out[:, 0] = state0
        limits = self.action_limits()
        if noise is None or tracking_gain == 0:
            applied = np.clip(actions if noise is None else actions + noise, -limits, limits)
            for t in range(h):
                out[:, t + 1] = self.integrate(out[:, t], applied[:, t], dt)
            return out
        reference = self.rollout(state0, actions, dt)
        for t in range(h):
            measured = out[:, t] if sense is None else sense(out[:, t])
            command = self.saturate(self.track(measured, reference[:, t], actions[:, t], dt, tracking_gain))
            out[:, t + 1] = self.integrate(out[:, t], np.clip(command + noise[:, t], -limits, limits), dt)
        return out


# How far ahead a tracking unicycle aims to have closed a sideways error: it cannot move sideways, so it steers.
TRACKING_LOOKAHEAD = 0.3  # metres


def unicycle_tracking(
    measured: np.ndarray, reference: np.ndarray, v_ref: np.ndarray, w_ref: np.ndarray, dt: float, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    """(v, omega) that track a unicycle's reference pose (x, y, theta in the first three states) from its sensed one.

    The error is taken in the body frame (the Kanayama et al. form): the along-track part is closed with speed, the
    heading and the sideways part with turning, steering toward the path in the direction of travel."""
    dx = reference[:, 0] - measured[:, 0]
    dy = reference[:, 1] - measured[:, 1]
    c, s = np.cos(measured[:, 2]), np.sin(measured[:, 2])
    along, sideways = c * dx + s * dy, -s * dx + c * dy
    heading = wrap_angle(reference[:, 2] - measured[:, 2])
    v = v_ref * np.cos(heading) + gain * along / dt
    w = w_ref + gain * (heading + np.sign(v_ref) * np.arctan2(sideways, TRACKING_LOOKAHEAD)) / dt
    return v, w


def _unicycle(x, y, th, v, w, dt):
    th2 = wrap_angle(th + w * dt)
    mid = th + 0.5 * w * dt
    return x + v * np.cos(mid) * dt, y + v * np.sin(mid) * dt, th2


@dataclass(frozen=True)
class Drone(Embodiment):
    kind: ClassVar[str] = "drone"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "z", "yaw")
    action_names: ClassVar[tuple[str, ...]] = ("vx", "vy", "vz", "yaw_rate")
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ((0, 0), (1, 1), (2, 2), (3, 3))
    angle_states: ClassVar[tuple[int, ...]] = (3,)
    max_speed: float = 3.0
    max_climb: float = 1.5
    max_yaw_rate: float = 3.0

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_speed, self.max_speed, self.max_climb, self.max_yaw_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0:3] += a[:, 0:3] * dt
        out[:, 3] = wrap_angle(state[:, 3] + a[:, 3] * dt)
        return out


@dataclass(frozen=True)
class Boat(Embodiment):
    """Differential-thrust surface vessel; the pool wall stops the hull (the world clips it: it cannot leave)."""

    kind: ClassVar[str] = "boat"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "heading")
    action_names: ClassVar[tuple[str, ...]] = ("thrust_left", "thrust_right")
    max_speed: float = 0.8
    max_turn_rate: float = 2.0

    def action_limits(self) -> np.ndarray:
        return np.array([1.0, 1.0])

    def track(self, measured, reference, planned, dt, gain):
        planned = self.saturate(np.asarray(planned, dtype=float))
        v_ref = self.max_speed * (planned[:, 0] + planned[:, 1]) / 2
        w_ref = self.max_turn_rate * (planned[:, 1] - planned[:, 0]) / 2
        v, w = unicycle_tracking(measured, reference, v_ref, w_ref, dt, gain)
        return np.stack([v / self.max_speed - w / self.max_turn_rate, v / self.max_speed + w / self.max_turn_rate], 1)

    def integrate(self, state, a, dt):
        v = self.max_speed * (a[:, 0] + a[:, 1]) / 2
        w = self.max_turn_rate * (a[:, 1] - a[:, 0]) / 2
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = _unicycle(state[:, 0], state[:, 1], state[:, 2], v, w, dt)
        return out


@dataclass(frozen=True)
class WheeledBase(Embodiment):
    kind: ClassVar[str] = "wheeled_base"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    action_names: ClassVar[tuple[str, ...]] = ("v", "omega")
    unicycle_base: ClassVar[bool] = True
    max_speed: float = 1.5
    max_turn_rate: float = 3.0

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_speed, self.max_turn_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = _unicycle(state[:, 0], state[:, 1], state[:, 2], a[:, 0], a[:, 1], dt)
        return out


@dataclass(frozen=True)
class WheeledTransporter(WheeledBase):
    """A wheeled base with a basket; basket_load is set by handovers and deliveries, not by its own commands."""

    kind: ClassVar[str] = "wheeled_transporter"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "basket_load")


@dataclass(frozen=True)
class WheeledBiped(Embodiment):
    """Two-wheeled legged base whose body height (and camera height with it) is commanded."""

    kind: ClassVar[str] = "wheeled_biped"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "height")
    action_names: ClassVar[tuple[str, ...]] = ("v", "omega", "dheight")
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ((3, 2),)
    unicycle_base: ClassVar[bool] = True
    max_speed: float = 2.0
    max_turn_rate: float = 3.0
    max_height_rate: float = 0.6
    min_height: float = 0.3
    max_height: float = 1.0

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_speed, self.max_turn_rate, self.max_height_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = _unicycle(state[:, 0], state[:, 1], state[:, 2], a[:, 0], a[:, 1], dt)
        out[:, 3] = np.clip(state[:, 3] + a[:, 2] * dt, self.min_height, self.max_height)
        return out


@dataclass(frozen=True)
class CarrierBiped(WheeledBiped):
    """The team world's Diablo: a wheeled biped with a basket."""

    kind: ClassVar[str] = "carrier_biped"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "height", "basket_load")


@dataclass(frozen=True)
class HeadCameraBase(Embodiment):
    """A wheeled humanoid base whose head camera pitches within limits (the monitoring world's Pepper)."""

    kind: ClassVar[str] = "head_camera_base"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "head_pitch")
    action_names: ClassVar[tuple[str, ...]] = ("v", "omega", "head_pitch_rate")
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ((3, 2),)
    unicycle_base: ClassVar[bool] = True
    max_speed: float = 1.0
    max_turn_rate: float = 2.0
    max_pitch_rate: float = 1.5
    min_pitch: float = -0.2  # radians, positive looks down
    max_pitch: float = 0.35

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_speed, self.max_turn_rate, self.max_pitch_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = _unicycle(state[:, 0], state[:, 1], state[:, 2], a[:, 0], a[:, 1], dt)
        out[:, 3] = np.clip(state[:, 3] + a[:, 2] * dt, self.min_pitch, self.max_pitch)
        return out


def clip_to_sphere(p: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    d = p - centre
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(n > radius, centre + d * (radius / np.maximum(n, 1e-9)), p)


@dataclass(frozen=True)
class MobileManipulator(Embodiment):
    """Pepper in the team world: a unicycle base plus one hand commanded in the body frame, within arm reach."""

    kind: ClassVar[str] = "mobile_manipulator"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "hand_x", "hand_y", "hand_z", "grip", "holding")
    action_names: ClassVar[tuple[str, ...]] = ("v", "omega", "hand_dx", "hand_dy", "hand_dz", "dgrip")
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ((3, 2), (4, 3), (5, 4), (6, 5))
    unicycle_base: ClassVar[bool] = True
    max_speed: float = 1.5
    max_turn_rate: float = 2.5
    max_hand_speed: float = 0.8
    grip_rate: float = 6.0
    shoulder: tuple[float, float, float] = (0.05, -0.15, 0.9)  # body frame
    reach: float = 0.6

    def action_limits(self) -> np.ndarray:
        h = self.max_hand_speed
        return np.array([self.max_speed, self.max_turn_rate, h, h, h, self.grip_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = _unicycle(state[:, 0], state[:, 1], state[:, 2], a[:, 0], a[:, 1], dt)
        hand = clip_to_sphere(state[:, 3:6] + a[:, 2:5] * dt, np.asarray(self.shoulder), self.reach)
        hand[:, 2] = np.maximum(hand[:, 2], 0.05)
        out[:, 3:6] = hand
        out[:, 6] = _grip_step(state[:, 6], a[:, 5], self.grip_rate, dt)
        return out


@dataclass(frozen=True)
class FixedArm(Embodiment):
    """A table-mounted arm commanded by end-effector velocity in its base frame, within its reach sphere."""

    kind: ClassVar[str] = "fixed_arm"
    state_names: ClassVar[tuple[str, ...]] = ("ee_x", "ee_y", "ee_z", "grip", "holding")
    action_names: ClassVar[tuple[str, ...]] = ("dx", "dy", "dz", "dgrip")
    tracked: ClassVar[tuple[tuple[int, int], ...]] = ((0, 0), (1, 1), (2, 2), (3, 3))
    max_ee_speed: float = 1.0
    grip_rate: float = 6.0
    shoulder: tuple[float, float, float] = (0.0, 0.0, 0.2)
    reach: float = 1.0
    min_z: float = -0.5  # base frame: the floor below the mounting surface

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_ee_speed] * 3 + [self.grip_rate])

    def integrate(self, state, a, dt):
        out = state.copy()
        ee = clip_to_sphere(state[:, 0:3] + a[:, 0:3] * dt, np.asarray(self.shoulder), self.reach)
        ee[:, 2] = np.maximum(ee[:, 2], self.min_z)
        out[:, 0:3] = ee
        out[:, 3] = _grip_step(state[:, 3], a[:, 3], self.grip_rate, dt)
        return out


@dataclass(frozen=True)
class DualArm(Embodiment):
    """Two end-effector-velocity arms on one base, each within the reach sphere of its own shoulder."""

    kind: ClassVar[str] = "dual_arm"
    state_names: ClassVar[tuple[str, ...]] = (
        "left_x",
        "left_y",
        "left_z",
        "left_grip",
        "left_holding",
        "right_x",
        "right_y",
        "right_z",
        "right_grip",
        "right_holding",
    )
    action_names: ClassVar[tuple[str, ...]] = (
        "left_dx",
        "left_dy",
        "left_dz",
        "left_dgrip",
        "right_dx",
        "right_dy",
        "right_dz",
        "right_dgrip",
    )
    tracked: ClassVar[tuple[tuple[int, int], ...]] = tuple(
        (s, a) for s0, a0 in ((0, 0), (5, 4)) for s, a in zip(range(s0, s0 + 4), range(a0, a0 + 4), strict=True)
    )
    max_ee_speed: float = 1.0
    grip_rate: float = 6.0
    left_shoulder: tuple[float, float, float] = (-0.2, 0.0, 0.4)
    right_shoulder: tuple[float, float, float] = (0.2, 0.0, 0.4)
    reach: float = 0.9
    min_z: float = -0.5

    def action_limits(self) -> np.ndarray:
        return np.array(([self.max_ee_speed] * 3 + [self.grip_rate]) * 2)

    def integrate(self, state, a, dt):
        out = state.copy()
        for s0, a0, shoulder in ((0, 0, self.left_shoulder), (5, 4, self.right_shoulder)):
            ee = clip_to_sphere(state[:, s0 : s0 + 3] + a[:, a0 : a0 + 3] * dt, np.asarray(shoulder), self.reach)
            ee[:, 2] = np.maximum(ee[:, 2], self.min_z)
            out[:, s0 : s0 + 3] = ee
            out[:, s0 + 3] = _grip_step(state[:, s0 + 3], a[:, a0 + 3], self.grip_rate, dt)
        return out


@dataclass(frozen=True)
class UR5Arm(Embodiment):
    """A UR5 commanded by joint velocities with joint limits; the gripper moves toward a commanded opening."""

    kind: ClassVar[str] = "ur5"
    state_names: ClassVar[tuple[str, ...]] = (
        "shoulder_pan",
        "shoulder_lift",
        "elbow",
        "wrist_1",
        "wrist_2",
        "wrist_3",
        "gripper",
    )
    action_names: ClassVar[tuple[str, ...]] = (
        "shoulder_pan_vel",
        "shoulder_lift_vel",
        "elbow_vel",
        "wrist_1_vel",
        "wrist_2_vel",
        "wrist_3_vel",
        "gripper_cmd",
    )
    # The gripper command is an opening to move toward, not a rate: it corrects itself. The joints are tracked.
    tracked: ClassVar[tuple[tuple[int, int], ...]] = tuple((j, j) for j in range(6))
    max_joint_speed: float = 3.15  # rad/s, the UR5's rated joint speed
    joint_limit: float = 2 * np.pi
    grip_rate: float = 8.0

    def action_limits(self) -> np.ndarray:
        return np.array([self.max_joint_speed] * 6 + [1.0])

    def integrate(self, state, a, dt):
        out = state.copy()
        out[:, 0:6] = np.clip(state[:, 0:6] + a[:, 0:6] * dt, -self.joint_limit, self.joint_limit)
        target = np.clip(a[:, 6], 0.0, 1.0)
        out[:, 6] = state[:, 6] + np.clip(target - state[:, 6], -self.grip_rate * dt, self.grip_rate * dt)
        return out


EMBODIMENTS: dict[str, type[Embodiment]] = {
    cls.kind: cls
    for cls in (
        Drone,
        Boat,
        WheeledBase,
        WheeledTransporter,
        WheeledBiped,
        CarrierBiped,
        HeadCameraBase,
        MobileManipulator,
        FixedArm,
        DualArm,
        UR5Arm,
    )
}


def make_embodiment(kind: str, params: dict[str, Any] | None, where: str) -> Embodiment:
    """The embodiment of a kind with the world file's parameters, or one line naming the bad kind/parameter."""
    cls = EMBODIMENTS.get(kind)
    if cls is None:
        raise EmbodimentError(f"{where}: unknown embodiment kind {kind!r} (known: {', '.join(sorted(EMBODIMENTS))})")
    known = {f.name for f in fields(cls)}
    params = dict(params or {})
    for key in params:
        if key not in known:
            raise EmbodimentError(
                f"{where}: embodiment {kind!r} has no parameter {key!r} (has: {', '.join(sorted(known))})"
            )
    converted = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
    return cls(**converted)
