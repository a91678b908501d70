"""The simulation protocols (Figs. 4-5): every ordered demonstrator -> learner pair, R runs per pair and seed, each
method acting from the same start, the world's oracle scoring what the executed actions achieved.

A run r of demonstrator d: the world draws a start state and one task from d's repertoire (`World.sample_task`, with
d's training distribution), d's scripted expert performs it, and what it achieved is the demonstrated intent. Every
learner then starts from that same world state: the method sees the demonstration (d's s and a) and the learner's
own observation, and returns actions or stays inactive; the world executes them with its actuator noise. Because the
demonstrations and start states depend only on `ProtocolConfig.world_seed`, IAIL and both baselines, under every
training seed, face identical runs; all their actions for one run are executed in one `execute_batch` call.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import torch

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_data.sim.state import WorldState
from iail_data.sim.world import World
from iail_data.trajectory import resample_sequence
from iail_models.baselines.density import DensityBaseline
from iail_models.baselines.description import DescriptionBaseline
from iail_models.evaluation.latent_metrics import LatentSet, task_key
from iail_models.evaluation.paper_numbers import Pair
from iail_models.evaluation.scores import METHODS, PairRuns, WorldScores, best_achievable, score_outcome
from iail_models.evaluation.team_metrics import RANKED_CANDIDATES, Assignment, ScenarioOutcome, StepOutcome
from iail_models.imitation.calibration import acceptance_key
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.instructions import equivalent_instruction

if TYPE_CHECKING:
    from iail_data.sim.scenarios import ChainStep, Scenario
    from iail_data.sim.team_demo import DemoStep

MAX_EXPERT_TRIES = 20


def stable_seed(*parts: object) -> int:
    """A seed from names and numbers that is the same in every process (Python's hash() is salted)."""
    return zlib.crc32("/".join(map(str, parts)).encode()) & 0x7FFFFFFF


@dataclass
class SeedModels:
    """One training seed's models: IAIL's imitator and the two baselines, per pair or learner."""

    seed: int
    imitator: Imitator | None = None
    density: dict[Pair, DensityBaseline] = field(default_factory=dict)
    description: dict[str, DescriptionBaseline] = field(default_factory=dict)  # learner -> baseline

    def methods(self) -> list[str]:
        have = {"iail": self.imitator is not None, "density": bool(self.density), "description": bool(self.description)}
        return [m for m in METHODS if have[m]]


@dataclass(frozen=True)
class ProtocolConfig:
    runs: int = 500
    candidates: int = 256
    world_seed: int = 0


@dataclass
class DemoSet:
    """R demonstrations by one robot: start world states, demonstrated intents and the (s, a) tensors."""

    robot: str
    world_states: list[WorldState]
    intents: list[Intent]
    states: np.ndarray  # (R, S): first frame's state followed by its context
    actions: np.ndarray  # (R, H, A)


def trajectory_state(state: np.ndarray, context: np.ndarray | None) -> np.ndarray:
    """The `s` of a trajectory tensor: proprioceptive state followed by the perceived context."""
    parts = [np.asarray(state, np.float32).reshape(-1)]
    if context is not None and np.size(context):
        parts.append(np.asarray(context, np.float32).reshape(-1))
    return np.concatenate(parts)


def demonstrations(world: World, robot: str, runs: int, seed: int) -> DemoSet:
    """`runs` expert demonstrations by `robot`. Run r's start state is drawn from a seed of (world, seed, r) alone,
    so every demonstrator's run r starts from the same world state (and every learner of run r too); a failed
    expert run is repeated from that state with fresh expert randomness."""
    horizon = world.spec(robot).horizon
    states, actions, intents, starts = [], [], [], []
    for r in range(runs):
        ws, intent = world.sample_task(robot, np.random.default_rng(stable_seed("run", world.name, seed, r)))
        rng = np.random.default_rng(stable_seed("demo", world.name, robot, seed, r))
        for _ in range(MAX_EXPERT_TRIES):
            episode, execution = world.expert_episode(robot, ws, rng, intent)
            if execution.intent.is_task:
                break
        else:
            raise IailError(f"{world.name}: the {robot} expert failed {MAX_EXPERT_TRIES} times in a row at run {r}")
        context = episode.context[0] if episode.context is not None else None
        states.append(trajectory_state(episode.state[0], context))
        actions.append(resample_sequence(episode.action, horizon))
        intents.append(execution.intent)
        starts.append(ws)
    return DemoSet(robot, starts, intents, np.stack(states), np.stack(actions))


def achievable_intents(world: World, robot: str, ws: WorldState) -> list[Intent]:
    """What `robot` could achieve from `ws`: its repertoire's monitored targets, or the items on its own table."""
    kind = world.file.kind
    if kind == "monitoring":
        out = []
        for task in world.entry(robot).tasks:
            weights = task.weights or [1.0] * len(task.targets)
            out += [Intent(phase=task.phase, target=t) for t, w in zip(task.targets, weights, strict=True) if w > 0]
        return out
    if kind == "picking":
        place = world.place(robot)
        return [Intent(phase="picking", item=world.catalogue.get(it.instance).ref()) for it in ws.items_at(place)]
    raise IailError(f"world {world.name!r} of kind {kind!r} has no single-pair protocol (use monitoring or picking)")


def learner_observations(world: World, robot: str, demos: DemoSet, seed: int) -> np.ndarray:
    """(R, S) the learner's `s` at the start of every run (its own sensors, its own noise)."""
    rows = []
    for r, ws in enumerate(demos.world_states):
        rng = np.random.default_rng(stable_seed("observe", world.name, robot, seed, r))
        state, context = world.observe(robot, ws, rng)
        rows.append(trajectory_state(state, context))
    return np.stack(rows)


@dataclass
class Candidates:
    """A learner's generator samples at every run's start and their embeddings, shared by all demonstrators."""

    actions: np.ndarray  # (R, K, H, A)
    embeddings: torch.Tensor  # (R, K, D)


def iail_candidates(
    imitator: Imitator, learner: str, learner_states: np.ndarray, candidates: int, seed: int
) -> Candidates:
    """Sample K candidates per run from the learner's generator and embed them with its motion encoder (Fig. 2A-B)."""
    generator, encoder = imitator.generators[learner], imitator.motion_encoders[learner]
    s = torch.as_tensor(np.asarray(learner_states, np.float32))
    with torch.no_grad():
        acts = generator.sample(s, candidates, seed=seed)  # (R, K, H, A)
        emb = encoder.encode(s.repeat_interleave(candidates, dim=0), acts.flatten(0, 1))
    return Candidates(acts.numpy(), emb.reshape(s.shape[0], candidates, -1).float())


def demo_embeddings(imitator: Imitator, demos: DemoSet) -> torch.Tensor:
    """(R, D) the demonstrations embedded by their demonstrator's motion encoder."""
    encoder = imitator.motion_encoders[demos.robot]
    with torch.no_grad():
        return encoder.encode(torch.as_tensor(demos.states), torch.as_tensor(demos.actions)).float()


def _iail_actions(
    models: SeedModels,
    pair: Pair,
    demos: DemoSet,
    learner_states: np.ndarray,
    config: ProtocolConfig,
    shared: Candidates | None = None,
) -> np.ndarray:
    """Eqs. 8-10 for every run: the best valid, aligned candidate (or the imitator's consensus of its best ones),
    or inactive (a NaN row); with the imitator's intent check when it has one."""
    imitator = models.imitator
    cands = shared or iail_candidates(
        imitator,
        pair.learner,
        learner_states,
        config.candidates,
        stable_seed("iail", pair.learner, models.seed, config.world_seed),
    )
    embedded = demo_embeddings(imitator, demos)
    decisions = imitator.associate_many(pair.learner, cands.embeddings, embedded)
    return imitator.executed_rows(cands.actions, decisions, imitator.reads_as_pick(embedded))


def method_actions(
    method: str,
    models: SeedModels,
    pair: Pair,
    demos: DemoSet,
    learner_states: np.ndarray,
    config: ProtocolConfig,
    shared: Candidates | None = None,
) -> np.ndarray:
    """(R, H, A) actions of one method under one seed for every run of a pair; NaN rows are inactive runs."""
    if method == "iail":
        return _iail_actions(models, pair, demos, learner_states, config, shared)
    if method == "density":
        if pair not in models.density:
            raise IailError(f"seed {models.seed}: no density baseline for {pair.label()}")
        return models.density[pair].act_batch(demos.states, demos.actions, learner_states)
    if method == "description":
        if pair.learner not in models.description:
            raise IailError(f"seed {models.seed}: no description baseline for learner {pair.learner}")
        return models.description[pair.learner].act_batch(
            pair.demonstrator, demos.states, demos.actions, learner_states
        )
    raise IailError(f"unknown method {method!r} (known: {', '.join(METHODS)})")


def run_pair(
    world: World,
    pair: Pair,
    demos: DemoSet,
    models: Sequence[SeedModels],
    config: ProtocolConfig,
    methods: Sequence[str],
    timings: dict[str, float] | None = None,
    shared: dict[int, Candidates] | None = None,
) -> dict[str, PairRuns]:
    """Every method under every seed on every run of one pair, executed and scored.

    `timings`, when given, accumulates seconds per stage: `act:<method>`, and `execute:<method>` (each batched
    execution's time shared among the methods by their number of executed rows).
    """
    clock = timings if timings is not None else {}
    learner_states = learner_observations(world, pair.learner, demos, config.world_seed)
    runs = demos.states.shape[0]
    best = np.array(
        [
            best_achievable(demos.intents[r], achievable_intents(world, pair.learner, demos.world_states[r]))
            for r in range(runs)
        ]
    )
    keys = [(m, sm.seed) for sm in models for m in methods]
    acts = {}
    for m in methods:
        start = time.perf_counter()
        for sm in models:
            acts[(m, sm.seed)] = method_actions(m, sm, pair, demos, learner_states, config, (shared or {}).get(sm.seed))
        clock[f"act:{m}"] = clock.get(f"act:{m}", 0.0) + time.perf_counter() - start
    scores = {k: np.zeros(runs) for k in keys}
    for r in range(runs):
        active = [k for k in keys if np.isfinite(acts[k][r]).all()]
        if not active:
            continue
        start = time.perf_counter()
        batch = np.stack([acts[k][r] for k in active])
        rng = np.random.default_rng(
            stable_seed("execute", world.name, pair.demonstrator, pair.learner, config.world_seed, r)
        )
        executed = world.execute_batch(pair.learner, demos.world_states[r], batch, rng)
        for k, achieved in zip(active, executed.intents, strict=True):
            scores[k][r] = score_outcome(demos.intents[r], achieved)
        share = (time.perf_counter() - start) / len(active)
        for m, _ in active:
            clock[f"execute:{m}"] = clock.get(f"execute:{m}", 0.0) + share
    out = {}
    for m in methods:
        out[m] = PairRuns.concat([PairRuns(scores[(m, sm.seed)], best, np.full(runs, sm.seed)) for sm in models])
    return out


def same_starts(a: DemoSet, b: DemoSet) -> bool:
    """Whether two demonstration sets start every run from the same world state (so candidates can be shared)."""
    if len(a.world_states) != len(b.world_states):
        return False
    for x, y in zip(a.world_states, b.world_states, strict=True):
        if x is y:
            continue
        if x.items != y.items or set(x.robots) != set(y.robots):
            return False
        if any(not np.array_equal(x.robots[r], y.robots[r]) for r in x.robots):
            return False
    return True


def run_world_protocol(
    world: World,
    pairs: Sequence[Pair],
    models: Sequence[SeedModels],
    config: ProtocolConfig = ProtocolConfig(),
    methods: Sequence[str] | None = None,
    on_pair: Callable[[Pair], None] | None = None,
    versions: dict[str, str] | None = None,
    timings: dict[str, float] | None = None,
) -> WorldScores:
    """The monitoring or picking protocol: all `pairs`, `config.runs` runs each, every method under every seed.

    `timings` (optional) accumulates seconds: `demonstrations` (shared by all methods) and `run_pair`'s stages.
    """
    clock = timings if timings is not None else {}
    if not models:
        raise IailError("protocol: no trained models (one SeedModels per training seed)")
    methods = list(methods or [m for m in METHODS if all(m in sm.methods() for sm in models)])
    if not methods:
        raise IailError("protocol: no method has models under every seed")
    scores = WorldScores(
        world=world.file.kind,
        pairs=list(pairs),
        seeds=[sm.seed for sm in models],
        runs_per_pair=config.runs,
        models=dict(versions or {}),
    )
    demo_sets: dict[str, DemoSet] = {}
    shared: dict[str, tuple[DemoSet, dict[int, Candidates]]] = {}
    for pair in pairs:
        if pair.demonstrator not in demo_sets:
            start = time.perf_counter()
            demo_sets[pair.demonstrator] = demonstrations(world, pair.demonstrator, config.runs, config.world_seed)
            clock["demonstrations"] = clock.get("demonstrations", 0.0) + time.perf_counter() - start
        demos = demo_sets[pair.demonstrator]
        if "iail" in methods and pair.learner not in shared:
            # Run r starts from the same state whoever demonstrates, so a learner's candidates serve every pair.
            start = time.perf_counter()
            states = learner_observations(world, pair.learner, demos, config.world_seed)
            shared[pair.learner] = (
                demos,
                {
                    sm.seed: iail_candidates(
                        sm.imitator,
                        pair.learner,
                        states,
                        config.candidates,
                        stable_seed("iail", pair.learner, sm.seed, config.world_seed),
                    )
                    for sm in models
                },
            )
            clock["act:iail"] = clock.get("act:iail", 0.0) + time.perf_counter() - start
        cands = None
        if pair.learner in shared and same_starts(shared[pair.learner][0], demos):
            cands = shared[pair.learner][1]
        for method, runs in run_pair(world, pair, demos, models, config, methods, clock, cands).items():
            scores.runs[(method, pair)] = runs
        if on_pair is not None:
            on_pair(pair)
    return scores


# -- the team world (Tables 1 and 2) ------------------------------------------------------------------------------
def within_capabilities(world: World, robot: str, before: WorldState, demonstrated: Intent) -> bool:
    """Did the demonstrated step lie within the robot's physical and functional capabilities where it stood (the
    paper's feasible assignment, Table 2: "only mobile robots were tasked with navigation and delivery")? True when
    its repertoire in `before` (`World.intents_in`) holds an intent imitation would accept for it: the place for a
    monitoring or a delivery (carrying something to deliver), an item of the class within its reach for a pick."""
    wanted = acceptance_key(demonstrated)
    for option, _share in world.intents_in(robot, before):
        if acceptance_key(option) != wanted:
            continue
        if option.phase == "delivery" and option.item is None:
            continue  # a delivery with empty hands and basket carries nothing to the place
        return True
    return False


def team_outcome(rollout, world: World, seed: int) -> ScenarioOutcome:
    """Table 1's verdicts, Table 2's assignments and what became of each demonstrated step of one team rollout.

    An assignment is the step's learner and the phase it achieved (the demonstrated phase when it achieved none). It
    is feasible when the demonstrated step lay within the learner's capabilities where it stood
    (`within_capabilities`; a step imitated from an unknown world counts as feasible), and executed when its
    execution achieved a task (not none, not invalid): a capable robot's motion can still miss under the noise.
    """
    verdict = rollout.outcome(world.catalogue)
    assignments = []
    for step in rollout.steps:
        if step.decision.robot is None:
            continue
        achieved = step.achieved
        executed = achieved is not None and achieved.is_task
        capable = step.before is None or within_capabilities(world, step.decision.robot, step.before, step.demo_intent)
        assignments.append(
            Assignment(achieved.phase if executed else step.demo_intent.phase, step.decision.robot, capable, executed)
        )
    return ScenarioOutcome(
        scenario=int(str(verdict["scenario"]).lstrip("s") or 0),
        seed=seed,
        situation=verdict["category"],
        success=verdict["success"],
        best=verdict["best_adaptation"],
        assignments=tuple(assignments),
        steps=tuple(
            StepOutcome(
                s.demo_intent.phase,
                step_result(s.demo_intent, s.achieved),
                read_right=None if s.reading is None else s.reading.names(s.demo_intent),
            )
            for s in rollout.steps
        ),
    )


def step_result(demonstrated: Intent, achieved: Intent | None) -> str:
    """One of STEP_RESULTS: inactive, no task, what imitation accepts of the demonstrated intent, or another task."""
    if achieved is None:
        return "inactive"
    if not achieved.is_task:
        return "no_task"
    return "imitated" if acceptance_key(achieved) == acceptance_key(demonstrated) else "other_task"


@dataclass(frozen=True)
class TeamCase:
    """A team protocol's scenario with the demonstrator team's steps for it, as every protocol shows them."""

    scenario: Scenario
    demo: list[DemoStep]


def team_cases(world: World, scenarios: int, world_seed: int) -> list[TeamCase]:
    """The `scenarios` drawn with `world_seed` and their demonstrations in this world (its noise): what the team
    protocols share, so that the protocols and ablation variants that run in one world draw them once."""
    from iail_data.sim.scenarios import demonstration, sample_scenarios

    return [
        TeamCase(s, demonstration(world, s, np.random.default_rng(stable_seed("team-demo", world_seed, s.id))))
        for s in sample_scenarios(world, scenarios, world_seed)
    ]


def run_team_protocol(
    world: World,
    imitators: dict[int, Imitator],
    scenarios: int = 30,
    world_seed: int = 0,
    candidates: int = 256,
    on_scenario: Callable[[int], None] | None = None,
    cases: Sequence[TeamCase] | None = None,
) -> list[ScenarioOutcome]:
    """The same `scenarios` (drawn with `world_seed`) imitated under every training seed's imitator; `cases`:
    `team_cases(world, scenarios, world_seed)`, when the caller has them already."""
    from iail_models.imitation.team import imitate_scenario

    if not imitators:
        raise IailError("team protocol: no imitators (one per training seed)")
    outcomes = []
    for k, case in enumerate(cases if cases is not None else team_cases(world, scenarios, world_seed)):
        scenario, demo = case.scenario, case.demo
        for seed, imitator in imitators.items():
            rollout = imitate_scenario(
                world,
                imitator,
                scenario,
                seed=stable_seed("team", seed, scenario.id),
                candidates=candidates,
                demo_steps=demo,
            )
            outcomes.append(team_outcome(rollout, world, seed))
        if on_scenario is not None:
            on_scenario(k)
    return outcomes


def run_team_step_protocol(
    world: World,
    imitators: dict[int, Imitator],
    scenarios: int = 30,
    world_seed: int = 0,
    candidates: int = 256,
    instructions: bool = True,
    cases: Sequence[TeamCase] | None = None,
) -> list[tuple[StepOutcome, ...]]:
    """Each demonstrated step of every feasible scenario imitated on its own, from the world the learner team's
    experts reach before that step (`learner_chain`), under every training seed's imitator: how good each phase is
    with the chain intact, where the full protocol's later steps inherit the earlier ones' failures. A demonstrated
    step the learners' chain does without (the handover, when the picker delivers itself) is not counted.

    With `instructions`, each step is imitated a second time from the same learner states and candidate draws with
    the equivalent text instruction (`equivalent_instruction`: the label naming what imitation accepts of the
    demonstrated intent; the paper's Discussion, issue 8), executed with the same noise, and the step records whether
    it chose the same robot and achieved the same thing at imitation's acceptance level.

    Every step also records whether its demonstration was read right (`read_demonstration`): whether the
    demonstrator's embedding lies nearest a label of the demonstrated intent (at imitation's acceptance level) among
    the intents the demonstrator could have meant from where it stood; a step lost on that side no learner can win.
    `cases`: `team_cases(world, scenarios, world_seed)`, when the caller has them already."""
    from iail_data.annotation.labels import LabelGenerator
    from iail_data.annotation.vocabulary import load_vocabulary
    from iail_data.sim.scenarios import learner_chain
    from iail_models.imitation.team import demonstration_of, observe_learners, read_demo_step

    if not imitators:
        raise IailError("team step protocol: no imitators (one per training seed)")
    labels = LabelGenerator(load_vocabulary(), variants=0)
    planner = world.with_noise(sensor=0.0, actuator=0.0)
    out = []
    for case in cases if cases is not None else team_cases(world, scenarios, world_seed):
        scenario, demo = case.scenario, case.demo
        chain = {step.phase: step for step in learner_chain(world, scenario)}
        if not chain:
            continue
        learners = [r for r in world.file.teams["learner"] if r != scenario.removed]
        for seed, imitator in imitators.items():
            rng = np.random.default_rng(stable_seed("team-step", seed, scenario.id))
            steps = []
            targets = [demonstration_of(d, world.spec(d.robot).horizon) for d in demo]
            # The equivalent instructions of every step: the whole task said in words, as the chain check reads it.
            item_itself = imitator.prefers_item_itself
            told_steps = [
                Demonstration(instruction=equivalent_instruction(labels, d.intent, item_itself=item_itself))
                for d in (demo if instructions else ())
            ]
            for k, shown in enumerate(demo):
                intact = chain.get(shown.intent.phase)
                if intact is None:
                    continue
                states = observe_learners(world, intact.before, learners, rng)
                args = (
                    world,
                    imitator,
                    states,
                    intact.before,
                    candidates,
                    stable_seed("team-step", seed, scenario.id, k),
                )
                target = targets[k]
                robot, achieved, ranked = _imitate_once(
                    target, *args, demonstrated=shown.intent, later=targets[k + 1 :]
                )
                reading = read_demo_step(imitator, world, shown, target, labels)
                outcome = StepOutcome(
                    shown.intent.phase,
                    step_result(shown.intent, achieved),
                    read_right=reading.names(shown.intent),
                    ranked_imitates=ranked,
                    expert_plan=_expert_plan_imitates(world, planner, intact, shown.intent, args[-1]),
                )
                if instructions:
                    told_robot, told, _ = _imitate_once(told_steps[k], *args, later=told_steps[k + 1 :])
                    same = told_robot == robot and _same_intent(told, achieved)
                    outcome = replace(outcome, instruction=step_result(shown.intent, told), agrees=same)
                steps.append(outcome)
            out.append(tuple(steps))
    return out


def _imitate_once(
    target: Demonstration,
    world: World,
    imitator: Imitator,
    states: dict[str, np.ndarray],
    before: WorldState,
    candidates: int,
    seed: int,
    demonstrated: Intent | None = None,
    later: Sequence[Demonstration] = (),
) -> tuple[str | None, Intent | None, bool | None]:
    """One team step from `before`: the chosen robot and what executing its motion achieved (None, None when the team
    stays inactive). The execution's noise comes from `seed`, so two demonstrations are executed alike. `later`: the
    demonstration's steps after this one, for a chain check (`Imitator.step_in_chain`).

    With `demonstrated`, also whether some candidate among each learner's RANKED_CANDIDATES best (passing first, then
    by V: `Decision.top`) imitates it, each executed with the same noise (else None)."""
    ranked = RANKED_CANDIDATES if demonstrated is not None else 3
    result = imitator.step_in_chain(target, later, states, candidates=candidates, seed=seed, top_k=ranked)
    held = None
    if demonstrated is not None:
        # The chosen robot's first: its best are the likeliest to imitate, and `any` stops at the first robot that has
        # one (each candidate runs with the same noise whatever the order, so the answer is the same).
        robots = sorted(result.decision.top, key=lambda r: r != result.decision.robot)
        held = any(
            step_result(demonstrated, intent) == "imitated"
            for r in robots
            if result.decision.top[r]
            for intent in world.execute_alike(
                r, before, result.candidates[r][[c.index for c in result.decision.top[r]]], seed
            ).intents
        )
    if result.decision.inactive:
        return None, None, held
    noise = np.random.default_rng(seed)
    return result.decision.robot, world.execute(result.decision.robot, before, result.actions, noise).intent, held


def _expert_plan_imitates(world: World, planner: World, step: ChainStep, demonstrated: Intent, seed: int) -> bool:
    """Whether the chain robot's own expert motion for the step, planned in `planner` (the world without noise) from
    the step's world, imitates the demonstrated intent when executed through the driver with the noise of `seed`, as
    `_imitate_once` executes the imitation's choice."""
    # Imported here: team_ceiling takes stable_seed and step_result from this module.
    from iail_models.evaluation.team_ceiling import expert_step

    executed = expert_step(world, planner, step.robot, step.before, step.intent, seed, np.random.default_rng(seed))
    return executed is not None and step_result(demonstrated, executed.intent) == "imitated"


def _same_intent(a: Intent | None, b: Intent | None) -> bool:
    """Both inactive, or both achieved the same thing as imitation judges it (`acceptance_key`): the instruction
    names a class, so two picks of different cups agree; achieving nothing twice agrees too."""
    if a is None or b is None:
        return a is b
    if a.is_task != b.is_task:
        return False
    return acceptance_key(a) == acceptance_key(b) if a.is_task else a.phase == b.phase


# -- the latent space (Tables 3-5) --------------------------------------------------------------------------------
def held_out_latent_set(
    world: World,
    encode: Callable[[str, np.ndarray, np.ndarray], np.ndarray],
    robots: Sequence[str],
    per_task: int = 3,
    seed: int = 1000,
    max_draws: int = 120,
) -> LatentSet:
    """Fresh expert trajectories (never in any training set: drawn with their own seed), `per_task` per robot and
    task, embedded with `encode(robot, states, actions)`. A robot draws from its own repertoire until every line of
    it (each phase at each of its places or targets) has produced a task and every task it has produced has
    `per_task` samples, or `max_draws` draws are spent."""
    embeddings, owners, intents = [], [], []
    for robot in robots:
        horizon = world.spec(robot).horizon
        rng = np.random.default_rng(stable_seed("held-out", world.name, robot, seed))
        kept: dict[str, list[tuple[np.ndarray, np.ndarray, Intent]]] = {}
        missing = _repertoire_lines(world, robot)
        for _ in range(max_draws):
            ws, intent = world.sample_task(robot, rng)
            episode, execution = world.expert_episode(robot, ws, rng, intent)
            if not execution.intent.is_task:
                continue
            key = task_key(execution.intent, "item")
            missing -= _lines_of(execution.intent)
            bucket = kept.setdefault(key, [])
            if len(bucket) < per_task:
                context = episode.context[0] if episode.context is not None else None
                bucket.append(
                    (
                        trajectory_state(episode.state[0], context),
                        resample_sequence(episode.action, horizon),
                        execution.intent,
                    )
                )
            if not missing and all(len(b) >= per_task for b in kept.values()):
                break
        rows = [row for bucket in kept.values() for row in bucket]
        if not rows:
            continue
        emb = encode(robot, np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows]))
        embeddings.append(np.asarray(emb, dtype=np.float64))
        owners += [robot] * len(rows)
        intents += [r[2] for r in rows]
    if not embeddings:
        raise IailError(f"{world.name}: no held-out trajectory succeeded for robots {', '.join(robots)}")
    return LatentSet(np.concatenate(embeddings), tuple(owners), tuple(intents))


def _repertoire_lines(world: World, robot: str) -> set[tuple[str, str | None]]:
    """Each (phase, place or target) the robot's repertoire lists, (phase, None) for a line without either.

    Why not a count of tasks: a draw stopped once as many tasks as lines had `per_task` samples, and Pepper's six
    deliveries (two places) then ended its set before its first pick (its pick lines name one area, I1)."""
    lines: set[tuple[str, str | None]] = set()
    for task in world.entry(robot).tasks:
        if task.targets:
            weights = task.weights or [1.0] * len(task.targets)
            lines |= {(task.phase, t) for t, w in zip(task.targets, weights, strict=True) if w > 0}
        elif task.places:
            lines |= {(task.phase, p) for p in task.places}
        else:
            lines.add((task.phase, None))
    return lines


def _lines_of(intent: Intent) -> set[tuple[str, str | None]]:
    """The repertoire lines an achieved intent covers: its phase at its place or target, and its phase alone."""
    return {(intent.phase, intent.place or intent.target), (intent.phase, None)}
