"""World files (`datasets/worlds/<name>.yaml`): their schema and the cross-checks against specs and the catalogue."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from iail_data.errors import IailError
from iail_data.paths import descriptions_dir
from iail_data.robot_spec import RobotSpec, RobotSpecError, get_robot_spec
from iail_data.sim.embodiments import EMBODIMENTS
from iail_data.sim.items import ItemCatalogue, ItemCatalogueError, load_item_catalogue
from iail_data.yaml_model import load_yaml_model

WORLD_KINDS = ("team", "monitoring", "picking")


class WorldFileError(IailError):
    """A world file is missing, malformed, or names a robot, area or item that does not exist."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class NoiseLevels(_Strict):
    """Multipliers on every sensor model's and embodiment's own noise (0 turns it off)."""

    sensor: float = Field(1.0, ge=0)
    actuator: float = Field(1.0, ge=0)
    actuator_std: float = Field(0.03, ge=0)  # fraction of each command's limit


class Driver(_Strict):
    """How a robot's low-level driver executes a planned action sequence (a candidate, a replayed demonstration).

    `tracking_gain` 0 sends the plan as it is, open loop, so actuator noise accumulates over the horizon. Above 0 the
    driver tracks the states the plan reaches without noise, closing that fraction of the error it senses each step,
    as a real robot's trajectory controller does. Closed-loop experts are not affected: they correct by themselves.
    """

    tracking_gain: float = Field(0.0, ge=0, le=1)


class Sight(_Strict):
    """The camera used to watch a place or target: how far, how wide, and how high above the robot's base."""

    range: float = Field(gt=0)
    fov: float = Field(gt=0, le=3.2)  # half-angle, radians
    height: float = 0.0  # above the base; a drone's camera is at its own z, a biped's at its height + this
    pitch: float = 0.0  # fixed downward tilt (radians); a head camera adds its head_pitch state
    vfov: float = Field(0.45, gt=0, le=1.6)  # vertical half-angle


class Task(_Strict):
    """One line of a robot's expert repertoire: what its scripted controllers demonstrate, and how often."""

    phase: str
    places: list[str] = Field(default_factory=list)
    targets: list[str] = Field(default_factory=list)
    weights: list[float] | None = None
    share: float = Field(1.0, gt=0)  # relative frequency of this line among the robot's tasks


class RobotEntry(_Strict):
    embodiment: str
    params: dict[str, Any] = Field(default_factory=dict)
    camera: dict[str, Any] = Field(default_factory=dict)
    sight: Sight | None = None
    base: list[float] | None = Field(None, min_length=4, max_length=4)  # x, y, z, yaw of a fixed base
    workspace: list[float] | None = Field(None, min_length=4, max_length=4)  # x0, y0, x1, y1
    radius: float = Field(0.25, ge=0)
    home: dict[str, list[float]] = Field(default_factory=dict)
    carrier: Literal["basket", "hand"] | None = None
    basket_height: float = 0.5
    handover_spot: list[float] | None = Field(None, min_length=2, max_length=2)
    sees: list[str] = Field(default_factory=list)
    tasks: list[Task] = Field(default_factory=list)
    items: list[str] = Field(default_factory=list)


class Area(_Strict):
    kind: Literal["monitoring", "items", "delivery"]
    position: list[float] | None = Field(None, min_length=2, max_length=3)
    radius: float = Field(0.4, gt=0)
    surface: str = ""
    slots: list[list[float]] = Field(default_factory=list)
    items: list[str] = Field(default_factory=list)
    count: int | None = Field(None, ge=0)  # items drawn per scenario from `items`; None: all of them, fixed
    jitter: float = Field(0.01, ge=0)


class Obstacle(_Strict):
    name: str
    rect: list[float] = Field(min_length=4, max_length=4)
    z: list[float] = Field(default_factory=lambda: [0.0, 0.75], min_length=2, max_length=2)
    water: bool = False


class Target(_Strict):
    position: list[float] = Field(min_length=3, max_length=3)
    size: float = Field(0.15, gt=0)


class PickingTable(_Strict):
    """Where items lie in each UR5's base frame, and what counts as a grasp."""

    x: list[float] = Field(min_length=2, max_length=2)
    y: list[float] = Field(min_length=2, max_length=2)
    surface_z: float = 0.0
    grasp_height: float = 0.04
    items_per_episode: int = Field(4, gt=0)
    min_separation: float = Field(0.1, ge=0)


class WorldFile(_Strict):
    name: str
    kind: Literal["team", "monitoring", "picking"]
    description: str = ""
    floor: list[float] = Field(default_factory=lambda: [0.0, 0.0, 8.0, 6.0], min_length=4, max_length=4)
    ceiling: float = 3.0
    noise: NoiseLevels = Field(default_factory=NoiseLevels)
    driver: Driver = Field(default_factory=Driver)
    robots: dict[str, RobotEntry]
    areas: dict[str, Area] = Field(default_factory=dict)
    obstacles: list[Obstacle] = Field(default_factory=list)
    targets: dict[str, Target] = Field(default_factory=dict)
    table: PickingTable | None = None
    teams: dict[str, list[str]] = Field(default_factory=dict)
    hold_frames: int = Field(5, gt=0)  # frames a target/place must stay in view at the end to count as monitored


def worlds_dir() -> Path:
    return descriptions_dir() / "worlds"


def world_path(name: str) -> Path:
    path = worlds_dir() / f"{name}.yaml"
    if not path.exists():
        raise WorldFileError(f"unknown world {name!r} (known: {', '.join(WORLD_KINDS)})")
    return path


def load_world_file(path: Path | str) -> tuple[WorldFile, dict[str, RobotSpec], ItemCatalogue]:
    """Parse and cross-check one world file; every problem is one line naming the file, the field and the value."""
    path = Path(path)
    world = load_yaml_model(path, WorldFile, WorldFileError, "world")
    try:
        catalogue = load_item_catalogue()
        specs = _check_references(path, world, catalogue)
    except (RobotSpecError, ItemCatalogueError) as exc:
        raise WorldFileError(str(exc)) from None
    return world, specs, catalogue


def _check_references(path: Path, world: WorldFile, catalogue: ItemCatalogue) -> dict[str, RobotSpec]:
    specs: dict[str, RobotSpec] = {}
    areas = set(world.areas)
    targets = set(world.targets)
    for name, entry in world.robots.items():
        where = f"{path}: robots.{name}"
        try:
            spec = get_robot_spec(name)
        except RobotSpecError:
            raise WorldFileError(f"{where}: unknown robot {name!r} (no datasets/robots/{name}.yaml)") from None
        if spec.world != world.name:
            raise WorldFileError(f"{where}: robot spec says world {spec.world!r}, this file is world {world.name!r}")
        cls = EMBODIMENTS.get(entry.embodiment)
        if cls is None:
            raise WorldFileError(f"{where}.embodiment: unknown embodiment {entry.embodiment!r}")
        if tuple(spec.state.names) != cls.state_names:
            raise WorldFileError(
                f"{where}: spec state {spec.state.names} does not match {entry.embodiment} "
                f"state {list(cls.state_names)}"
            )
        if tuple(spec.action.names) != cls.action_names:
            raise WorldFileError(
                f"{where}: spec action {spec.action.names} does not match {entry.embodiment} "
                f"action {list(cls.action_names)}"
            )
        for key in entry.home:
            if key not in cls.state_names:
                raise WorldFileError(f"{where}.home: {key!r} is not a state of {entry.embodiment}")
        for area in entry.sees:
            if area not in areas:
                raise WorldFileError(f"{where}.sees: unknown area {area!r} (known: {', '.join(sorted(areas))})")
        for i, task in enumerate(entry.tasks):
            for place in task.places:
                if place not in areas:
                    raise WorldFileError(f"{where}.tasks[{i}].places: unknown area {place!r}")
            for target in task.targets:
                if target not in targets:
                    raise WorldFileError(f"{where}.tasks[{i}].targets: unknown target {target!r}")
        for item in entry.items:
            catalogue.get(item, f"{where}.items")
        specs[name] = spec
    for name, area in world.areas.items():
        for item in area.items:
            catalogue.get(item, f"{path}: areas.{name}.items")
    for team, members in world.teams.items():
        for member in members:
            if member not in world.robots:
                raise WorldFileError(f"{path}: teams.{team}: unknown robot {member!r}")
    return specs
