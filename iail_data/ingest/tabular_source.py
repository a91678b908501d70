"""Table input (CSV / Parquet): a column mapping and an episode column turn rows into timed source episodes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from iail_data.ingest.contract import IngestContract
from iail_data.ingest.errors import IngestError

NS = 1_000_000_000
GROUPS = ("state", "action", "context")


@dataclass
class SourceFrames:
    """One source episode already decoded: sample times (ns), scaled values per group, its labels and provenance."""

    name: str
    times: np.ndarray
    values: dict[str, np.ndarray]
    labels: list[str] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)


def read_table(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise IngestError(f"{path}: no such table file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            return pd.read_csv(path)
        if suffix in (".parquet", ".pq"):
            return pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001 - pandas/pyarrow raise many types on a malformed file
        raise IngestError(f"{path}: not a readable {suffix[1:]} table ({type(exc).__name__})") from None
    raise IngestError(f"{path}: unknown table format {suffix!r} (use .csv or .parquet)")


def checked_times(times: np.ndarray, where: str) -> None:
    """Sample times must not go backwards inside one source episode."""
    back = np.flatnonzero(np.diff(times) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise IngestError(f"{where}: time goes backwards at row {i} ({times[i - 1] / NS:.6f} -> {times[i] / NS:.6f} s)")


def table_sources(contract: IngestContract, path: Path, fps: int) -> list[SourceFrames]:
    """Rows grouped by the episode column (in order of first appearance); times from the time column or row / fps."""
    df = read_table(path)
    needed = [f.field for g in GROUPS for f in contract.features(g)]
    for col in [contract.episode_column, contract.time_column, *needed]:
        if col is not None and col not in df.columns:
            raise IngestError(
                f"{path}: column {col!r} named by the contract is not in the table "
                f"(columns: {', '.join(map(str, df.columns))})"
            )
    groups = df.groupby(contract.episode_column, sort=False) if contract.episode_column else [(None, df)]
    out = []
    for key, part in groups:
        where = f"{path}" + (f" episode {key!r}" if key is not None else "")
        if contract.time_column is not None:
            secs = part[contract.time_column].to_numpy(dtype=np.float64)
            if not np.isfinite(secs).all():
                row = int(part.index[np.flatnonzero(~np.isfinite(secs))[0]])
                raise IngestError(f"{path}: column {contract.time_column!r} is not finite at row {row}")
            times = np.round(secs * NS).astype(np.int64)
            checked_times(times, where)
        else:
            times = (np.arange(len(part), dtype=np.int64) * NS) // fps
        values = {}
        for group in GROUPS:
            feats = contract.features(group)
            if not feats:
                continue
            block = np.empty((len(part), len(feats)), dtype=np.float64)
            for j, f in enumerate(feats):
                try:
                    col = part[f.field].to_numpy(dtype=np.float64)
                except (TypeError, ValueError):
                    raise IngestError(f"{path}: column {f.field!r} is not numeric") from None
                bad = ~np.isfinite(col)
                if bad.any():
                    row = int(part.index[np.flatnonzero(bad)[0]])
                    raise IngestError(f"{path}: column {f.field!r} is {col[bad][0]} at row {row}")
                block[:, j] = col * f.scale + f.offset
            values[group] = block
        meta = {"source_kind": "table", "source_file": str(path)}
        if key is not None:
            meta["source_episode"] = key.item() if hasattr(key, "item") else key
        out.append(SourceFrames(name=where, times=times, values=values, metadata=meta))
    return out
