"""`iail ingest`: turn MCAP / ROS 2 bags, CSV / Parquet tables and LeRobot datasets into per-robot datasets."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from iail_data.ingest.pipeline import IngestOptions
    from iail_data.ingest.report import IngestReport

from cli.common import IailTyper, JsonFlag, console, err_console, print_json, progress_bar

app = IailTyper(help="Ingest real recordings into per-robot LeRobot v3 datasets through an ingest contract.")

ContractArg = Annotated[Path, typer.Argument(help="The ingest contract YAML (see datasets/contracts/).")]
OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Dataset directory to write (must not exist).")]
DryRunOpt = Annotated[bool, typer.Option("--dry-run", help="Print what would be written; write nothing.")]
StrictOpt = Annotated[bool, typer.Option("--strict", help="An episode shorter than the horizon is an error.")]
AppendOpt = Annotated[bool, typer.Option("--append", help="Add the episodes to an existing dataset at --out.")]
RepoIdOpt = Annotated[str | None, typer.Option("--repo-id", help="repo_id recorded in the dataset (local/<robot>).")]


def _options(out: Path | None, dry_run: bool, strict: bool, append: bool, repo_id: str | None) -> IngestOptions:
    from iail_data.ingest.pipeline import IngestOptions

    return IngestOptions(out=out, dry_run=dry_run, strict=strict, append=append, repo_id=repo_id)


def _ingest(
    kind: str, contract: Path, source: list[Path] | str, total: int | None, options: IngestOptions, as_json: bool
) -> None:
    """Read the contract, run the `kind` pipeline over `source` (files, or a LeRobot dataset) with a progress bar of
    `total` steps (None: the pipeline does not know ahead), and print its report."""
    from iail_data.ingest import pipeline
    from iail_data.ingest.contract import load_contract

    run = {"mcap": pipeline.ingest_mcap, "table": pipeline.ingest_table, "lerobot": pipeline.ingest_lerobot}[kind]
    ctr, spec = load_contract(contract)
    with progress_bar(f"ingest {kind}", total=total, enabled=not as_json) as bar:
        report = run(ctr, spec, source, options, lambda _: bar.advance())
    _print_report(report, as_json)


def _print_report(report: IngestReport, as_json: bool) -> None:
    for warning in report.warnings:
        err_console.print(f"warning: {warning}")
    if as_json:
        print_json(report.to_dict())
        return
    for src in report.sources:
        console.print(
            f"[bold]{src.source}[/bold]: {src.ticks} ticks, {len(src.episodes)} episode(s), "
            f"{src.frames} frames, dropped ticks {src.dropped_ticks}, short episodes skipped "
            f"{src.short_skipped}"
        )
        for t in src.topics:
            console.print(
                f"  topic {t.topic}  {t.type_name}  {t.messages} messages  {t.rate_hz:.2f} Hz  {t.time_base} time",
                soft_wrap=True,
            )
        if src.other_topics:
            others = ", ".join(f"{t} ({kind}, {n})" for t, (kind, n) in src.other_topics.items())
            console.print(f"  not read: {others}", soft_wrap=True)
        for i, ep in enumerate(src.episodes):
            console.print(f"  episode {i}: {ep.frames} frames from {ep.start_time_ns} ns, task {ep.task!r}")
    verb = "would write" if report.dry_run else "wrote"
    console.print(
        f"{verb} {report.episodes} episode(s), {report.frames} frames of robot {report.robot}"
        + ("" if report.dry_run else f" to {report.out}")
        + f"; {report.short_skipped} short episode(s) skipped"
    )


@app.command()
def mcap(
    contract: ContractArg,
    files: Annotated[list[Path], typer.Argument(help="MCAP files (one ROS 2 bag each).")],
    out: OutOpt = None,
    dry_run: DryRunOpt = False,
    strict: StrictOpt = False,
    append: AppendOpt = False,
    repo_id: RepoIdOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Ingest MCAP files: `iail ingest mcap datasets/contracts/cub1.yaml flight.mcap --out cub1_ds`."""
    _ingest("mcap", contract, files, len(files), _options(out, dry_run, strict, append, repo_id), as_json)


@app.command()
def table(
    contract: ContractArg,
    files: Annotated[list[Path], typer.Argument(help="CSV or Parquet files.")],
    out: OutOpt = None,
    dry_run: DryRunOpt = False,
    strict: StrictOpt = False,
    append: AppendOpt = False,
    repo_id: RepoIdOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Ingest CSV / Parquet tables with a column mapping and an episode column."""
    _ingest("table", contract, files, len(files), _options(out, dry_run, strict, append, repo_id), as_json)


@app.command()
def lerobot(
    contract: ContractArg,
    source: Annotated[str, typer.Argument(help="A LeRobot v3 dataset directory, or a repo id in the local cache.")],
    out: OutOpt = None,
    dry_run: DryRunOpt = False,
    strict: StrictOpt = False,
    append: AppendOpt = False,
    repo_id: RepoIdOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Ingest an existing LeRobot v3 dataset with a feature mapping, keeping its task strings as labels."""
    _ingest("lerobot", contract, source, None, _options(out, dry_run, strict, append, repo_id), as_json)
