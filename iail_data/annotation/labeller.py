"""The interactive labeller: go through unlabelled episodes in a terminal; accept, edit, skip, quit, and resume later.

Progress lives in a session file under the data home (`annotate/sessions/`), rewritten atomically after every answer:
which episodes were answered, and the labels not yet stored. Quitting (or end of input) stores the pending labels as
one annotation set; the next run for the same dataset resumes with the first episode not yet answered.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from iail_data.annotation.auto import propose_labels
from iail_data.annotation.episode_summary import episode_summaries
from iail_data.annotation.rules import RuleSet
from iail_data.annotation.sheet import human_labels
from iail_data.annotation.store import AnnotationError, Label, read_episode_labels, write_annotation_set
from iail_data.annotation.vocabulary import Vocabulary, load_vocabulary
from iail_data.paths import home_subdir

PROMPT = "[a]ccept  [e]dit  [s]kip  [q]uit > "
EDIT_PROMPT = "label > "


@dataclass
class LabelSessionResult:
    root: Path
    version: str | None
    accepted: int = 0
    edited: int = 0
    skipped: int = 0
    remaining: int = 0
    finished: bool = False
    answered: list[int] = field(default_factory=list)


def session_path(root: Path) -> Path:
    digest = hashlib.sha256(str(Path(root).resolve()).encode()).hexdigest()[:16]
    folder = home_subdir("annotate") / "sessions"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{Path(root).name}-{digest}.json"


def _load_session(path: Path) -> dict:
    if not path.exists():
        return {"answered": [], "pending": {}}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        raise AnnotationError(f"{path}: labelling session file is damaged; delete it to start over") from None


def _save_session(path: Path, session: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(session, indent=2, sort_keys=True))
    os.replace(tmp, path)


def run_labeller(
    root: Path | str,
    vocab: Vocabulary | None = None,
    rules: RuleSet | None = None,
    annotator: str = "",
    ask: Callable[[str], str] = input,
    say: Callable[[str], None] = print,
) -> LabelSessionResult:
    """Ask about every episode that has only its dataset task as label; `ask`/`say` are the terminal."""
    root = Path(root).resolve()
    vocab = vocab or load_vocabulary()
    annotator = annotator or os.environ.get("USER", "")
    path = session_path(root)
    session = _load_session(path)
    answered: list[int] = list(session["answered"])
    pending: dict[str, list[dict]] = dict(session["pending"])
    current = read_episode_labels(root)
    queue = [
        s
        for s in episode_summaries(root)
        if s.episode_index not in answered and all(lb.source == "dataset" for lb in current.get(s.episode_index, []))
    ]
    proposals = propose_labels(root, vocab, rules, variants=0, annotator=annotator)
    result = LabelSessionResult(root, None)
    if answered:
        say(f"resuming: {len(answered)} episodes answered before, {len(queue)} to go")
    quit_early = False
    for position, summary in enumerate(queue, start=1):
        i = summary.episode_index
        say("")
        say(f"episode {i} ({position}/{len(queue)}) {summary.robot}: {summary.text()}")
        say(f"  current: {' | '.join(lb.text for lb in current.get(i, [])) or '-'}")
        proposal = proposals.get(i)
        if proposal:
            for lb in proposal.labels:
                say(f"  suggestion {lb.level}: {lb.text}")
        else:
            say("  no suggestion")
        answer = _answer(i, proposal.labels if proposal else None, vocab, annotator, ask, say)
        if answer is None:
            quit_early = True
            break
        kind, labels = answer
        answered.append(i)
        if kind == "accept":
            result.accepted += 1
        elif kind == "edit":
            result.edited += 1
        else:
            result.skipped += 1
        if labels:
            pending[str(i)] = [lb.to_dict() for lb in labels]
        result.answered.append(i)
        _save_session(path, {"root": str(root), "answered": answered, "pending": pending})
    if pending:
        stored = {int(k): [Label.from_dict(d) for d in v] for k, v in pending.items()}
        result.version = write_annotation_set(root, stored, note=f"interactive labelling by {annotator or 'someone'}")
        pending = {}
    done_count = len(result.answered)
    result.remaining = len(queue) - done_count
    result.finished = not quit_early and result.remaining == 0
    if result.finished:
        path.unlink(missing_ok=True)
    else:
        _save_session(path, {"root": str(root), "answered": answered, "pending": pending})
    stored_note = f"stored as {result.version}" if result.version else "nothing new to store"
    say(
        f"{result.accepted} accepted, {result.edited} edited, {result.skipped} skipped; {stored_note}; "
        f"{result.remaining} left"
    )
    return result


def _answer(
    index: int,
    suggestions: list[Label] | None,
    vocab: Vocabulary,
    annotator: str,
    ask: Callable[[str], str],
    say: Callable[[str], None],
) -> tuple[str, list[Label]] | None:
    """One episode's answer: ("accept" | "edit" | "skip", labels), or None to quit."""
    while True:
        try:
            choice = ask(PROMPT).strip().lower()
        except EOFError:
            return None
        if choice in ("q", "quit"):
            return None
        if choice in ("s", "skip"):
            return "skip", []
        if choice in ("a", "accept"):
            if not suggestions:
                say("  no suggestion to accept: edit or skip")
                continue
            return "accept", [
                Label(lb.text, lb.level, lb.source, annotator, lb.created_at, lb.variant) for lb in suggestions
            ]
        if choice in ("e", "edit"):
            try:
                text = ask(EDIT_PROMPT)
            except EOFError:
                return None
            try:
                labels = human_labels(text, vocab, annotator)
            except AnnotationError as exc:
                say(f"  not understood: {exc}")
                continue
            say("  stored: " + " | ".join(lb.text for lb in labels))
            return "edit", labels
        say(f"  answer a, e, s or q (episode {index})")
