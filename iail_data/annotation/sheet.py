"""Review sheets: export an editable CSV/JSONL of episodes and labels; import it back, validated whole, all or nothing.

A sheet row is one episode: where it comes from (`dataset`, `base_version`: the annotation set it was exported from),
what it is (`episode_index`, `robot`, `duration_s`, `summary`), and its `current_labels` and `suggestions`
(read-only), and `labels`, the one column to edit. Labels in a cell are separated by " | ", most detailed first. A
row whose `labels` equals its `current_labels` (the canonical phrasing of each level; rephrasing variants are
not listed) is left alone; a changed row becomes human labels: one label is parsed
through the vocabulary and the less detailed levels are generated from its intent; several are kept as written.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from iail_data.annotation.auto import propose_labels
from iail_data.annotation.episode_summary import episode_summaries
from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.parser import parse_label
from iail_data.annotation.rules import RuleSet
from iail_data.annotation.store import (
    AnnotationError,
    Label,
    annotation_set_version,
    now_iso,
    read_episode_labels,
    write_annotation_set,
)
from iail_data.annotation.vocabulary import Vocabulary, VocabularyError, load_vocabulary
from iail_data.errors import IailError

SHEET_COLUMNS = (
    "dataset",
    "base_version",
    "episode_index",
    "robot",
    "duration_s",
    "summary",
    "current_labels",
    "suggestions",
    "labels",
)
SEPARATOR = " | "
MAX_LEVELS = 5


class SheetError(IailError):
    """A review sheet cannot be imported; nothing was written."""


def join_labels(texts: list[str]) -> str:
    return SEPARATOR.join(texts)


def split_labels(cell: str) -> list[str]:
    return [t.strip() for t in cell.split("|")] if cell.strip() else []


@dataclass
class ExportResult:
    path: Path
    rows: int
    with_suggestions: int


def export_sheet(
    root: Path | str,
    out: Path | str,
    vocab: Vocabulary | None = None,
    rules: RuleSet | None = None,
    only_unlabelled: bool = False,
) -> ExportResult:
    """Write the sheet as CSV or JSONL (by the file's suffix), atomically."""
    root, out = Path(root).resolve(), Path(out)
    fmt = _format_of(out)
    vocab = vocab or load_vocabulary()
    current = read_episode_labels(root)
    proposals = propose_labels(root, vocab, rules, variants=0)
    version = annotation_set_version(root) or ""
    rows = []
    for summary in episode_summaries(root):
        i = summary.episode_index
        labels = current.get(i, [])
        if only_unlabelled and any(lb.source != "dataset" for lb in labels):
            continue
        texts = join_labels([lb.text for lb in labels if lb.variant == 0])
        suggestion = proposals.get(i)
        rows.append(
            {
                "dataset": str(root),
                "base_version": version,
                "episode_index": i,
                "robot": summary.robot,
                "duration_s": round(summary.duration_s, 3),
                "summary": summary.text(),
                "current_labels": texts,
                "suggestions": join_labels([lb.text for lb in suggestion.labels]) if suggestion else "",
                "labels": texts,
            }
        )
    tmp = out.with_name(f".{out.name}.tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tmp.open("w", newline="") as fh:
        if fmt == "csv":
            writer = csv.DictWriter(fh, fieldnames=SHEET_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        else:
            for row in rows:
                fh.write(json.dumps(row, ensure_ascii=False) + "\n")
    os.replace(tmp, out)
    return ExportResult(out, len(rows), sum(1 for r in rows if r["suggestions"]))


@dataclass
class ImportResult:
    root: Path
    version: str | None
    changed: list[int] = field(default_factory=list)
    unchanged: int = 0


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix in (".jsonl", ".json"):
        return "jsonl"
    raise SheetError(f"{path}: sheet must end in .csv or .jsonl, not {suffix or 'nothing'}")


def read_sheet(path: Path | str) -> list[dict[str, str]]:
    """The rows of a sheet as strings, after checking its column set is exactly the exported one."""
    path = Path(path)
    fmt = _format_of(path)
    if not path.exists():
        raise SheetError(f"{path}: no such sheet")
    rows: list[dict[str, str]] = []
    if fmt == "csv":
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            _check_columns(path, list(reader.fieldnames or []))
            for row in reader:
                if None in row:
                    raise SheetError(f"{path}: line {reader.line_num} has more cells than the header")
                rows.append({k: (v or "") for k, v in row.items()})
    else:
        for n, line in enumerate(path.read_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise SheetError(f"{path}: line {n} is not valid JSON ({exc.msg})") from None
            if not isinstance(record, dict):
                raise SheetError(f"{path}: line {n} is not a JSON object")
            _check_columns(path, list(record), line=n)
            rows.append({k: "" if v is None else str(v) for k, v in record.items()})
    return rows


def _check_columns(path: Path, columns: list[str], line: int | None = None) -> None:
    if set(columns) == set(SHEET_COLUMNS) and len(columns) == len(SHEET_COLUMNS):
        return
    added = [c for c in columns if c not in SHEET_COLUMNS]
    removed = [c for c in SHEET_COLUMNS if c not in columns]
    where = f"line {line}: " if line else ""
    parts = ([f"added {', '.join(added)}"] if added else []) + ([f"removed {', '.join(removed)}"] if removed else [])
    detail = "; ".join(parts) or "a column appears twice"
    raise SheetError(f"{path}: {where}column set differs from the exported sheet ({detail}); export a new sheet")


def import_sheets(
    sheets: list[Path | str],
    root: Path | str | None = None,
    vocab: Vocabulary | None = None,
    annotator: str = "",
    created_at: str | None = None,
) -> list[ImportResult]:
    """Validate every sheet completely, then write one annotation set per dataset; on any problem nothing is written."""
    if not sheets:
        raise SheetError("no sheet given")
    vocab = vocab or load_vocabulary()
    stamp = created_at or now_iso()
    annotator = annotator or os.environ.get("USER", "")
    plans: dict[Path, tuple[Path, dict[int, list[Label]], int]] = {}
    for sheet in sheets:
        sheet = Path(sheet)
        rows = read_sheet(sheet)
        target = _dataset_of(sheet, rows, root)
        if target in plans:
            raise SheetError(
                f"{sheet}: imports into {target} like {plans[target][0]}; import one sheet per dataset at a time"
            )
        changes, unchanged = _validate(sheet, rows, target, vocab, annotator, stamp)
        plans[target] = (sheet, changes, unchanged)
    results = []
    for target, (sheet, changes, unchanged) in plans.items():
        version = None
        if changes:
            version = write_annotation_set(target, changes, note=f"import {sheet.name}", created_at=stamp)
        results.append(ImportResult(target, version, sorted(changes), unchanged))
    return results


def _dataset_of(sheet: Path, rows: list[dict[str, str]], root: Path | str | None) -> Path:
    named = {r["dataset"] for r in rows}
    if len(named) > 1:
        raise SheetError(f"{sheet}: rows name {len(named)} datasets; a sheet belongs to one dataset")
    if root is not None:
        return Path(root).resolve()
    if not named:
        raise SheetError(f"{sheet}: has no rows, so no dataset to import into")
    return Path(named.pop()).resolve()


def _validate(
    sheet: Path, rows: list[dict[str, str]], root: Path, vocab: Vocabulary, annotator: str, stamp: str
) -> tuple[dict[int, list[Label]], int]:
    current_version = annotation_set_version(root) or ""
    current = read_episode_labels(root)
    generator = LabelGenerator(vocab, variants=0)
    problems: list[str] = []
    changes: dict[int, list[Label]] = {}
    seen: set[int] = set()
    unchanged = 0
    for n, row in enumerate(rows, start=2 if sheet.suffix.lower() == ".csv" else 1):
        where = f"line {n}"
        if row["base_version"] != current_version:
            problems.append(
                f"{where}: exported from annotation set {row['base_version'] or 'none'}, the dataset is now at "
                f"{current_version or 'none'} (export again)"
            )
            break
        try:
            index = int(row["episode_index"])
        except ValueError:
            problems.append(f"{where}: episode_index {row['episode_index']!r} is not a number")
            continue
        where = f"line {n} (episode {index})"
        if index not in current:
            problems.append(f"{where}: no episode {index} in {root}")
            continue
        if index in seen:
            problems.append(f"{where}: episode {index} appears twice")
            continue
        seen.add(index)
        texts = split_labels(row["labels"])
        if not texts or any(not t for t in texts):
            problems.append(f"{where}: empty label")
            continue
        if texts == split_labels(row["current_labels"]):
            unchanged += 1
            continue
        try:
            changes[index] = _human_labels(texts, vocab, generator, annotator, stamp)
        except _LabelProblem as exc:
            problems.append(f"{where}: {exc}")
    if problems:
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise SheetError(f"{sheet}: {problems[0]}{more}; nothing was imported")
    return changes, unchanged


class _LabelProblem(Exception):
    """One sheet row's label cannot be used; collected so that the whole sheet is checked before anything is written."""


def _human_labels(
    texts: list[str], vocab: Vocabulary, generator: LabelGenerator, annotator: str, stamp: str
) -> list[Label]:
    """A person's labels: each must be vocabulary words; one label is expanded into the less detailed levels."""
    for text in texts:
        result = parse_label(text, vocab)
        if not result.ok:
            raise _LabelProblem(f"{text!r}: {result.describe_failure()}")
    if len(texts) > 1:
        return [Label(t, level, "human", annotator, stamp) for level, t in enumerate(texts[:MAX_LEVELS])]
    parsed = parse_label(texts[0], vocab).intent
    assert parsed is not None
    out = [Label(texts[0], 0, "human", annotator, stamp)]
    if not parsed.is_task:
        return out
    try:
        levels = generator.levels(parsed)
    except VocabularyError:
        return out
    # The person's label stands for the most detailed level; the generator's own detailed level comes back only when
    # the others alone would leave fewer than three levels (a concise human label such as "monitor M2").
    rest = [t for t in levels[1:] if t != texts[0]]
    if len(rest) + 1 < 3 and levels[0] != texts[0]:
        rest.insert(0, levels[0])
    for text in rest[: MAX_LEVELS - 1]:
        out.append(Label(text, len(out), "generated", annotator, stamp))
    return out


def human_labels(text: str, vocab: Vocabulary, annotator: str = "", created_at: str | None = None) -> list[Label]:
    """The labels one typed label becomes (the labeller's edit); AnnotationError when it is not understood."""
    texts = split_labels(text)
    if not texts or any(not t for t in texts):
        raise AnnotationError("empty label")
    try:
        return _human_labels(texts, vocab, LabelGenerator(vocab, variants=0), annotator, created_at or now_iso())
    except _LabelProblem as exc:
        raise AnnotationError(str(exc)) from None
