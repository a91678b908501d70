"""Scripted closed-loop expert controllers shared by the worlds: go-to-pose for bases, drones and end effectors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iail_data.sim.geometry import wrap_angle


@dataclass(frozen=True)
class GoToGains:
    """Per-episode gains: different experts approach at different speeds and turn differently (the variation)."""

    k_dist: float = 2.5
    k_turn: float = 4.0
    k_final_turn: float = 3.0
    arrive: float = 0.06

    @classmethod
    def sample(cls, rng: np.random.Generator) -> GoToGains:
        return cls(
            k_dist=rng.uniform(2.5, 4.0),
            k_turn=rng.uniform(3.0, 5.0),
            k_final_turn=rng.uniform(4.0, 6.0),
            arrive=rng.uniform(0.15, 0.25),
        )


def unicycle_to_pose(
    x: float, y: float, theta: float, goal: np.ndarray, goal_theta: float, gains: GoToGains, reverse_ok: bool = False
) -> tuple[float, float]:
    """(v, omega) steering a unicycle to (goal, goal_theta): turn toward the goal, drive, then turn to the heading."""
    dx, dy = goal[0] - x, goal[1] - y
    rho = float(np.hypot(dx, dy))
    if rho < gains.arrive:
        # Close enough: creep onto the point while turning to the final heading.
        along = np.cos(theta) * dx + np.sin(theta) * dy
        return gains.k_dist * along, gains.k_final_turn * float(wrap_angle(goal_theta - theta))
    alpha = float(wrap_angle(np.arctan2(dy, dx) - theta))
    sign = 1.0
    if reverse_ok and abs(alpha) > np.pi / 2:
        alpha = float(wrap_angle(alpha + np.pi))
        sign = -1.0
    # Turn on the spot first when far off the line: arcs cut corners around obstacles.
    v = 0.0 if abs(alpha) > 0.7 else sign * gains.k_dist * rho * np.cos(alpha) ** 2
    return v, gains.k_turn * alpha


def point_to(target: np.ndarray, current: np.ndarray, gain: float) -> np.ndarray:
    """A proportional velocity command from current toward target (saturation is the embodiment's job)."""
    return gain * (np.asarray(target, dtype=float) - np.asarray(current, dtype=float))


def waypoints(start: np.ndarray, goal: np.ndarray, rng: np.random.Generator, detour: float) -> list[np.ndarray]:
    """A straight path, or one bent through a random side point: two ways to go to the same place."""
    if rng.random() < 0.5:
        return [goal]
    mid = (start + goal) / 2
    d = goal - start
    normal = np.array([-d[1], d[0], *([0.0] * (len(d) - 2))]) / max(np.linalg.norm(d[:2]), 1e-9)
    return [mid + normal * rng.uniform(-detour, detour), goal]
