"""Fig. 3D with the trained models: each situation (`iail_data/sim/situations.py`) rolled out many times, and how
often the team did what the paper shows.

A situation is one fixed world, so its rate is the models' reliability there; the team protocol's 30 sampled
scenarios say how they do in general.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from iail_data.sim.scenarios import Scenario, demonstration, learner_chain
from iail_data.sim.situations import situation
from iail_data.sim.team_world import TeamWorld
from iail_models.evaluation.protocols import stable_seed
from iail_models.evaluation.team_ceiling import chain_run
from iail_models.imitation.imitator import Imitator
from iail_models.imitation.team import TeamRollout, imitate_scenario


def _achieved(step) -> str | None:
    return None if step.achieved is None else step.achieved.key()


def _at_destination(rollout: TeamRollout) -> list[str]:
    return [inst for inst, place in rollout.delivered if place == rollout.scenario.destination]


def _same_item(rollout: TeamRollout) -> bool:
    return rollout.scenario.demo_item in _at_destination(rollout)


def _pepper_substitute(rollout: TeamRollout) -> bool:
    substitute = rollout.scenario.deliverable[0]
    picked_by_pepper = any(
        s.decision.robot == "pepper" and (_achieved(s) or "").startswith(f"picking:{substitute}@")
        for s in rollout.steps
    )
    return picked_by_pepper and substitute in _at_destination(rollout)


def _inactive_from_picking(rollout: TeamRollout) -> bool:
    first = next(i for i, s in enumerate(rollout.steps) if s.demo_intent.phase == "picking")
    return all(s.decision.inactive for s in rollout.steps[first:])


def _another_robot_monitors(rollout: TeamRollout) -> bool:
    wanted = f"monitoring@{rollout.scenario.user_location}"
    return any(
        s.decision.robot not in (None, rollout.scenario.removed) and _achieved(s) == wanted
        for s in rollout.steps
        if s.demo_intent.phase == "monitoring"
    )


# Scenario id -> (what counts as reproducing the figure, the check on one rollout).
CRITERIA: dict[str, tuple[str, Callable[[TeamRollout], bool]]] = {
    "same-item": ("the demonstrated item is delivered to the destination", _same_item),
    "pepper-substitute": ("Pepper picks the substitute and it reaches the destination", _pepper_substitute),
    "no-item-of-class": ("every learner is inactive at every step from picking on", _inactive_from_picking),
    "cuboat-removed": ("a robot still in the team monitors the user's location", _another_robot_monitors),
}


@dataclass(frozen=True)
class SituationResult:
    id: str
    paper: str  # what Fig. 3D shows
    criterion: str
    runs: int
    reproduced: int
    task_success: int  # the demonstrated item or one of its class delivered (Table 1's verdict)
    chain: str  # the most common sequence of chosen robots ("-" inactive), with its count
    chain_count: int
    # Of as many runs, how many the learner team's experts deliver in with their own motions, planned without noise
    # and executed under it (`team_ceiling.chain_run`), the ceiling; None where their chain cannot deliver.
    expert_plan_ceiling: int | None = None
    # Reproduced per training seed, in the imitators' order: a situation is one fixed world, so its runs within one
    # training are far from independent, and this says whether a rate is every training's or mostly one's.
    per_seed: tuple[int, ...] = ()

    @property
    def rate(self) -> float:
        return self.reproduced / self.runs if self.runs else 0.0


def _chain(rollout: TeamRollout) -> str:
    return " > ".join(s.decision.robot or "-" for s in rollout.steps)


def situation_rollouts(
    world: TeamWorld, imitators: dict[int, Imitator], scenario: Scenario, runs: int = 10, candidates: int = 256
) -> Iterator[tuple[int, TeamRollout]]:
    """The situation's `runs` rollouts under every training seed's imitator (run-major), each with its seed: fresh
    demonstrations, sensing, candidates and execution noise each time, the same world (the scenario's start poses
    and items)."""
    for r in range(runs):
        demo = demonstration(world, scenario, np.random.default_rng(stable_seed("situation-demo", scenario.id, r)))
        for seed, imitator in imitators.items():
            yield (
                seed,
                imitate_scenario(
                    world,
                    imitator,
                    scenario,
                    seed=stable_seed("situation", seed, scenario.id, r),
                    candidates=candidates,
                    demo_steps=demo,
                ),
            )


def run_situations(
    world: TeamWorld,
    imitators: dict[int, Imitator],
    scenarios: list[Scenario],
    runs: int = 10,
    candidates: int = 256,
) -> list[SituationResult]:
    """Each situation's `situation_rollouts`, judged by its criterion."""
    results = []
    for scenario in scenarios:
        criterion, check = CRITERIA[scenario.id]
        success = 0
        by_seed: Counter[int] = Counter()
        chains: Counter[str] = Counter()
        for seed, rollout in situation_rollouts(world, imitators, scenario, runs, candidates):
            by_seed[seed] += check(rollout)
            success += rollout.outcome(world.catalogue)["success"]
            chains[_chain(rollout)] += 1
        reproduced = sum(by_seed.values())
        chain, count = chains.most_common(1)[0]
        paper = situation(scenario.id).paper
        total = runs * len(imitators)
        ceiling = _expert_plan_ceiling(world, scenario, total)
        results.append(
            SituationResult(
                scenario.id,
                paper,
                criterion,
                total,
                reproduced,
                success,
                chain,
                count,
                ceiling,
                per_seed=tuple(by_seed[seed] for seed in imitators),
            )
        )
    return results


def _expert_plan_ceiling(world: TeamWorld, scenario: Scenario, runs: int) -> int | None:
    chain = learner_chain(world, scenario)
    if not chain:  # infeasible: a feasible scenario's chain always reaches the delivery (`categorise`)
        return None
    return sum(
        chain_run(world, scenario, chain, np.random.default_rng(stable_seed("situation ceiling", scenario.id, r)),
                  ("situation", scenario.id, r))[0]
        for r in range(runs)
    )  # fmt: skip
