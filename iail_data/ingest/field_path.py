"""Field paths into decoded messages: `pose.position.x`, `data[2]`, `position[name=elbow_joint]` (by name)."""

from __future__ import annotations

import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np


class FieldPathSyntaxError(ValueError):
    """The path text itself is malformed."""


class FieldPathError(LookupError):
    """The path does not exist in a message; the message says at which step."""


@dataclass(frozen=True)
class Attr:
    name: str


@dataclass(frozen=True)
class Index:
    index: int


@dataclass(frozen=True)
class Match:
    """`[name=elbow_joint]`: the element at the position where the parent's sibling list `name` holds the value."""

    sibling: str
    value: str


Step = Attr | Index | Match


@dataclass(frozen=True)
class FieldPath:
    text: str
    steps: tuple[Step, ...]

    def number_getter(self) -> Callable[[Any], float]:
        """A fast `resolve_number` for decoded messages: attribute runs become one `operator.attrgetter` (C speed).

        Dicts, `[name=...]` selectors, and every error go through `resolve_number`, so results and messages match.
        """
        getters: list[Callable[[Any], Any]] = []
        run: list[str] = []
        for step in self.steps:
            if isinstance(step, Attr):
                run.append(step.name)
                continue
            if run:
                getters.append(operator.attrgetter(".".join(run)))
                run = []
            if isinstance(step, Match):
                return self.resolve_number
            getters.append(operator.itemgetter(step.index))
        if run:
            getters.append(operator.attrgetter(".".join(run)))
        slow = self.resolve_number

        def get(message: Any) -> float:
            if type(message) is dict:
                return slow(message)
            try:
                value = message
                for g in getters:
                    value = g(value)
            except (AttributeError, IndexError, KeyError, TypeError):
                return slow(message)
            if type(value) is float or type(value) is int:
                return float(value)
            return slow(message)

        return get

    def resolve(self, message: Any) -> Any:
        """The value at this path; raises FieldPathError naming the step that does not exist."""
        parent: Any = None
        current = message
        i = 0
        steps = self.steps
        while i < len(steps):
            step = steps[i]
            if isinstance(step, Attr):
                parent = current
                current, used = _attribute(current, steps, i, self.text)
                i += used
                continue
            if isinstance(step, Index):
                current = _element(current, step.index, self.text)
            else:
                current = _matched(parent, current, step, self.text)
            i += 1
        return current

    def resolve_number(self, message: Any) -> float:
        value = self.resolve(message)
        if type(value) in (float, int, bool) or isinstance(value, Real | np.number):
            return float(value)
        kind = (
            "a list"
            if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str)
            else type(value).__name__
        )
        raise FieldPathError(f"field '{self.text}' is {kind}, not a number")


_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\[\]]+\])*)$")
_BRACKET = re.compile(r"\[([^\[\]]+)\]")


def parse_field_path(text: str) -> FieldPath:
    """Parse once; resolving a parsed path per message is then a few attribute look-ups."""
    if not text or text.strip() != text:
        raise FieldPathSyntaxError(f"empty or padded field path {text!r}")
    steps: list[Step] = []
    for segment in text.split("."):
        m = _SEGMENT.match(segment)
        if m is None:
            raise FieldPathSyntaxError(f"bad segment {segment!r} in field path {text!r}")
        steps.append(Attr(m.group(1)))
        for inner in _BRACKET.findall(m.group(2)):
            if "=" in inner:
                key, _, value = inner.partition("=")
                if not key or not value:
                    raise FieldPathSyntaxError(f"bad selector [{inner}] in field path {text!r}")
                steps.append(Match(key.strip(), value.strip()))
            elif re.fullmatch(r"-?\d+", inner.strip()):
                steps.append(Index(int(inner)))
            else:
                raise FieldPathSyntaxError(f"bad selector [{inner}] in field path {text!r} (use [3] or [name=...])")
    return FieldPath(text, tuple(steps))


_MISSING = object()


def _attribute(obj: Any, steps: tuple[Step, ...], i: int, text: str) -> tuple[Any, int]:
    name = steps[i].name  # type: ignore[union-attr]
    if type(obj) is not dict and not name.startswith("_"):
        value = getattr(obj, name, _MISSING)  # decoded ROS 2 / protobuf messages: one attribute look-up
        if value is not _MISSING:
            return value, 1
    if isinstance(obj, Mapping):
        if name in obj:
            return obj[name], 1
        # Keys with dots (LeRobot's `observation.state`): take the longest run of following names that is a key.
        joined = name
        for j in range(i + 1, len(steps)):
            nxt = steps[j]
            if not isinstance(nxt, Attr):
                break
            joined = f"{joined}.{nxt.name}"
            if joined in obj:
                return obj[joined], j - i + 1
        raise FieldPathError(f"field '{text}': no '{name}' (has: {', '.join(map(str, obj))})")
    have = ", ".join(_field_names(obj))
    raise FieldPathError(f"field '{text}': no '{name}'" + (f" (has: {have})" if have else ""))


def _field_names(obj: Any) -> list[str]:
    """The fields a decoded message has, for the error message (ROS 2 namespaces, protobuf, plain objects)."""
    if hasattr(obj, "DESCRIPTOR"):
        return [f.name for f in obj.DESCRIPTOR.fields]
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return [s for s in slots if not s.startswith("_")]
    if hasattr(obj, "__dict__"):
        return [k for k in vars(obj) if not k.startswith("_")]
    return []


def _element(seq: Any, index: int, text: str) -> Any:
    try:
        return seq[index]
    except (IndexError, KeyError):
        raise FieldPathError(f"field '{text}': index {index} out of range (length {len(seq)})") from None
    except TypeError:
        raise FieldPathError(f"field '{text}': {type(seq).__name__} cannot be indexed") from None


def _matched(parent: Any, seq: Any, step: Match, text: str) -> Any:
    try:
        keys = parent[step.sibling] if isinstance(parent, Mapping) else getattr(parent, step.sibling)
    except (KeyError, AttributeError):
        raise FieldPathError(f"field '{text}': no sibling list '{step.sibling}' to select by") from None
    keys = list(keys)
    try:
        pos = keys.index(step.value)
    except ValueError:
        raise FieldPathError(
            f"field '{text}': {step.sibling} {step.value!r} not in the message's {step.sibling} list {keys}"
        ) from None
    if pos >= len(seq):
        raise FieldPathError(f"field '{text}': {step.sibling} {step.value!r} has no value (list length {len(seq)})")
    return seq[pos]
