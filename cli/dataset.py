"""`iail dataset`: describe and check LeRobot v3 dataset directories."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import IailTyper, JsonFlag, console, print_json

app = IailTyper(help="Inspect and validate LeRobot v3 datasets (ours or anyone's).")

DatasetPath = Annotated[Path, typer.Argument(help="A LeRobot v3 dataset directory.")]


@app.command()
def info(path: DatasetPath, as_json: JsonFlag = False) -> None:
    """Robot type, fps, episodes, frames, features with shapes and label coverage."""
    from iail_data.dataset_inspect import dataset_info

    result = dataset_info(path)
    if as_json:
        print_json({**result.__dict__, "label_coverage": result.label_coverage})
        return
    console.print(f"[bold]{result.root}[/bold]  LeRobot {result.codebase_version}")
    console.print(
        f"robot type {result.robot_type or '-'}, {result.fps} fps, {result.episodes} episodes, "
        f"{result.frames} frames, {result.tasks} tasks, {result.data_files} data file(s), "
        f"{result.size_mb:.2f} MB"
    )
    table = Table()
    table.add_column("feature", no_wrap=True)
    table.add_column("dtype", no_wrap=True)
    table.add_column("shape", no_wrap=True)
    table.add_column("names", overflow="fold")
    for ft in result.features:
        names = ", ".join(ft.names[:6]) + (" ..." if ft.names and len(ft.names) > 6 else "") if ft.names else "-"
        table.add_row(ft.name, ft.dtype, str(tuple(ft.shape)), names)
    console.print(table)
    console.print(
        f"labels: {result.episodes_with_task}/{result.episodes} episodes have a task "
        f"({100 * result.label_coverage:.0f}%)"
    )
    if result.language_columns:
        console.print(
            f"language columns: {', '.join(result.language_columns)}; "
            f"{result.episodes_with_language}/{result.episodes} episodes have language rows"
        )


@app.command()
def validate(path: DatasetPath, as_json: JsonFlag = False) -> None:
    """Check metadata, files, frame indices, timestamps, values and stats; list every problem found."""
    from iail_data.dataset_inspect import validate_dataset

    report = validate_dataset(path)
    if as_json:
        print_json(
            {
                "root": report.root,
                "ok": report.ok,
                "checked": report.checked,
                "problems": [str(p) for p in report.problems],
            }
        )
    elif report.ok:
        console.print(f"ok  {report.root}  (checked: {', '.join(report.checked)})")
    else:
        console.print(f"[red]{len(report.problems)} problem(s)[/red] in {report.root}:")
        for problem in report.problems:
            console.print(f"  {problem}")
    if not report.ok:
        raise typer.Exit(1)
