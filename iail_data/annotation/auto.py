"""Automatic annotation: labels from the structured intents simulated episodes carry, and from rule files."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from iail_data.annotation.episode_summary import episode_summaries
from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.rules import RuleSet
from iail_data.annotation.store import AnnotationError, Label, now_iso, write_annotation_set
from iail_data.annotation.vocabulary import Vocabulary, VocabularyError, load_vocabulary
from iail_data.episode_metadata import episode_metadata_by_index
from iail_data.intent import INTENT_METADATA_KEY, Intent


@dataclass(frozen=True)
class Proposal:
    """Labels proposed for one episode and where they came from ("sim" intent or the rule that matched)."""

    episode_index: int
    source: str
    intent: Intent
    labels: list[Label]
    rule: str | None = None


@dataclass
class AutoResult:
    root: Path
    version: str
    episodes: int
    labelled: int
    labels: int
    by_source: dict[str, int] = field(default_factory=dict)
    unlabelled: list[int] = field(default_factory=list)


def _episode_count(root: Path) -> int:
    info = root / "meta" / "info.json"
    if not info.exists():
        raise AnnotationError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    return int(json.loads(info.read_text())["total_episodes"])


def propose_labels(
    root: Path | str,
    vocab: Vocabulary | None = None,
    rules: RuleSet | None = None,
    variants: int = 2,
    seed: int = 0,
    annotator: str = "iail annotate auto",
    created_at: str = "",
) -> dict[int, Proposal]:
    """episode_index -> proposal, for every episode with an intent in its metadata or a matching rule."""
    root = Path(root)
    vocab = vocab or load_vocabulary()
    generator = LabelGenerator(vocab, variants=variants, seed=seed)
    n = _episode_count(root)
    metadata = episode_metadata_by_index(root)
    proposals: dict[int, Proposal] = {}
    for i in range(n):
        raw = metadata.get(i, {}).get(INTENT_METADATA_KEY)
        if not raw:
            continue
        try:
            intent = Intent.from_dict(raw)
            labels = generator.labels(intent, salt=i, source="sim", annotator=annotator, created_at=created_at)
        except (KeyError, TypeError) as exc:
            raise AnnotationError(f"{root}: episode {i}: intent in its metadata lacks {exc}") from None
        except VocabularyError as exc:
            raise AnnotationError(f"{root}: episode {i}: {exc}") from None
        proposals[i] = Proposal(i, "sim", intent, labels)
    if rules is not None and len(proposals) < n:
        summaries = episode_summaries(root)
        if summaries:
            rules.check_against(summaries[0].robot, summaries[0].state_names)
        for summary in summaries:
            if summary.episode_index in proposals:
                continue
            rule = rules.match(summary)
            if rule is None:
                continue
            labels = generator.labels(
                rule.intent, salt=summary.episode_index, source="rule", annotator=annotator, created_at=created_at
            )
            proposals[summary.episode_index] = Proposal(summary.episode_index, "rule", rule.intent, labels, rule.name)
    return proposals


def auto_annotate(
    root: Path | str,
    vocab: Vocabulary | None = None,
    rules: RuleSet | None = None,
    variants: int = 2,
    seed: int = 0,
    annotator: str = "iail annotate auto",
    created_at: str | None = None,
) -> AutoResult:
    """Label every episode that has an intent or matches a rule, as one new annotation set; others keep theirs."""
    root = Path(root)
    stamp = created_at or now_iso()
    proposals = propose_labels(root, vocab, rules, variants, seed, annotator, stamp)
    n = _episode_count(root)
    if not proposals:
        hint = " and no rule matched" if rules is not None else " (pass a rule file for ingested data)"
        raise AnnotationError(f"{root}: nothing to annotate: no episode has an intent in its metadata{hint}")
    labels = {i: p.labels for i, p in proposals.items()}
    by_source: dict[str, int] = {}
    for p in proposals.values():
        by_source[p.source] = by_source.get(p.source, 0) + 1
    note = f"auto: {', '.join(f'{k} {v}' for k, v in sorted(by_source.items()))}; variants {variants}, seed {seed}"
    version = write_annotation_set(root, labels, note=note, created_at=stamp)
    return AutoResult(
        root=root,
        version=version,
        episodes=n,
        labelled=len(proposals),
        labels=sum(len(v) for v in labels.values()),
        by_source=by_source,
        unlabelled=[i for i in range(n) if i not in proposals],
    )
