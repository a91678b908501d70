"""`iail quickstart`: the main job on the simulated team world, from data to report, in one command."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from cli.common import JsonFlag, console, pipeline_hooks, print_json, print_stage_times
from iail_data.errors import IailError


def quickstart(
    out: Annotated[Path | None, typer.Option("--out", help="Output folder (default: IAIL_HOME/quickstart).")] = None,
    size: Annotated[
        str,
        typer.Option(
            "--size",
            help="fast (a smoke test of every stage, ~1 min), default (2-4 min on 2 cores, with the machine's load) "
            "or large (16x the data, wider generators, rollout encoders, 6x the intention steps, 16x the candidates, "
            "the mean of 16 of the 32 best executed, the intent check, a minimum of 8 passing candidates, each step to "
            "the learner with the most; ~20 min on 2 cores).",
        ),
    ] = "default",
    fast: Annotated[bool, typer.Option("--fast", help="The same as --size fast.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Redo every stage instead of reusing what exists.")] = False,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            min=1,
            help="Processes for the per-robot stages (data, generators, unknown samples) and for the evaluation's "
            "ablations beside its protocols; default one per core. Changes the time taken, not the results.",
        ),
    ] = None,
    seeds: Annotated[
        int,
        typer.Option(
            "--seeds",
            min=1,
            help="Training seeds (the paper: 3). Each trains its own generators, 'unknown' samples and intention "
            "spaces on the same data; the report pools them (mean ± SD). Each extra seed adds about 2.5 min at the "
            "default size.",
        ),
    ] = 1,
    as_json: JsonFlag = False,
) -> None:
    """Generate the team world's datasets, annotate them, train the generators, draw "unknown" samples, train the
    intention space, calibrate and register it as `production`, run the team-to-team evaluation with the latent
    metrics, write the report and a Rerun recording of one team rollout. Re-running reuses every stage whose settings
    are unchanged; another size or seed count redoes only the stages made from what changed, and says which."""
    from iail_models.quickstart import QuickstartSettings, run_quickstart

    if fast and size not in ("default", "fast"):
        raise IailError(f"--fast and --size {size} ask for two sizes: give one")
    settings = replace(QuickstartSettings.named("fast" if fast else size), seeds=seeds)

    stage, log = pipeline_hooks(as_json)
    result = run_quickstart(
        out, settings, force=force, registry_uri=registry_uri, stage=stage, log=log, workers=workers
    )  # fmt: skip
    if as_json:
        print_json(result.to_dict())
        return
    st = result.stages
    console.print(f"\n[bold]quickstart done[/bold] in {result.out}")
    console.print(f"  datasets        {st['generate']['datasets']} (held out: {st['generate']['heldout']})")
    console.print(f"  generators      {', '.join(st['generators']['refs'].values())}")
    console.print(f"  unknown samples {len(st['unknown']['datasets'])} companion datasets")
    console.print(f"  intention       {st['intention']['ref']} -> calibrated {st['calibrate']['ref']} (production)")
    console.print(f"  paper's loss    {st['paper_loss']['ref']} (the ablation's intention space)")
    for k in range(1, seeds):
        console.print(f"  seed {k}          {st[f'calibrate@seed{k}']['ref']} (alias seed{k}), its own generators")
    console.print(f"  report          {st['evaluate']['report']}")
    summary = st["evaluate"].get("summary", {})
    for key, value in sorted(summary.items()):
        if isinstance(value, int | float):
            console.print(f"  {key:30s} {value}")
    console.print(f"  recording       {st['rollout']['recording']}  (open with: rerun {st['rollout']['recording']})")
    print_stage_times(result)
