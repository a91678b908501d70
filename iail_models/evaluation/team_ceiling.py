"""The team task's expert-plan ceiling: the task success a perfect imitator would reach in this world. Every step goes
to the robot the learner team's expert chain gives it (`learner_chain`), and that robot executes its own expert's
motion, planned by the closed-loop expert without noise from the world as it actually is at that step, then
executed through the robot's driver under the world's noise (how imitation executes a chosen candidate: `World.execute`,
open loop or tracking the plan, as the world file's `driver` says), step after step.

So this is Table 1's yardstick from the world's side: a step the expert's own plan loses is lost to the world's
execution, not to the models. It is not a strict bound (imitation may choose another robot, or a motion that happens
to withstand the noise better), but above it lies only what the experts themselves do not reach. With the open-loop
driver the team world lost mostly Pepper's picks (its hand must meet the item within the grasp radius after a drive
whose heading noise grows with distance) and Diablo's handover preparations: 82% over world seeds 0-2; the tracking
driver of the shipped world file reaches 98% (182 of 186 runs; 93% while three feasible scenarios had no chain past
the monitoring, see `categorise`). No models are involved: it costs a few seconds of simulation; Fig. 3D's
situations use the same runs (`chain_run`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_data.sim.scenarios import ChainStep, Scenario, learner_chain, learner_start, sample_scenarios
from iail_data.sim.state import DELIVERED, WorldState
from iail_data.sim.world import Execution, World
from iail_models.evaluation.protocols import stable_seed, step_result
from iail_models.imitation.calibration import acceptance_key

PLAN_TRIES = 8  # expert draws per step (`learner_chain` finds the chain with 2; a ceiling may look further)


@dataclass(frozen=True)
class TeamCeiling:
    runs: int  # feasible scenarios x runs per scenario
    succeeded: int  # runs that delivered an item of the demonstrated class to the destination
    runs_per_scenario: int
    # "phase by robot" -> runs in which that chain step did not achieve its intent (a run may lose several)
    lost_steps: dict[str, int] = field(default_factory=dict)

    @property
    def rate(self) -> float | None:
        return self.succeeded / self.runs if self.runs else None

    def to_dict(self) -> dict:
        return {**asdict(self), "rate": self.rate}


def expert_plan_ceiling(world: World, scenarios: int, world_seed: int, runs_per_scenario: int = 3) -> TeamCeiling:
    """Each feasible scenario among `sample_scenarios(world, scenarios, world_seed)` run `runs_per_scenario` times
    (`chain_run`), each run under its own execution noise."""
    if runs_per_scenario < 1:
        raise IailError(f"expert-plan ceiling: runs per scenario must be >= 1 (got {runs_per_scenario})")
    runs = succeeded = 0
    lost: Counter[str] = Counter()
    # The seed labels date from when the driver was open loop; kept, so that runs stay comparable across versions.
    for scenario in sample_scenarios(world, scenarios, world_seed):
        chain = learner_chain(world, scenario)
        for run in range(runs_per_scenario if chain else 0):
            noise = np.random.default_rng(stable_seed("open-loop ceiling", world_seed, scenario.id, run))
            delivered, missed = chain_run(world, scenario, chain, noise, (scenario.id, run))
            runs += 1
            succeeded += delivered
            lost.update(missed)
    return TeamCeiling(runs, succeeded, runs_per_scenario, dict(sorted(lost.items())))


def chain_run(
    world: World, scenario: Scenario, chain: list[ChainStep], noise: np.random.Generator, plan_key: tuple
) -> tuple[bool, list[str]]:
    """One run of the perfect imitator through `chain` (the scenario's `learner_chain`) under `noise`, the experts
    drawing their routes from `plan_key`: whether it delivered (Table 1's success: an item of the demonstrated class
    at the destination) and the steps it lost ("phase by robot"). A lost step leaves the world as it left it and the
    chain goes on, as the team protocol does."""
    planner = world.with_noise(sensor=0.0, actuator=0.0)
    ws = learner_start(world, scenario)
    lost = []
    for k, step in enumerate(chain):
        plan_seed = stable_seed("open-loop plan", *plan_key, k)
        execution = expert_step(world, planner, step.robot, ws, step.intent, plan_seed, noise)
        if execution is None or step_result(step.intent, execution.intent) != "imitated":
            lost.append(f"{step.phase} by {step.robot}")
        if execution is not None:  # else from where the world now is, the expert finds no motion that does it
            ws = execution.world_state
    wanted = world.catalogue.get(scenario.demo_item).item_class
    return _delivered(world, ws, scenario.destination, wanted), lost


def expert_step(
    world: World,
    planner: World,
    robot: str,
    ws: WorldState,
    intent: Intent,
    plan_seed: int,
    noise: np.random.Generator,
) -> Execution | None:
    """`robot`'s own expert motion for `intent`, planned in `planner` (the world without noise) from `ws`, executed in
    `world` through the robot's driver under `noise`, as imitation executes a chosen candidate; None when the expert
    finds no plan."""
    plan = expert_plan(planner, robot, ws, intent, plan_seed)
    return None if plan is None else world.execute(robot, ws, plan, noise)


def expert_plan(planner: World, robot: str, ws: WorldState, intent: Intent, seed: int) -> np.ndarray | None:
    """The expert's actions for `intent` from `ws` that achieve it in `planner` (a world without noise): the expert
    draws its route at random, so a few tries; None when none does or the expert cannot start."""
    for k in range(PLAN_TRIES):
        try:
            episode, execution = planner.expert_episode(robot, ws, np.random.default_rng([seed, k]), intent)
        except IailError:
            return None
        if execution.intent.is_task and acceptance_key(execution.intent) == acceptance_key(intent):
            return episode.action
    return None


def _delivered(world: World, ws: WorldState, destination: str, item_class: str) -> bool:
    return any(
        it.status == DELIVERED and it.place == destination and world.catalogue.get(it.instance).item_class == item_class
        for it in ws.items
    )
