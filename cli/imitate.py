"""`iail imitate`: learners imitate a demonstration (or a text instruction) by intention, optionally in a world."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer

if TYPE_CHECKING:
    from iail_models.imitation.association import Decision
    from iail_models.imitation.imitator import Demonstration
from rich.table import Table

from cli.common import (
    AllocationOpt,
    ChainCheckOpt,
    ConsensusOpt,
    ExactFirstOpt,
    GeneratorsOpt,
    IntentCheckOpt,
    JsonFlag,
    MinPassingOpt,
    PickConsensusOpt,
    console,
    generator_refs,
    print_json,
)
from iail_data.errors import IailError


class ImitateArgumentError(IailError):
    """The command line names demonstrations, learners or scenarios that cannot be used together."""


def _check_learners(team: list[str], sim, scen) -> None:
    """Every learner must be in the world, and in a scenario in its learner team (less a removed robot): one line
    naming the robot, before any model loads."""
    if sim is None:
        return
    if scen is None:
        allowed, where = list(sim.robots), f"a robot of the {sim.name} world"
    else:
        allowed = [r for r in sim.file.teams.get("learner", []) if r != scen.removed]
        where = f"in scenario {scen.id}'s learner team" + (f" ({scen.removed} removed)" if scen.removed else "")
    for robot in team:
        if robot not in allowed:
            raise ImitateArgumentError(f"--learners: {robot!r} is not {where} ({', '.join(allowed)})")


def _parse_episode_ref(text: str) -> tuple[Path, int]:
    path, sep, index = text.rpartition(":")
    if not sep or not index.isdigit():
        raise ImitateArgumentError(f"--demo {text!r}: expected DATASET:EPISODE, e.g. out/datasets/tello:3")
    return Path(path), int(index)


def _demonstrations(demo: str | None, instruction: str | None) -> list[Demonstration]:
    from iail_data.trajectory import load_trajectories
    from iail_models.imitation.imitator import Demonstration

    if instruction is not None:
        if demo is not None:
            raise ImitateArgumentError("give either --demo or --instruction, not both")
        return [Demonstration(instruction=instruction)]
    if demo is None:
        return []
    out = []
    for part in demo.split(","):
        root, index = _parse_episode_ref(part.strip())
        traj = load_trajectories(root)
        where = np.flatnonzero(traj.episode_index == index)
        if where.size == 0:
            raise ImitateArgumentError(f"--demo {part}: {root} has no episode {index} (it has {len(traj)})")
        i = int(where[0])
        out.append(Demonstration(robot=traj.robot, state=traj.states[i], actions=traj.actions[i]))
    return out


def _decision_rows(decision: Decision) -> list[dict]:
    rows = []
    for robot, scores in decision.top.items():
        for c in scores:
            chosen = robot == decision.robot and c.index == decision.candidate
            rows.append(
                {
                    "robot": robot,
                    "candidate": c.index,
                    "v_valid": c.v_valid,
                    "v_aligned": c.v_aligned,
                    "v": c.v,
                    "passed": c.passed,
                    "reads_as_demo": c.reads_as_demo,  # False only when the intent check turned it away
                    "supported": c.supported,  # False when its robot had fewer passing than --min-passing
                    "chosen": chosen,
                }
            )
    return rows


def _reading_row(reading) -> dict | None:
    if reading is None:
        return None
    return {
        "intent": reading.intent.to_dict(),
        "label": reading.label,
        "cosine": reading.cosine,
        "margin": reading.margin,
    }


def _passes(row: dict) -> str:
    if row["passed"]:
        return "yes"
    if not row["reads_as_demo"]:
        return "no: reads as another intent"
    return "no" if row["supported"] else "no: too few pass"


def _print_decision(title: str, decision: Decision, achieved: str | None) -> None:
    table = Table(title=title, title_justify="left")
    for col in ("robot", "cand.", "V_valid", "V_aligned", "V", "passes", ""):
        table.add_column(col)
    for row in _decision_rows(decision):
        table.add_row(
            row["robot"],
            str(row["candidate"]),
            f"{row['v_valid']:.3f}",
            f"{row['v_aligned']:.3f}",
            f"{row['v']:.3f}",
            _passes(row),
            "<- chosen" if row["chosen"] else "",
        )
    console.print(table)
    console.print(f"  {decision.reason}" + (f"; achieved: {achieved}" if achieved else ""))


def imitate(
    model: Annotated[str, typer.Option("--model", help="models:/iail-intention@production or a folder.")],
    learners: Annotated[str, typer.Option("--learners", help="Comma-separated learner robots.")] = "",
    generator: GeneratorsOpt = None,
    demo: Annotated[str | None, typer.Option("--demo", help="DATASET:EPISODE[,DATASET:EPISODE...] steps.")] = None,
    instruction: Annotated[str | None, typer.Option("--instruction", help="A text instruction as the demo.")] = None,
    world: Annotated[str | None, typer.Option("--world", help="Execute in a simulated world (team, ...).")] = None,
    scenario: Annotated[str | None, typer.Option("--scenario", help="FILE:N, a team-world scenario.")] = None,
    candidates: Annotated[int, typer.Option("--candidates", min=1, help="Candidates K per learner.")] = 256,
    thresholds: Annotated[
        str,
        typer.Option(
            "--thresholds",
            help="stored (calibrated if so), pairs (aligned thresholds calibrated on expert pairs) or fixed.",
        ),
    ] = "stored",
    consensus: ConsensusOpt = 1,
    intent_check: IntentCheckOpt = False,
    exact_first: ExactFirstOpt = False,
    chain_check: ChainCheckOpt = False,
    pick_consensus: PickConsensusOpt = None,
    min_passing: MinPassingOpt = 1,
    allocation: AllocationOpt = "best-v",
    seed: Annotated[int, typer.Option("--seed")] = 0,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Sample each learner's candidates, score them against the demonstration (V_valid, V_aligned), pick or stay
    inactive; in a world, execute each decision and report what it achieved."""
    from iail_models.imitation.decision_rules import DecisionRules

    _run(
        model,
        learners,
        generator,
        demo,
        instruction,
        world,
        scenario,
        candidates,
        thresholds,
        DecisionRules(consensus, intent_check, min_passing, allocation, exact_first, chain_check, pick_consensus),
        seed,
        registry_uri,
        as_json,
    )


def _run(
    model,
    learners,
    generator,
    demo,
    instruction,
    world_name,
    scenario_ref,
    candidates,
    threshold_mode,
    rules,
    seed,
    registry_uri,
    as_json,
) -> None:
    from iail_data.sim.loader import load_world
    from iail_data.sim.scenarios import learner_start, load_scenarios
    from iail_models.imitation.from_registry import build_imitator
    from iail_models.imitation.reading import nearest_labels
    from iail_models.imitation.team import imitate_scenario, observe_learners

    demos = _demonstrations(demo, instruction)
    sim = load_world(world_name) if world_name else None
    scen = None
    if scenario_ref is not None:
        if sim is None:
            raise ImitateArgumentError("--scenario needs --world team")
        path, _, index = scenario_ref.rpartition(":")
        scenarios = load_scenarios(path)
        if not index.isdigit() or int(index) >= len(scenarios):
            raise ImitateArgumentError(f"--scenario {scenario_ref!r}: FILE:N with N < {len(scenarios)}")
        scen = scenarios[int(index)]
    team = [r.strip() for r in learners.split(",") if r.strip()]
    if not team:
        if sim is None:
            raise ImitateArgumentError("--learners is required outside a world")
        team = [r for r in sim.file.teams.get("learner", []) if scen is None or r != scen.removed]
    _check_learners(team, sim, scen)
    imitator, bundle = build_imitator(
        model,
        team,
        generator_refs(generator, team),
        registry_uri=registry_uri,
        threshold_mode=threshold_mode,
        rules=rules,
    )

    if scen is not None and not demos:
        rollout = imitate_scenario(sim, imitator, scen, seed=seed, candidates=candidates)
        verdict = rollout.outcome(sim.catalogue)
        if as_json:
            print_json(
                {
                    "scenario": scen.to_dict(),
                    "outcome": verdict,
                    "steps": [
                        {
                            "demo_robot": s.demo_robot,
                            "demo_intent": s.demo_intent.to_dict(),
                            "decision": _decision_rows(s.decision),
                            "reason": s.decision.reason,
                            "read_as": _reading_row(s.reading),
                            "achieved": None if s.achieved is None else s.achieved.to_dict(),
                        }
                        for s in rollout.steps
                    ],
                }
            )
            return
        for k, step in enumerate(rollout.steps):
            achieved = step.achieved.key() if step.achieved else None
            if step.reading is not None:
                r = step.reading
                console.print(
                    f"demonstration read as {r.intent.key()}: {r.label!r} (cos {r.cosine:.2f}, "
                    f"{r.margin:+.2f} over the next intent)" + ("" if r.names(step.demo_intent) else " - read wrong")
                )
            _print_decision(
                f"step {k + 1}: {step.demo_robot} demonstrated {step.demo_intent.key()}", step.decision, achieved
            )
        console.print(
            f"scenario {scen.id} ({scen.category}): success={verdict['success']}, "
            f"best adaptation={verdict['best_adaptation']}, delivered={verdict['delivered']}"
        )
        return

    if not demos:
        raise ImitateArgumentError("give --demo DATASET:EPISODE, --instruction TEXT, or --world team --scenario FILE:N")
    if sim is None:
        raise ImitateArgumentError("learner states come from a world: add --world (team, monitoring or picking)")
    rng = np.random.default_rng(seed)
    ws = sim.initial_state(rng) if scen is None else learner_start(sim, scen)
    vocabulary = bundle.vocabulary or list(bundle.annotation_encoder.cache)  # the texts the bundle was trained with
    results = []
    for k, d in enumerate(demos):
        read_as = None
        if d.instruction is None:
            read_as = nearest_labels(imitator.embed_demonstration(d), vocabulary, imitator.encode_texts)
        states = observe_learners(sim, ws, team, rng)
        step = imitator.step_in_chain(d, demos[k + 1 :], states, candidates=candidates, seed=seed * 101 + k)
        achieved = None
        if not step.decision.inactive:
            execution = sim.execute(step.decision.robot, ws, step.actions, rng)
            ws = execution.world_state
            achieved = execution.intent.key()
        results.append((d, step.decision, achieved, read_as))
    if as_json:
        print_json(
            [
                {
                    "demonstration": d.label,
                    "decision": _decision_rows(dec),
                    "reason": dec.reason,
                    "chosen_robot": dec.robot,
                    "achieved": ach,
                    "read_as": None if read is None else [{"label": t, "cosine": c} for t, c in read],
                }
                for d, dec, ach, read in results
            ]
        )
        return
    for k, (d, dec, ach, read) in enumerate(results):
        if read:
            console.print("demonstration read as: " + "; ".join(f"{t!r} ({c:.2f})" for t, c in read))
        _print_decision(f"step {k + 1}: {d.label}", dec, ach)
