"""Write per-robot trajectory episodes into a LeRobot v3.0 dataset, atomically, through lerobot's own writer."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from iail_data.episode import Episode
from iail_data.episode_data_files import EpisodeDataFiles
from iail_data.episode_metadata import EPISODE_METADATA_FILE, read_episode_metadata
from iail_data.episode_stats import episode_stats
from iail_data.errors import IailError
from iail_data.lerobot_io import (
    LeRobotDatasetMetadata,
    aggregate_stats,
    flatten_dict,
    write_info,
    write_stats,
)
from iail_data.robot_spec import ACTION_KEY, CONTEXT_KEY, STATE_KEY, RobotSpec


class DatasetWriteError(IailError):
    """An episode does not fit the robot spec or the target directory cannot be written."""


@dataclass(frozen=True)
class WriteSummary:
    root: Path
    robot: str
    episodes_written: int
    frames_written: int
    total_episodes: int
    total_frames: int


def default_repo_id(spec: RobotSpec) -> str:
    return f"local/{spec.name}"


class TrajectoryDatasetWriter:
    """Builds the dataset in a temporary sibling directory and renames it into place only on success.

    Use as a context manager: an exception inside the `with` block (or a crash) leaves the target exactly as it was,
    either absent or the previous dataset when appending.

        with TrajectoryDatasetWriter(spec, root) as writer:
            writer.add_episode(episode)
    """

    def __init__(self, spec: RobotSpec, root: Path | str, repo_id: str | None = None, append: bool = False):
        self.spec = spec
        self.root = Path(root)
        self.repo_id = repo_id or default_repo_id(spec)
        self.append = append
        self._meta: LeRobotDatasetMetadata | None = None
        self._data_files: EpisodeDataFiles | None = None
        self._staging: Path | None = None
        self._metadata: list[dict[str, Any]] = []
        self._first_new_episode = 0
        self._frames_written = 0
        self._episode_stats: list[dict] = []

    # -- life cycle -------------------------------------------------------------------------------------------------
    def __enter__(self) -> TrajectoryDatasetWriter:
        self.root.parent.mkdir(parents=True, exist_ok=True)
        exists = self.root.exists()
        if exists and not self.append:
            raise DatasetWriteError(f"{self.root}: already exists (pass append to add episodes to it)")
        if self.append and not exists:
            self.append = False
        # A sibling of the target so that the final rename stays on one file system.
        scratch = Path(tempfile.mkdtemp(prefix=f".{self.root.name}.", suffix=".tmp", dir=self.root.parent))
        self._staging = scratch / self.root.name
        try:
            if self.append:
                self._open_for_append()
            else:
                self._meta = LeRobotDatasetMetadata.create(
                    repo_id=self.repo_id,
                    fps=self.spec.fps,
                    features=self.spec.lerobot_features(),
                    root=self._staging,
                    robot_type=self.spec.name,
                    use_videos=False,
                    # Trajectory episodes are small: flush their metadata rows in large batches.
                    metadata_buffer_size=1000,
                )
            self._data_files = EpisodeDataFiles(self._meta, self._staging)
        except BaseException:
            shutil.rmtree(scratch, ignore_errors=True)
            raise
        return self

    def _open_for_append(self) -> None:
        assert self._staging is not None
        meta = LeRobotDatasetMetadata(self.repo_id, root=self.root)
        if meta.robot_type != self.spec.name:
            raise DatasetWriteError(
                f"{self.root}: holds robot {meta.robot_type!r}, cannot append episodes of {self.spec.name!r}"
            )
        wanted = self.spec.lerobot_features()
        for key, ft in wanted.items():
            have = meta.features.get(key)
            if have is None or tuple(have["shape"]) != tuple(ft["shape"]):
                got = None if have is None else tuple(have["shape"])
                raise DatasetWriteError(f"{self.root}: feature {key!r} has shape {got}, spec wants {ft['shape']}")
        shutil.copytree(self.root, self._staging)
        self._metadata = read_episode_metadata(self._staging)
        self._first_new_episode = meta.total_episodes
        self._meta = LeRobotDatasetMetadata(self.repo_id, root=self._staging, metadata_buffer_size=1000)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        assert self._staging is not None
        scratch = self._staging.parent
        try:
            if exc_type is None:
                self._commit()
        finally:
            shutil.rmtree(scratch, ignore_errors=True)

    def _commit(self) -> None:
        assert self._meta is not None and self._data_files is not None and self._staging is not None
        self._data_files.close()
        meta = self._meta
        if self._episode_stats:
            meta.info.total_tasks = len(meta.tasks)
            meta.info.splits = {"train": f"0:{meta.info.total_episodes}"}
            write_info(meta.info, self._staging)
            previous = [meta.stats] if meta.stats else []
            meta.stats = aggregate_stats(previous + self._episode_stats)
            write_stats(meta.stats, self._staging)
        meta.finalize()
        _write_metadata_file(self._staging, self._metadata)
        if self.append:
            # Swap in two renames; the old copy is removed only after the new one is in place.
            retired = self._staging.parent / (self.root.name + ".old")
            self.root.rename(retired)
            self._staging.rename(self.root)
        else:
            self._staging.rename(self.root)

    # -- writing ----------------------------------------------------------------------------------------------------
    def add_episode(self, episode: Episode) -> int:
        """Validate one episode against the spec and write it; returns its episode index.

        The same steps as lerobot's `save_episode` (tasks, frame columns, episode stats, episode metadata) with
        lerobot's own metadata class, but the frames go to parquet as one Arrow table per episode: lerobot's writer
        builds a `datasets.Dataset` per episode (dill-hashing it for a fingerprint) and runs `embed_images` row by
        row, which is most of its time for vector-only data. The episode stats are lerobot's numbers computed without
        its per-column histograms (`iail_data.episode_stats`). See bench/bench_dataset_writer.py.
        """
        if self._meta is None or self._data_files is None:
            raise RuntimeError("TrajectoryDatasetWriter must be used as a context manager")
        meta = self._meta
        columns = self._episode_columns(episode)
        n = episode.length
        index = meta.total_episodes
        meta.save_episode_tasks([episode.task])
        columns["episode_index"] = np.full(n, index, dtype=np.int64)
        columns["index"] = np.arange(meta.total_frames, meta.total_frames + n, dtype=np.int64)
        columns["task_index"] = np.full(n, meta.get_task_index(episode.task), dtype=np.int64)
        stats = episode_stats(columns, meta.features)
        location = self._data_files.write_episode(columns)
        # What lerobot's `meta.save_episode` does, except that info.json and stats.json are written once at the end
        # instead of after every episode (rewriting both per episode was most of the remaining per-episode cost).
        meta._save_episode_metadata(
            {"episode_index": index, "tasks": [episode.task], "length": n, **location, **flatten_dict({"stats": stats})}
        )
        meta.info.total_episodes += 1
        meta.info.total_frames += n
        self._episode_stats.append(stats)
        self._metadata.append({"episode_index": index, **episode.metadata})
        self._frames_written += n
        return index

    def add_episodes(self, episodes: Iterable[Episode]) -> int:
        count = 0
        for episode in episodes:
            self.add_episode(episode)
            count += 1
        return count

    def _episode_columns(self, episode: Episode) -> dict[str, np.ndarray]:
        spec = self.spec
        n = episode.length
        if n < 1:
            raise DatasetWriteError(f"{spec.name}: an episode needs at least one frame")
        if not episode.task or not episode.task.strip():
            raise DatasetWriteError(f"{spec.name}: episode task (its most detailed label) is empty")
        arrays = {
            STATE_KEY: _checked(episode.state, n, spec.state_dim, "state", spec.name),
            ACTION_KEY: _checked(episode.action, n, spec.action_dim, "action", spec.name),
        }
        if spec.context_dim > 0:
            if episode.context is None:
                raise DatasetWriteError(f"{spec.name}: spec declares {spec.context_dim} context values, none given")
            arrays[CONTEXT_KEY] = _checked(episode.context, n, spec.context_dim, "context", spec.name)
        elif episode.context is not None and np.asarray(episode.context).size > 0:
            raise DatasetWriteError(f"{spec.name}: spec declares no context, but the episode has some")
        _check_json(episode.metadata, spec.name)
        return {
            **arrays,
            # The same timestamps lerobot's add_frame computes: frame_index / fps in float64 for the episode stats,
            # stored as float32 by the parquet schema.
            "timestamp": np.arange(n) / spec.fps,
            "frame_index": np.arange(n, dtype=np.int64),
        }

    @property
    def summary(self) -> WriteSummary:
        assert self._meta is not None
        meta = self._meta
        return WriteSummary(
            root=self.root,
            robot=self.spec.name,
            episodes_written=meta.total_episodes - self._first_new_episode,
            frames_written=self._frames_written,
            total_episodes=meta.total_episodes,
            total_frames=meta.total_frames,
        )


def write_episodes(
    spec: RobotSpec,
    episodes: Iterable[Episode],
    root: Path | str,
    repo_id: str | None = None,
    append: bool = False,
) -> WriteSummary:
    """Write (or append) episodes in one atomic step; the one-call form of `TrajectoryDatasetWriter`."""
    with TrajectoryDatasetWriter(spec, root, repo_id=repo_id, append=append) as writer:
        writer.add_episodes(episodes)
        summary = writer.summary
    return summary


def _checked(values: np.ndarray, n: int, dim: int, what: str, robot: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float32)
    if arr.ndim != 2 or arr.shape != (n, dim):
        raise DatasetWriteError(f"{robot}: {what} has shape {tuple(arr.shape)}, spec wants ({n}, {dim})")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DatasetWriteError(f"{robot}: {what} has a non-finite value at frame {bad[0]}, column {bad[1]}")
    return arr


def _check_json(metadata: dict[str, Any], robot: str) -> None:
    try:
        json.dumps(metadata, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DatasetWriteError(f"{robot}: episode metadata is not JSON-serialisable ({exc})") from None


def _write_metadata_file(root: Path, records: list[dict[str, Any]]) -> None:
    path = root / EPISODE_METADATA_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as fh:
        for record in records:
            fh.write(json.dumps(record, sort_keys=True) + "\n")
