"""Free text -> structured intent through the vocabulary; every word it cannot place is reported, never dropped."""

from __future__ import annotations

from dataclasses import dataclass, field

from iail_data.annotation.labels import UNKNOWN_LABEL
from iail_data.annotation.vocabulary import ATTRIBUTES, Meaning, Vocabulary, tokenize
from iail_data.intent import NO_OUTCOME, Intent, ItemRef


@dataclass(frozen=True)
class ParseResult:
    """What a label says. `candidates` are the catalogue instances (or targets) it can mean; `intent.item.instance` is
    the one instance when exactly one fits and "" when the label names a class ("pick up a cup")."""

    text: str
    intent: Intent | None
    unknown_words: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()
    candidates: tuple[str, ...] = ()
    matched: tuple[tuple[str, Meaning], ...] = field(default=(), repr=False)

    @property
    def ok(self) -> bool:
        return self.intent is not None and not self.unknown_words and not self.problems

    def describe_failure(self) -> str:
        parts = []
        if self.unknown_words:
            parts.append(f"unknown word{'s' if len(self.unknown_words) > 1 else ''} {', '.join(self.unknown_words)}")
        parts.extend(self.problems)
        return "; ".join(parts)

    def consistent_with(self, intent: Intent) -> bool:
        """The label could have been written for `intent`: same phase, and what it names (place, item, target) fits."""
        mine = self.intent
        if mine is None or mine.phase != intent.phase:
            return False
        if mine.place is not None and mine.place != intent.place:
            return False
        if mine.item is not None:
            if intent.item is None or intent.item.instance not in self.candidates:
                return False
        if mine.target is not None and mine.target != intent.target:
            return False
        if self.candidates and intent.target is not None and intent.target not in self.candidates:
            return False
        return True


def parse_label(text: str, vocab: Vocabulary) -> ParseResult:
    tokens = tokenize(text)
    if tokens == [UNKNOWN_LABEL]:
        return ParseResult(text, Intent(NO_OUTCOME))
    lexicon = vocab.lexicon
    longest = max((len(k.split()) for k in lexicon), default=1)
    matched: list[tuple[str, Meaning]] = []
    unknown: list[str] = []
    i = 0
    while i < len(tokens):
        for n in range(min(longest, len(tokens) - i), 0, -1):
            phrase = " ".join(tokens[i : i + n])
            meaning = lexicon.get(phrase)
            if meaning is not None:
                matched.append((phrase, meaning))
                i += n
                break
        else:
            if tokens[i] not in vocab.stopwords:
                unknown.append(tokens[i])
            i += 1
    return _assemble(text, vocab, matched, unknown)


def _assemble(text: str, vocab: Vocabulary, matched: list[tuple[str, Meaning]], unknown: list[str]) -> ParseResult:
    by_kind: dict[str, list[str]] = {}
    for _, meaning in matched:
        values = by_kind.setdefault(meaning.kind, [])
        if meaning.value not in values:
            values.append(meaning.value)
    problems: list[str] = []
    for kind in ("phase", "place", "class", "instance", "target", "target_class", *ATTRIBUTES):
        if len(by_kind.get(kind, [])) > 1:
            problems.append(f"names two {kind}s ({', '.join(by_kind[kind])})")
    phase = (by_kind.get("phase") or [None])[0]
    if phase is None:
        problems.append("names no action (verb) of the vocabulary")
    place = (by_kind.get("place") or [None])[0]
    wants_target = "target" in by_kind or "target_class" in by_kind
    wants_item = (
        "instance" in by_kind or "class" in by_kind or (not wants_target and any(a in by_kind for a in ATTRIBUTES))
    )
    attrs = {a: by_kind[a][0] for a in ATTRIBUTES if a in by_kind}
    item: ItemRef | None = None
    target: str | None = None
    candidates: tuple[str, ...] = ()
    if wants_target:
        found = [
            t.id
            for t in vocab.targets.values()
            if t.id in by_kind.get("target", [t.id])
            and t.target_class in by_kind.get("target_class", [t.target_class])
            and t.colour == attrs.get("colour", t.colour)
        ]
        candidates = tuple(found)
        if len(found) == 1:
            target = found[0]
        elif not found:
            wanted = " ".join([*attrs.values(), *by_kind.get("target_class", []), *by_kind.get("target", [])])
            problems.append(f"no monitored target is a {wanted}")
    elif wants_item:
        found = [
            ref.instance
            for ref in vocab.items.values()
            if ref.instance in by_kind.get("instance", [ref.instance])
            and ref.item_class in by_kind.get("class", [ref.item_class])
            and all(ref.attributes.get(a) == v for a, v in attrs.items())
        ]
        candidates = tuple(found)
        if len(found) == 1:
            item = vocab.items[found[0]]
        elif not found:
            wanted = " ".join([*attrs.values(), *by_kind.get("class", []), *by_kind.get("instance", [])])
            problems.append(f"no catalogue item is a {wanted}")
        else:
            classes = {vocab.items[i].item_class for i in found}
            item = ItemRef("", classes.pop() if len(classes) == 1 else "", attrs)
    intent = None if phase is None else Intent(phase=phase, place=place, item=item, target=target)
    return ParseResult(text, intent, tuple(unknown), tuple(problems), candidates, tuple(matched))
