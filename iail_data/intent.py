"""The structured intent of a trajectory: what it achieved, independent of which robot achieved it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

# The team world's five task phases (the paper's Table 4), the monitoring world's phase, and two non-tasks.
PHASES = ("monitoring", "picking", "prepare_handover", "complete_handover", "delivery")
NO_OUTCOME = "none"  # executed, achieved nothing
INVALID = "invalid"  # collision, left the workspace, dropped an item
NON_TASK_PHASES = (NO_OUTCOME, INVALID)

INTENT_METADATA_KEY = "intent"  # where an episode's intent lives in its metadata record


@dataclass(frozen=True)
class ItemRef:
    """One physical item: its instance id, its class, and the attributes that tell instances of a class apart."""

    instance: str  # "yellow_tape"
    item_class: str  # "tape"
    attributes: dict[str, str] = field(default_factory=dict)  # {"colour": "yellow", "material": "plastic"}

    def to_dict(self) -> dict[str, Any]:
        return {"instance": self.instance, "class": self.item_class, "attributes": dict(self.attributes)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ItemRef:
        return cls(instance=data["instance"], item_class=data["class"], attributes=dict(data.get("attributes", {})))


@dataclass(frozen=True)
class Intent:
    """phase + what it acted on + where. `target` names a monitored thing that is not an item (the red box)."""

    phase: str
    place: str | None = None
    item: ItemRef | None = None
    target: str | None = None

    @property
    def is_task(self) -> bool:
        return self.phase not in NON_TASK_PHASES

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"phase": self.phase}
        if self.place is not None:
            out["place"] = self.place
        if self.item is not None:
            out["item"] = self.item.to_dict()
        if self.target is not None:
            out["target"] = self.target
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Intent:
        item = data.get("item")
        return cls(
            phase=data["phase"],
            place=data.get("place"),
            item=ItemRef.from_dict(item) if item else None,
            target=data.get("target"),
        )

    def key(self) -> str:
        """A compact identity for counting and grouping: `picking:yellow_tape@I3`, `monitoring:M2`."""
        what = self.item.instance if self.item else (self.target or "")
        parts = [self.phase, what] if what else [self.phase]
        key = ":".join(parts)
        return f"{key}@{self.place}" if self.place else key
