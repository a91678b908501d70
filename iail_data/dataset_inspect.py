"""Describe and check any LeRobot v3 dataset directory, ours or not, reading it through lerobot's own metadata."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from iail_data.episode_metadata import EPISODE_METADATA_FILE, read_episode_metadata
from iail_data.errors import IailError
from iail_data.lerobot_io import LeRobotDatasetMetadata

LANGUAGE_COLUMNS = ("language_persistent", "language_events")


class DatasetOpenError(IailError):
    """The directory is not a LeRobot v3 dataset at all."""


@dataclass
class FeatureInfo:
    name: str
    dtype: str
    shape: list[int]
    names: list[str] | None


@dataclass
class DatasetInfo:
    root: Path
    codebase_version: str
    robot_type: str | None
    fps: int
    episodes: int
    frames: int
    tasks: int
    features: list[FeatureInfo]
    episodes_with_task: int
    language_columns: list[str]
    episodes_with_language: int | None
    has_iail_metadata: bool
    data_files: int
    size_mb: float

    @property
    def label_coverage(self) -> float:
        return self.episodes_with_task / self.episodes if self.episodes else 0.0


@dataclass
class Problem:
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


@dataclass
class ValidationReport:
    root: Path
    problems: list[Problem] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, where: str, message: str) -> None:
        self.problems.append(Problem(where, message))


def open_metadata(root: Path | str, repo_id: str | None = None) -> LeRobotDatasetMetadata:
    """lerobot's metadata object for a local directory, or one clear error when it is not a v3 dataset."""
    root = Path(root)
    info_path = root / "meta" / "info.json"
    if not root.is_dir():
        raise DatasetOpenError(f"{root}: no such dataset directory")
    if not info_path.exists():
        raise DatasetOpenError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        version = json.loads(info_path.read_text()).get("codebase_version")
    except json.JSONDecodeError as exc:
        raise DatasetOpenError(f"{info_path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if version != "v3.0":
        raise DatasetOpenError(f"{info_path}: codebase_version is {version!r}; only LeRobot v3.0 is supported")
    try:
        return LeRobotDatasetMetadata(repo_id or f"local/{root.name}", root=root)
    except Exception as exc:  # lerobot raises many kinds here; the user needs the file, not the type
        raise DatasetOpenError(f"{root}: lerobot cannot read its metadata ({type(exc).__name__}: {exc})") from None


def dataset_info(root: Path | str) -> DatasetInfo:
    root = Path(root)
    meta = open_metadata(root)
    eps = meta.episodes
    n_eps = meta.total_episodes
    with_task = 0
    if eps is not None and n_eps:
        with_task = sum(1 for t in eps["tasks"] if any(str(x).strip() for x in (t or [])))
    language = [c for c in LANGUAGE_COLUMNS if c in meta.features]
    data_files = _data_files(root, meta)
    episodes_with_language = _episodes_with_language(root, data_files, language) if language else None
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6
    features = [
        FeatureInfo(name, ft["dtype"], list(ft["shape"]), _names_list(ft.get("names")))
        for name, ft in meta.features.items()
    ]
    return DatasetInfo(
        root=root,
        codebase_version=str(meta.info.codebase_version),
        robot_type=meta.robot_type,
        fps=meta.fps,
        episodes=n_eps,
        frames=meta.total_frames,
        tasks=meta.total_tasks,
        features=features,
        episodes_with_task=with_task,
        language_columns=language,
        episodes_with_language=episodes_with_language,
        has_iail_metadata=(root / EPISODE_METADATA_FILE).exists(),
        data_files=len(data_files),
        size_mb=round(size, 3),
    )


def validate_dataset(root: Path | str) -> ValidationReport:
    """Every problem found, not just the first: metadata, files, frame indices, timestamps, values, stats."""
    root = Path(root)
    report = ValidationReport(root)
    try:
        meta = open_metadata(root)
    except DatasetOpenError as exc:
        report.add(str(root), str(exc).removeprefix(f"{root}: "))
        return report
    _check_episode_table(meta, report)
    data_files = _data_files(root, meta)
    _check_data_files(root, meta, data_files, report)
    _check_stats(meta, report)
    _check_iail_metadata(root, meta, report)
    return report


# -- checks ---------------------------------------------------------------------------------------------------------
def _check_episode_table(meta: LeRobotDatasetMetadata, report: ValidationReport) -> None:
    report.checked.append("episode table")
    eps = meta.episodes
    if meta.total_episodes == 0 or eps is None:
        report.add("meta/info.json", "dataset has no episodes")
        return
    index = np.asarray(eps["episode_index"])
    if len(index) != meta.total_episodes:
        report.add("meta/episodes", f"{len(index)} episode rows, info.json says total_episodes={meta.total_episodes}")
    if not np.array_equal(index, np.arange(len(index))):
        report.add("meta/episodes", "episode_index is not 0..N-1 in order")
    lengths = np.asarray(eps["length"])
    starts = np.asarray(eps["dataset_from_index"])
    ends = np.asarray(eps["dataset_to_index"])
    if int(lengths.sum()) != meta.total_frames:
        report.add("meta/episodes", f"lengths add up to {int(lengths.sum())}, info.json says {meta.total_frames}")
    if not np.array_equal(ends - starts, lengths):
        bad = int(np.flatnonzero(ends - starts != lengths)[0])
        report.add(f"episode {bad}", "dataset_to_index - dataset_from_index differs from length")
    if len(starts) and (starts[0] != 0 or not np.array_equal(starts[1:], ends[:-1])):
        report.add("meta/episodes", "episode frame ranges are not contiguous from 0")
    for i, tasks in zip(index, eps["tasks"], strict=True):
        if not tasks or not any(str(t).strip() for t in tasks):
            report.add(f"episode {int(i)}", "has no task (label)")
        elif meta.tasks is not None:
            missing = [t for t in tasks if t not in meta.tasks.index]
            if missing:
                report.add(f"episode {int(i)}", f"task {missing[0]!r} is not in meta/tasks.parquet")


def _check_data_files(root: Path, meta: LeRobotDatasetMetadata, files: list[Path], report: ValidationReport) -> None:
    report.checked.append("data files")
    if not files:
        report.add("data/", "no data files")
        return
    eps = meta.episodes
    if eps is None:
        return
    feats = meta.features
    vector_keys = [k for k, ft in feats.items() if ft["dtype"] in ("float32", "float64") and k != "timestamp"]
    tol = 1.0 / meta.fps / 2
    seen_frames = 0
    lengths = dict(zip((int(i) for i in eps["episode_index"]), (int(n) for n in eps["length"]), strict=True))
    for path in files:
        rel = str(path.relative_to(root))
        if not path.exists():
            report.add(rel, "referenced by meta/episodes but missing")
            continue
        try:
            table = pq.read_table(path)
        except Exception as exc:  # a truncated or foreign file: say which, go on with the others
            report.add(rel, f"unreadable parquet ({exc})")
            continue
        for key, ft in feats.items():
            if ft["dtype"] in ("image", "video") or key in LANGUAGE_COLUMNS:
                continue
            if key not in table.column_names:
                report.add(rel, f"feature {key!r} declared in info.json is missing from the file")
                continue
            col = table.column(key)
            shape = tuple(ft["shape"])
            if pa.types.is_fixed_size_list(col.type) and (col.type.list_size,) != shape:
                report.add(rel, f"feature {key!r} has width {col.type.list_size}, info.json says {shape}")
        seen_frames += table.num_rows
        if not {"episode_index", "frame_index", "timestamp", "index"} <= set(table.column_names):
            report.add(rel, "missing one of the index columns episode_index, frame_index, timestamp, index")
            continue
        ep = table.column("episode_index").to_numpy()
        frame = table.column("frame_index").to_numpy()
        ts = table.column("timestamp").to_numpy().astype(np.float64)
        for e in np.unique(ep):
            mask = ep == e
            n = int(mask.sum())
            # lerobot v3 never splits an episode across data files, so a file holds all of an episode's frames.
            if lengths.get(int(e)) not in (None, n):
                report.add(f"episode {int(e)}", f"{n} frames in {rel}, meta says {lengths[int(e)]}")
            fi = frame[mask]
            if not np.array_equal(np.sort(fi), np.arange(fi.min(), fi.min() + n)):
                report.add(f"episode {int(e)}", "frame_index has gaps or repeats")
            expected = fi / meta.fps
            off = np.abs(ts[mask] - expected)
            if off.max() > tol:
                worst = int(fi[int(off.argmax())])
                report.add(f"episode {int(e)}", f"timestamp at frame {worst} is off the {meta.fps} fps grid")
        for key in vector_keys:
            if key not in table.column_names:
                continue
            col = table.column(key).combine_chunks()
            values = col.flatten().to_numpy() if pa.types.is_fixed_size_list(col.type) else col.to_numpy()
            if not np.isfinite(values).all():
                report.add(rel, f"feature {key!r} has NaN or infinite values")
    if seen_frames != meta.total_frames:
        report.add("data/", f"{seen_frames} frames in data files, info.json says {meta.total_frames}")


def _check_stats(meta: LeRobotDatasetMetadata, report: ValidationReport) -> None:
    report.checked.append("stats")
    stats = meta.stats
    if not stats:
        report.add("meta/stats.json", "missing or empty: models cannot normalise without it")
        return
    for key, ft in meta.features.items():
        if ft["dtype"] not in ("float32", "float64") or key == "timestamp":
            continue
        st = stats.get(key)
        if st is None:
            report.add("meta/stats.json", f"no statistics for {key!r}")
            continue
        for stat in ("mean", "std", "min", "max"):
            if stat not in st:
                report.add("meta/stats.json", f"{key!r} has no {stat!r}")
            elif np.asarray(st[stat]).reshape(-1).shape[0] != int(np.prod(ft["shape"])):
                report.add("meta/stats.json", f"{key!r} {stat} has the wrong size for shape {tuple(ft['shape'])}")


def _check_iail_metadata(root: Path, meta: LeRobotDatasetMetadata, report: ValidationReport) -> None:
    path = root / EPISODE_METADATA_FILE
    if not path.exists():
        return
    report.checked.append("episode metadata")
    try:
        records = read_episode_metadata(root)
    except (json.JSONDecodeError, KeyError) as exc:
        report.add(EPISODE_METADATA_FILE, f"unreadable ({exc})")
        return
    indices = [int(r["episode_index"]) for r in records]
    if indices != list(range(meta.total_episodes)):
        report.add(EPISODE_METADATA_FILE, f"{len(indices)} records do not match the {meta.total_episodes} episodes")


# -- helpers --------------------------------------------------------------------------------------------------------
def _data_files(root: Path, meta: LeRobotDatasetMetadata) -> list[Path]:
    eps = meta.episodes
    if eps is None or meta.total_episodes == 0:
        return sorted((root / "data").rglob("*.parquet")) if (root / "data").exists() else []
    pairs = sorted({(int(c), int(f)) for c, f in zip(eps["data/chunk_index"], eps["data/file_index"], strict=True)})
    return [root / meta.data_path.format(chunk_index=c, file_index=f) for c, f in pairs]


def _episodes_with_language(root: Path, files: list[Path], columns: list[str]) -> int:
    episodes: set[int] = set()
    for path in files:
        if not path.exists():
            continue
        table = pq.read_table(path, columns=["episode_index", *columns])
        ep = table.column("episode_index").to_numpy()
        for c in columns:
            lengths = table.column(c).combine_chunks().value_lengths().fill_null(0).to_numpy()
            episodes.update(int(e) for e in np.unique(ep[lengths > 0]))
    return len(episodes)


def _names_list(names: Any) -> list[str] | None:
    if names is None:
        return None
    if isinstance(names, dict):  # lerobot allows {"motors": [...]} in older datasets
        flat: list[str] = []
        for v in names.values():
            flat.extend(v if isinstance(v, list) else [v])
        return [str(n) for n in flat]
    return [str(n) for n in names]
