"""A team demonstration: the demonstrator team's five steps, each executed on the world state the last one left."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from iail_data.episode import Episode
from iail_data.intent import Intent
from iail_data.sim.state import WorldState
from iail_data.sim.world import Execution

if TYPE_CHECKING:
    from iail_data.sim.team_world import TeamWorld

DEMO_TRIES = 6


@dataclass
class DemoStep:
    """One step of a team demonstration: who acted, what it meant, its episode, and what executing it did."""

    robot: str
    intent: Intent
    episode: Episode
    execution: Execution
    before: WorldState


def team_demonstration(world: TeamWorld, scenario: Any, rng: np.random.Generator) -> list[DemoStep]:
    """Monitor the user, pick the item from the fixed area, prepare and complete the handover, deliver it."""
    ws = world.scenario_state(scenario, rng, "demonstrator")
    ref = world.catalogue.get(scenario.demo_item).ref()
    monitor, picker, carrier = world.file.teams["demonstrator"]
    demo_area = next(n for n, a in world.item_areas.items() if a.count is None)
    plan = [
        (monitor, Intent(phase="monitoring", place=scenario.user_location)),
        (picker, Intent(phase="picking", place=demo_area, item=ref)),
        (carrier, Intent(phase="prepare_handover", item=ref)),
        (picker, Intent(phase="complete_handover", item=ref)),
        (carrier, Intent(phase="delivery", place=scenario.destination, item=ref)),
    ]
    steps = []
    for robot, intent in plan:
        # A demonstrator records a step again when it went wrong (a bumped table), as a person would.
        for _ in range(DEMO_TRIES):
            episode, execution = world.expert_episode(robot, ws, rng, intent)
            if execution.intent.to_dict() == intent.to_dict():
                break
        steps.append(DemoStep(robot, intent, episode, execution, ws))
        ws = execution.world_state
    return steps
