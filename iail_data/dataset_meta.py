"""A dataset's `meta/` read for loading, not for editing: lerobot's own readers for info (with its version check)
and stats, and only the needed columns of the episodes table, read with pyarrow.

Why not `LeRobotDatasetMetadata`: it loads `meta/episodes` as a `datasets.Dataset` of every column, the per-episode
stats included (dropped right after), and indexing that Dataset by column formats every row one at a time. Building
its features took 0.51 of a 0.52 s open of a 600-episode dataset here, and the quickstart opens datasets about a
hundred times. The values are the same (`tests/test_trajectory.py` checks them against lerobot's classes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

EPISODES_DIR = Path("meta") / "episodes"


def read_parquet(path: Path, columns: list[str] | None = None) -> pa.Table:
    """One parquet file, read through `ParquetFile`: `pq.read_table` goes through the dataset API, whose per-row-group
    overhead made reading a data file with one row group per episode four times slower (measured)."""
    return pq.ParquetFile(path).read(columns=columns)


def column_array(column: pa.ChunkedArray) -> np.ndarray:
    """One data column as numpy: a LeRobot vector feature (a fixed-size list) as (rows, size), a variable-size list
    of numbers as float32 (rows, size), a plain column as (rows,)."""
    col = column.combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy().reshape(len(col), col.type.list_size)
    if pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
        return np.asarray(col.to_pylist(), dtype=np.float32)
    return col.to_numpy(zero_copy_only=False)


@dataclass(frozen=True)
class DatasetMeta:
    info: Any  # lerobot's DatasetInfo
    stats: dict[str, dict[str, np.ndarray]] | None
    episodes: pa.Table  # the episodes table without its stats/ columns; no rows when the dataset has no episodes

    @property
    def features(self) -> dict[str, dict]:
        return self.info.features

    @property
    def robot_type(self) -> str | None:
        return self.info.robot_type

    @property
    def data_path(self) -> str:
        return self.info.data_path

    @property
    def fps(self) -> int:
        return self.info.fps

    def column(self, name: str) -> list:
        return self.episodes.column(name).to_pylist()

    def data_files(self, root: Path) -> list[Path]:
        """The data parquet files the episodes live in, in (chunk, file) order; none when there are no episodes."""
        if self.episodes.num_rows == 0:
            return []
        pairs = zip(self.column("data/chunk_index"), self.column("data/file_index"), strict=True)
        return [
            root / self.data_path.format(chunk_index=c, file_index=f)
            for c, f in sorted({(int(c), int(f)) for c, f in pairs})
        ]

    def read_columns(self, root: Path, columns: list[str]) -> dict[str, np.ndarray]:
        """These columns of every data file (`column_array`), concatenated in file order."""
        parts: dict[str, list[np.ndarray]] = {c: [] for c in columns}
        for path in self.data_files(root):
            table = read_parquet(path, columns=columns)
            for c in columns:
                parts[c].append(column_array(table.column(c)))
        return {c: np.concatenate(v) for c, v in parts.items()}


def open_dataset_meta(root: Path, repo_id: str | None = None) -> DatasetMeta:
    """`root`'s metadata; the caller checks first that `root/meta/info.json` exists (and says so in its own words).
    lerobot's version check raises as LeRobotDatasetMetadata would on a dataset of an incompatible format."""
    # Imported here: importing lerobot costs about 20 s, and callers that read no dataset should not pay for it.
    from iail_data.lerobot_io import CODEBASE_VERSION, check_version_compatibility, load_info, load_stats

    info = load_info(root)
    check_version_compatibility(repo_id or f"local/{root.name}", info.codebase_version, CODEBASE_VERSION)
    files = sorted((root / EPISODES_DIR).glob("*/*.parquet"))
    if files:
        names = [n for n in pq.read_schema(files[0]).names if not n.startswith("stats/")]
        episodes = pa.concat_tables([read_parquet(f, columns=names) for f in files])
    else:
        episodes = pa.table({"episode_index": pa.array([], pa.int64())})
    return DatasetMeta(info, load_stats(root), episodes)
