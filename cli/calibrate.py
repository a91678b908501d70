"""`iail calibrate`: per-robot association thresholds from held-out labelled data, stored as a new bundle version."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import JsonFlag, console, generator_refs, print_json
from iail_data.errors import IailError


def calibrate(
    model: Annotated[str, typer.Option("--model", help="Intention bundle: models:/iail-intention@ALIAS or a folder.")],
    heldout: Annotated[
        list[Path], typer.Option("--heldout", help="Held-out simulated dataset of one robot, with intents (repeat).")
    ],
    unknown: Annotated[
        list[Path] | None, typer.Option("--unknown", help="That robot's 'unknown' companion dataset (repeat).")
    ] = None,
    alias: Annotated[list[str] | None, typer.Option("--alias", help="Alias(es) for the new version.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seeds the choice of held-out trajectories.")] = 0,
    world: Annotated[
        str | None,
        typer.Option(
            "--world",
            help="Also calibrate each robot's aligned threshold on decisions in this simulated world (team, ...): "
            "the best of K of its generator's candidates, executed; and its cut for text instructions on the same "
            "decisions (instruction_aligned).",
        ),
    ] = None,
    generator: Annotated[
        list[str] | None,
        typer.Option("--generator", help="ROBOT=REF for --world (repeat); default each robot's production one."),
    ] = None,
    candidates: Annotated[int, typer.Option("--candidates", min=1, help="K per start state, with --world.")] = 256,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Calibrate V_valid and V_aligned thresholds per robot (expert vs 'unknown' trajectories, same-intent vs
    different-intent pairs across robots) and register the bundle with them as the next iail-intention version; the
    paper's fixed pair stays available to `iail imitate --thresholds fixed`."""
    from iail_models.imitation.calibrated_bundle import register_calibrated_bundle

    decisions = None
    if world is not None:
        decisions = _decision_settings(world, heldout, generator or [], candidates, seed, registry_uri)
    elif generator:
        raise IailError("--generator is for calibrating on decisions: give --world too")
    outcome = register_calibrated_bundle(
        model, list(heldout), list(unknown or []), registry_uri=registry_uri, aliases=list(alias or []), seed=seed,
        decisions=decisions,
    )  # fmt: skip
    ref = outcome.version.ref
    if as_json:
        print_json({"model": ref, "aliases": outcome.version.aliases, "thresholds": outcome.thresholds.to_dict()})
        return
    console.print(f"registered {ref} (aliases: {', '.join(outcome.version.aliases) or 'none'})")
    for robot, th in sorted(outcome.thresholds.per_robot.items()):
        parts = ", ".join(f"{k} {v:.3f}" for k, v in sorted(th.items()))
        console.print(f"  {robot:14s} {parts}")


def _decision_settings(
    world: str, heldout: list[Path], generator: list[str], candidates: int, seed: int, registry_uri: str | None
):
    from iail_data.sim.loader import load_world
    from iail_data.trajectory import load_trajectories
    from iail_models.imitation.calibrated_bundle import DecisionSettings
    from iail_models.imitation.from_registry import generator_ref, load_learner_generators

    refs = generator_refs(generator)
    robots = [load_trajectories(p).robot for p in heldout]
    generators = load_learner_generators(robots, refs, registry_uri)
    named = {r: refs.get(r, generator_ref(r)) for r in robots}
    return DecisionSettings(load_world(world), generators, named, candidates=candidates, seed=seed)
