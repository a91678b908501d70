"""Team-world evaluation scenarios (the paper's 30): sampled, saved as JSON, categorised by executing experts."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_data.sim.state import PLACED, WorldState
from iail_data.sim.team_demo import DemoStep
from iail_data.sim.team_world import TeamWorld, scenario_world_state
from iail_data.sim.world import Execution, SimError, World

SAME_ITEM, SAME_CLASS, INFEASIBLE = "same_item", "same_class", "infeasible"
CATEGORIES = (SAME_ITEM, SAME_CLASS, INFEASIBLE)
SCENARIO_FORMAT = "iail-sim-scenarios/1"
# Route draws per chain step before an expert counts as unable to do it. An expert draws its route at random, and
# from some worlds (Diablo preparing a handover from the user's place) few routes work: at 2 draws world seed 0's
# s021 had no chain past the monitoring, yet the trained imitators ran one there in 5 of 6 runs. At 16 the team
# protocol's 30 scenarios keep their categories and s021 gets its chain.
CHAIN_TRIES = 16


class ScenarioError(IailError):
    """A scenario file is missing, malformed, or does not fit the world."""


@dataclass(frozen=True)
class Scenario:
    """One evaluation case: the demonstration's user location, item and destination, and the learners' side."""

    id: str
    seed: int
    user_location: str
    demo_item: str
    destination: str
    items: dict[str, list[str]]  # area -> instances, slot order
    removed: str | None = None  # the learner removed from the team, if any
    category: str = ""  # computed: same_item | same_class | infeasible
    deliverable: list[str] = field(default_factory=list)  # same-class items the learners can deliver (executed)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        return cls(
            id=str(d["id"]),
            seed=int(d["seed"]),
            user_location=d["user_location"],
            demo_item=d["demo_item"],
            destination=d["destination"],
            items={k: list(v) for k, v in d["items"].items()},
            removed=d.get("removed"),
            category=d.get("category", ""),
            deliverable=list(d.get("deliverable", [])),
        )


def _require_team(world: World) -> TeamWorld:
    if not isinstance(world, TeamWorld):
        raise SimError(f"scenarios exist for the team world only, not {world.name!r}")
    return world


def _noise_free(world: TeamWorld, key: tuple, compute: Callable[[], list]) -> list:
    """`compute()`, once per world file: for answers found by running experts noise-free, which are the same for
    every noise level and driver of the world (`TeamWorld.noise_free_memo`). An evaluation asks for the same 30
    scenarios and their chains a dozen times (each protocol, each ablation variant)."""
    memo = world.noise_free_memo
    if key not in memo:
        memo[key] = compute()
    return list(memo[key])


def sample_scenarios(world: World, count: int, seed: int) -> list[Scenario]:
    """`count` scenarios with the paper's variations, each categorised by executing the learner team's experts."""
    world = _require_team(world)
    return _noise_free(world, ("scenarios", count, seed), lambda: _sample_scenarios(world, count, seed))


def _sample_scenarios(world: TeamWorld, count: int, seed: int) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    learners = world.file.teams["learner"]
    removed_at = set(rng.choice(count, size=count // 3, replace=False).tolist()) if count >= 3 else set()
    monitors = [a for a, area in world.file.areas.items() if area.kind == "monitoring"]
    out = []
    for k in range(count):
        sub_seed = int(rng.integers(2**31))
        items = {}
        for name, area in world.item_areas.items():
            if area.count is None:
                items[name] = list(rng.permutation(area.items))
            else:
                items[name] = list(rng.choice(area.items, size=area.count, replace=False))
        demo_area = next(n for n, a in world.item_areas.items() if a.count is None)
        scenario = Scenario(
            id=f"s{k:03d}",
            seed=sub_seed,
            user_location=str(rng.choice(monitors)),
            demo_item=str(rng.choice(items[demo_area])),
            destination=str(rng.choice(list(world.deliveries))),
            items={a: [str(x) for x in v] for a, v in items.items()},
            removed=str(rng.choice(learners)) if k in removed_at else None,
        )
        out.append(categorise(world, scenario))
    return out


def learner_start(world: World, scenario: Scenario) -> WorldState:
    """The world the learner team starts a scenario in: its robots where the scenario's own seed puts them, its items.
    Feasibility is judged from this world, and the scenario is imitated from it, so a category holds for both."""
    return scenario_world_state(_require_team(world), scenario, np.random.default_rng(scenario.seed), "learner")


def categorise(world: World, scenario: Scenario) -> Scenario:
    """The scenario with its category and deliverable items, found by running the learners' experts noise-free."""
    world = _require_team(world).with_noise(sensor=0.0, actuator=0.0)
    ws = learner_start(world, scenario)
    demo_class = world.catalogue.get(scenario.demo_item).item_class
    # Only same-class items decide the category; each is checked by executing a whole pick-to-delivery chain.
    candidates = [
        it
        for it in ws.items
        if it.status == PLACED
        and world.catalogue.get(it.instance).item_class == demo_class
        and world.item_areas[it.place].count is not None
    ]
    # The task starts with the monitoring, so an item counts as deliverable only from a world the team's monitoring
    # leaves (Diablo prepares a handover from the user's place, not from home): the same worlds `learner_chain` starts
    # its deliveries from, so that every feasible scenario has a chain the learners' experts can run to the end.
    after = [left for _, left in _monitorings(world, ws, scenario)]
    deliverable = sorted(
        {
            it.instance
            for it in candidates
            if any(_deliverable(world, w, it.uid, scenario.destination, scenario.seed) for w in after)
        }
    )
    if scenario.demo_item in deliverable:
        category = SAME_ITEM
    elif any(world.catalogue.get(i).item_class == demo_class for i in deliverable):
        category = SAME_CLASS
    else:
        category = INFEASIBLE
    return Scenario(**{**scenario.to_dict(), "category": category, "deliverable": deliverable})


def _try(world: TeamWorld, robot: str, ws: WorldState, intent: Intent, seed: int) -> Execution | None:
    """The expert's execution when one of a few tries achieves the intent; None when none does or it cannot try."""
    for k in range(CHAIN_TRIES):
        try:
            _, execution = world.expert_episode(robot, ws, np.random.default_rng([seed, k]), intent)
        except SimError:
            return None
        if execution.intent.to_dict() == intent.to_dict():
            return execution
    return None


@dataclass(frozen=True)
class ChainStep:
    """One step of a chain the learner team's experts can run: who does what, from which world state."""

    phase: str
    robot: str
    intent: Intent
    before: WorldState


def _delivery_chain(world: TeamWorld, ws: WorldState, uid: str, destination: str, seed: int) -> list[ChainStep] | None:
    """A chain of expert steps in `ws` that picks this item and gets it to the destination (the picker delivering
    it, or a handover to a basket robot that does), or None when there is none."""
    item = ws.item(uid)
    ref = world.catalogue.get(item.instance).ref()

    def step(robot: str, before: WorldState, intent: Intent) -> tuple[ChainStep, WorldState] | None:
        done = _try(world, robot, before, intent, seed)
        return None if done is None else (ChainStep(intent.phase, robot, intent, before), done.world_state)

    for picker in ws.robots:
        if not world.hands[picker]:
            continue
        picked = step(picker, ws, Intent(phase="picking", place=item.place, item=ref))
        if picked is None:
            continue
        after = picked[1]
        delivered = step(picker, after, Intent(phase="delivery", place=destination, item=ref))
        if delivered:
            return [picked[0], delivered[0]]
        for carrier in world.basket_robots:
            if carrier not in after.robots:
                continue
            prepared = step(carrier, after, Intent(phase="prepare_handover", item=ref))
            if prepared is None:
                continue
            handed = step(picker, prepared[1], Intent(phase="complete_handover", item=ref))
            if handed is None:
                continue
            delivered = step(carrier, handed[1], Intent(phase="delivery", place=destination, item=ref))
            if delivered:
                return [picked[0], prepared[0], handed[0], delivered[0]]
    return None


def _deliverable(world: TeamWorld, ws: WorldState, uid: str, destination: str, seed: int) -> bool:
    """Can the team in `ws` pick this item and get it to the destination, by any chain of expert steps?"""
    return _delivery_chain(world, ws, uid, destination, seed) is not None


def learner_chain(world: World, scenario: Scenario) -> list[ChainStep]:
    """What the learner team's experts can do with a feasible scenario, step by step from the scenario's start:
    monitor the user's location, then pick the demonstrated item (or, when it cannot be delivered, a deliverable
    item of its class) and deliver it, with or without a handover. Empty for an infeasible scenario. Each step's
    `before` is the world its expert starts from, so any step can be imitated on its own with the chain intact."""
    world = _require_team(world).with_noise(sensor=0.0, actuator=0.0)
    if scenario.category == INFEASIBLE or not scenario.deliverable:
        return []
    key = ("learner chain", json.dumps(scenario.to_dict(), sort_keys=True))
    return _noise_free(world, key, lambda: _learner_chain(world, scenario))


def _learner_chain(world: TeamWorld, scenario: Scenario) -> list[ChainStep]:
    ws = learner_start(world, scenario)
    wanted = scenario.demo_item if scenario.demo_item in scenario.deliverable else scenario.deliverable[0]
    uids = [
        it.uid
        for it in ws.items
        if it.instance == wanted and it.status == PLACED and world.item_areas[it.place].count is not None
    ]
    # The rest of the chain starts where the monitoring left the team; of the robots that can monitor, the first
    # whose monitoring leaves a delivery possible (`categorise` judged the scenario from the same worlds).
    for monitoring, after in _monitorings(world, ws, scenario):
        for uid in uids:
            chain = _delivery_chain(world, after, uid, scenario.destination, scenario.seed)
            if chain:
                return ([monitoring] if monitoring else []) + chain
    return []


def _monitorings(world: TeamWorld, ws: WorldState, scenario: Scenario) -> list[tuple[ChainStep | None, WorldState]]:
    """Each way the learner team can begin the task: a robot that can watch the user's location, in team order, with
    its monitoring step and the world that step leaves; when none can, no step and the scenario's start."""
    watch = Intent(phase="monitoring", place=scenario.user_location)
    out = []
    for robot in ws.robots:
        watched = _try(world, robot, ws, watch, scenario.seed)
        if watched is not None:
            out.append((ChainStep("monitoring", robot, watch, ws), watched.world_state))
    return out or [(None, ws)]


def demonstration(world: World, scenario: Scenario, rng: np.random.Generator) -> list[DemoStep]:
    """The demonstrator team's five steps for a scenario (see `TeamWorld.demonstration`)."""
    return _require_team(world).demonstration(scenario, rng)


def save_scenarios(scenarios: list[Scenario], path: Path | str, world: str = "team") -> Path:
    """Write scenarios as one JSON document, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"format": SCENARIO_FORMAT, "world": world, "scenarios": [s.to_dict() for s in scenarios]}
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh, indent=2, sort_keys=True)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_scenarios(path: Path | str) -> list[Scenario]:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != SCENARIO_FORMAT:
        raise ScenarioError(f"{path}: field 'format': expected {SCENARIO_FORMAT!r}")
    try:
        return [Scenario.from_dict(s) for s in doc["scenarios"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{path}: field 'scenarios': malformed scenario ({exc})") from None
