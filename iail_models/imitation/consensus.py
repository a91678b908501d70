"""Executing the consensus of the chosen robot's best candidates: the mean of its M highest-V passing candidates'
actions, instead of the single best one. An option (`--consensus M`); M = 1 is the paper's Eq. 10, its argmax.

Why: the argmax of V over thousands of candidates is where the motion encoder's errors are largest. At the team
world's picking and delivery steps (the large quickstart's models, 1,024 candidates, every candidate executed), 20 of
21 picking steps had some candidate that imitated, yet the chosen one achieved nothing in 5 of them (Pepper's hand
passing a few centimetres from the item), with imitating candidates a few ranks lower. The robot and the intent still
come from Eqs. 8-11; only which of that robot's passing motions is executed changes.

Measured on the three large trainings (each step on its own, world seeds 1 and 2, 456 steps): delivery imitated 67
-> 77 of 116 steps with M = 4, preparing the handover 49 -> 51, picking 83 -> 83, monitoring 100 -> 95; in the full
team protocol task success 28.8% -> 31.8% (4,096 candidates). It is not free: the mean is a motion the generator did
not draw, and it blends two intents when the best candidates disagree (monitoring's loss; in the picking world,
where the best candidates of a UR5 reach for different items, IAIL's mean score fell by 0.03). The team protocol's
ablation row measures it against the argmax in every report (`iail_models.evaluation.ablations`).
"""

from __future__ import annotations

import numpy as np

PAPER = 1  # the argmax alone


def check_consensus(m: int, where: str) -> None:
    from iail_data.errors import IailError

    if not isinstance(m, int) or isinstance(m, bool) or m < 1:
        raise IailError(f"{where}: consensus must be a whole number >= 1 (1 = the paper's argmax), got {m!r}")


def consensus_rows(actions: np.ndarray, total: np.ndarray, passing: np.ndarray, m: int) -> np.ndarray:
    """(N, K, H, A) candidates, their V (N, K) and which pass (N, K) -> (N, H, A): each row's mean over its (at most)
    m passing candidates of highest V; rows without a passing candidate are NaN."""
    masked = np.where(passing, total, -np.inf)
    m = min(m, masked.shape[1])
    top = np.argpartition(-masked, m - 1, axis=1)[:, :m] if m < masked.shape[1] else np.argsort(-masked, axis=1)
    used = np.take_along_axis(passing, top, axis=1).astype(actions.dtype)  # (N, m): fewer than m may pass
    picked = np.take_along_axis(actions, top[:, :, None, None], axis=1)  # (N, m, H, A)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.einsum("nm,nmha->nha", used, picked) / used.sum(1)[:, None, None]
