"""The label generator: one structured intent -> 3-5 labels from detailed to concise, plus seeded phrasing variants."""

from __future__ import annotations

import random
import re
from dataclasses import dataclass, field

from iail_data.annotation.store import Label
from iail_data.annotation.vocabulary import SHAPES, Vocabulary, VocabularyError
from iail_data.intent import Intent

UNKNOWN_LABEL = "unknown"  # the text of every sample that achieved nothing or something invalid
_SLOT_RE = re.compile(r"\{([a-z_]+)\}")
_ARTICLE_RE = re.compile(r"\ba (?=[aeiou])")
_REPEAT_RE = re.compile(r"\b(\w+) \1\b")  # "wood wood block": a material that is also the class's first word
MAX_LEVELS = 5


def _shape_of(intent: Intent) -> str:
    if intent.item is not None:
        return "item"
    if intent.target is not None:
        return "target"
    if intent.place is not None:
        return "place"
    return "bare"


def _fill(template: str, words: dict[str, str]) -> str | None:
    """The template with its slots filled, or None when a slot it needs has no value for this intent."""
    slots = _SLOT_RE.findall(template)
    if any(not words.get(s) for s in slots):
        return None
    text = _SLOT_RE.sub(lambda m: words[m.group(1)], template)
    return _ARTICLE_RE.sub("an ", _REPEAT_RE.sub(r"\1", " ".join(text.split())))


@dataclass
class _Plan:
    """An intent's canonical texts with the template and the word choices behind each level."""

    texts: list[str]
    templates: list[str]
    options: list[dict[str, list[str]]]


@dataclass
class LabelGenerator:
    """Deterministic for (vocabulary, variants, seed): the same intent and salt give the same labels.

    `labels(intent, salt)` returns the canonical levels (variant 0, level 0 = most detailed) followed by `variants`
    rephrasings that swap verbs, class names, place names and attribute words for their synonyms and keep the level of
    the label they rephrase. `salt` (an episode index, say) varies the variants between episodes of one intent.
    """

    vocab: Vocabulary
    variants: int = 2
    seed: int = 0
    _plans: dict[str, _Plan] = field(default_factory=dict, repr=False)

    def levels(self, intent: Intent) -> list[str]:
        """The canonical labels of one intent, detailed -> concise."""
        return list(self._plan(intent).texts)

    def level_naming_only(self, intent: Intent, slots: set[str] | frozenset[str]) -> str:
        """The most detailed canonical label that a template naming nothing outside `slots` (the verb always may)
        also says; the most concise one when none does. Texts, not templates, are compared: "pick up a wood block"
        is the level of "{verb} a {material} {class}" (the material is the class's first word) and also what
        "{verb} a {class}" says."""
        plan = self._plan(intent)
        allowed = set(slots) | {"verb"}
        words = self._canonical_words(intent)
        sayable = {_fill(t, words) for t in self._templates(intent) if set(_SLOT_RE.findall(t)) <= allowed}
        return next((text for text in plan.texts if text in sayable), plan.texts[-1])

    def labels(
        self,
        intent: Intent,
        salt: int | str = 0,
        source: str = "sim",
        annotator: str = "",
        created_at: str = "",
    ) -> list[Label]:
        if not intent.is_task:
            return [Label(UNKNOWN_LABEL, 0, source, annotator, created_at)]
        plan = self._plan(intent)
        canonical = plan.texts
        out = [Label(text, level, source, annotator, created_at) for level, text in enumerate(canonical)]
        if self.variants <= 0:
            return out
        rng = random.Random(f"{self.seed}/{intent.key()}/{salt}")
        seen = set(canonical)
        tries = 0
        while len(out) - len(canonical) < self.variants and tries < 8 * self.variants:
            tries += 1
            level = rng.randrange(len(canonical))
            template, choices = plan.templates[level], plan.options[level]
            words = {slot: rng.choice(values) for slot, values in choices.items()}
            text = _fill(template, words)
            if text is None or text in seen:
                continue
            seen.add(text)
            out.append(Label(text, level, source, annotator, created_at, variant=len(out) - len(canonical) + 1))
        return out

    # -- planning (cached per intent) ---------------------------------------------------------------------------------
    def _templates(self, intent: Intent) -> list[str]:
        phase = self.vocab.phases.get(intent.phase)
        if phase is None:
            have = ", ".join(self.vocab.phases)
            raise VocabularyError(f"phase {intent.phase!r} is not in the vocabulary (have {have})")
        shape = _shape_of(intent)
        order = [shape] + [s for s in ("place", "bare") if s != shape and SHAPES.index(s) > SHAPES.index(shape)]
        for candidate in order:
            if candidate in phase.templates:
                words = self._canonical_words(intent)
                return [t for t in phase.templates[candidate] if _fill(t, words) is not None]
        raise VocabularyError(f"phase {intent.phase!r} has no label templates for an intent like {intent.key()!r}")

    def _plan(self, intent: Intent) -> _Plan:
        key = _cache_key(intent)
        plan = self._plans.get(key)
        if plan is None:
            words = self._canonical_words(intent)
            synonyms = self._synonyms(intent)
            plan = _Plan([], [], [])
            for template in self._templates(intent):
                text = _fill(template, words)
                if text is None or text in plan.texts:
                    continue
                if len(plan.texts) == MAX_LEVELS:
                    break
                plan.texts.append(text)
                plan.templates.append(template)
                plan.options.append({s: synonyms.get(s, [words[s]]) for s in _SLOT_RE.findall(template)})
            if not plan.texts:
                raise VocabularyError(f"no label template of phase {intent.phase!r} fits intent {intent.key()!r}")
            self._plans[key] = plan
        return plan

    def _canonical_words(self, intent: Intent) -> dict[str, str]:
        vocab = self.vocab
        words: dict[str, str] = {"verb": vocab.phases[intent.phase].verbs[0]}
        if intent.item is not None:
            item = intent.item
            cls = vocab.classes.get(item.item_class)
            words["class"] = cls.name if cls else item.item_class.replace("_", " ")
            attrs = vocab.items[item.instance].attributes if item.instance in vocab.items else item.attributes
            for attr in ("colour", "material", "shape"):
                if attrs.get(attr):
                    words[attr] = attrs[attr]
        if intent.target is not None:
            target = vocab.targets.get(intent.target)
            if target is None:
                raise VocabularyError(f"target {intent.target!r} is not in the vocabulary")
            words["target_colour"] = target.colour
            words["target_class"] = target.target_class
        if intent.place is not None:
            place = vocab.places.get(intent.place)
            if place is None:
                raise VocabularyError(f"place {intent.place!r} is not in the vocabulary")
            words["place"] = place.id
            words["place_name"] = place.name
        return words

    def _synonyms(self, intent: Intent) -> dict[str, list[str]]:
        vocab = self.vocab
        words = self._canonical_words(intent)
        out: dict[str, list[str]] = {"verb": list(vocab.phases[intent.phase].verbs)}
        if intent.item is not None and intent.item.item_class in vocab.classes:
            cls = vocab.classes[intent.item.item_class]
            out["class"] = [cls.name, *cls.synonyms]
        for attr in ("colour", "material", "shape"):
            if attr in words:
                out[attr] = [words[attr], *vocab.attribute_words.get(attr, {}).get(words[attr], ())]
        if intent.target is not None:
            tc = words["target_class"]
            out["target_class"] = [tc, *vocab.target_classes.get(tc, ())]
        if intent.place is not None:
            place = vocab.places[intent.place]
            out["place_name"] = [place.name, *place.aliases]
        return out


def _cache_key(intent: Intent) -> str:
    attrs = sorted(intent.item.attributes.items()) if intent.item else []
    cls = intent.item.item_class if intent.item else ""
    return f"{intent.key()}|{cls}|{attrs}"
