"""Executing the consensus of the chosen robot's best candidates: the mean of M of its highest-V passing candidates'
actions, taken within one mode (below), instead of the single best one. An option (`--consensus M`); M = 1 is the
paper's Eq. 10, its argmax.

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

So the mean is taken within one mode: of the 2M best passing candidates (by V), the M nearest their medoid (the one
with the least summed distance to the others; distances over the whole action sequence, each column scaled by its
spread over the robot's K candidates). Why: the best candidates can split between two ways of doing the same thing,
and the mean of both goes between them. In the team protocol (large seed-0 models, world seed 0, 4,096 candidates),
at two delivery steps (Pepper's, Diablo's) each of the four best candidates delivered and their mean collided.
Measured side by side at world seeds 0-2 (`iail eval team ... --consensus 4 --intent-check`), the plain mean of the M
best -> this: task success 59.1%, 38.9%, 68.2% -> 59.1%, 50.0%, 77.3%, best adaptation 56.7%, 63.3%, 73.3% -> 56.7%,
70.0%, 80.0%, instruction agreement 88.9%, 89.6%, 89.4% -> 92.6%, 92.5%, 91.8%.
"""

from __future__ import annotations

import numpy as np

PAPER = 1  # the argmax alone
# The medoid is found among POOL_FACTOR * M best passing candidates. 3 instead (the same runs as the module's note):
# task success 54.5%, 61.1%, 63.6%, best adaptation 56.7%, 76.7%, 70.0%, on average 59.7% and 67.8% against 62.1%
# and 68.9%.
POOL_FACTOR = 2


def check_consensus(m: int, where: str) -> None:
    from iail_data.errors import IailError

    if not isinstance(m, int) or isinstance(m, bool) or m < 1:
        raise IailError(f"{where}: consensus must be a whole number >= 1 (1 = the paper's argmax), got {m!r}")


def consensus_rows(actions: np.ndarray, total: np.ndarray, passing: np.ndarray, m: int) -> np.ndarray:
    """(N, K, H, A) candidates, their V (N, K) and which pass (N, K) -> (N, H, A): each row's mean over the (at most)
    m of its POOL_FACTOR * m highest-V passing candidates nearest their medoid; rows without a passing candidate are
    NaN. With m = 1 it is the argmax among the passing."""
    n, k = total.shape
    pool = min(POOL_FACTOR * m, k)
    masked = np.where(passing, total, -np.inf)
    top = np.argsort(-masked, axis=1, kind="stable")[:, :pool]  # (N, P), best first
    ok = np.take_along_axis(passing, top, axis=1)  # (N, P): fewer than P may pass
    flat = actions.reshape(n, k, -1)
    scale = flat.std(axis=1, keepdims=True) + 1e-6  # (N, 1, F): each column's spread over the row's candidates
    x = np.take_along_axis(flat, top[:, :, None], axis=1) / scale  # (N, P, F)
    both = ok[:, :, None] & ok[:, None, :]
    # Pairwise distances through the Gram matrix: (N, P, P), never the (N, P, P, F) differences.
    sq = (x**2).sum(-1)
    d2 = sq[:, :, None] + sq[:, None, :] - 2 * np.einsum("npf,nqf->npq", x, x)
    dist = np.where(both, np.sqrt(np.maximum(d2, 0.0)), np.inf)
    summed = np.where(ok, np.where(both, dist, 0.0).sum(2), np.inf)
    medoid = summed.argmin(axis=1)  # the first on ties: the higher V
    to_medoid = dist[np.arange(n), medoid]  # (N, P), inf where not passing
    near = np.argsort(to_medoid, axis=1, kind="stable")[:, :m]
    used = np.isfinite(np.take_along_axis(to_medoid, near, axis=1)).astype(actions.dtype)  # (N, m)
    picked = np.take_along_axis(actions, np.take_along_axis(top, near, axis=1)[:, :, None, None], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.einsum("nm,nmha->nha", used, picked) / used.sum(1)[:, None, None]
