"""The episode view: one trajectory's state and action curves, its path and every label, on shared timelines."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import rerun as rr
import rerun.blueprint as rrb

from iail_data.annotation.store import Label, annotation_set_version, read_episode_labels
from iail_data.dataset_inspect import open_metadata
from iail_data.episode_metadata import episode_metadata_by_index
from iail_data.errors import IailError
from iail_data.robot_spec import ACTION_KEY, STATE_KEY

APPLICATION_ID = "iail_episode"
FRAME_TIMELINE = "frame"
TIME_TIMELINE = "time"


class EpisodeViewError(IailError):
    """The episode asked for cannot be shown: no such dataset, no such episode, no state or action."""


@dataclass(frozen=True)
class PathGroup:
    """Position columns of the state that trace a path: `x`, `y` (and `z`) sharing a prefix (`left_x`, ...)."""

    name: str
    columns: tuple[int, ...]  # indices of x, y[, z] in the state vector


@dataclass
class EpisodeFrames:
    """Everything the view shows of one episode, read from the dataset."""

    root: Path
    episode: int
    robot: str
    fps: int
    task: str
    state_names: list[str]
    action_names: list[str]
    state: np.ndarray  # (T, ds)
    action: np.ndarray  # (T, da)
    timestamps: np.ndarray  # (T,) seconds
    labels: list[Label]
    annotation_set: str | None
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(self.state.shape[0])

    @property
    def paths(self) -> list[PathGroup]:
        return path_groups(self.state_names)


@dataclass(frozen=True)
class EpisodeViewSummary:
    """What a recording holds: its entities, timelines and label texts (what the tests read back)."""

    path: Path | None
    dataset: Path
    episode: int
    robot: str
    frames: int
    entities: list[str]
    timelines: list[str]
    labels: list[str]
    paths: list[str]


def path_groups(state_names: list[str]) -> list[PathGroup]:
    """Every prefix P with `Px` and `Py` state names (and `Pz` when present), in state order."""
    index = {n: i for i, n in enumerate(state_names)}
    groups = []
    for name in state_names:
        if not name.endswith("x"):
            continue
        prefix = name[:-1]
        if prefix and not prefix.endswith("_"):
            continue  # `vx`, `max` ... are not positions
        y = index.get(prefix + "y")
        if y is None:
            continue
        cols = (index[name], y) + ((index[prefix + "z"],) if prefix + "z" in index else ())
        groups.append(PathGroup(prefix.rstrip("_") or "base", cols))
    return groups


def load_episode(root: Path | str, episode: int) -> EpisodeFrames:
    """Read one episode's frames straight from its parquet file (lerobot v3 keeps an episode in one file)."""
    root = Path(root)
    meta = open_metadata(root)
    n = meta.total_episodes
    if not 0 <= episode < n:
        raise EpisodeViewError(f"{root}: no episode {episode} (the dataset has episodes 0..{n - 1})")
    for key in (STATE_KEY, ACTION_KEY):
        if key not in meta.features:
            raise EpisodeViewError(f"{root}: dataset has no {key!r} feature to plot")
    row = meta.episodes[episode]
    chunk, file = int(row["data/chunk_index"]), int(row["data/file_index"])
    path = root / meta.data_path.format(chunk_index=chunk, file_index=file)
    # pyarrow with a row filter reads one episode; LeRobotDataset would load and index every frame of the dataset.
    table = pq.read_table(
        path,
        columns=[STATE_KEY, ACTION_KEY, "timestamp", "frame_index", "episode_index"],
        filters=[("episode_index", "=", episode)],
    )
    order = np.argsort(table.column("frame_index").to_numpy(), kind="stable")
    tasks = list(row["tasks"] or [])
    labels = read_episode_labels(root).get(episode, [])
    return EpisodeFrames(
        root=root,
        episode=episode,
        robot=meta.robot_type or "robot",
        fps=meta.fps,
        task=str(tasks[0]) if tasks else "",
        state_names=_names(meta.features[STATE_KEY], "state"),
        action_names=_names(meta.features[ACTION_KEY], "action"),
        state=_matrix(table.column(STATE_KEY))[order],
        action=_matrix(table.column(ACTION_KEY))[order],
        timestamps=table.column("timestamp").to_numpy().astype(np.float64)[order],
        labels=labels,
        annotation_set=annotation_set_version(root),
        metadata={k: v for k, v in episode_metadata_by_index(root).get(episode, {}).items() if k != "episode_index"},
    )


def episode_blueprint(frames: EpisodeFrames) -> rrb.Blueprint:
    """Curves on the left (state above action); path, labels and the episode's facts on the right."""
    right: list[Any] = []
    if frames.paths:
        right.append(rrb.Spatial3DView(origin="/world", name="path"))
    right += [rrb.TextLogView(origin="/labels", name="labels"), rrb.TextDocumentView(origin="/episode", name="episode")]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/state", name=f"{frames.robot} state"),
                rrb.TimeSeriesView(origin="/action", name=f"{frames.robot} action"),
            ),
            rrb.Vertical(*right, row_shares=[2, 1, 1][: len(right)] if frames.paths else None),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=FRAME_TIMELINE),
        collapse_panels=False,
    )


def log_episode(rec: rr.RecordingStream, frames: EpisodeFrames) -> EpisodeViewSummary:
    """Log the episode into `rec`: every entity on the `frame` sequence and the `time` (seconds) timelines."""
    n = frames.length
    index = [
        rr.TimeColumn(FRAME_TIMELINE, sequence=np.arange(n)),
        rr.TimeColumn(TIME_TIMELINE, duration=frames.timestamps),
    ]
    entities: list[str] = []
    curves = (("state", frames.state_names, frames.state), ("action", frames.action_names, frames.action))
    for group, names, values in curves:
        for j, name in enumerate(names):
            entity = f"{group}/{_entity_part(name)}"
            rec.log(entity, rr.SeriesLines(names=name), static=True)
            rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values[:, j].astype(np.float64)))
            entities.append(entity)
    for group in frames.paths:
        xyz = _positions(frames.state, group)
        rec.log(f"world/{group.name}/path", rr.LineStrips3D([xyz], labels=[group.name]), static=True)
        rec.send_columns(
            f"world/{group.name}/position",
            indexes=index,
            columns=rr.Points3D.columns(positions=xyz).partition(np.ones(n, dtype=np.int64)),
        )
        entities += [f"world/{group.name}/path", f"world/{group.name}/position"]
    texts = [_label_text(lb) for lb in frames.labels] or [f"[task] {frames.task}"]
    levels = [f"L{lb.level}" for lb in frames.labels] or ["TASK"]
    # Labels belong to the whole episode: all of them at its first frame, so they are on screen from the start.
    label_index = [
        rr.TimeColumn(FRAME_TIMELINE, sequence=np.zeros(len(texts), dtype=np.int64)),
        rr.TimeColumn(TIME_TIMELINE, duration=np.full(len(texts), frames.timestamps[0])),
    ]
    rec.send_columns("labels", indexes=label_index, columns=rr.TextLog.columns(text=texts, level=levels))
    rec.log("episode", rr.TextDocument(_episode_markdown(frames), media_type=rr.MediaType.MARKDOWN), static=True)
    entities += ["labels", "episode"]
    return EpisodeViewSummary(
        path=None,
        dataset=frames.root,
        episode=frames.episode,
        robot=frames.robot,
        frames=n,
        entities=entities,
        timelines=[FRAME_TIMELINE, TIME_TIMELINE],
        labels=texts,
        paths=[g.name for g in frames.paths],
    )


def save_episode_view(root: Path | str, episode: int, out: Path | str) -> EpisodeViewSummary:
    """Write the episode's recording with its blueprint to `out` (.rrd), atomically (temp file, then rename)."""
    frames = load_episode(root, episode)
    out = Path(out)
    if out.suffix != ".rrd":
        raise EpisodeViewError(f"{out}: a recording file must end in .rrd")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        rec = _recording(frames)
        rec.save(tmp, default_blueprint=episode_blueprint(frames))
        summary = log_episode(rec, frames)
        rec.flush()
        rec.disconnect()  # closes the file sink and writes the footer
        tmp.rename(out)
    finally:
        tmp.unlink(missing_ok=True)
    return EpisodeViewSummary(**{**summary.__dict__, "path": out})


def spawn_episode_view(root: Path | str, episode: int) -> EpisodeViewSummary:
    """Open a native Rerun viewer (the `rerun` binary of rerun-sdk) and stream the episode to it."""
    frames = load_episode(root, episode)
    rec = _recording(frames)
    rec.spawn(default_blueprint=episode_blueprint(frames))
    summary = log_episode(rec, frames)
    rec.flush()
    return summary


def serve_episode_view(
    root: Path | str, episode: int, grpc_port: int | None = None, web_port: int | None = None
) -> tuple[rr.RecordingStream, str, EpisodeViewSummary]:
    """Serve the episode over gRPC with a web viewer; the caller keeps the returned stream alive while serving."""
    frames = load_episode(root, episode)
    rec = _recording(frames)
    url = rec.serve_grpc(grpc_port=grpc_port, default_blueprint=episode_blueprint(frames))
    summary = log_episode(rec, frames)
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=url)
    return rec, url, summary


# -- helpers --------------------------------------------------------------------------------------------------------
def _recording(frames: EpisodeFrames) -> rr.RecordingStream:
    # A recording id from the dataset and episode: the same episode always gives the same recording.
    rid = f"{frames.root.resolve()}#{frames.episode}"
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid)
    return rec


def _names(feature: dict[str, Any], prefix: str) -> list[str]:
    names = feature.get("names")
    if isinstance(names, dict):  # lerobot allows {"motors": [...]} in older datasets
        names = [n for v in names.values() for n in (v if isinstance(v, list) else [v])]
    width = int(np.prod(feature["shape"]))
    names = [str(n) for n in (names or [])]
    return names if len(names) == width else [f"{prefix}_{i}" for i in range(width)]


def _matrix(column: pa.ChunkedArray) -> np.ndarray:
    col = column.combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy().reshape(len(col), col.type.list_size).astype(np.float64)
    return np.stack(col.to_numpy(zero_copy_only=False)).astype(np.float64)


def _positions(state: np.ndarray, group: PathGroup) -> np.ndarray:
    xyz = np.zeros((state.shape[0], 3), dtype=np.float32)
    xyz[:, : len(group.columns)] = state[:, list(group.columns)]
    return xyz


def _entity_part(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "_"


def _label_text(label: Label) -> str:
    who = f", {label.annotator}" if label.annotator else ""
    return f"[level {label.level}] {label.text}  ({label.source}{who})"


def _episode_markdown(frames: EpisodeFrames) -> str:
    lines = [
        f"## {frames.robot}: episode {frames.episode}",
        "",
        f"- dataset: `{frames.root}`",
        f"- frames: {frames.length} at {frames.fps} fps ({frames.length / frames.fps:.1f} s)",
        f"- task: {frames.task}",
        f"- annotation set: {frames.annotation_set or 'none'}",
        f"- paths: {', '.join(g.name for g in frames.paths) or 'none (no x/y state)'}",
        "",
        "| level | label | source | annotator |",
        "|---|---|---|---|",
    ]
    lines += [f"| {lb.level} | {lb.text} | {lb.source} | {lb.annotator} |" for lb in frames.labels]
    if frames.metadata:
        lines += ["", "```json", json.dumps(frames.metadata, indent=2, sort_keys=True), "```"]
    return "\n".join(lines)
