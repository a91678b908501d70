"""The `iail` command: one sub-app per stage of the flow, each a thin layer over one library function."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import Annotated

import typer

from cli import annotate, dataset, hub, ingest, registry, robots, sim, train, viz
from cli import eval as evaluation
from cli.calibrate import calibrate
from cli.common import IailTyper, JsonFlag, console, print_json
from cli.imitate import imitate
from cli.protocol import protocol
from cli.quickstart import quickstart
from iail_data.paths import iail_home

app = IailTyper(help="Intention-Aligned Imitation Learning: heterogeneous robot teams imitate each other by intention.")
app.add_typer(robots.app, name="robots")
app.add_typer(dataset.app, name="dataset")
app.add_typer(sim.app, name="sim")
app.add_typer(ingest.app, name="ingest")
app.add_typer(annotate.app, name="annotate")
hub.register(app)  # the `push` and `pull` groups
app.add_typer(viz.app, name="viz")
app.add_typer(train.app, name="train")
app.add_typer(registry.app, name="registry")
app.add_typer(evaluation.app, name="eval")
app.command(name="imitate")(imitate)
app.command(name="calibrate")(calibrate)
app.command(name="quickstart")(quickstart)
app.command(name="protocol")(protocol)

_COMPONENTS = ("iail", "lerobot", "torch", "rerun-sdk", "mlflow-skinny", "sentence-transformers")


def _versions() -> dict[str, str]:
    out = {}
    for name in _COMPONENTS:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def _print_versions() -> None:
    console.print(f"data home (IAIL_HOME): {iail_home()}")
    for name, ver in _versions().items():
        console.print(f"{name:22s} {ver}")


def _version_callback(value: bool) -> None:
    if value:
        _print_versions()
        raise typer.Exit()


@app.callback()
def _root(
    version_: Annotated[
        bool, typer.Option("--version", callback=_version_callback, is_eager=True, help="Versions and data home.")
    ] = False,
) -> None:
    """Run `iail COMMAND --help` for any command."""


@app.command()
def info(as_json: JsonFlag = False) -> None:
    """Where the data home is and which versions of lerobot, torch, rerun-sdk and mlflow are in use."""
    if as_json:
        print_json({"iail_home": str(iail_home()), "versions": _versions()})
    else:
        _print_versions()


def main() -> None:
    app()


if __name__ == "__main__":
    main()
