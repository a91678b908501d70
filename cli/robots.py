"""`iail robots`: the robot specs under datasets/robots/."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import IailTyper, JsonFlag, console, print_json
from iail_data.robot_spec import RobotSpec, get_robot_spec, list_robot_specs, load_robot_spec

app = IailTyper(help="Robot specs: state, context and action spaces of every robot.")


def _spec_summary(spec: RobotSpec) -> dict:
    return {
        "name": spec.name,
        "embodiment": spec.embodiment,
        "world": spec.world,
        "fps": spec.fps,
        "horizon": spec.horizon,
        "state_dim": spec.state_dim,
        "context_dim": spec.context_dim,
        "action_dim": spec.action_dim,
    }


@app.command("list")
def list_(as_json: JsonFlag = False) -> None:
    """List every robot spec with its sizes."""
    specs = list_robot_specs()
    if as_json:
        print_json([_spec_summary(s) for s in specs])
        return
    table = Table("name", "embodiment", "world", "fps", "horizon", "state", "context", "action")
    for s in specs:
        table.add_row(
            s.name,
            s.embodiment,
            s.world or "-",
            str(s.fps),
            str(s.horizon),
            str(s.state_dim),
            str(s.context_dim),
            str(s.action_dim),
        )
    console.print(table)


@app.command()
def show(name: Annotated[str, typer.Argument(help="Robot name, e.g. tello.")], as_json: JsonFlag = False) -> None:
    """Show one robot spec: every state, context and action feature."""
    spec = get_robot_spec(name)
    if as_json:
        print_json(spec.model_dump(mode="json"))
        return
    console.print(f"[bold]{spec.name}[/bold]  ({spec.embodiment}, world: {spec.world or '-'})")
    console.print(spec.description.strip())
    console.print(f"fps {spec.fps}, horizon {spec.horizon} steps ({spec.horizon / spec.fps:.1f} s)")
    console.print(f"state  ({spec.state_dim}): {', '.join(spec.state.names)}")
    console.print(f"action ({spec.action_dim}): {', '.join(spec.action.names)}")
    if spec.context:
        console.print(f"context ({spec.context_dim}):")
        for block in spec.context:
            console.print(f"  {block.name} [{block.size}]  {block.description}")
    else:
        console.print("context: none")


@app.command()
def validate(paths: Annotated[list[Path], typer.Argument(help="Spec files to check.")]) -> None:
    """Check robot spec files; the first problem is reported as one line naming the file and field."""
    for path in paths:
        spec = load_robot_spec(path)
        console.print(
            f"ok  {path}  ({spec.name}: state {spec.state_dim}, context {spec.context_dim}, action {spec.action_dim})"
        )
