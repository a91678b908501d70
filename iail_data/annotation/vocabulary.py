"""The intent vocabulary: phases with verbs and label templates, places, item and target names, validated on load.

Vocabulary files (`datasets/vocab/*.yaml`) are merged into one `Vocabulary`. Items are not listed in them: the item
catalogue (`datasets/worlds/items.yaml`, referenced by `catalogue:`) supplies instances, classes and attributes, and the
vocabulary only adds the words people use for them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from iail_data.errors import IailError
from iail_data.intent import PHASES, ItemRef
from iail_data.paths import descriptions_dir

SHAPES = ("item", "target", "place", "bare")  # which template set an intent uses, by what it names
SLOTS = ("verb", "colour", "material", "shape", "class", "target_colour", "target_class", "place", "place_name")
ATTRIBUTES = ("colour", "material", "shape")
_SLOT_RE = re.compile(r"\{([a-z_]+)\}")


class VocabularyError(IailError):
    """A vocabulary or catalogue file is missing, malformed or contradicts another one."""


# -- file schemas ---------------------------------------------------------------------------------------------------
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PhaseEntry(_Strict):
    verbs: list[str] = Field(default_factory=list)
    templates: dict[Literal["item", "target", "place", "bare"], list[str]] = Field(default_factory=dict)

    @field_validator("templates")
    @classmethod
    def _templates_are_known(cls, value: dict[str, list[str]]) -> dict[str, list[str]]:
        for shape, templates in value.items():
            if not 3 <= len(templates) <= 6:
                raise ValueError(f"{shape}: needs 3 to 6 templates (detailed -> concise), has {len(templates)}")
            for template in templates:
                for slot in _SLOT_RE.findall(template):
                    if slot not in SLOTS:
                        raise ValueError(f"{shape}: template {template!r} uses unknown slot {{{slot}}}")
                if "{verb}" not in template:
                    raise ValueError(f"{shape}: template {template!r} has no {{verb}}")
        return value


class PlaceEntry(_Strict):
    name: str = Field(min_length=1)
    aliases: list[str] = Field(default_factory=list)


class TargetEntry(_Strict):
    class_: str = Field(alias="class", min_length=1)
    colour: str = Field(min_length=1)


class VocabFile(_Strict):
    catalogue: str | None = None
    phases: dict[str, PhaseEntry] = Field(default_factory=dict)
    places: dict[str, PlaceEntry] = Field(default_factory=dict)
    classes: dict[str, list[str]] = Field(default_factory=dict)
    attribute_words: dict[Literal["colour", "material", "shape"], dict[str, list[str]]] = Field(default_factory=dict)
    targets: dict[str, TargetEntry] = Field(default_factory=dict)
    target_classes: dict[str, list[str]] = Field(default_factory=dict)
    stopwords: list[str] = Field(default_factory=list)
    generic_words: list[str] = Field(default_factory=list)


class CatalogueClass(_Strict):
    name: str = Field(min_length=1)


class CatalogueItem(_Strict):
    instance: str = Field(min_length=1)
    class_: str = Field(alias="class", min_length=1)
    colour: str
    material: str
    shape: str


class CatalogueFile(_Strict):
    classes: dict[str, CatalogueClass]
    items: list[CatalogueItem]


# -- the merged vocabulary ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Phase:
    name: str
    verbs: tuple[str, ...]
    templates: dict[str, tuple[str, ...]]


@dataclass(frozen=True)
class Place:
    id: str
    name: str
    aliases: tuple[str, ...]


@dataclass(frozen=True)
class ItemClass:
    id: str
    name: str
    synonyms: tuple[str, ...]


@dataclass(frozen=True)
class Target:
    id: str
    target_class: str
    colour: str


@dataclass(frozen=True)
class Meaning:
    """What a phrase stands for: ("phase", "picking"), ("place", "I3"), ("colour", "red"), ("class", "cup") ..."""

    kind: str
    value: str


@dataclass
class Vocabulary:
    phases: dict[str, Phase]
    places: dict[str, Place]
    classes: dict[str, ItemClass]
    items: dict[str, ItemRef]
    attribute_words: dict[str, dict[str, tuple[str, ...]]]
    targets: dict[str, Target]
    target_classes: dict[str, tuple[str, ...]]
    stopwords: frozenset[str]
    generic_words: frozenset[str] = frozenset()
    sources: tuple[Path, ...] = ()
    _lexicon: dict[str, Meaning] = field(default_factory=dict, repr=False)

    def item_ref(self, instance: str) -> ItemRef:
        try:
            return self.items[instance]
        except KeyError:
            raise VocabularyError(f"item {instance!r} is not in the item catalogue") from None

    def instances_of(self, item_class: str) -> list[str]:
        return [i for i, ref in self.items.items() if ref.item_class == item_class]

    @property
    def lexicon(self) -> dict[str, Meaning]:
        """Every phrase the parser understands, lower-case, mapped to one meaning (built once)."""
        if not self._lexicon:
            self._lexicon.update(_build_lexicon(self))
        return self._lexicon


def default_vocab_paths() -> list[Path]:
    folder = descriptions_dir() / "vocab"
    paths = sorted(folder.glob("*.yaml"))
    if not paths:
        raise VocabularyError(f"{folder}: no vocabulary files (*.yaml)")
    return paths


def load_vocabulary(paths: list[Path | str] | None = None) -> Vocabulary:
    """Merge and validate vocabulary files (default: every `datasets/vocab/*.yaml`)."""
    resolved = tuple(Path(p).resolve() for p in (paths or default_vocab_paths()))
    stamps = tuple(p.stat().st_mtime_ns if p.exists() else -1 for p in resolved)
    return _load_cached(resolved, stamps)


@cache
def _load_cached(paths: tuple[Path, ...], _stamps: tuple[int, ...]) -> Vocabulary:
    files = [(p, _read_vocab_file(p)) for p in paths]
    return _merge(files)


def _read_yaml(path: Path) -> object:
    if not path.exists():
        raise VocabularyError(f"{path}: no such vocabulary file")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise VocabularyError(f"{path}: not valid YAML{where}") from None


def _validation_message(path: Path, exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
    return f"{path}: field {loc}: {err['msg']}"


def _read_vocab_file(path: Path) -> VocabFile:
    data = _read_yaml(path) or {}
    try:
        return VocabFile.model_validate(data)
    except ValidationError as exc:
        raise VocabularyError(_validation_message(path, exc)) from None


def _read_catalogue(path: Path) -> CatalogueFile:
    try:
        return CatalogueFile.model_validate(_read_yaml(path) or {})
    except ValidationError as exc:
        raise VocabularyError(_validation_message(path, exc)) from None


_TOKEN_RE = re.compile(r"[a-z0-9]+(?:[-'][a-z0-9]+)*")


def tokenize(text: str) -> list[str]:
    """Lower-case words; punctuation separates them, hyphens and apostrophes inside a word stay ("drop-off")."""
    return _TOKEN_RE.findall(text.lower())


def _norm(text: str) -> str:
    return " ".join(tokenize(text))


def _merge(files: list[tuple[Path, VocabFile]]) -> Vocabulary:
    catalogue_path: Path | None = None
    verbs: dict[str, list[str]] = {}
    templates: dict[str, dict[str, tuple[str, ...]]] = {}
    places: dict[str, Place] = {}
    class_words: dict[str, list[str]] = {}
    attribute_words: dict[str, dict[str, tuple[str, ...]]] = {a: {} for a in ATTRIBUTES}
    targets: dict[str, Target] = {}
    target_classes: dict[str, tuple[str, ...]] = {}
    stopwords: set[str] = set()
    generic: set[str] = set()
    for path, vf in files:
        if vf.catalogue is not None:
            cat = (path.parent / vf.catalogue).resolve()
            if catalogue_path is not None and cat != catalogue_path:
                raise VocabularyError(f"{path}: field catalogue: {cat} differs from {catalogue_path} named before")
            catalogue_path = cat
        for name, entry in vf.phases.items():
            if name not in PHASES:
                raise VocabularyError(f"{path}: field phases.{name}: not a phase (known: {', '.join(PHASES)})")
            have = verbs.setdefault(name, [])
            have.extend(v for v in entry.verbs if v not in have)
            for shape, tpl in entry.templates.items():
                if shape in templates.get(name, {}):
                    raise VocabularyError(f"{path}: field phases.{name}.templates.{shape}: defined in two files")
                templates.setdefault(name, {})[shape] = tuple(tpl)
        for pid, pe in vf.places.items():
            if pid in places:
                raise VocabularyError(f"{path}: field places.{pid}: defined in two files")
            places[pid] = Place(pid, pe.name, tuple(pe.aliases))
        for cls, words in vf.classes.items():
            class_words.setdefault(cls, []).extend(words)
        for attr, values in vf.attribute_words.items():
            for value, words in values.items():
                attribute_words[attr][value] = attribute_words[attr].get(value, ()) + tuple(words)
        for tid, te in vf.targets.items():
            if tid in targets:
                raise VocabularyError(f"{path}: field targets.{tid}: defined in two files")
            targets[tid] = Target(tid, te.class_, te.colour)
        for cls, words in vf.target_classes.items():
            target_classes[cls] = target_classes.get(cls, ()) + tuple(words)
        stopwords.update(_norm(w) for w in vf.stopwords)
        generic.update(_norm(w) for w in vf.generic_words)

    first = files[0][0] if files else Path("vocabulary")
    classes: dict[str, ItemClass] = {}
    items: dict[str, ItemRef] = {}
    if catalogue_path is not None:
        catalogue = _read_catalogue(catalogue_path)
        for cid, ce in catalogue.classes.items():
            classes[cid] = ItemClass(cid, ce.name, ())
        for it in catalogue.items:
            if it.class_ not in classes:
                raise VocabularyError(f"{catalogue_path}: field items.{it.instance}.class: unknown class {it.class_!r}")
            if it.instance in items:
                raise VocabularyError(f"{catalogue_path}: field items.{it.instance}: listed twice")
            attrs = {"colour": it.colour, "material": it.material, "shape": it.shape}
            items[it.instance] = ItemRef(it.instance, it.class_, attrs)
    for cls, words in class_words.items():
        where = next(p for p, vf in files if cls in vf.classes)
        if cls not in classes:
            raise VocabularyError(f"{where}: field classes.{cls}: not a class of the item catalogue")
        classes[cls] = ItemClass(cls, classes[cls].name, tuple(words))
    known_values = {a: {ref.attributes[a] for ref in items.values()} for a in ATTRIBUTES}
    for attr, values in attribute_words.items():
        for value in values:
            if value not in known_values[attr]:
                where = next(p for p, vf in files if value in vf.attribute_words.get(attr, {}))  # type: ignore[call-overload]
                raise VocabularyError(f"{where}: field attribute_words.{attr}.{value}: no catalogue item has it")
    for target in targets.values():
        target_classes.setdefault(target.target_class, ())
    for name in templates:
        if not verbs.get(name):
            raise VocabularyError(f"{first}: field phases.{name}.verbs: phase {name} has templates but no verbs")
    phases = {n: Phase(n, tuple(verbs[n]), templates.get(n, {})) for n in verbs}
    for name, phase in phases.items():
        if not phase.templates:
            raise VocabularyError(f"{first}: field phases.{name}.templates: phase {name} has verbs but no templates")
    vocab = Vocabulary(
        phases=phases,
        places=places,
        classes=classes,
        items=items,
        attribute_words=attribute_words,
        targets=targets,
        target_classes=target_classes,
        stopwords=frozenset(stopwords),
        generic_words=frozenset(generic),
        sources=tuple(p for p, _ in files),
    )
    _ = vocab.lexicon  # builds it now, so that an ambiguous phrase is a load error naming the files
    return vocab


def _build_lexicon(vocab: Vocabulary) -> dict[str, Meaning]:
    entries: list[tuple[str, Meaning]] = []
    for phase in vocab.phases.values():
        entries += [(v, Meaning("phase", phase.name)) for v in phase.verbs]
    for place in vocab.places.values():
        entries += [(w, Meaning("place", place.id)) for w in (place.id, place.name, *place.aliases)]
    for cls in vocab.classes.values():
        entries += [(w, Meaning("class", cls.id)) for w in (cls.name, cls.id.replace("_", " "), *cls.synonyms)]
    for ref in vocab.items.values():
        entries.append((ref.instance.replace("_", " "), Meaning("instance", ref.instance)))
        for attr in ATTRIBUTES:
            value = ref.attributes[attr]
            entries.append((value, Meaning(attr, value)))
            entries += [(w, Meaning(attr, value)) for w in vocab.attribute_words.get(attr, {}).get(value, ())]
    for target in vocab.targets.values():
        entries.append((target.id.replace("_", " "), Meaning("target", target.id)))
        entries.append((target.colour, Meaning("colour", target.colour)))
    for cls_name, words in vocab.target_classes.items():
        entries += [(w, Meaning("target_class", cls_name)) for w in (cls_name, *words)]
    entries += [(w, Meaning("generic", w)) for w in vocab.generic_words]
    lexicon: dict[str, Meaning] = {}
    for phrase, meaning in entries:
        key = _norm(phrase)
        have = lexicon.get(key)
        if have is not None and have != meaning:
            # An attribute word that is also a shape ("cylinder") or a class name stays with what it named first
            # only when both are attributes of the same value; anything else would make parsing a guess.
            if {have.kind, meaning.kind} <= set(ATTRIBUTES) and have.value == meaning.value:
                continue
            files = ", ".join(str(p) for p in vocab.sources)
            raise VocabularyError(
                f"{files}: phrase {phrase!r} means both {have.kind} {have.value!r} and {meaning.kind} {meaning.value!r}"
            )
        lexicon[key] = meaning
    return lexicon
