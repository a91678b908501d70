"""Cutting aligned runs of ticks into episodes: per file, fixed windows, or start/end markers; labels per episode."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segment:
    """Ticks [start, stop) of the grid that make one episode."""

    start: int
    stop: int

    @property
    def length(self) -> int:
        return self.stop - self.start


def fixed_windows(runs: list[tuple[int, int]], window: int) -> list[Segment]:
    """Each run cut into consecutive windows of `window` ticks; a shorter remainder is its own (short) segment."""
    out: list[Segment] = []
    for a, b in runs:
        for s in range(a, b, window):
            out.append(Segment(s, min(s + window, b)))
    return out


def marker_intervals(times: np.ndarray, starts: np.ndarray) -> list[tuple[int, int]]:
    """[start, end] time pairs from marker events (True = start, False = end); an open start runs to the end.

    A start while one is open restarts the episode there; an end with no open start is ignored.
    """
    out: list[tuple[int, int]] = []
    open_at: int | None = None
    for t, is_start in zip(times.tolist(), starts.tolist(), strict=True):
        if is_start:
            if open_at is not None:
                out.append((open_at, t - 1))
            open_at = t
        elif open_at is not None:
            out.append((open_at, t))
            open_at = None
    if open_at is not None:
        out.append((open_at, np.iinfo(np.int64).max))
    return out


def within_markers(runs: list[tuple[int, int]], ticks: np.ndarray, intervals: list[tuple[int, int]]) -> list[Segment]:
    """Runs intersected with marker intervals (inclusive times): ticks outside every interval belong to no episode."""
    out: list[Segment] = []
    for t0, t1 in intervals:
        lo = int(np.searchsorted(ticks, t0, side="left"))
        hi = int(np.searchsorted(ticks, t1, side="right"))
        for a, b in runs:
            s, e = max(a, lo), min(b, hi)
            if s < e:
                out.append(Segment(s, e))
    return sorted(out, key=lambda seg: seg.start)


def labels_for(start_ns: int, end_ns: int, times: np.ndarray, texts: list[str]) -> list[str]:
    """The label in force at the episode's start plus every label given during it, in order, without repeats."""
    i0 = int(np.searchsorted(times, start_ns, side="right")) - 1
    i1 = int(np.searchsorted(times, end_ns, side="right"))
    out: list[str] = []
    for text in texts[max(i0, 0) : i1]:
        text = text.strip()
        if text and text not in out:
            out.append(text)
    return out


def most_detailed(labels: list[str]) -> str:
    """The most detailed of several labels: the one with the most words (then characters); first on a tie."""
    return max(labels, key=lambda s: (len(s.split()), len(s)))
