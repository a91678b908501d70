"""Time alignment onto a fixed grid: the last sample at or before each tick, within a tolerance, never a future one."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NS = 1_000_000_000


@dataclass(frozen=True)
class Stream:
    """One source of samples on the grid's clock: sorted times (ns), how old a held sample may be, clock jumps.

    `jumps[i]` is True when the clock jumped between sample i and i + 1 (the episode must end there).
    """

    name: str
    times: np.ndarray
    tolerance_ns: int
    jumps: np.ndarray | None = None


@dataclass
class AlignedGrid:
    """Ticks, the sample each stream holds at each tick, and which ticks can be frames."""

    ticks: np.ndarray
    held: dict[str, np.ndarray]
    valid: np.ndarray
    epoch: np.ndarray  # ticks in different epochs are separated by a gap or clock jump
    dropped: dict[str, int] = field(default_factory=dict)

    def runs(self) -> list[tuple[int, int]]:
        """Maximal [start, stop) ranges of valid ticks that no gap or clock jump separates."""
        if self.ticks.size == 0:
            return []
        keep = self.valid.astype(np.int8)
        cut = np.ones(self.ticks.size, dtype=bool)
        cut[1:] = (self.epoch[1:] != self.epoch[:-1]) | (keep[1:] != keep[:-1])
        starts = np.flatnonzero(cut)
        stops = np.append(starts[1:], self.ticks.size)
        return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True) if self.valid[a]]


def grid_ticks(start_ns: int, end_ns: int, fps: int) -> np.ndarray:
    """start + k/fps for every k with the tick <= end, in integer ns (no float drift over long recordings)."""
    if end_ns < start_ns:
        return np.empty(0, dtype=np.int64)
    count = (end_ns - start_ns) * fps // NS + 1
    return start_ns + (np.arange(count, dtype=np.int64) * NS) // fps


def align_streams(streams: list[Stream], fps: int, max_gap_ns: int) -> AlignedGrid:
    """As-of-backward alignment of every stream onto one grid from the first sample to the last.

    A tick is a frame only when every stream has a sample at or before it (ticks before that are warm-up, dropped,
    never zero-filled), each held sample is at most its stream's tolerance old (else stale), and no stream is inside
    a gap longer than `max_gap_ns`. Gaps and clock jumps also start a new epoch, so an episode never spans them.
    """
    if not streams:
        raise ValueError("alignment needs at least one stream")
    start = min(int(s.times[0]) for s in streams)
    end = max(int(s.times[-1]) for s in streams)
    ticks = grid_ticks(start, end, fps)
    warm = np.zeros(ticks.size, dtype=bool)
    stale = np.zeros(ticks.size, dtype=bool)
    in_gap = np.zeros(ticks.size, dtype=bool)
    epoch = np.zeros(ticks.size, dtype=np.int64)
    held: dict[str, np.ndarray] = {}
    for s in streams:
        idx = np.searchsorted(s.times, ticks, side="right") - 1
        before = idx < 0
        warm |= before
        safe = np.maximum(idx, 0)
        age = ticks - s.times[safe]
        stale |= ~before & (age > s.tolerance_ns)
        # A sample followed by a gap longer than the limit is no longer held once the tick has moved past it.
        gaps = np.diff(s.times) > max_gap_ns
        breaks = gaps if s.jumps is None else (gaps | s.jumps)
        nxt = np.append(gaps, False)[safe]
        in_gap |= ~before & nxt & (age > 0)
        crossed = np.concatenate([[0], np.cumsum(breaks)])
        epoch += crossed[safe]  # non-decreasing per stream, so the sum changes exactly when any stream's does
        held[s.name] = safe
    valid = ~warm & ~stale & ~in_gap
    # Warm-up counts the ticks before the last stream starts; stale/gap ticks are counted where they are not warm-up.
    dropped = {
        "warm_up": int(warm.sum()),
        "stale": int((~warm & stale).sum()),
        "gap": int((~warm & ~stale & in_gap).sum()),
    }
    return AlignedGrid(ticks=ticks, held=held, valid=valid, epoch=epoch, dropped=dropped)
