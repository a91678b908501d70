"""Per-episode feature statistics, equal to lerobot's `compute_episode_stats` for vector features, about ten times
faster.

Why our own: lerobot computes each episode's quantiles from a 5,000-bin histogram per column, filled with
`np.histogram` and read with a `cumsum` per column and quantile. For an episode of 20 frames that is ~11 ms, most of
the time of writing one of the thousands of short episodes that a simulated world or an "unknown"-sample draw writes.
Here the same histogram is never built: with the same bin edges (the same `np.linspace` call, vectorised over
columns), its cumulative counts at any bin are counts of sorted values below an edge, so each quantile needs one
`searchsorted` per column. The arithmetic that makes the returned values (bin edges, interpolation, dtypes) is the
same as lerobot's, so the numbers are equal bit for bit; `tests/test_episode_stats.py` holds them equal to lerobot's
function on random, constant, integer and single-frame data.

Anything that is not a plain numeric vector feature (images, videos, a single frame) goes to lerobot's function.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from iail_data.lerobot_io import DEFAULT_QUANTILES, compute_episode_stats

# lerobot's RunningQuantileStats defaults: bins per column and the padding of its first edges.
_BINS = 5000
_PAD = 1e-10
_QUANTILE_KEYS = [f"q{int(q * 100):02d}" for q in DEFAULT_QUANTILES]


def episode_stats(columns: dict[str, Any], features: dict[str, dict]) -> dict[str, dict[str, np.ndarray]]:
    """The per-feature stats lerobot stores for one episode (min, max, mean, std, count, q01 ... q99)."""
    if any(features[k]["dtype"] in {"image", "video"} for k in columns):
        return compute_episode_stats(columns, features)
    out: dict[str, dict[str, np.ndarray]] = {}
    # Quantiles are computed column by column, so the columns of every feature with the same dtype go through one
    # call (an episode's five index and time columns cost one call, not five).
    batches: dict[np.dtype, list[tuple[str, np.ndarray]]] = {}
    for key, data in columns.items():
        if features[key]["dtype"] in {"string", "language"}:
            continue
        data = np.asarray(data)
        if data.shape[0] < 2 or data.ndim > 2:
            out.update(compute_episode_stats({key: data}, {key: features[key]}))
            continue
        # lerobot's promotion: integers and low precision to at least float32 before any arithmetic.
        batch = data.reshape(data.shape[0], -1)
        batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
        out[key] = _moments(batch)
        batches.setdefault((batch.dtype, batch.shape[0]), []).append((key, batch))
    for group in batches.values():
        values, interpolated = _quantiles(np.concatenate([b for _, b in group], axis=1))
        start = 0
        for key, batch in group:
            cols = slice(start, start + batch.shape[1])
            start = cols.stop
            for qi, name in enumerate(_QUANTILE_KEYS):
                # lerobot makes a quantile's per-column values one array: float64 as soon as one was interpolated.
                value = values[cols, qi]
                out[key][name] = value if interpolated[cols, qi].any() else value.astype(batch.dtype)
    for key, data in columns.items():
        if key in out and np.asarray(data).ndim == 1 and np.asarray(data).shape[0] >= 2:
            # lerobot keeps the reduced axis of a scalar feature: shape (1,)
            out[key] = {k: v if k == "count" else v.reshape(1) for k, v in out[key].items()}
    return out


def _moments(batch: np.ndarray) -> dict[str, np.ndarray]:
    """RunningQuantileStats' min, max, mean, std and count after its first update with `batch` (N, D), N >= 2;
    computed per feature exactly as lerobot does (a reduction's rounding depends on the array's shape)."""
    mean = np.mean(batch, axis=0)
    mean_sq = np.mean(batch**2, axis=0)
    return {
        "min": np.min(batch, axis=0),
        "max": np.max(batch, axis=0),
        "mean": mean,
        "std": np.sqrt(np.maximum(0, mean_sq - mean**2)),
        "count": np.array([batch.shape[0]]),
    }


def _quantiles(batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """lerobot's histogram quantiles of every column of `batch` (N, D): values (D, Q) in float64 and whether each
    was interpolated within a bin (lerobot's value is float64 then, else the edge itself in the batch's dtype)."""
    n, width = batch.shape
    edges = _edges(np.min(batch, axis=0), np.max(batch, axis=0))  # (D, BINS + 1), one row per column
    ordered = np.sort(batch, axis=0).T  # (D, N)
    rows = np.arange(width)[:, None]
    # np.histogram's counts with these edges: bin j holds e_j <= x < e_{j+1} (the last bin also x == e_B), so the
    # cumulative count through bin j is below(e_{j+1}) - below(e_0), below(e) = #(x < e); through the last bin it
    # is #(x <= e_B) - below(e_0).
    below_first = (ordered < edges[:, :1]).sum(axis=1, keepdims=True)  # (D, 1)
    through_last = (ordered <= edges[:, -1:]).sum(axis=1, keepdims=True)
    targets = np.array(DEFAULT_QUANTILES) * n  # the same q * count products as lerobot's
    # lerobot takes the first bin whose cumulative count reaches the target. Counts are whole, so that is the bin
    # holding the ceil(target)-th smallest counted value, or past the end when fewer values are counted.
    need = np.ceil(targets).astype(np.int64)[None, :]  # (1, Q)
    past_end = need > through_last - below_first  # (D, Q)
    value = np.take_along_axis(ordered, np.minimum(below_first + need - 1, n - 1), axis=1)
    idx = np.stack([np.searchsorted(edges[i], value[i], side="right") - 1 for i in range(width)])
    idx = np.where(past_end, _BINS, np.clip(idx, 0, _BINS - 1))
    j = np.clip(idx, 1, _BINS - 1)
    lower, upper = edges[rows, j], edges[rows, j + 1]
    count_before = (ordered[:, None, :] < lower[:, :, None]).sum(axis=2) - below_first
    through = np.where(j == _BINS - 1, through_last, (ordered[:, None, :] < upper[:, :, None]).sum(axis=2))
    count_before = count_before.astype(np.float64)
    count_in_bin = (through - below_first).astype(np.float64) - count_before
    interpolate = (idx > 0) & (idx < _BINS) & (count_in_bin != 0)
    # An edge (the first, the last, an empty bin's) or edge + float64 fraction * bin width, as lerobot computes it.
    fraction = (targets[None, :] - count_before) / np.where(interpolate, count_in_bin, 1.0)
    values = np.where(interpolate, lower + fraction * (upper - lower), edges[rows, idx])
    return values, interpolate


def _edges(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """lerobot's bin edges, `np.linspace(min - 1e-10, max + 1e-10, 5001)` per column, in one call per kind of column.

    One vectorised linspace is bit-identical to per-column calls unless some column's step is zero (a constant
    column), which switches numpy to another formula for every column of that call: those columns get their own.
    """
    start, stop = low - _PAD, high + _PAD
    flat = (stop - start) / _BINS == 0
    edges = np.empty((low.shape[0], _BINS + 1), dtype=low.dtype)  # linspace keeps a float32 or float64 input's
    for group in (flat, ~flat):
        if group.any():
            edges[group] = np.linspace(start[group], stop[group], _BINS + 1, axis=1)
    return edges
