"""Which worlds exist and how to build one by name from its world file."""

from __future__ import annotations

from iail_data.sim.monitoring_world import MonitoringWorld
from iail_data.sim.picking_world import PickingWorld
from iail_data.sim.team_world import TeamWorld
from iail_data.sim.world import World
from iail_data.sim.world_file import WORLD_KINDS, load_world_file, world_path, worlds_dir


def list_worlds() -> list[str]:
    """The shipped worlds that have a world file (team, monitoring, picking)."""
    return [k for k in WORLD_KINDS if (worlds_dir() / f"{k}.yaml").exists()]


def load_world(name: str) -> World:
    """The world `name` (team | monitoring | picking) built from datasets/worlds/<name>.yaml."""
    return load_world_from(world_path(name))


def load_world_from(path) -> World:
    """A world from any world file (a user's own variant of a shipped one)."""
    file, specs, catalogue = load_world_file(path)
    cls = {"monitoring": MonitoringWorld, "picking": PickingWorld, "team": TeamWorld}[file.kind]
    return cls(file, specs, catalogue, path)
