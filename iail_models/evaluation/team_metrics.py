"""Team-to-team results (Tables 1 and 2) from the outcome of every scenario under every training seed.

Definitions (Results, "Task success rate", "Adaptation accuracy", "Flexibility in robot role assignments"):

- A scenario is feasible when some learner can deliver the demonstrated item or one of its class to the demonstrated
  place; its situation is "same item" (the exact item is reachable), "same class" (only items of its class are), or
  "infeasible".
- Task success: the exact item or an item of its class was delivered to the demonstrated place; counted over the
  feasible scenarios.
- Best adaptation: the exact item delivered when it was available, a same-class item when only that was, the team
  inactive when infeasible; counted over all scenarios and per situation.
- Table 1's "mean achieved trials +- SD" is over seeds (SD ddof=1); the rate is the mean over the applicable count.
- Table 2: among successful scenarios, the share in which each learner was assigned monitoring, picking, delivery of
  an item it picked itself, and delivery of an item handed over by another robot; and, over every assignment a learner
  received in any scenario, the share within its capabilities (its repertoire where it stood held the demonstrated
  task: the paper's feasible assignments) and the share whose execution achieved a task.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from iail_data.errors import IailError

if TYPE_CHECKING:  # the ceiling's module runs the world's scenarios, which these tables never need to import
    from iail_models.evaluation.team_ceiling import TeamCeiling

SITUATIONS = ("same_item", "same_class", "infeasible")
# What the team did with one demonstrated step: what imitation accepts of the demonstrated intent (the place, or the
# item's class: `acceptance_key`), another task, a motion that achieved no task (nothing or an invalid one), or
# staying inactive.
STEP_RESULTS = ("imitated", "other_task", "no_task", "inactive")
# Each learner's best candidates executed at every step on its own: enough to hold the imitating candidates that the
# large quickstart's near misses outranked (ranks 1-32 of 1,024), few enough to execute (the team world runs one
# candidate at a time).
RANKED_CANDIDATES = 32


@dataclass(frozen=True)
class Assignment:
    """One imitated step given to one learner: whether it lay within that learner's capabilities where it stood (the
    paper's feasible assignment), and whether its execution achieved a task (a capable robot can still miss)."""

    phase: str
    robot: str
    feasible: bool = True
    executed: bool = True


@dataclass(frozen=True)
class StepOutcome:
    """One demonstrated step of a scenario and what the learner team did with it."""

    phase: str  # the demonstrated phase
    result: str  # one of STEP_RESULTS
    # The same step imitated from the equivalent text instruction (None: not tried): its result, and whether it chose
    # the demonstration's robot and achieved the same thing at imitation's acceptance level (or both stayed inactive).
    instruction: str | None = None
    agrees: bool | None = None
    # Whether the demonstrator's embedding lies nearest a label of what imitation accepts of the demonstrated intent,
    # among the intents the demonstrator could have meant (`iail_models/imitation/reading.py`; None: not read).
    read_right: bool | None = None
    # Whether some candidate among each learner's RANKED_CANDIDATES best (passing first, then by V) imitates the
    # step when executed (None: not tried): a step lost with one there was lost by the ranking, not the generators.
    ranked_imitates: bool | None = None
    # Whether the chain robot's own expert motion, planned without noise from the same world and executed through the
    # driver with the same noise, achieves the step (`team_ceiling.expert_plan`; None: not tried): the step's ceiling.
    expert_plan: bool | None = None

    def __post_init__(self) -> None:
        for result in (self.result, self.instruction):
            if result is not None and result not in STEP_RESULTS:
                raise IailError(f"step result {result!r} is not one of {STEP_RESULTS}")


@dataclass(frozen=True)
class ScenarioOutcome:
    """What the learner team did in one scenario under one training seed."""

    scenario: int
    seed: int
    situation: str  # same_item | same_class | infeasible
    success: bool
    best: bool
    assignments: tuple[Assignment, ...] = ()
    steps: tuple[StepOutcome, ...] = ()

    def __post_init__(self) -> None:
        if self.situation not in SITUATIONS:
            raise IailError(f"scenario {self.scenario}: situation {self.situation!r} is not one of {SITUATIONS}")


@dataclass(frozen=True)
class CountRow:
    """Table 1's row: applicable scenarios per seed, mean +- SD achieved over seeds, and the rate."""

    name: str
    scenarios: int
    mean: float
    sd: float
    rate: float
    # What each seed achieved, in the tables' seed order: a one-seed comparison against another run needs its own
    # seed's count, which the mean and SD do not give back.
    per_seed: list[int] = field(default_factory=list)


@dataclass
class TeamTables:
    table1: list[CountRow]
    table2: dict[str, dict[str, float | None]] = field(default_factory=dict)
    seeds: list[int] = field(default_factory=list)
    every_learner_used: bool = False
    feasible_assignment_rate: float = 1.0
    # The share of assignments whose execution achieved a task: stricter, since noise can spoil a capable robot's step.
    executed_assignment_rate: float = 1.0
    # Over the feasible scenarios: per demonstrated phase (in the order first demonstrated), the number of steps and
    # the share of each STEP_RESULTS. Where the team's chain breaks; a step after a failed one may have no right answer.
    steps: dict[str, dict[str, float]] = field(default_factory=dict)
    # The same, each step imitated on its own from the world the learners' experts reach before it (the chain intact):
    # how good each phase is by itself. Filled by the runner from `run_team_step_protocol`.
    steps_alone: dict[str, dict[str, float]] = field(default_factory=dict)
    # Over those steps: the share where the equivalent instruction chose the same robot and outcome as the
    # demonstration (None: not measured).
    instruction_agreement: float | None = None
    # The same over the steps whose demonstration was imitated: two failures alike count above, not here.
    instruction_agreement_imitated: float | None = None
    # Over the scenarios (per training seed): the share where the instruction agreed at every step (issue 8 asks it
    # of "sampled scenarios").
    instruction_agreement_scenarios: float | None = None
    # Fig. 3D's situations, each rolled out many times (`iail_models.evaluation.situations`; empty: not run).
    situations: list = field(default_factory=list)
    # The task success a perfect imitator reaches executing its experts' plans (`iail_models.evaluation.team_ceiling`;
    # None: not measured).
    expert_plan_ceiling: TeamCeiling | None = None
    # How the world's robots ran the chosen motions: its driver's tracking gain (0: open loop; None: not recorded).
    tracking_gain: float | None = None


def _count_row(name: str, outcomes: Sequence[ScenarioOutcome], seeds: list[int], which, hit) -> CountRow:
    applicable = [sum(1 for o in outcomes if o.seed == s and which(o)) for s in seeds]
    achieved = np.array([sum(1 for o in outcomes if o.seed == s and which(o) and hit(o)) for s in seeds], float)
    n = applicable[0] if len(set(applicable)) == 1 else float(np.mean(applicable))
    total = sum(applicable)
    return CountRow(
        name,
        int(round(n)),
        float(achieved.mean()),
        float(achieved.std(ddof=1)) if len(seeds) > 1 else 0.0,
        float(achieved.sum() / total) if total else 0.0,
        [int(a) for a in achieved],
    )


def team_tables(outcomes: Sequence[ScenarioOutcome], learners: Sequence[str]) -> TeamTables:
    """Tables 1 and 2 over all scenarios and seeds (see the module docstring)."""
    if not outcomes:
        raise IailError("team results: no scenario outcomes")
    seeds = sorted({o.seed for o in outcomes})
    feasible = lambda o: o.situation != "infeasible"  # noqa: E731
    table1 = [
        _count_row("Task success", outcomes, seeds, feasible, lambda o: o.success),
        _count_row("Best adaptation", outcomes, seeds, lambda o: True, lambda o: o.best),
        _count_row("Same item available", outcomes, seeds, lambda o: o.situation == "same_item", lambda o: o.best),
        _count_row(
            "Same-class item available", outcomes, seeds, lambda o: o.situation == "same_class", lambda o: o.best
        ),
        _count_row("Completion infeasible", outcomes, seeds, lambda o: o.situation == "infeasible", lambda o: o.best),
    ]
    successful = [o for o in outcomes if o.success]
    table2: dict[str, dict[str, float | None]] = {}
    for robot in learners:
        shares: dict[str, float | None] = {}
        for column in ("monitoring", "picking", "delivery", "delivery_handover"):
            count = sum(1 for o in successful if _did(o, robot, column))
            shares[column] = count / len(successful) if successful and count else None
        mine = [a for o in outcomes for a in o.assignments if a.robot == robot]
        shares["feasible"] = sum(a.feasible for a in mine) / len(mine) if mine else None
        shares["executed"] = sum(a.executed for a in mine) / len(mine) if mine else None
        table2[robot] = shares
    used = {a.robot for o in outcomes for a in o.assignments}
    every = [a for o in outcomes for a in o.assignments]
    return TeamTables(
        table1=table1,
        table2=table2,
        seeds=seeds,
        every_learner_used=set(learners) <= used,
        feasible_assignment_rate=sum(a.feasible for a in every) / len(every) if every else 1.0,
        executed_assignment_rate=sum(a.executed for a in every) / len(every) if every else 1.0,
        steps=step_table([o.steps for o in outcomes if feasible(o)]),
    )


def step_table(step_lists: Iterable[Sequence[StepOutcome]], order: Sequence[str] = ()) -> dict[str, dict[str, float]]:
    """Per demonstrated phase: {"steps": n, result: share for each of STEP_RESULTS}, over every scenario's steps;
    the phases named in `order` first, in that order, then the rest as first met. Steps imitated from an instruction
    as well add "instruction_imitated" and "instruction_agrees" (shares of those steps), steps whose demonstration
    was read add "read_right", steps whose best candidates were executed add "ranked_imitates", steps whose expert
    motion was replayed add "expert_plan"."""
    by_phase: dict[str, list[StepOutcome]] = {phase: [] for phase in order}
    for steps in step_lists:
        for step in steps:
            by_phase.setdefault(step.phase, []).append(step)
    table = {}
    for phase, found in by_phase.items():
        if not found:
            continue
        results = [s.result for s in found]
        row = {"steps": len(results), **{r: results.count(r) / len(results) for r in STEP_RESULTS}}
        told = [s for s in found if s.instruction is not None]
        if told:
            row["instruction_imitated"] = sum(s.instruction == "imitated" for s in told) / len(told)
            row["instruction_agrees"] = sum(bool(s.agrees) for s in told) / len(told)
        read = [s for s in found if s.read_right is not None]
        if read:
            row["read_right"] = sum(bool(s.read_right) for s in read) / len(read)
        ranked = [s for s in found if s.ranked_imitates is not None]
        if ranked:
            row["ranked_imitates"] = sum(bool(s.ranked_imitates) for s in ranked) / len(ranked)
        replayed = [s for s in found if s.expert_plan is not None]
        if replayed:
            row["expert_plan"] = sum(bool(s.expert_plan) for s in replayed) / len(replayed)
        table[phase] = row
    return table


def instruction_agreement(step_lists: Iterable[Sequence[StepOutcome]], imitated_only: bool = False) -> float | None:
    """Over all steps imitated from an instruction too: the share where it chose the demonstration's robot and
    outcome (issue 8's >= 90%); with `imitated_only`, over those whose demonstration was imitated, where agreeing
    means succeeding alike rather than perhaps failing alike. None when no step counts."""
    told = [
        s
        for steps in step_lists
        for s in steps
        if s.instruction is not None and (not imitated_only or s.result == "imitated")
    ]
    return sum(bool(s.agrees) for s in told) / len(told) if told else None


def instruction_agreement_by_scenario(step_lists: Iterable[Sequence[StepOutcome]]) -> float | None:
    """Over the step lists (one per scenario and training seed) with a step imitated from an instruction: the share
    where the instruction agreed with the demonstration at every such step. None when no list counts."""
    told = [[bool(s.agrees) for s in steps if s.instruction is not None] for steps in step_lists]
    told = [t for t in told if t]
    return sum(all(t) for t in told) / len(told) if told else None


def _did(outcome: ScenarioOutcome, robot: str, column: str) -> bool:
    pickers = {a.robot for a in outcome.assignments if a.phase == "picking"}
    for a in outcome.assignments:
        if a.robot != robot:
            continue
        if column in ("monitoring", "picking") and a.phase == column:
            return True
        if a.phase == "delivery":
            handed_over = robot not in pickers
            if (column == "delivery" and not handed_over) or (column == "delivery_handover" and handed_over):
                return True
    return False
