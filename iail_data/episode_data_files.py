"""Frame storage of a LeRobot v3 dataset: episodes appended to data/chunk-*/file-*.parquet, rolling over by size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from iail_data.lerobot_io import LeRobotDatasetMetadata, get_hf_features_from_features, update_chunk_file_indices


class EpisodeDataFiles:
    """Writes each episode as one row group, with the schema lerobot's own writer gives the same features.

    Rolls over to the next file when the current one would pass `data_files_size_in_mb`, and starts a new file when
    appending to an existing dataset, exactly as lerobot's `DatasetWriter` positions episodes.
    """

    def __init__(self, meta: LeRobotDatasetMetadata, root: Path):
        self.meta = meta
        self.root = root
        self.schema: pa.Schema = get_hf_features_from_features(meta.features).arrow_schema
        self._writer: pq.ParquetWriter | None = None
        self._bytes_in_file = 0
        self._limit_bytes = meta.data_files_size_in_mb * 1024 * 1024
        if meta.total_episodes > 0:
            last = meta.episodes[-1]
            self.chunk, self.file = update_chunk_file_indices(
                last["data/chunk_index"], last["data/file_index"], meta.chunks_size
            )
        else:
            self.chunk, self.file = 0, 0

    def write_episode(self, columns: dict[str, np.ndarray]) -> dict[str, int]:
        """Append one episode's columns; returns lerobot's per-episode location fields."""
        table = self._to_table(columns)
        if self._writer is not None and self._bytes_in_file + table.nbytes > self._limit_bytes:
            self.close()
            self.chunk, self.file = update_chunk_file_indices(self.chunk, self.file, self.meta.chunks_size)
        if self._writer is None:
            path = self.root / self.meta.data_path.format(chunk_index=self.chunk, file_index=self.file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, schema=self.schema, compression="snappy", use_dictionary=True)
            self._bytes_in_file = 0
        self._writer.write_table(table)
        self._bytes_in_file += table.nbytes
        first = int(columns["index"][0])
        return {
            "data/chunk_index": self.chunk,
            "data/file_index": self.file,
            "dataset_from_index": first,
            "dataset_to_index": first + len(columns["index"]),
        }

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _to_table(self, columns: dict[str, np.ndarray]) -> pa.Table:
        arrays = []
        n = len(columns["index"])
        for field in self.schema:
            if field.name not in columns and pa.types.is_list(field.type):
                # A language column of an annotated dataset: new episodes arrive unlabelled (empty lists) until the
                # annotation tool labels them.
                # (Built from offsets because pyarrow cannot convert Python lists into its JSON extension type.)
                empty = pa.nulls(0, type=field.type.value_type)
                arrays.append(pa.ListArray.from_arrays(pa.array(np.zeros(n + 1, dtype=np.int32)), empty))
                continue
            values = np.asarray(columns[field.name])
            if pa.types.is_fixed_size_list(field.type):
                flat = pa.array(values.reshape(-1), type=field.type.value_type)
                arrays.append(pa.FixedSizeListArray.from_arrays(flat, field.type.list_size))
            else:
                arrays.append(pa.array(values.reshape(-1), type=field.type))
        return pa.Table.from_arrays(arrays, schema=self.schema)
