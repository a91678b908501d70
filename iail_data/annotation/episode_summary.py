"""What a person (or a rule) needs to know about each episode: length, start and end state, joint extremes, metadata."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from iail_data.annotation.store import AnnotationError
from iail_data.dataset_meta import DatasetMeta, open_dataset_meta
from iail_data.episode_metadata import episode_metadata_by_index
from iail_data.robot_spec import STATE_KEY

_POSITION_NAMES = ("x", "y", "z")


@dataclass(frozen=True)
class EpisodeSummary:
    episode_index: int
    robot: str
    frames: int
    duration_s: float
    state_names: tuple[str, ...]
    start: np.ndarray  # first frame of observation.state
    end: np.ndarray  # last frame
    low: np.ndarray  # per-dimension minimum over the episode
    high: np.ndarray
    metadata: dict[str, Any]

    def state_at(self, which: str) -> dict[str, float]:
        values = {"start": self.start, "end": self.end}[which]
        return {n: float(v) for n, v in zip(self.state_names, values, strict=True)}

    def position_names(self) -> list[str]:
        """State names that are positions (x, y, z, or *_x ...); empty for joint-space robots."""
        return [n for n in self.state_names if n in _POSITION_NAMES or n.rsplit("_", 1)[-1] in _POSITION_NAMES]

    def text(self) -> str:
        """One line: duration, then start -> end positions, or each joint's extremes when there are no positions."""
        head = f"{self.duration_s:.1f} s, {self.frames} frames"
        names = self.position_names()
        if names:
            idx = [self.state_names.index(n) for n in names]
            start = ", ".join(f"{n}={self.start[i]:.2f}" for n, i in zip(names, idx, strict=True))
            end = ", ".join(f"{n}={self.end[i]:.2f}" for n, i in zip(names, idx, strict=True))
            return f"{head}; start {start}; end {end}"
        extremes = ", ".join(
            f"{n} {lo:.2f}..{hi:.2f}" for n, lo, hi in zip(self.state_names, self.low, self.high, strict=True)
        )
        return f"{head}; joint range {extremes}"


def episode_summaries(root: Path | str) -> list[EpisodeSummary]:
    """One summary per episode, read column-wise with pyarrow (fast enough for 10,000 episodes)."""
    root = Path(root)
    if not (root / "meta" / "info.json").exists():
        raise AnnotationError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    meta = open_dataset_meta(root)
    if STATE_KEY not in meta.features:
        raise AnnotationError(f"{root}: dataset has no {STATE_KEY!r} feature to summarise")
    if meta.episodes.num_rows == 0:
        raise AnnotationError(f"{root}: the dataset has no episodes (meta/episodes is empty)")
    ft = meta.features[STATE_KEY]
    names = tuple(ft.get("names") or [f"state_{i}" for i in range(ft["shape"][0])])
    episodes, states = _read_states(root, meta)
    order = np.argsort(episodes, kind="stable")
    episodes, states = episodes[order], states[order]
    cuts = np.flatnonzero(np.diff(episodes)) + 1
    starts = np.concatenate([[0], cuts]).astype(np.int64)
    ends = np.concatenate([cuts, [len(episodes)]]).astype(np.int64)
    low = np.minimum.reduceat(states, starts, axis=0)
    high = np.maximum.reduceat(states, starts, axis=0)
    metadata = episode_metadata_by_index(root)
    robot = meta.robot_type or root.name
    out = []
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        index = int(episodes[a])
        frames = int(b - a)
        out.append(
            EpisodeSummary(
                episode_index=index,
                robot=robot,
                frames=frames,
                duration_s=frames / meta.fps,
                state_names=names,
                start=states[a],
                end=states[b - 1],
                low=low[k],
                high=high[k],
                metadata=metadata.get(index, {}),
            )
        )
    return out


def _read_states(root: Path, meta: DatasetMeta) -> tuple[np.ndarray, np.ndarray]:
    columns = meta.read_columns(root, ["episode_index", STATE_KEY])
    return columns["episode_index"], columns[STATE_KEY].astype(np.float32)
