"""Rule files for ingested data: "episodes of robot X whose final position lies in area D1 are 'deliver to D1'".

A rule file (YAML) names areas as boxes over state features and an ordered list of rules; the first rule whose
conditions all hold gives an episode its intent, written either as a structured intent or as a label the vocabulary
parses (every word must be known: a rule is checked when it is loaded, not when it first matches).

    areas:
      D1: {x: [2.5, 3.5], y: [-0.5, 0.5]}
      loaded: {basket_load: [0.5, 1.5]}
    rules:
      - name: deliveries to D1
        robot: spark
        when: {start_in: loaded, end_in: D1}
        label: deliver to D1

`start_in` and `end_in` take one area or a list that must all hold. An area can bound any state feature, not only
positions: a robot that arrives at a drop-off carrying nothing has delivered nothing, and says so only through its
load.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from iail_data.annotation.episode_summary import EpisodeSummary
from iail_data.annotation.parser import parse_label
from iail_data.annotation.vocabulary import Vocabulary, VocabularyError
from iail_data.errors import IailError
from iail_data.intent import Intent


class RuleError(IailError):
    """A rule file is malformed, uses words outside the vocabulary, or names state features the robot lacks."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Conditions(_Strict):
    # An area's name, or several that must all hold (a place and a load: "ends in D1", "starts carrying").
    end_in: str | list[str] | None = None
    start_in: str | list[str] | None = None
    metadata: dict[str, Any] = Field(default_factory=dict)  # dotted key -> required value
    min_duration_s: float | None = None
    max_duration_s: float | None = None


class RuleEntry(_Strict):
    name: str = Field(min_length=1)
    robot: str | None = None
    when: Conditions = Field(default_factory=Conditions)
    label: str | None = None
    intent: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _one_outcome(self) -> RuleEntry:
        if (self.label is None) == (self.intent is None):
            raise ValueError("give exactly one of label or intent")
        if self.label is not None and not self.label.strip():
            raise ValueError("label is empty")
        return self


class RuleFileModel(_Strict):
    areas: dict[str, dict[str, tuple[float, float]]] = Field(default_factory=dict)
    rules: list[RuleEntry] = Field(min_length=1)


@dataclass(frozen=True)
class Rule:
    name: str
    robot: str | None
    when: Conditions
    intent: Intent


@dataclass(frozen=True)
class RuleSet:
    path: Path
    areas: dict[str, dict[str, tuple[float, float]]]
    rules: tuple[Rule, ...]

    def match(self, episode: EpisodeSummary) -> Rule | None:
        """The first rule whose robot and conditions fit the episode."""
        for rule in self.rules:
            if rule.robot is not None and rule.robot != episode.robot:
                continue
            if self._holds(rule, episode):
                return rule
        return None

    def check_against(self, robot: str, state_names: tuple[str, ...]) -> None:
        """Every area a rule for this robot uses must bound state features the robot has."""
        for rule in self.rules:
            if rule.robot not in (None, robot):
                continue
            for area in [*_names(rule.when.end_in), *_names(rule.when.start_in)]:
                missing = [n for n in self.areas[area] if n not in state_names]
                if missing:
                    raise RuleError(
                        f"{self.path}: rule {rule.name!r}: area {area!r} bounds {missing[0]!r}, which robot {robot} "
                        f"does not have (state: {', '.join(state_names)})"
                    )

    def _holds(self, rule: Rule, ep: EpisodeSummary) -> bool:
        when = rule.when
        if not all(self._inside(area, ep, ep.end) for area in _names(when.end_in)):
            return False
        if not all(self._inside(area, ep, ep.start) for area in _names(when.start_in)):
            return False
        if when.min_duration_s is not None and ep.duration_s < when.min_duration_s:
            return False
        if when.max_duration_s is not None and ep.duration_s > when.max_duration_s:
            return False
        for key, wanted in when.metadata.items():
            if _dotted(ep.metadata, key) != wanted:
                return False
        return True

    def _inside(self, area: str, ep: EpisodeSummary, values: Any) -> bool:
        for name, (lo, hi) in self.areas[area].items():
            v = float(values[ep.state_names.index(name)])
            if not lo <= v <= hi:
                return False
        return True


_MISSING = object()


def _names(areas: str | list[str] | None) -> list[str]:
    return [] if areas is None else [areas] if isinstance(areas, str) else list(areas)


def _dotted(data: dict[str, Any], key: str) -> Any:
    value: Any = data
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return _MISSING
        value = value[part]
    return value


def load_rules(path: Path | str, vocab: Vocabulary) -> RuleSet:
    path = Path(path)
    if not path.exists():
        raise RuleError(f"{path}: no such rule file")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError:
        raise RuleError(f"{path}: not valid YAML") from None
    try:
        model = RuleFileModel.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
        raise RuleError(f"{path}: field {loc}: {err['msg']}") from None
    for area, bounds in model.areas.items():
        for name, (lo, hi) in bounds.items():
            if lo > hi:
                raise RuleError(f"{path}: field areas.{area}.{name}: lower bound {lo} is above upper bound {hi}")
    rules = []
    for k, entry in enumerate(model.rules):
        for field_name in ("end_in", "start_in"):
            for area in _names(getattr(entry.when, field_name)):
                if area not in model.areas:
                    raise RuleError(f"{path}: field rules.{k}.when.{field_name}: no area {area!r} in areas")
        rules.append(Rule(entry.name, entry.robot, entry.when, _rule_intent(path, k, entry, vocab)))
    return RuleSet(path, model.areas, tuple(rules))


def _rule_intent(path: Path, k: int, entry: RuleEntry, vocab: Vocabulary) -> Intent:
    if entry.label is not None:
        result = parse_label(entry.label, vocab)
        if not result.ok:
            raise RuleError(f"{path}: field rules.{k}.label {entry.label!r}: {result.describe_failure()}")
        assert result.intent is not None
        return result.intent
    try:
        intent = Intent.from_dict(entry.intent or {})
    except (KeyError, TypeError) as exc:
        raise RuleError(f"{path}: field rules.{k}.intent: missing {exc}") from None
    if intent.phase not in vocab.phases:
        raise RuleError(f"{path}: field rules.{k}.intent.phase: {intent.phase!r} is not in the vocabulary")
    if intent.place is not None and intent.place not in vocab.places:
        raise RuleError(f"{path}: field rules.{k}.intent.place: {intent.place!r} is not in the vocabulary")
    if intent.item is not None:
        try:
            intent = Intent(intent.phase, intent.place, vocab.item_ref(intent.item.instance), intent.target)
        except VocabularyError as exc:
            raise RuleError(f"{path}: field rules.{k}.intent.item: {exc}") from None
    return intent
