"""What an ingest found and did, per source and in total: the dry-run listing and the final summary."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from iail_data.dataset_writer import WriteSummary


@dataclass
class TopicReport:
    topic: str
    type_name: str
    messages: int
    rate_hz: float
    time_base: str


@dataclass
class EpisodeReport:
    frames: int
    start_time_ns: int
    end_time_ns: int
    task: str


@dataclass
class SourceReport:
    """One input file / source episode."""

    source: str
    ticks: int
    topics: list[TopicReport] = field(default_factory=list)
    other_topics: dict[str, list] = field(default_factory=dict)  # in the file, not read: topic -> [type, messages]
    episodes: list[EpisodeReport] = field(default_factory=list)
    dropped_ticks: dict[str, int] = field(default_factory=dict)
    short_skipped: int = 0

    @property
    def frames(self) -> int:
        return sum(e.frames for e in self.episodes)


@dataclass
class IngestReport:
    robot: str
    out: str | None
    dry_run: bool
    sources: list[SourceReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    written: WriteSummary | None = None

    @property
    def episodes(self) -> int:
        return sum(len(s.episodes) for s in self.sources)

    @property
    def frames(self) -> int:
        return sum(s.frames for s in self.sources)

    @property
    def short_skipped(self) -> int:
        return sum(s.short_skipped for s in self.sources)

    @property
    def dropped_ticks(self) -> dict[str, int]:
        total: dict[str, int] = {}
        for s in self.sources:
            for k, v in s.dropped_ticks.items():
                total[k] = total.get(k, 0) + v
        return total

    def to_dict(self) -> dict:

        return {
            **asdict(self),
            "episodes": self.episodes,
            "frames": self.frames,
            "short_skipped": self.short_skipped,
            "dropped_ticks": self.dropped_ticks,
        }
