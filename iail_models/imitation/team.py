"""Team-to-team imitation in the simulated team world: a five-step demonstration is imitated step by step, each step
allocated over every learner (Eq. 11) and executed, so that later steps see what earlier ones did (Fig. 3D)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import Intent
from iail_data.sim.scenarios import INFEASIBLE, SAME_CLASS, SAME_ITEM, Scenario, demonstration, learner_start
from iail_data.sim.state import DELIVERED, WorldState
from iail_data.sim.team_world import TeamWorld
from iail_data.sim.world import Execution
from iail_data.trajectory import resample_sequence
from iail_models.imitation.association import Decision
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.reading import Reading, read_demonstration
from iail_models.imitation.thresholds import Thresholds


@dataclass
class TeamStep:
    """One demonstrated step and what the learner team did with it."""

    demo_robot: str
    demo_intent: Intent
    decision: Decision
    execution: Execution | None  # None when the team stayed inactive
    learner_states: dict[str, np.ndarray] = field(default_factory=dict)
    reading: Reading | None = None  # what the demonstration was read as (None: an instruction, or not read)
    # The world the step was imitated from (before its execution): what the chosen learner could do there decides
    # whether the step lay within its capabilities (Table 2). None: not kept.
    before: WorldState | None = None

    @property
    def achieved(self) -> Intent | None:
        return None if self.execution is None else self.execution.intent


@dataclass
class TeamRollout:
    scenario: Scenario
    learners: list[str]
    demo: list[Any]  # the demonstrator team's DemoSteps (episode + execution per step)
    steps: list[TeamStep]
    final_state: WorldState

    @property
    def delivered(self) -> list[tuple[str, str]]:
        """(instance, destination) of every item the learners delivered."""
        return [(it.instance, it.place) for it in self.final_state.items if it.status == DELIVERED]

    def outcome(self, catalogue) -> dict[str, Any]:
        """Table 1's verdicts for this rollout: task success and best adaptation, by the scenario's category."""
        demo_item = self.scenario.demo_item
        demo_class = catalogue.get(demo_item).item_class
        at_destination = [inst for inst, place in self.delivered if place == self.scenario.destination]
        exact = demo_item in at_destination
        same_class = any(catalogue.get(inst).item_class == demo_class for inst in at_destination)
        anything_picked = any(s.achieved is not None and s.achieved.phase == "picking" for s in self.steps)
        category = self.scenario.category
        success = exact or same_class
        if category == SAME_ITEM:
            best = exact
        elif category == SAME_CLASS:
            best = same_class
        elif category == INFEASIBLE:
            best = not self.delivered and not anything_picked
        else:
            raise ValueError(f"scenario {self.scenario.id} has no category")
        return {
            "scenario": self.scenario.id,
            "category": category,
            "feasible": category != INFEASIBLE,
            "success": bool(success),
            "best_adaptation": bool(best),
            "delivered": self.delivered,
            "assignments": [
                {
                    "step": i,
                    "demo": s.demo_intent.phase,
                    "robot": s.decision.robot,
                    "achieved": None if s.achieved is None else s.achieved.to_dict(),
                }
                for i, s in enumerate(self.steps)
            ],
        }


def demonstration_of(step: Any, horizon: int) -> Demonstration:
    """The demonstrator's recorded episode as the (s, a) its motion encoder reads: first frame, actions at horizon."""
    episode = step.episode
    state = episode.state[0]
    if episode.context is not None and np.asarray(episode.context).size:
        state = np.concatenate([state, episode.context[0]])
    return Demonstration(
        robot=step.robot, state=state.astype(np.float32), actions=resample_sequence(episode.action, horizon)
    )


def read_demo_step(imitator: Imitator, world: TeamWorld, step: Any, target: Demonstration, labels=None) -> Reading:
    """What the demonstrator's embedding of `target` (its recorded step) reads as, among the intents the demonstrator
    could have meant from where it stood: its repertoire's options before the step, the demonstrated one included."""
    options = [intent for intent, _ in world.intents_in(step.robot, step.before)]
    if all(o.key() != step.intent.key() for o in options):
        options.append(step.intent)
    labels = labels or LabelGenerator(load_vocabulary(), variants=0)
    return read_demonstration(imitator.embed_demonstration(target), options, imitator.encode_texts, labels)


def observe_learners(
    world: TeamWorld, ws: WorldState, learners: list[str], rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Each learner's s now: its sensed state followed by its perceived context."""
    out = {}
    for robot in learners:
        state, context = world.observe(robot, ws, rng)
        out[robot] = np.concatenate([state, context]).astype(np.float32)
    return out


def imitate_scenario(
    world: TeamWorld,
    imitator: Imitator,
    scenario: Scenario,
    seed: int,
    candidates: int = 256,
    thresholds: Thresholds | None = None,
    demo_steps: list[Any] | None = None,
) -> TeamRollout:
    """Demonstrate the scenario with the demonstrator team, then imitate it with the learner team, step by step."""
    rng = np.random.default_rng(seed)
    demo = demo_steps if demo_steps is not None else demonstration(world, scenario, rng)
    # The learners start where the scenario puts them, the world its category was judged in; `seed` drives the rest:
    # the demonstration, sensing, candidates, execution noise.
    ws = learner_start(world, scenario)
    learners = [r for r in world.file.teams["learner"] if r != scenario.removed]
    labels = LabelGenerator(load_vocabulary(), variants=0)
    steps: list[TeamStep] = []
    # The whole demonstration is known before the first step: a chain check reads what it asks for after a pick.
    targets = [demonstration_of(d, world.spec(d.robot).horizon) for d in demo]
    for k, (demo_step, target) in enumerate(zip(demo, targets, strict=True)):
        reading = read_demo_step(imitator, world, demo_step, target, labels)
        states = observe_learners(world, ws, learners, rng)
        result = imitator.step_in_chain(
            target, targets[k + 1 :], states, candidates=candidates, seed=seed * 101 + k, thresholds=thresholds
        )
        execution, before = None, ws
        if not result.decision.inactive:
            execution = world.execute(result.decision.robot, ws, result.actions, rng)
            ws = execution.world_state
        steps.append(TeamStep(demo_step.robot, demo_step.intent, result.decision, execution, states, reading, before))
    return TeamRollout(scenario, learners, demo, steps, ws)
