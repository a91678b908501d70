"""LeRobot v3 input: a local dataset directory or a repo id already in the local cache, mapped feature by feature."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from iail_data.ingest.contract import IngestContract
from iail_data.ingest.errors import IngestError
from iail_data.ingest.field_path import Attr, Index, Match, parse_field_path
from iail_data.ingest.tabular_source import GROUPS, NS, SourceFrames
from iail_data.lerobot_io import LeRobotDatasetMetadata


def resolve_lerobot_root(source: str) -> tuple[Path, str]:
    """(root, repo_id) of a local directory, `$HF_LEROBOT_HOME/<repo_id>`, or a cached hub snapshot; never downloads."""
    path = Path(source).expanduser()
    if path.is_dir():
        if not (path / "meta" / "info.json").is_file():
            raise IngestError(f"{path}: not a LeRobot dataset (no meta/info.json)")
        return path, f"local/{path.name}"
    home = Path(os.environ.get("HF_LEROBOT_HOME", Path.home() / ".cache" / "huggingface" / "lerobot")).expanduser()
    if (home / source / "meta" / "info.json").is_file():
        return home / source, source
    if source.count("/") != 1 or source.startswith(("/", ".")):
        raise IngestError(f"{source}: no such dataset directory (and not a hub repo id like owner/name)")
    try:
        meta = LeRobotDatasetMetadata(source)  # the hub snapshot cache; offline (lerobot_io sets HF_HUB_OFFLINE)
    except Exception:  # noqa: BLE001 - huggingface_hub raises several types when nothing is cached offline
        raise IngestError(f"{source}: not a directory and not in the local LeRobot cache ({home})") from None
    return Path(meta.root), source


def _feature_column(path_text: str, features: dict, where: str) -> tuple[str, int | None]:
    """The dataset feature a path names and the element index inside it (by number or by the feature's names)."""
    path = parse_field_path(path_text)
    names: list[str] = []
    rest = list(path.steps)
    while rest and isinstance(rest[0], Attr):
        names.append(rest.pop(0).name)  # type: ignore[union-attr]
    key = next((".".join(names[:k]) for k in range(len(names), 0, -1) if ".".join(names[:k]) in features), None)
    if key is None or key.count(".") + 1 != len(names):
        raise IngestError(f"{where}: feature {path_text!r} not in the dataset (features: {', '.join(features)})")
    shape = tuple(features[key].get("shape", (1,)))
    if not rest:
        if shape not in ((1,), ()):
            raise IngestError(f"{where}: feature {key!r} has shape {shape}; pick one value with [i] or [name=...]")
        return key, None
    if len(rest) != 1:
        raise IngestError(f"{where}: feature path {path_text!r} selects more than one level")
    step = rest[0]
    if isinstance(step, Index):
        if not -shape[0] <= step.index < shape[0]:
            raise IngestError(f"{where}: feature {path_text!r}: index {step.index} out of range (size {shape[0]})")
        return key, step.index % shape[0]
    assert isinstance(step, Match)
    fnames = features[key].get("names") or []
    if isinstance(fnames, dict):  # lerobot allows {"axes": [...]}
        fnames = next(iter(fnames.values()), [])
    if step.value not in fnames:
        raise IngestError(f"{where}: feature {key!r} has no element named {step.value!r} (names: {fnames})")
    return key, list(fnames).index(step.value)


def _column_array(table: pa.Table, key: str) -> np.ndarray:
    col = table.column(key).combine_chunks()
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        flat = col.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(col), -1).astype(np.float64)
    return col.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, 1)


def lerobot_sources(contract: IngestContract, source: str) -> tuple[list[SourceFrames], Path]:
    """Each source episode's frames (times from frame_index / fps), mapped values and its task strings as labels."""
    root, repo_id = resolve_lerobot_root(source)
    try:
        meta = LeRobotDatasetMetadata(repo_id, root=root)
    except Exception as exc:  # noqa: BLE001 - lerobot raises various errors on a malformed dataset
        raise IngestError(f"{root}: not a readable LeRobot v3 dataset ({type(exc).__name__})") from None
    features = meta.features
    mapping = {
        group: [_feature_column(f.field, features, str(root)) for f in contract.features(group)] for group in GROUPS
    }
    files = sorted((root / "data").glob("**/*.parquet"))
    if not files:
        raise IngestError(f"{root}: no data files under data/")
    needed = sorted({key for cols in mapping.values() for key, _ in cols} | {"episode_index", "frame_index", "index"})
    table = pa.concat_tables([pq.read_table(f, columns=needed) for f in files])
    order = np.argsort(table.column("index").to_numpy(), kind="stable")
    table = table.take(pa.array(order))
    arrays = {key: _column_array(table, key) for key in needed}
    episode_index = arrays["episode_index"][:, 0].astype(np.int64)
    frame_index = arrays["frame_index"][:, 0].astype(np.int64)
    tasks_by_episode = {int(e["episode_index"]): list(e["tasks"]) for e in meta.episodes}
    out = []
    for ep in np.unique(episode_index).tolist():
        rows = np.flatnonzero(episode_index == ep)
        where = f"{root} episode {ep}"
        times = (frame_index[rows] * NS) // meta.fps
        values = {}
        for group in GROUPS:
            feats = contract.features(group)
            if not feats:
                continue
            block = np.empty((rows.size, len(feats)), dtype=np.float64)
            for j, (f, (key, idx)) in enumerate(zip(feats, mapping[group], strict=True)):
                col = arrays[key][rows, 0 if idx is None else idx]
                bad = ~np.isfinite(col)
                if bad.any():
                    raise IngestError(f"{where}: feature {f.field!r} is {col[bad][0]} at frame {int(np.argmax(bad))}")
                block[:, j] = col * f.scale + f.offset
            values[group] = block
        labels = [t for t in tasks_by_episode.get(ep, []) if t and t.strip()]
        meta_out = {
            "source_kind": "lerobot",
            "source_dataset": str(root),
            "source_repo_id": repo_id,
            "source_episode": ep,
            "source_fps": meta.fps,
        }
        out.append(SourceFrames(name=where, times=times, values=values, labels=labels, metadata=meta_out))
    return out, root
