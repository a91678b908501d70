"""The trajectory tensor tau = (s, a) that every model uses: initial state + context, actions resampled to a horizon."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iail_data.dataset_meta import DatasetMeta, open_dataset_meta
from iail_data.episode_metadata import episode_metadata_by_index
from iail_data.errors import IailError
from iail_data.robot_spec import ACTION_KEY, CONTEXT_KEY, STATE_KEY, RobotSpecError, get_robot_spec


class TrajectoryError(IailError):
    """A dataset cannot be turned into trajectories (missing features, too-short episodes)."""


@dataclass(frozen=True)
class Normalizer:
    """Per-dimension affine normalisation taken from the dataset's own `meta/stats.json`."""

    state_mean: np.ndarray
    state_std: np.ndarray
    action_mean: np.ndarray
    action_std: np.ndarray

    def state(self, s: np.ndarray) -> np.ndarray:
        return (s - self.state_mean) / self.state_std

    def action(self, a: np.ndarray) -> np.ndarray:
        return (a - self.action_mean) / self.action_std

    def unnormalize_action(self, a: np.ndarray) -> np.ndarray:
        return a * self.action_std + self.action_mean

    def to_dict(self) -> dict[str, list[float]]:
        return {k: getattr(self, k).astype(float).tolist() for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> Normalizer:
        return cls(**{k: np.asarray(v, dtype=np.float32) for k, v in data.items()})


@dataclass
class Trajectories:
    """All episodes of one robot's dataset as fixed-size arrays.

    `states[i]` is s: the episode's first frame of `observation.state` followed by `observation.environment_state`
    when the dataset has one. `actions[i]` is a: the episode's actions resampled to `horizon` steps.
    """

    robot: str
    root: Path
    states: np.ndarray  # (N, state_dim + context_dim) float32
    actions: np.ndarray  # (N, horizon, action_dim) float32
    episode_index: np.ndarray  # (N,) int64
    tasks: list[str]
    metadata: list[dict]
    normalizer: Normalizer
    state_names: list[str]
    action_names: list[str]
    # (N, horizon, body) observation.state at every frame, resampled like the actions (transition t: the state at
    # frame t, action t -> the state at frame t + 1); what a dynamics model learns from. None when not read.
    state_frames: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.episode_index)

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[1])

    @property
    def state_dim(self) -> int:
        return int(self.states.shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[2])


def resample_sequence(values: np.ndarray, horizon: int) -> np.ndarray:
    """Linear interpolation of a (T, D) sequence onto `horizon` evenly spaced points spanning the same interval.

    Equal lengths come back unchanged (bit for bit); a single frame is repeated.
    """
    values = np.asarray(values, dtype=np.float32)
    length = values.shape[0]
    if length == horizon:
        return values.copy()
    if length == 1:
        return np.repeat(values, horizon, axis=0)
    source = np.linspace(0.0, 1.0, length)
    target = np.linspace(0.0, 1.0, horizon)
    return np.stack([np.interp(target, source, values[:, d]) for d in range(values.shape[1])], axis=1).astype(
        np.float32
    )


def load_trajectories(root: Path | str, horizon: int | None = None, repo_id: str | None = None) -> Trajectories:
    """Build (s, a) for every episode of a LeRobot v3 dataset.

    `horizon` defaults to the robot spec's horizon when the dataset's robot type has one, else the shortest episode.
    """
    root = Path(root)
    meta = _open_meta(root, repo_id)
    features = meta.features
    for key in (STATE_KEY, ACTION_KEY):
        if key not in features:
            raise TrajectoryError(f"{root}: dataset has no {key!r} feature, cannot form trajectories")
    has_context = CONTEXT_KEY in features
    columns = ["episode_index", STATE_KEY, ACTION_KEY] + ([CONTEXT_KEY] if has_context else [])
    frames = _read_frames(root, meta, columns)

    episode_ids = frames["episode_index"]
    boundaries = np.flatnonzero(np.diff(episode_ids)) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [len(episode_ids)]])
    lengths = ends - starts
    if horizon is None:
        horizon = _spec_horizon(meta.robot_type) or int(lengths.min())

    state_first = frames[STATE_KEY][starts]
    if has_context:
        state_first = np.concatenate([state_first, frames[CONTEXT_KEY][starts]], axis=1)
    actions = np.stack([resample_sequence(frames[ACTION_KEY][a:b], horizon) for a, b in zip(starts, ends, strict=True)])
    state_frames = np.stack(
        [resample_sequence(frames[STATE_KEY][a:b], horizon) for a, b in zip(starts, ends, strict=True)]
    )

    ep_index = episode_ids[starts].astype(np.int64)
    task_of = _episode_tasks(meta)
    metadata = episode_metadata_by_index(root)
    names = features[STATE_KEY].get("names") or [f"state_{i}" for i in range(features[STATE_KEY]["shape"][0])]
    if has_context:
        ctx = features[CONTEXT_KEY]
        names = list(names) + list(ctx.get("names") or [f"context_{i}" for i in range(ctx["shape"][0])])
    action_names = features[ACTION_KEY].get("names") or [f"action_{i}" for i in range(features[ACTION_KEY]["shape"][0])]
    return Trajectories(
        robot=meta.robot_type or root.name,
        root=root,
        states=state_first.astype(np.float32),
        actions=actions.astype(np.float32),
        episode_index=ep_index,
        tasks=[task_of.get(int(i), "") for i in ep_index],
        metadata=[metadata.get(int(i), {"episode_index": int(i)}) for i in ep_index],
        normalizer=_normalizer(meta, has_context),
        state_names=list(names),
        action_names=list(action_names),
        state_frames=state_frames.astype(np.float32),
    )


def _open_meta(root: Path, repo_id: str | None) -> DatasetMeta:
    if not (root / "meta" / "info.json").exists():
        raise TrajectoryError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    meta = open_dataset_meta(root, repo_id)
    if meta.episodes.num_rows == 0:
        raise TrajectoryError(f"{root}: the dataset has no episodes (meta/episodes is empty)")
    return meta


def _read_frames(root: Path, meta: DatasetMeta, columns: list[str]) -> dict[str, np.ndarray]:
    """The needed columns of every data file, read with pyarrow (the same values LeRobotDataset returns), in episode
    order."""
    out = meta.read_columns(root, columns)
    order = np.argsort(out["episode_index"], kind="stable")
    return {c: v[order] for c, v in out.items()}


def _episode_tasks(meta: DatasetMeta) -> dict[int, str]:
    return {
        int(i): (t[0] if t else "") for i, t in zip(meta.column("episode_index"), meta.column("tasks"), strict=True)
    }


def _normalizer(meta: DatasetMeta, has_context: bool) -> Normalizer:
    stats = meta.stats or {}

    def mean_std(key: str, dim: int) -> tuple[np.ndarray, np.ndarray]:
        st = stats.get(key)
        if st is None:
            return np.zeros(dim, np.float32), np.ones(dim, np.float32)
        mean = np.asarray(st["mean"], dtype=np.float32).reshape(-1)
        # A constant dimension (a flag that never changes) must not divide by zero.
        std = np.maximum(np.asarray(st["std"], dtype=np.float32).reshape(-1), 1e-3)
        return mean, std

    feats = meta.features
    s_mean, s_std = mean_std(STATE_KEY, feats[STATE_KEY]["shape"][0])
    if has_context:
        c_mean, c_std = mean_std(CONTEXT_KEY, feats[CONTEXT_KEY]["shape"][0])
        s_mean, s_std = np.concatenate([s_mean, c_mean]), np.concatenate([s_std, c_std])
    a_mean, a_std = mean_std(ACTION_KEY, feats[ACTION_KEY]["shape"][0])
    return Normalizer(s_mean, s_std, a_mean, a_std)


def _spec_horizon(robot_type: str | None) -> int | None:
    if not robot_type:
        return None
    try:
        return get_robot_spec(robot_type).horizon
    except RobotSpecError:
        return None
