"""`iail protocol monitoring|picking`: an agent-to-agent protocol of the paper, from data to report, in one command."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from cli.common import JsonFlag, console, pipeline_hooks, print_json, print_stage_times


def protocol(
    world: Annotated[str, typer.Argument(help="monitoring (Fig. 4) or picking (Fig. 5).")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Output folder (default: IAIL_HOME/protocols/WORLD).")
    ] = None,
    size: Annotated[
        str,
        typer.Option(
            "--size",
            help="default (the measured settings: monitoring 300 episodes per robot, generators with the path term "
            "and a 16-neighbour exemplar prior, and 30,000 executed 'unknown' samples each; picking 10,000 "
            "episodes and 30,000 samples per arm, the item-selecting decoder and encoders that read which item a "
            "motion goes for; in both, encoders that read each robot's learned-dynamics rollout) or fast (every "
            "stage at smoke-test sizes).",
        ),
    ] = "default",
    seeds: Annotated[
        int,
        typer.Option("--seeds", min=1, help="Training seeds (the paper: 3); the report pools them (mean ± SD)."),
    ] = 1,
    unknown: Annotated[
        int | None,
        typer.Option(
            "--unknown",
            min=1,
            help="Executed 'unknown' samples per robot and seed (default: the preset's). Changing it redoes the "
            "samples, the intention space and the evaluation, and keeps the data and generators.",
        ),
    ] = None,
    runs: Annotated[
        int | None, typer.Option("--runs", min=1, help="Runs per pair and seed (default: the paper's 500).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Redo every stage instead of reusing what exists.")] = False,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Processes for the per-robot stages; default one per core."),
    ] = None,
    as_json: JsonFlag = False,
) -> None:
    """Generate the world's datasets, annotate them, train a generator per robot, draw executed "unknown" samples,
    train the intention space (registered with alias WORLD, WORLD-seedK for more seeds), then run the protocol
    against the density and description baselines and write the report beside the paper's numbers. Re-running
    reuses what is there."""
    from iail_models.protocol_job import ProtocolSettings, run_protocol_job

    settings = replace(ProtocolSettings.for_world(world, size), seeds=seeds)
    if unknown is not None:
        settings = replace(settings, unknown_per_robot=unknown)
    if runs is not None:
        settings = replace(settings, runs=runs)

    stage, log = pipeline_hooks(as_json)
    result = run_protocol_job(
        world, out, settings, force=force, registry_uri=registry_uri, stage=stage, log=log, workers=workers
    )  # fmt: skip
    if as_json:
        print_json(result.to_dict())
        return
    st = result.stages
    console.print(f"\n[bold]{world} protocol done[/bold] in {result.out}")
    console.print(f"  datasets        {st['generate']['datasets']}")
    console.print(f"  generators      {', '.join(st['generators']['refs'].values())}")
    console.print(f"  intention       {st['intention']['ref']} (alias {world})")
    for k in range(1, seeds):
        console.print(f"  seed {k}          {st[f'intention@seed{k}']['ref']} (alias {world}-seed{k})")
    console.print(f"  report          {st['evaluate']['report']}")
    for key, value in sorted(st["evaluate"].get("summary", {}).items()):
        if isinstance(value, int | float):
            console.print(f"  {key:40s} {value}")
    print_stage_times(result)
