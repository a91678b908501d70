"""World state: where every present robot is and where every item is (placed, held, carried, delivered)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

PLACED, HELD, CARRIED, DELIVERED = "placed", "held", "carried", "delivered"


@dataclass(frozen=True)
class ItemState:
    """One physical item. `holder` is 'robot' or 'robot:hand' while held or carried; `place` is where it lies."""

    uid: str  # "I3/2": area and slot, unique even when two areas hold copies of one instance
    instance: str
    place: str  # the area it lies in, or the delivery area once delivered
    position: tuple[float, float, float]  # world frame (picking world: the owning arm's base frame)
    yaw: float = 0.0
    status: str = PLACED
    holder: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "uid": self.uid,
            "instance": self.instance,
            "place": self.place,
            "position": list(self.position),
            "yaw": self.yaw,
            "status": self.status,
            "holder": self.holder,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ItemState:
        return cls(
            d["uid"],
            d["instance"],
            d["place"],
            tuple(d["position"]),
            d.get("yaw", 0.0),
            d.get("status", PLACED),
            d.get("holder"),
        )


@dataclass(frozen=True)
class WorldState:
    """Immutable: every change returns a new state, so an evaluator can execute from one state many times."""

    robots: dict[str, np.ndarray]
    items: tuple[ItemState, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    def robot_state(self, robot: str) -> np.ndarray:
        return np.array(self.robots[robot], dtype=float)

    def with_robot(self, robot: str, state: np.ndarray) -> WorldState:
        robots = dict(self.robots)
        robots[robot] = np.array(state, dtype=float)
        return replace(self, robots=robots)

    def with_item(self, item: ItemState) -> WorldState:
        return replace(self, items=tuple(item if it.uid == item.uid else it for it in self.items))

    def without_robot(self, robot: str) -> WorldState:
        return replace(self, robots={k: v for k, v in self.robots.items() if k != robot})

    def item(self, uid: str) -> ItemState:
        for it in self.items:
            if it.uid == uid:
                return it
        raise KeyError(uid)

    def items_at(self, place: str) -> list[ItemState]:
        return [it for it in self.items if it.place == place and it.status == PLACED]

    def held_by(self, holder_prefix: str) -> ItemState | None:
        for it in self.items:
            if it.holder is not None and (it.holder == holder_prefix or it.holder.startswith(holder_prefix + ":")):
                if it.status in (HELD, CARRIED):
                    return it
        return None

    def to_dict(self) -> dict[str, Any]:
        return {
            "robots": {k: [float(x) for x in v] for k, v in self.robots.items()},
            "items": [it.to_dict() for it in self.items],
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldState:
        return cls(
            robots={k: np.asarray(v, dtype=float) for k, v in d["robots"].items()},
            items=tuple(ItemState.from_dict(x) for x in d.get("items", [])),
            info=dict(d.get("info", {})),
        )
