"""Versioned annotation sets stored inside a LeRobot dataset: language columns for lerobot, provenance for us.

Layout inside the dataset root:

- every data parquet file gains (or has replaced) the `language_persistent` column lerobot declares in
  `lerobot.datasets.language`: each frame of an episode carries the episode's labels as persistent rows
  (role "user", style "task_aug", timestamp 0.0), ordered detailed -> concise; `meta/info.json` declares the column;
- the episode's LeRobot task (`meta/tasks.parquet`, the episodes' `tasks`, the frames' `task_index` and its stats)
  becomes its most detailed label;
- `meta/iail/annotations/<version>.jsonl` holds one record per episode with each label's level, source, annotator and
  time; `meta/iail/annotations/index.json` lists the versions and points at the current one. `v0000` is the dataset's
  own tasks as found before the first annotation set, so nothing that was there is lost.

Every write stages a copy of the dataset beside it (hard links for the files it does not rewrite), rewrites there,
and swaps it into place with two renames; a lock file beside the dataset refuses a second writer.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from iail_data.dataset_meta import read_parquet
from iail_data.errors import IailError

# lerobot's column name for persistent language rows (`lerobot.datasets.language.LANGUAGE_PERSISTENT`), spelled here
# so that importing this module does not import lerobot: its package pulls in torchvision, transformers and datasets,
# about 20 s on these 2-core machines, and running a world or imitating imports the annotation package for its labels
# without writing any. `tests/test_import_cost.py` checks it against lerobot's constant; writing a set imports lerobot
# (`_rewrite_dataset`) and uses lerobot's own helpers.
LANGUAGE_PERSISTENT = "language_persistent"

ANNOTATIONS_DIR = "meta/iail/annotations"
INDEX_FILE = f"{ANNOTATIONS_DIR}/index.json"
BASELINE_VERSION = "v0000"
LABEL_STYLE = "task_aug"  # lerobot's persistent style for task rephrasings: our labels are exactly that
LABEL_ROLE = "user"
SOURCES = ("sim", "rule", "human", "generated", "dataset")


class AnnotationError(IailError):
    """Labels that cannot be stored: unknown episodes, empty text, a dataset already being annotated."""


@dataclass(frozen=True)
class Label:
    """One language label of one episode. `level` 0 is the most detailed; `variant` 0 is the canonical phrasing."""

    text: str
    level: int = 0
    source: str = "human"
    annotator: str = ""
    created_at: str = ""
    variant: int = 0

    def to_dict(self) -> dict[str, Any]:
        # Spelled out: dataclasses.asdict deep-copies field by field, a tenth of a 10,000-episode write.
        return {
            "text": self.text,
            "level": self.level,
            "source": self.source,
            "annotator": self.annotator,
            "created_at": self.created_at,
            "variant": self.variant,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Label:
        return cls(
            text=str(data["text"]),
            level=int(data.get("level", 0)),
            source=str(data.get("source", "human")),
            annotator=str(data.get("annotator", "")),
            created_at=str(data.get("created_at", "")),
            variant=int(data.get("variant", 0)),
        )


@dataclass(frozen=True)
class AnnotationSetInfo:
    """One entry of the version index."""

    version: str
    note: str
    created_at: str
    episodes: int
    labels: int
    sha256: str
    sources: dict[str, int] = field(default_factory=dict)


def now_iso() -> str:
    return datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def ordered(labels: list[Label]) -> list[Label]:
    """Detailed -> concise, canonical phrasing before its variants; a stable order otherwise."""
    return sorted(labels, key=lambda lb: (lb.level, lb.variant))


# -- reading --------------------------------------------------------------------------------------------------------
def annotation_set_version(root: Path | str) -> str | None:
    """The current annotation set's version id, or None for a dataset that has never been annotated."""
    index = _read_index(Path(root))
    return index["current"] if index else None


def list_annotation_sets(root: Path | str) -> list[AnnotationSetInfo]:
    index = _read_index(Path(root))
    return [AnnotationSetInfo(**v) for v in index["versions"]] if index else []


def read_episode_labels(root: Path | str, version: str | None = None) -> dict[int, list[Label]]:
    """episode_index -> labels ordered detailed -> concise, from `version` (default: the current set).

    A dataset without an annotation set gives each episode its LeRobot task as one level-0 label, source "dataset".
    """
    root = Path(root)
    index = _read_index(root)
    if index is None:
        if version not in (None, BASELINE_VERSION):
            raise AnnotationError(f"{root}: has no annotation sets, so no version {version!r}")
        return _dataset_task_labels(root)
    version = version or index["current"]
    known = [v["version"] for v in index["versions"]]
    if version not in known:
        raise AnnotationError(f"{root / INDEX_FILE}: no annotation set {version!r} (have {', '.join(known)})")
    return _read_version_file(root / ANNOTATIONS_DIR / f"{version}.jsonl")


def _read_index(root: Path) -> dict[str, Any] | None:
    path = root / INDEX_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise AnnotationError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


def _read_version_file(path: Path) -> dict[int, list[Label]]:
    if not path.exists():
        raise AnnotationError(f"{path}: annotation set file is missing")
    out: dict[int, list[Label]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            record = json.loads(line)
            out[int(record["episode_index"])] = [Label.from_dict(lb) for lb in record["labels"]]
    return out


def _read_info(root: Path) -> dict[str, Any]:
    path = root / "meta" / "info.json"
    if not path.exists():
        raise AnnotationError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    return json.loads(path.read_text())


def _episode_tasks(root: Path) -> dict[int, list[str]]:
    """episode_index -> its LeRobot tasks, read straight from meta/episodes with pyarrow.

    lerobot's `LeRobotDatasetMetadata` loads the same table through `datasets`, which costs about a second per open
    for 10,000 episodes; only two columns are needed here.
    """
    out: dict[int, list[str]] = {}
    for path in sorted((root / "meta" / "episodes").rglob("*.parquet")):
        table = read_parquet(path, columns=["episode_index", "tasks"])
        for i, tasks in zip(table.column("episode_index").to_pylist(), table.column("tasks").to_pylist(), strict=True):
            out[int(i)] = [str(t) for t in (tasks or [])]
    return out


def _dataset_task_labels(root: Path) -> dict[int, list[Label]]:
    _read_info(root)
    out: dict[int, list[Label]] = {}
    for i, tasks in sorted(_episode_tasks(root).items()):
        texts = [t for t in tasks if t.strip()]
        out[i] = [Label(text=t, level=0, source="dataset") for t in texts[:1]]
    return out


# -- writing --------------------------------------------------------------------------------------------------------
def write_annotation_set(
    root: Path | str,
    labels: Mapping[int, list[Label]],
    note: str = "",
    merge: bool = True,
    created_at: str | None = None,
) -> str:
    """Store `labels` as a new annotation set and make it current; returns its version id.

    With `merge` (the default) episodes missing from `labels` keep their current labels; without it they must all be
    given. Every episode ends with at least one label. Atomic: the dataset is the old one or the new one.
    """
    root = Path(root)
    with dataset_lock(root):
        n_episodes = int(_read_info(root)["total_episodes"])
        bad = sorted(i for i in labels if not 0 <= int(i) < n_episodes)
        if bad:
            raise AnnotationError(f"{root}: episode {bad[0]} is not in the dataset (it has {n_episodes} episodes)")
        index = _read_index(root)
        baseline = _dataset_task_labels(root) if index is None else None  # becomes v0000 on the first write
        current = baseline if baseline is not None else read_episode_labels(root)
        merged: dict[int, list[Label]] = {}
        for i in range(n_episodes):
            chosen = labels.get(i)
            if chosen is None:
                if not merge:
                    raise AnnotationError(f"{root}: no labels given for episode {i} (merge keeps current ones)")
                chosen = current.get(i, [])
            chosen = ordered(list(chosen))
            if not chosen:
                raise AnnotationError(f"{root}: episode {i} would have no label")
            empty = [lb for lb in chosen if not lb.text.strip()]
            if empty:
                raise AnnotationError(f"{root}: episode {i} has an empty label at level {empty[0].level}")
            unknown_source = [lb.source for lb in chosen if lb.source not in SOURCES]
            if unknown_source:
                raise AnnotationError(f"{root}: episode {i} label source {unknown_source[0]!r} is not one of {SOURCES}")
            merged[i] = chosen

        stamp = created_at or now_iso()
        versions: list[dict[str, Any]] = list((index or {"versions": []})["versions"])
        files: dict[str, bytes] = {}
        if not versions:
            assert baseline is not None
            files[f"{ANNOTATIONS_DIR}/{BASELINE_VERSION}.jsonl"] = _version_bytes(baseline)
            versions.append(_set_info(BASELINE_VERSION, "the dataset's own tasks", stamp, baseline, files))
        version = f"v{int(versions[-1]['version'][1:]) + 1:04d}"
        files[f"{ANNOTATIONS_DIR}/{version}.jsonl"] = _version_bytes(merged)
        versions.append(_set_info(version, note, stamp, merged, files))
        files[INDEX_FILE] = (json.dumps({"current": version, "versions": versions}, indent=2) + "\n").encode()

        with _staged_copy(root) as staging:
            _rewrite_dataset(staging, n_episodes, merged)
            for rel, payload in files.items():
                _replace_bytes(staging / rel, payload)
    return version


def _version_bytes(labels: Mapping[int, list[Label]]) -> bytes:
    lines = [
        json.dumps({"episode_index": i, "labels": [lb.to_dict() for lb in labels[i]]}, sort_keys=True)
        for i in sorted(labels)
    ]
    return ("\n".join(lines) + "\n").encode()


def _set_info(
    version: str, note: str, stamp: str, labels: Mapping[int, list[Label]], files: dict[str, bytes]
) -> dict[str, Any]:
    sources: dict[str, int] = {}
    for lbs in labels.values():
        for lb in lbs:
            sources[lb.source] = sources.get(lb.source, 0) + 1
    digest = hashlib.sha256(files[f"{ANNOTATIONS_DIR}/{version}.jsonl"]).hexdigest()
    info = AnnotationSetInfo(
        version=version,
        note=note,
        created_at=stamp,
        episodes=len(labels),
        labels=sum(len(v) for v in labels.values()),
        sha256=digest,
        sources=dict(sorted(sources.items())),
    )
    return asdict(info)


# -- the dataset rewrite --------------------------------------------------------------------------------------------
def _rewrite_dataset(staging: Path, n: int, labels: Mapping[int, list[Label]]) -> None:
    """Tasks and language column in the staged copy; every other value is carried over unchanged."""
    from iail_data.lerobot_io import get_hf_features_from_features, language_feature_info

    task_texts = [labels[i][0].text for i in range(n)]
    task_order = list(dict.fromkeys(task_texts))
    task_index_of = {t: k for k, t in enumerate(task_order)}
    episode_task_index = np.array([task_index_of[t] for t in task_texts], dtype=np.int64)

    info_path = staging / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"][LANGUAGE_PERSISTENT] = _jsonable_feature(language_feature_info()[LANGUAGE_PERSISTENT])
    info["total_tasks"] = len(task_order)
    _replace_bytes(info_path, (json.dumps(info, indent=4, ensure_ascii=False) + "\n").encode())
    features = {k: {**v, "shape": tuple(v["shape"])} for k, v in info["features"].items()}
    schema = get_hf_features_from_features(features).arrow_schema

    per_episode = _language_lists(labels, n)
    for path in sorted((staging / "data").rglob("*.parquet")):
        table = read_parquet(path)
        episodes = table.column("episode_index").to_numpy()
        task_index = pa.array(episode_task_index[episodes], type=pa.int64())
        language = per_episode.take(pa.array(episodes))
        columns = []
        for fld in schema:
            if fld.name == LANGUAGE_PERSISTENT:
                columns.append(language)
            elif fld.name == "task_index":
                columns.append(task_index)
            else:
                columns.append(table.column(fld.name))
        # One contiguous chunk per column: slicing it per episode is then free, which is most of the write's time.
        new = pa.Table.from_arrays(columns, schema=schema).combine_chunks()
        _replace_with(path, lambda tmp, t=new: _write_one_row_group_per_episode(t, tmp))

    tasks_table = pa.table(
        {"task_index": pa.array(range(len(task_order)), type=pa.int64()), "task": pa.array(task_order)}
    )
    # lerobot keeps tasks as a pandas frame indexed by task text; written the same way it writes it.
    frame = tasks_table.to_pandas().set_index("task")
    _replace_with(staging / "meta" / "tasks.parquet", lambda tmp: frame.to_parquet(tmp))
    _rewrite_episode_tables(staging, task_texts, episode_task_index)


def _write_one_row_group_per_episode(table: pa.Table, path: Path) -> None:
    """lerobot's layout (`write_table_one_row_group_per_episode`: one row group per episode, snappy), except that the
    nested language column is not dictionary-encoded: per-row-group dictionaries of its six leaf columns were a third
    of the rewrite's time (1.85 s -> 1.17 s per 1,000 episodes, measured); the values read back are the same."""
    episodes = table.column("episode_index").to_numpy()
    starts = np.concatenate(([0], np.flatnonzero(np.diff(episodes)) + 1))
    stops = np.append(starts[1:], len(episodes))
    plain = [name for name in table.column_names if name != LANGUAGE_PERSISTENT]
    writer = pq.ParquetWriter(str(path), table.schema, compression="snappy", use_dictionary=plain)
    try:
        for start, stop in zip(starts, stops, strict=True):
            writer.write_table(table.slice(start, stop - start))
    finally:
        writer.close()


def _jsonable_feature(ft: dict[str, Any]) -> dict[str, Any]:
    return {**ft, "shape": list(ft["shape"])}


def _language_lists(labels: Mapping[int, list[Label]], n: int) -> pa.ListArray:
    """One list of persistent rows per episode, as lerobot's `language_persistent` type."""
    from iail_data.lerobot_io import language_persistent_arrow_type

    row_type = language_persistent_arrow_type().value_type
    texts: list[str] = []
    offsets = [0]
    for i in range(n):
        texts.extend(lb.text for lb in labels[i])
        offsets.append(len(texts))
    total = len(texts)
    fields = {f.name: f.type for f in row_type}
    rows = pa.StructArray.from_arrays(
        [
            pa.array([LABEL_ROLE] * total, type=fields["role"]),
            pa.array(texts, type=fields["content"]),
            pa.array([LABEL_STYLE] * total, type=fields["style"]),
            pa.array(np.zeros(total, dtype=np.float32), type=fields["timestamp"]),
            pa.nulls(total, type=fields["camera"]),
            pa.nulls(total, type=fields["tool_calls"]),
        ],
        fields=list(row_type),
    )
    return pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()), rows, type=language_persistent_arrow_type())


def _rewrite_episode_tables(staging: Path, task_texts: list[str], episode_task_index: np.ndarray) -> None:
    for path in sorted((staging / "meta" / "episodes").rglob("*.parquet")):
        table = read_parquet(path)
        ep = table.column("episode_index").to_numpy()
        replaced: dict[str, pa.Array] = {
            "tasks": pa.array([[task_texts[i]] for i in ep], type=table.schema.field("tasks").type)
        }
        values = episode_task_index[ep]
        for name in table.column_names:
            if not name.startswith("stats/task_index/"):
                continue
            stat = name.rsplit("/", 1)[1]
            if stat == "count":
                continue
            typ = table.schema.field(name).type
            per = np.zeros(len(ep)) if stat == "std" else values
            replaced[name] = pa.array([[v] for v in per.tolist()], type=typ)
        columns = [replaced.get(name, table.column(name)) for name in table.column_names]
        new = pa.Table.from_arrays(columns, schema=table.schema)
        _replace_with(path, lambda tmp, t=new: pq.write_table(t, tmp))
    _rewrite_task_index_stats(staging, episode_task_index)


def _rewrite_task_index_stats(staging: Path, episode_task_index: np.ndarray) -> None:
    """meta/stats.json's task_index entry, aggregated from per-episode stats the way lerobot aggregates them."""
    from iail_data.lerobot_io import aggregate_feature_stats

    stats_path = staging / "meta" / "stats.json"
    if not stats_path.exists():
        return
    stats = json.loads(stats_path.read_text())
    if "task_index" not in stats:
        return
    lengths = _episode_lengths(staging)
    per_episode = []
    for value, length in zip(episode_task_index.tolist(), lengths, strict=True):
        v = np.array([float(value)])
        entry = {"min": v, "max": v, "mean": v, "std": np.zeros(1), "count": np.array([length])}
        entry.update({q: v for q in stats["task_index"] if q.startswith("q")})
        per_episode.append(entry)
    agg = aggregate_feature_stats(per_episode)
    stats["task_index"] = {k: np.asarray(v).reshape(-1).tolist() for k, v in agg.items()}
    _replace_bytes(stats_path, (json.dumps(stats, indent=4) + "\n").encode())


def _episode_lengths(root: Path) -> list[int]:
    lengths: dict[int, int] = {}
    for path in sorted((root / "meta" / "episodes").rglob("*.parquet")):
        table = read_parquet(path, columns=["episode_index", "length"])
        lengths.update(zip(table.column("episode_index").to_pylist(), table.column("length").to_pylist(), strict=True))
    return [lengths[i] for i in sorted(lengths)]


# -- atomic file system steps ---------------------------------------------------------------------------------------
def _replace_bytes(path: Path, payload: bytes) -> None:
    def write(tmp: Path) -> None:
        tmp.write_bytes(payload)

    _replace_with(path, write)


def _replace_with(path: Path, write: Any) -> None:
    """Write through a temporary sibling and rename over `path`: a hard-linked original is never modified."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@contextmanager
def _staged_copy(root: Path) -> Iterator[Path]:
    """A hard-linked copy of `root` beside it; on a clean exit it replaces `root`, otherwise it is removed."""
    scratch = Path(tempfile.mkdtemp(prefix=f".{root.name}.", suffix=".annotate", dir=root.parent))
    staging = scratch / root.name
    try:
        shutil.copytree(root, staging, copy_function=_link_or_copy)
        yield staging
        retired = scratch / f"{root.name}.old"
        root.rename(retired)
        staging.rename(root)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def lock_path(root: Path) -> Path:
    return root.parent / f".{root.name}.annotate.lock"


@contextmanager
def dataset_lock(root: Path) -> Iterator[None]:
    """Refuse a second annotation writer (two sheet imports at once) for one dataset; a dead holder's lock is taken."""
    root = Path(root)
    path = lock_path(root)
    if not root.exists():
        raise AnnotationError(f"{root}: no such dataset directory")
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            holder = _lock_holder(path)
            if holder is not None and _alive(holder):
                raise AnnotationError(
                    f"{root}: another annotation write (process {holder}) is in progress; wait for it to finish"
                ) from None
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        break
    else:
        raise AnnotationError(f"{path}: cannot take the annotation lock")
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def _lock_holder(path: Path) -> int | None:
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
