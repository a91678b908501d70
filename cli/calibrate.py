"""`iail calibrate`: per-robot association thresholds from held-out labelled data, stored as a new bundle version."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import JsonFlag, console, print_json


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
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Calibrate V_valid and V_aligned thresholds per robot (expert vs 'unknown' trajectories, same-intent vs
    different-intent pairs across robots) and register the bundle with them as the next iail-intention version; the
    paper's fixed pair stays available to `iail imitate --thresholds fixed`."""
    from iail_models.imitation.calibrated_bundle import register_calibrated_bundle

    outcome = register_calibrated_bundle(
        model, list(heldout), list(unknown or []), registry_uri=registry_uri, aliases=list(alias or []), seed=seed
    )
    ref = outcome.version.ref
    if as_json:
        print_json({"model": ref, "aliases": outcome.version.aliases, "thresholds": outcome.thresholds.to_dict()})
        return
    console.print(f"registered {ref} (aliases: {', '.join(outcome.version.aliases) or 'none'})")
    for robot, th in sorted(outcome.thresholds.per_robot.items()):
        parts = ", ".join(f"{k} {v:.3f}" for k, v in sorted(th.items()))
        console.print(f"  {robot:14s} {parts}")
