"""Start states for team-world expert episodes: a repertoire task and a world that meets its preconditions."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from iail_data.intent import Intent
from iail_data.sim.state import CARRIED, HELD, PLACED, ItemState, WorldState

if TYPE_CHECKING:
    from iail_data.sim.team_world import TeamWorld


def put_in_hand(
    world: TeamWorld, ws: WorldState, robot: str, hand_name: str, uid: str, rng: np.random.Generator
) -> WorldState:
    """The world with an item already held (hand closed, at a carrying pose a little above the robot's home)."""
    state = ws.robot_state(robot)
    hand = next(h for h in world.hands[robot] if h.name == hand_name)
    state[hand.grip] = 1.0
    state[hand.holding] = 1.0
    p = world.hand_world(robot, hand, state)
    it = ws.item(uid)
    ws = ws.with_robot(robot, state)
    return ws.with_item(ItemState(it.uid, it.instance, it.place, tuple(p), it.yaw, HELD, f"{robot}:{hand_name}"))


def put_in_basket(world: TeamWorld, ws: WorldState, robot: str, uid: str) -> WorldState:
    state = ws.robot_state(robot)
    state[-1] = 1.0
    it = ws.item(uid)
    ws = ws.with_robot(robot, state)
    return ws.with_item(
        ItemState(it.uid, it.instance, it.place, tuple(world.basket_world(robot, state)), it.yaw, CARRIED, robot)
    )


def _random_item(ws: WorldState, rng: np.random.Generator, places: list[str]) -> ItemState:
    items = [it for it in ws.items if it.status == PLACED and it.place in places]
    return items[int(rng.integers(len(items)))]


def _arm_holding(world: TeamWorld, ws: WorldState, arm: str, rng: np.random.Generator) -> tuple[WorldState, ItemState]:
    area = world.entry(arm).sees[0]
    item = _random_item(ws, rng, [area])
    hand = world.hands[arm][int(rng.integers(len(world.hands[arm])))]
    return put_in_hand(world, ws, arm, hand.name, item.uid, rng), item


def _park_at_spot(world: TeamWorld, ws: WorldState, robot: str, arm: str, rng: np.random.Generator) -> WorldState:
    state = ws.robot_state(robot)
    state[:2] = np.asarray(world.entry(arm).handover_spot) + rng.uniform(-0.05, 0.05, 2)
    state[2] = rng.uniform(-np.pi, np.pi)
    return ws.with_robot(robot, state)


# Each robot other than the one acting (and any partner its task needs) is left out of an episode's world with this
# probability. The evaluation's worlds hold one team only (the learners, or the demonstrators, maybe minus one), and a
# robot's context reports whether the arms it hands over with are there (`_perceive_spots`): trained only on worlds
# with every robot present, Diablo saw an absent Dual-Arm for the first time in every team scenario (its generator's
# deliveries from the handover spot were nearly all collisions there, against 7% at the same poses in training).
ABSENT_RATE = 0.5


# A robot that monitors and also does other tasks (Diablo) starts one of those from where a monitoring episode left
# it with this probability, and from its home pose otherwise. In a team task it monitors first and then prepares the
# handover from the monitoring place; trained only from home poses, its prepare-handover candidates from there
# mostly achieved nothing (the team's chain prepared the handover 18% of the time where, started from where its own
# expert would stand, the same step succeeds 90%).
AFTER_MONITORING_RATE = 0.5

# A robot that picks and delivers with its own hand (Pepper) starts a delivery from where its expert's pick of the
# item ends with this probability, and with the item put in its hand at home otherwise. In a team task it delivers
# what it has just picked, from the table: trained only from home, its generator's samples delivered from there 5% of
# the time (37% from home; its expert 97-100% from either).
AFTER_PICKING_RATE = 0.5


def sample_team_task(world: TeamWorld, robot: str, rng: np.random.Generator) -> tuple[WorldState, Intent]:
    """A task line from the robot's repertoire (weighted by `share`), a world state where it can be done, and the
    robots that are not needed each left out with probability ABSENT_RATE."""
    ws, intent, needed = _task_and_world(world, robot, rng)
    absent = [r for r in world.robots if r != robot and r not in needed and rng.random() < ABSENT_RATE]
    for other in absent:
        ws = ws.without_robot(other)
    return ws, intent


def _task_and_world(world: TeamWorld, robot: str, rng: np.random.Generator) -> tuple[WorldState, Intent, set[str]]:
    """The task, its start world with every robot, and the other robots the task needs."""
    tasks = world.entry(robot).tasks
    shares = np.array([t.share for t in tasks], dtype=float)
    task = tasks[int(rng.choice(len(tasks), p=shares / shares.sum()))]
    ws = world.initial_state(rng)
    monitoring = next((t for t in tasks if t.phase == "monitoring"), None)
    if monitoring is not None and task.phase != "monitoring" and rng.random() < AFTER_MONITORING_RATE:
        ws = _after_monitoring(world, ws, robot, monitoring, rng)
    catalogue = world.catalogue
    match task.phase:
        case "monitoring":
            return ws, Intent(phase="monitoring", place=str(rng.choice(task.places))), set()
        case "picking":
            item = _random_item(ws, rng, task.places)
            return ws, Intent(phase="picking", place=item.place, item=catalogue.get(item.instance).ref()), set()
        case "prepare_handover":
            arm = world.arms[int(rng.integers(len(world.arms)))]
            ws, item = _arm_holding(world, ws, arm, rng)
            return ws, Intent(phase="prepare_handover", item=catalogue.get(item.instance).ref()), {arm}
        case "complete_handover":
            ws, item = _arm_holding(world, ws, robot, rng)
            partner = world.basket_robots[int(rng.integers(len(world.basket_robots)))]
            ws = _park_at_spot(world, ws, partner, robot, rng)
            return ws, Intent(phase="complete_handover", item=catalogue.get(item.instance).ref()), {partner}
        case "delivery":
            place = str(rng.choice(task.places))
            entry = world.entry(robot)
            if entry.carrier == "basket" and rng.random() < 0.5:
                ws = _park_at_spot(world, ws, robot, world.arms[int(rng.integers(len(world.arms)))], rng)
            if entry.carrier == "basket":
                item = _random_item(ws, rng, list(world.item_areas))
                ws = put_in_basket(world, ws, robot, item.uid)
            else:
                item = _random_item(ws, rng, entry.sees)
                picked = None
                if any(t.phase == "picking" for t in tasks) and rng.random() < AFTER_PICKING_RATE:
                    pick = Intent(phase="picking", place=item.place, item=catalogue.get(item.instance).ref())
                    picked = _where_expert_ends(world, ws, robot, pick, rng)  # the item in its hand
                if picked is None:
                    picked = put_in_hand(world, ws, robot, world.hands[robot][0].name, item.uid, rng)
                ws = picked
            return ws, Intent(phase="delivery", place=place, item=catalogue.get(item.instance).ref()), set()
    raise ValueError(f"{robot}: task phase {task.phase!r} has no start-state sampler")


def _after_monitoring(world: TeamWorld, ws: WorldState, robot: str, monitoring, rng: np.random.Generator) -> WorldState:
    """The world with the robot where its expert ends a monitoring episode from `ws` (monitoring moves nothing but
    the robot, so the next task's preconditions are set on top as usual); `ws` unchanged when that episode failed."""
    intent = Intent(phase="monitoring", place=str(rng.choice(monitoring.places)))
    end = _where_expert_ends(world, ws, robot, intent, rng)
    return ws if end is None else ws.with_robot(robot, end.robot_state(robot))


def _where_expert_ends(
    world: TeamWorld, ws: WorldState, robot: str, intent: Intent, rng: np.random.Generator
) -> WorldState | None:
    """The world after the robot's expert does `intent` from `ws`, or None when that episode failed."""
    _, execution = world.expert_episode(robot, ws, rng, intent)
    return execution.world_state if execution.intent.to_dict() == intent.to_dict() else None


def team_intents_in(world: TeamWorld, robot: str, ws: WorldState) -> list[tuple[Intent, float]]:
    """What the robot's repertoire allows from `ws`: each task line's share split over its concrete intents."""
    cat = world.catalogue
    entry = world.entry(robot)
    state = ws.robot_state(robot)
    out: list[tuple[Intent, float]] = []
    for task in entry.tasks:
        options: list[Intent] = []
        match task.phase:
            case "monitoring":
                options = [Intent(phase="monitoring", place=p) for p in task.places]
            case "picking":
                if any(state[h.holding] < 0.5 for h in world.hands[robot]):
                    options = [
                        Intent(phase="picking", place=it.place, item=cat.get(it.instance).ref())
                        for p in task.places
                        for it in ws.items_at(p)
                    ]
            case "prepare_handover":
                if state[-1] < 0.5:
                    held = [
                        it
                        for a in world.arms
                        if a in ws.robots
                        for h in world.hands[a]
                        if (it := ws.held_by(f"{a}:{h.name}")) is not None
                    ]
                    options = [Intent(phase="prepare_handover", item=cat.get(it.instance).ref()) for it in held]
            case "complete_handover":
                held = [it for h in world.hands[robot] if (it := ws.held_by(f"{robot}:{h.name}")) is not None]
                options = [Intent(phase="complete_handover", item=cat.get(it.instance).ref()) for it in held]
            case "delivery":
                carried = ws.held_by(robot) if entry.carrier == "basket" else ws.held_by(f"{robot}:hand")
                ref = cat.get(carried.instance).ref() if carried is not None else None
                options = [Intent(phase="delivery", place=p, item=ref) for p in task.places]
        out.extend((intent, task.share / len(options)) for intent in options)
    return out
