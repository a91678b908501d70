"""Angles in a state vector given to a network as sin and cos besides their normalised value.

A heading that wraps at +-pi is a discontinuous input for an MLP: two nearly equal headings either side of the wrap
sit at opposite ends of the normalised range, and the turn a robot must make to face a goal is a sine of the heading,
not a line. Measured with `iail quickstart --size large` (same data and seeds, raw heading -> sin/cos added): team
task success 1/22 -> 4/22, delivery imitated on its own 23% -> 41%, feasible assignments 49% -> 59%; the generators'
held-out task rates moved by a point or two (Pepper 0.28 -> 0.29), and Pepper's own posterior decodes still achieve
a held-out picking only 5% of the time (an earlier throwaway run had read 19%). The dynamics model reads angles the
same way (`iail_models.dynamics.ForwardModel.features`); there the raw angle is replaced, here it is kept, so a model
without angles is the same network as before.
"""

from __future__ import annotations

import numpy as np
import torch

from iail_models.dynamics import angle_columns


def state_angle_columns(states: np.ndarray, frames: np.ndarray | None = None) -> tuple[int, ...]:
    """Angle columns of start states (N, S) (by covering the circle) and, where recorded, of the body's frames
    (N, T, B) (also by wrapping); body columns come first in a state, so both index the same vector.

    With the frames, only body columns count: a robot's angles are its own (headings, joints), and a perceived
    position can spread over [-pi, pi] as evenly as a heading (Diablo's view of the Dual-Arm's handover spot in 120
    episodes, once it also started where its monitoring ended)."""
    found = set(angle_columns(np.asarray(states)[:, None, :]))
    if frames is not None:
        body = np.asarray(frames).shape[-1]
        found = {c for c in found if c < body} | set(angle_columns(np.asarray(frames)))
    return tuple(sorted(found))


def with_angle_features(normalized: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """(N, S) normalised states and (N, k) of their angles in radians -> (N, S + 2k): [normalised s, sin, cos]."""
    if angles.shape[1] == 0:
        return normalized
    return torch.cat([normalized, torch.sin(angles), torch.cos(angles)], dim=1)
