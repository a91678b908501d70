"""Sensor models: how one robot's camera turns item poses and looks into its context vector (viewpoint + noise)."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from iail_data.sim.geometry import wrap_half_turn
from iail_data.sim.items import APPEARANCE_DIM


@dataclass(frozen=True)
class CameraModel:
    """A per-robot viewpoint: positions rotated/offset/scaled into the camera's frame, looks mixed by its optics.

    `appearance_mix` is the strength of a fixed per-camera colour/lighting transform (I + mix * N(0, 1), seeded by
    `appearance_seed`), so the same item gives each robot a different, consistent appearance vector.
    """

    yaw: float = 0.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    appearance_mix: float = 0.25
    appearance_seed: str = ""
    position_noise: float = 0.01
    appearance_noise: float = 0.03
    _matrix: np.ndarray = field(init=False, repr=False, compare=False)
    _bias: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(zlib.crc32(self.appearance_seed.encode()))
        matrix = np.eye(APPEARANCE_DIM) + self.appearance_mix * rng.normal(size=(APPEARANCE_DIM, APPEARANCE_DIM))
        object.__setattr__(self, "_matrix", matrix / np.sqrt(1 + self.appearance_mix**2))
        object.__setattr__(self, "_bias", self.appearance_mix * rng.normal(size=APPEARANCE_DIM))

    def positions(self, local_xyz: np.ndarray, rng: np.random.Generator | None, noise_scale: float) -> np.ndarray:
        """Positions (..., 3) already in the robot's body frame, as this camera reports them."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        p = np.asarray(local_xyz, dtype=float) - np.asarray(self.offset)
        out = np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1], p[..., 2]], -1) * self.scale
        if rng is not None and noise_scale > 0:
            out = out + rng.normal(scale=self.position_noise * noise_scale, size=out.shape)
        return out

    def yaws(self, local_yaw: np.ndarray, rng: np.random.Generator | None, noise_scale: float) -> np.ndarray:
        y = np.asarray(local_yaw, dtype=float) - self.yaw
        if rng is not None and noise_scale > 0:
            y = y + rng.normal(scale=3 * self.position_noise * noise_scale, size=np.shape(y))
        return wrap_half_turn(y)

    def appearance(self, looks: np.ndarray, rng: np.random.Generator | None, noise_scale: float) -> np.ndarray:
        """Canonical looks (..., APPEARANCE_DIM) through this camera's optics, plus per-observation noise."""
        out = np.asarray(looks, dtype=float) @ self._matrix.T + self._bias
        if rng is not None and noise_scale > 0:
            out = out + rng.normal(scale=self.appearance_noise * noise_scale, size=out.shape)
        return out


ITEM_SLOT_XYZ = 3 + APPEARANCE_DIM + 1  # (x, y, z, appearance, present)
ITEM_SLOT_XY_YAW = 3 + APPEARANCE_DIM + 1  # (x, y, yaw, appearance, present)
HELD_ITEM = APPEARANCE_DIM + 1  # (appearance, present)
# Both layouts are one slot's width in an `items` block (what `iail_models.item_selection` reads).
ITEM_SLOT_WIDTH = ITEM_SLOT_XYZ


def item_slots_block(
    camera: CameraModel,
    local_xyz: np.ndarray,
    looks: np.ndarray,
    present: np.ndarray,
    rng: np.random.Generator | None,
    noise_scale: float,
) -> np.ndarray:
    """Flattened (x, y, z, appearance[6], present) per slot; an empty slot is all zeros."""
    pos = camera.positions(local_xyz, rng, noise_scale)
    look = camera.appearance(looks, rng, noise_scale)
    slots = np.concatenate([pos, look, np.ones((len(present), 1))], axis=1) * present[:, None]
    return slots.ravel()
