"""What an annotation set holds: coverage, counts per level and source, the most frequent labels, gaps."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from iail_data.annotation.store import annotation_set_version, list_annotation_sets, read_episode_labels


@dataclass
class AnnotationStats:
    root: Path
    version: str | None
    versions: list[str]
    episodes: int
    labelled: int  # episodes with at least one label that is not just the dataset's own task
    labels: int
    per_level: dict[int, int] = field(default_factory=dict)
    per_source: dict[str, int] = field(default_factory=dict)
    labels_per_episode: dict[int, int] = field(default_factory=dict)  # label count -> episodes
    levels_per_episode: dict[int, int] = field(default_factory=dict)  # distinct level count -> episodes
    most_frequent: list[tuple[str, int]] = field(default_factory=list)
    unlabelled: list[int] = field(default_factory=list)

    @property
    def coverage(self) -> float:
        return self.labelled / self.episodes if self.episodes else 0.0


def annotation_stats(root: Path | str, version: str | None = None, top: int = 10) -> AnnotationStats:
    root = Path(root)
    labels = read_episode_labels(root, version)
    per_level: Counter[int] = Counter()
    per_source: Counter[str] = Counter()
    counts: Counter[int] = Counter()
    levels: Counter[int] = Counter()
    texts: Counter[str] = Counter()
    unlabelled = []
    for i in sorted(labels):
        episode = labels[i]
        if not episode or all(lb.source == "dataset" for lb in episode):
            unlabelled.append(i)
        per_level.update(lb.level for lb in episode)
        per_source.update(lb.source for lb in episode)
        texts.update(lb.text for lb in episode)
        counts[len(episode)] += 1
        levels[len({lb.level for lb in episode})] += 1
    return AnnotationStats(
        root=root,
        version=version or annotation_set_version(root),
        versions=[s.version for s in list_annotation_sets(root)],
        episodes=len(labels),
        labelled=len(labels) - len(unlabelled),
        labels=sum(per_level.values()),
        per_level=dict(sorted(per_level.items())),
        per_source=dict(sorted(per_source.items())),
        labels_per_episode=dict(sorted(counts.items())),
        levels_per_episode=dict(sorted(levels.items())),
        most_frequent=texts.most_common(top),
        unlabelled=unlabelled,
    )
