"""The ingest pipeline: sources -> aligned grid -> segments -> validated episodes -> one atomic dataset write."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from iail_data.dataset_writer import Episode, TrajectoryDatasetWriter
from iail_data.ingest.alignment import NS, AlignedGrid, Stream, align_streams
from iail_data.ingest.contract import IngestContract
from iail_data.ingest.errors import IngestError
from iail_data.ingest.lerobot_source import lerobot_sources
from iail_data.ingest.mcap_source import (
    McapContents,
    ScaledField,
    TopicMessages,
    field_values,
    header_stamps,
    read_mcap,
)
from iail_data.ingest.report import EpisodeReport, IngestReport, SourceReport, TopicReport
from iail_data.ingest.segmentation import (
    Segment,
    fixed_windows,
    labels_for,
    marker_intervals,
    most_detailed,
    within_markers,
)
from iail_data.ingest.tabular_source import SourceFrames, table_sources
from iail_data.robot_spec import RobotSpec

GROUPS = ("state", "action", "context")
Progress = Callable[[str], None]


@dataclass(frozen=True)
class IngestOptions:
    out: Path | None = None
    dry_run: bool = False
    strict: bool = False
    append: bool = False
    repo_id: str | None = None


class _Sink:
    """Episodes go to the dataset writer, or nowhere in a dry run; either way the report sees each one."""

    def __init__(self, writer: TrajectoryDatasetWriter | None):
        self.writer = writer

    def add(self, episode: Episode) -> None:
        if self.writer is not None:
            self.writer.add_episode(episode)


@contextmanager
def _sink(spec: RobotSpec, options: IngestOptions, report: IngestReport) -> Iterator[_Sink]:
    if options.dry_run:
        yield _Sink(None)
        return
    if options.out is None:
        raise IngestError("an output directory (--out) is needed unless this is a dry run")
    if options.out.exists() and not options.append:
        raise IngestError(f"{options.out}: already exists (choose another --out, or --append)")
    with TrajectoryDatasetWriter(spec, options.out, repo_id=options.repo_id, append=options.append) as writer:
        yield _Sink(writer)
        report.written = writer.summary


def _require_source(contract: IngestContract, source: str) -> None:
    if contract.source != source:
        raise IngestError(f"contract for {contract.robot!r} has source {contract.source!r}, not {source!r}")


def _source_files(contract: IngestContract, source: str, files: Iterable[Path | str], what: str) -> list[Path]:
    """The contract must be for this kind of input, and there must be something to read."""
    _require_source(contract, source)
    paths = [Path(f) for f in files]
    if not paths:
        raise IngestError(f"no {what} files given")
    return paths


# -- MCAP --------------------------------------------------------------------------------------------------------------


def ingest_mcap(
    contract: IngestContract,
    spec: RobotSpec,
    files: Iterable[Path | str],
    options: IngestOptions,
    progress: Progress | None = None,
) -> IngestReport:
    """Ingest MCAP files into one dataset of `spec`; nothing is written unless every file ingests cleanly."""
    files = _source_files(contract, "mcap", files, "MCAP")
    report = IngestReport(robot=spec.name, out=str(options.out) if options.out else None, dry_run=options.dry_run)
    with _sink(spec, options, report) as sink:
        for path in files:
            source, episodes = mcap_episodes(contract, spec, path, options.strict, report.warnings)
            report.sources.append(source)
            for ep in episodes:
                sink.add(ep)
            if progress is not None:
                progress(path.name)
        _check_something_written(report)
    return report


def _check_something_written(report: IngestReport) -> None:
    """An ingest that would write a dataset without one episode is a mistake worth one line, not an empty dataset."""
    if report.episodes == 0 and not report.dry_run:
        raise IngestError(
            f"no episodes to write for robot {report.robot!r}: {report.short_skipped} too short, "
            f"dropped ticks {report.dropped_ticks}"
        )


def _wanted_topics(contract: IngestContract) -> dict[str, str | None]:
    wanted: dict[str, str | None] = {t: spec.type for t, spec in contract.topics.items()}
    for topic in (contract.segmentation.marker_topic, contract.segmentation.label_topic):
        if topic is not None and topic not in wanted:
            wanted[topic] = None
    return wanted


def mcap_streams(contract: IngestContract, contents: McapContents) -> dict[str, Stream]:
    """Each contract topic's sample times on its own time base, checked for order and for a shared clock domain."""
    max_gap = int(round(contract.alignment.max_gap_s * NS))
    streams: dict[str, Stream] = {}
    offsets: dict[str, float] = {}
    for topic, tspec in contract.topics.items():
        tm = contents.topics[topic]
        jumps = None
        if tspec.time_base == "header":
            times = header_stamps(tm, tspec.stamp_field)
            back = np.flatnonzero(np.diff(times) < 0)
            if back.size:
                i = int(back[0])
                raise IngestError(
                    f"{contents.path}: topic {topic}: header stamp goes backwards at log time {tm.log_times[i + 1]} ns "
                    f"({times[i]} -> {times[i + 1]} ns)"
                )
            offset = tm.log_times - times
            jumps = np.abs(np.diff(offset)) > max_gap
            offsets[topic] = _steady_offset(offset, jumps)
        else:
            times = tm.log_times
            offsets[topic] = 0.0
        streams[topic] = Stream(topic, times, contract.tolerance_ns(topic), jumps)
    limit = contract.alignment.max_clock_offset_s * NS
    ref = next(iter(offsets))
    for topic, off in offsets.items():
        if abs(off - offsets[ref]) > limit:
            raise IngestError(
                f"{contents.path}: topic {topic} ({contract.topics[topic].time_base} time) is "
                f"{(off - offsets[ref]) / NS:.3f} s from topic {ref} ({contract.topics[ref].time_base} time): "
                f"different clock domains cannot share a grid"
            )
    return streams


def _steady_offset(offset: np.ndarray, jumps: np.ndarray) -> float:
    """Median log-minus-header offset over the longest stretch without a clock jump (the first on a tie)."""
    bounds = np.concatenate([[0], np.flatnonzero(jumps) + 1, [offset.size]])
    longest = int(np.argmax(np.diff(bounds)))
    return float(np.median(offset[bounds[longest] : bounds[longest + 1]]))


def _marker_events(contract: IngestContract, tm: TopicMessages) -> tuple[np.ndarray, np.ndarray]:
    seg = contract.segmentation
    times, starts = [], []
    for i in range(tm.count):
        value = getattr(tm.decoded(i), "data", None)
        if isinstance(value, bool):
            times.append(int(tm.log_times[i]))
            starts.append(value)
        elif isinstance(value, str):
            if value.strip() in (seg.marker_start, seg.marker_end):
                times.append(int(tm.log_times[i]))
                starts.append(value.strip() == seg.marker_start)
        else:
            raise IngestError(f"{tm.path}: marker topic {tm.topic} ({tm.type_name}) is not a std_msgs String or Bool")
    return np.asarray(times, dtype=np.int64), np.asarray(starts, dtype=bool)


def _label_stream(tm: TopicMessages) -> tuple[np.ndarray, list[str]]:
    texts = []
    for i in range(tm.count):
        value = getattr(tm.decoded(i), "data", None)
        if not isinstance(value, str):
            raise IngestError(f"{tm.path}: label topic {tm.topic} ({tm.type_name}) is not a std_msgs String")
        texts.append(value)
    return tm.log_times, texts


def segments_for(
    contract: IngestContract, spec: RobotSpec, grid: AlignedGrid, contents: McapContents | None
) -> list[Segment]:
    seg = contract.segmentation
    runs = grid.runs()
    if seg.mode == "windows":
        assert seg.window_s is not None
        return fixed_windows(runs, max(1, int(round(seg.window_s * spec.fps))))
    if seg.mode == "marker":
        assert contents is not None and seg.marker_topic is not None
        times, starts = _marker_events(contract, contents.topics[seg.marker_topic])
        return within_markers(runs, grid.ticks, marker_intervals(times, starts))
    return [Segment(a, b) for a, b in runs]


def mcap_episodes(
    contract: IngestContract, spec: RobotSpec, path: Path, strict: bool, warnings: list[str]
) -> tuple[SourceReport, list[Episode]]:
    """One MCAP file's episodes and its report; raises IngestError naming file/topic/field/time on bad input."""
    contents = read_mcap(path, _wanted_topics(contract))
    warnings.extend(contents.warnings)
    streams = mcap_streams(contract, contents)
    grid = align_streams(list(streams.values()), spec.fps, int(round(contract.alignment.max_gap_s * NS)))
    segments = segments_for(contract, spec, grid, contents)
    labels = None
    if contract.segmentation.label_topic is not None:
        label_times, label_texts = _label_stream(contents.topics[contract.segmentation.label_topic])

        def labels(t0: int, t1: int) -> list[str]:
            return labels_for(t0, t1, label_times, label_texts)

    fields = {
        group: {
            topic: [
                ScaledField(f.name, f.path, f.scale, f.offset) for f in contract.features(group) if f.topic == topic
            ]
            for topic in dict.fromkeys(f.topic for f in contract.features(group))
        }
        for group in GROUPS
    }
    columns = {group: [f.topic for f in contract.features(group)] for group in GROUPS}

    def values(group: str, a: int, b: int) -> np.ndarray | None:
        feats = contract.features(group)
        if not feats:
            return None
        out = np.empty((b - a, len(feats)), dtype=np.float64)
        for topic, flist in fields[group].items():
            assert topic is not None
            vals = field_values(contents.topics[topic], grid.held[topic][a:b], flist)
            cols = [i for i, t in enumerate(columns[group]) if t == topic]
            out[:, cols] = vals
        return out

    topics_meta = {
        t: {"type": contents.topics[t].type_name, "time_base": s.time_base, "messages": contents.topics[t].count}
        for t, s in contract.topics.items()
    }
    source = SourceReport(
        source=str(path),
        ticks=int(grid.ticks.size),
        topics=[
            TopicReport(
                t, contents.topics[t].type_name, contents.topics[t].count, contents.topics[t].rate_hz(), s.time_base
            )
            for t, s in contract.topics.items()
        ],
        other_topics={t: list(v) for t, v in sorted(contents.channels.items()) if t not in contract.topics},
    )
    base_meta = {"source_kind": "mcap", "source_file": str(path), "topics": topics_meta}
    episodes = build_episodes(contract, spec, grid, segments, values, labels, base_meta, source, strict)
    return source, episodes


# -- shared episode building -------------------------------------------------------------------------------------------


def build_episodes(
    contract: IngestContract,
    spec: RobotSpec,
    grid: AlignedGrid,
    segments: list[Segment],
    values: Callable[[str, int, int], np.ndarray | None],
    labels: Callable[[int, int], list[str]] | None,
    base_meta: dict[str, Any],
    source: SourceReport,
    strict: bool,
) -> list[Episode]:
    """Episodes for the segments of one source; short ones skipped (or an error under strict), drops counted."""
    dropped = dict(grid.dropped)
    in_segments = sum(s.length for s in segments)
    dropped["outside_segments"] = int(grid.valid.sum()) - in_segments
    episodes: list[Episode] = []
    short_ticks = 0
    for seg in segments:
        t0, t1 = int(grid.ticks[seg.start]), int(grid.ticks[seg.stop - 1])
        if seg.length < spec.horizon:
            if strict:
                raise IngestError(
                    f"{source.source}: episode at {t0} ns has {seg.length} frames, shorter than robot "
                    f"{spec.name!r} horizon {spec.horizon} (--strict)"
                )
            source.short_skipped += 1
            short_ticks += seg.length
            continue
        ep_labels = labels(t0, t1) if labels is not None else []
        task = most_detailed(ep_labels) if ep_labels else contract.default_task
        state = values("state", seg.start, seg.stop)
        action = values("action", seg.start, seg.stop)
        context = values("context", seg.start, seg.stop)
        assert state is not None and action is not None
        meta = {
            **base_meta,
            "start_time_ns": t0,
            "end_time_ns": t1,
            "start_tick": seg.start,
            "fps": spec.fps,
            "labels": ep_labels,
        }
        episodes.append(Episode(state=state, action=action, task=task, context=context, metadata=meta))
        source.episodes.append(EpisodeReport(seg.length, t0, t1, task))
    dropped["short_episodes"] = short_ticks
    source.dropped_ticks = dropped
    for ep in episodes:
        ep.metadata["dropped_ticks"] = dropped
    return episodes


# -- tables and LeRobot datasets ---------------------------------------------------------------------------------------


def frames_episodes(
    contract: IngestContract, spec: RobotSpec, frames: SourceFrames, strict: bool
) -> tuple[SourceReport, list[Episode]]:
    """One decoded source episode, aligned onto the spec's grid (a resample when its rate differs) and segmented."""
    if frames.times.size == 0:
        raise IngestError(f"{frames.name}: no rows")
    stream = Stream(frames.name, frames.times, int(round(contract.alignment.tolerance_s * NS)))
    grid = align_streams([stream], spec.fps, int(round(contract.alignment.max_gap_s * NS)))
    segments = segments_for(contract, spec, grid, None)
    held = grid.held[frames.name]

    def values(group: str, a: int, b: int) -> np.ndarray | None:
        block = frames.values.get(group)
        return None if block is None else block[held[a:b]]

    source = SourceReport(source=frames.name, ticks=int(grid.ticks.size))
    static = list(frames.labels)
    labels = (lambda t0, t1: static) if static else None
    episodes = build_episodes(contract, spec, grid, segments, values, labels, frames.metadata, source, strict)
    return source, episodes


def _ingest_frames(
    spec: RobotSpec,
    contract: IngestContract,
    batches: Iterable[list[SourceFrames]],
    options: IngestOptions,
    progress: Progress | None,
) -> IngestReport:
    report = IngestReport(robot=spec.name, out=str(options.out) if options.out else None, dry_run=options.dry_run)
    with _sink(spec, options, report) as sink:
        for batch in batches:
            for frames in batch:
                source, episodes = frames_episodes(contract, spec, frames, options.strict)
                report.sources.append(source)
                for ep in episodes:
                    sink.add(ep)
                if progress is not None:
                    progress(frames.name)
        _check_something_written(report)
    return report


def ingest_table(
    contract: IngestContract,
    spec: RobotSpec,
    files: Iterable[Path | str],
    options: IngestOptions,
    progress: Progress | None = None,
) -> IngestReport:
    """Ingest CSV / Parquet tables; one source episode per value of the episode column (or per file)."""
    files = _source_files(contract, "table", files, "table")
    # All tables are read and checked before the writer opens, so a bad file leaves nothing behind.
    batches = [table_sources(contract, path, spec.fps) for path in files]
    return _ingest_frames(spec, contract, batches, options, progress)


def ingest_lerobot(
    contract: IngestContract,
    spec: RobotSpec,
    source: str,
    options: IngestOptions,
    progress: Progress | None = None,
) -> IngestReport:
    """Ingest an existing LeRobot v3 dataset through the contract's feature mapping; its tasks become labels."""
    _require_source(contract, "lerobot")
    frames, root = lerobot_sources(contract, source)
    if options.out is not None and options.out.resolve() == root.resolve():
        raise IngestError(f"{options.out}: the output may not be the source dataset")
    return _ingest_frames(spec, contract, [frames], options, progress)
