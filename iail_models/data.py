"""Labelled trajectory sets for training: every robot's (s, a) with its language labels, plus "unknown" samples."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from iail_data.annotation import annotation_set_version, read_episode_labels
from iail_data.annotation.unknown import UNKNOWN_METADATA_KEY
from iail_data.errors import IailError
from iail_data.trajectory import Normalizer, Trajectories, load_trajectories

DEFAULT_UNKNOWN_TEXT = "unknown"


class TrainingDataError(IailError):
    """Datasets that cannot be trained on together (no labels, robots whose sizes disagree)."""


@dataclass
class LabelledDataset:
    """One dataset's trajectories and, per trajectory (in the same order), the texts of its labels."""

    trajectories: Trajectories
    labels: list[list[str]]
    annotation_version: str | None
    unknown: bool

    @property
    def robot(self) -> str:
        return self.trajectories.robot

    @property
    def root(self) -> Path:
        return self.trajectories.root


def load_labelled_dataset(root: Path | str, unknown: bool = False, version: str | None = None) -> LabelledDataset:
    """Trajectories plus labels from the annotation store (or the episode task when never annotated)."""
    traj = load_trajectories(root)
    by_episode = read_episode_labels(root, version)
    labels = [[lb.text for lb in by_episode.get(int(i), [])] for i in traj.episode_index]
    for i, texts in zip(traj.episode_index, labels, strict=True):
        if not texts:
            raise TrainingDataError(f"{traj.root}: episode {int(i)} has no label and no task text")
    return LabelledDataset(traj, labels, version or annotation_set_version(root), unknown)


@dataclass
class RobotTrajectories:
    """One robot's rows (expert and unknown datasets concatenated) as tensors, with label ids into a vocabulary."""

    robot: str
    states: torch.Tensor  # (N, S)
    actions: torch.Tensor  # (N, H, A)
    label_ids: list[list[int]]
    unknown: np.ndarray  # (N,) bool: row came from an "unknown" companion dataset
    normalizer: Normalizer
    # (N, H, body) recorded states per frame (an "unknown" sample drawn without running repeats its start); None if
    # absent
    state_frames: torch.Tensor | None = None
    # (N,) bool: the row's frames are a run's, recorded as it went (expert episodes, executed "unknown" samples);
    # None: the expert rows only
    frames_recorded: np.ndarray | None = None

    def recorded_rows(self) -> np.ndarray:
        """(N,) bool: rows whose state frames a dynamics model may learn from."""
        return ~self.unknown if self.frames_recorded is None else self.frames_recorded

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def subset(self, rows: np.ndarray) -> RobotTrajectories:
        idx = torch.as_tensor(rows, dtype=torch.long)
        return RobotTrajectories(
            self.robot,
            self.states[idx],
            self.actions[idx],
            [self.label_ids[int(i)] for i in rows],
            self.unknown[rows],
            self.normalizer,
            None if self.state_frames is None else self.state_frames[idx],
            self.recorded_rows()[rows],
        )


@dataclass
class IntentionCorpus:
    """The union D^l of all robots' labelled data, split into training and held-out rows by a seed."""

    vocabulary: list[str]
    train: dict[str, RobotTrajectories]
    holdout: dict[str, RobotTrajectories]
    datasets: list[LabelledDataset] = field(default_factory=list)
    unknown_text: str = DEFAULT_UNKNOWN_TEXT

    @property
    def robots(self) -> list[str]:
        return sorted(self.train)

    def text_id(self, text: str) -> int:
        return self.vocabulary.index(text)


def build_corpus(
    datasets: list[LabelledDataset],
    holdout_fraction: float = 0.1,
    seed: int = 0,
    unknown_text: str = DEFAULT_UNKNOWN_TEXT,
) -> IntentionCorpus:
    """Group datasets by robot, index every text once (sorted, "unknown" always in), split each dataset by seed."""
    if not datasets:
        raise TrainingDataError("no datasets given to train on")
    experts = {d.robot for d in datasets if not d.unknown}
    for d in datasets:
        if d.unknown and d.robot not in experts:
            raise TrainingDataError(f"{d.root}: unknown samples of robot {d.robot!r} but no expert dataset for it")
    vocabulary = sorted({t for d in datasets for texts in d.labels for t in texts} | {unknown_text})
    index = {t: i for i, t in enumerate(vocabulary)}
    rng = np.random.default_rng(seed)
    train: dict[str, list[RobotTrajectories]] = {}
    holdout: dict[str, list[RobotTrajectories]] = {}
    normalizers = {d.robot: d.trajectories.normalizer for d in datasets if not d.unknown}
    shapes: dict[str, tuple[int, int, int]] = {}
    for d in sorted(datasets, key=lambda d: (d.robot, d.unknown, str(d.root))):
        t = d.trajectories
        shape = (t.state_dim, t.horizon, t.action_dim)
        if shapes.setdefault(d.robot, shape) != shape:
            raise TrainingDataError(
                f"{d.root}: robot {d.robot!r} has (state, horizon, action) sizes {shape}, "
                f"another of its datasets has {shapes[d.robot]}"
            )
        rows = RobotTrajectories(
            d.robot,
            torch.as_tensor(t.states),
            torch.as_tensor(t.actions),
            [[index[x] for x in texts] for texts in d.labels],
            np.full(len(t), d.unknown),
            normalizers[d.robot],
            None if t.state_frames is None else torch.as_tensor(t.state_frames),
            _frames_recorded(d),
        )
        order = rng.permutation(len(t))
        n_hold = int(round(holdout_fraction * len(t))) if len(t) > 1 else 0
        holdout.setdefault(d.robot, []).append(rows.subset(np.sort(order[:n_hold])))
        train.setdefault(d.robot, []).append(rows.subset(np.sort(order[n_hold:])))
    return IntentionCorpus(
        vocabulary,
        {r: concat_rows(parts) for r, parts in train.items()},
        {r: concat_rows(parts) for r, parts in holdout.items()},
        list(datasets),
        unknown_text,
    )


def concat_rows(parts: list[RobotTrajectories]) -> RobotTrajectories:
    first = parts[0]
    return RobotTrajectories(
        first.robot,
        torch.cat([p.states for p in parts]),
        torch.cat([p.actions for p in parts]),
        [ids for p in parts for ids in p.label_ids],
        np.concatenate([p.unknown for p in parts]),
        first.normalizer,
        None if any(p.state_frames is None for p in parts) else torch.cat([p.state_frames for p in parts]),
        np.concatenate([p.recorded_rows() for p in parts]),
    )


def _frames_recorded(d: LabelledDataset) -> np.ndarray:
    """Which of a dataset's episodes recorded a run's frames: all of an expert dataset's; of an "unknown" companion,
    the samples that were executed (`iail_data.annotation.unknown`; older companions repeat the start instead)."""
    if not d.unknown:
        return np.ones(len(d.trajectories), dtype=bool)
    return np.array(
        [(md.get(UNKNOWN_METADATA_KEY) or {}).get("state_frames") == "executed" for md in d.trajectories.metadata]
    )
