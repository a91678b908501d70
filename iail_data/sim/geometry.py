"""Planar and 3-D geometry of a world: axis-aligned regions, frames, angle wrapping and line-of-sight tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def wrap_half_turn(a: np.ndarray | float) -> np.ndarray:
    """Angles of a two-fold symmetric thing (a parallel gripper, a box) wrapped into [-pi/2, pi/2)."""
    return (np.asarray(a) + np.pi / 2) % np.pi - np.pi / 2


def rotation_2d(theta: np.ndarray | float) -> np.ndarray:
    """Rotation matrices (..., 2, 2) for angles theta."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def to_local_frame(points_xy: np.ndarray, origin_xy: np.ndarray, theta: np.ndarray | float) -> np.ndarray:
    """World-frame points (..., 2) expressed in a frame at origin with heading theta."""
    d = np.asarray(points_xy) - np.asarray(origin_xy)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


@dataclass(frozen=True)
class Rect:
    """An axis-aligned floor rectangle, optionally with a vertical extent [z_low, z_high] (an obstacle volume)."""

    x0: float
    y0: float
    x1: float
    y1: float
    z_low: float = 0.0
    z_high: float = 0.0

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points (..., 2) lie inside the rectangle grown by margin (a robot footprint radius)."""
        x, y = xy[..., 0], xy[..., 1]
        return (x > self.x0 - margin) & (x < self.x1 + margin) & (y > self.y0 - margin) & (y < self.y1 + margin)

    def clip(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Points pushed back inside the rectangle shrunk by margin (a hull against a wall)."""
        out = np.array(xy, dtype=float, copy=True)
        out[..., 0] = np.clip(out[..., 0], self.x0 + margin, self.x1 - margin)
        out[..., 1] = np.clip(out[..., 1], self.y0 + margin, self.y1 - margin)
        return out

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Euclidean distance from points (..., 2) to the rectangle (0 inside)."""
        dx = np.maximum(np.maximum(self.x0 - xy[..., 0], 0.0), xy[..., 0] - self.x1)
        dy = np.maximum(np.maximum(self.y0 - xy[..., 1], 0.0), xy[..., 1] - self.y1)
        return np.hypot(dx, dy)

    @property
    def center(self) -> np.ndarray:
        return np.array([(self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2])


def segment_hits_box(p0: np.ndarray, p1: np.ndarray, box: Rect) -> np.ndarray:
    """Whether 3-D segments p0 -> p1 (..., 3) pass through the box volume (slab test; vectorised)."""
    lo = np.array([box.x0, box.y0, box.z_low])
    hi = np.array([box.x1, box.y1, box.z_high])
    d = p1 - p0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t_a = (lo - p0) * inv
        t_b = (hi - p0) * inv
    t_near = np.where(np.isnan(t_a), -np.inf, np.minimum(t_a, t_b))
    t_far = np.where(np.isnan(t_b), np.inf, np.maximum(t_a, t_b))
    # A zero-length direction component: inside that slab for all t, or never.
    parallel = d == 0
    inside_slab = (p0 >= lo) & (p0 <= hi)
    t_near = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), t_near)
    t_far = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), t_far)
    enter = np.max(t_near, axis=-1)
    leave = np.min(t_far, axis=-1)
    return (enter <= leave) & (leave > 1e-6) & (enter < 1 - 1e-6)
