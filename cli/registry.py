"""`iail registry`: the registered generators and intention bundles, their versions, aliases, lineage and files."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from iail_models.registry.models import ModelRegistry
from rich.table import Table

from cli.common import IailTyper, JsonFlag, console, print_json

app = IailTyper(help="MLflow-backed model registry: versions, aliases, lineage, export/import (`mlflow ui` works too).")
alias_app = IailTyper(help="Point an alias (production, candidate, any) at a version, or remove it.")
app.add_typer(alias_app, name="alias")

UriOpt = Annotated[
    str | None, typer.Option("--registry-uri", help="MLflow URI (default $IAIL_REGISTRY_URI or the SQLite file).")
]
RefArg = Annotated[str, typer.Argument(help="NAME, NAME@ALIAS, NAME/VERSION or models:/... ")]


def _registry(uri: str | None) -> ModelRegistry:
    from iail_models.registry.models import ModelRegistry

    return ModelRegistry(uri=uri)


@app.command("list")
def list_(registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """Every registered model with its latest version and aliases."""
    models = _registry(registry_uri).list_models()
    if as_json:
        print_json(models)
        return
    if not models:
        console.print("no registered models")
        return
    table = Table()
    for col in ("name", "latest", "versions", "aliases"):
        table.add_column(col)
    for m in models:
        aliases = ", ".join(f"{a}->{v}" for a, v in sorted(m["aliases"].items())) or "-"
        table.add_row(m["name"], str(m["latest_version"]), str(m["versions"]), aliases)
    console.print(table)


@app.command()
def show(ref: RefArg, registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """One version: aliases, tags, run, metrics."""
    info = _registry(registry_uri).version_info(ref)
    if as_json:
        print_json(info)
        return
    console.print(f"[bold]{info.ref}[/bold]  aliases: {', '.join(info.aliases) or '-'}  run {info.run_id}")
    if info.description:
        console.print(info.description)
    for key, value in sorted(info.tags.items()):
        console.print(f"  tag {key} = {value}")
    for key, value in sorted(info.metrics.items()):
        console.print(f"  metric {key} = {value:.4g}")


@alias_app.command("set")
def alias_set(ref: RefArg, alias: str, registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """Point ALIAS of the model at the version REF names."""
    info = _registry(registry_uri).set_alias(ref, alias)
    if as_json:
        print_json({"name": info.name, "version": info.version, "alias": alias})
    else:
        console.print(f"models:/{info.name}@{alias} -> version {info.version}")


@alias_app.command("remove")
def alias_remove(name: str, alias: str, registry_uri: UriOpt = None) -> None:
    """Remove ALIAS from model NAME."""
    _registry(registry_uri).remove_alias(name, alias)
    console.print(f"removed models:/{name}@{alias}")


@app.command()
def lineage(ref: RefArg, registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """The datasets (repo id, path, content hash), annotation sets, config, seed and code a version came from."""
    info = _registry(registry_uri).lineage(ref)
    if as_json:
        print_json(info)
        return
    console.print(f"[bold]{info['model']}[/bold]  run {info['run_id']}  seed {info.get('seed')}")
    code = info.get("code", {})
    console.print(f"code: iail {code.get('iail_version')}, commit {code.get('git_commit')}")
    for d in info.get("datasets", []):
        console.print(
            f"  {d['role']:8s} {d['repo_id']}  robot {d['robot']}  sha256 {d['content_sha256'][:16]}  "
            f"annotations {d.get('annotation_set_version') or '-'}  {d['path']}"
        )


@app.command()
def compare(ref_a: RefArg, ref_b: RefArg, registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """Metrics of two versions side by side, and the params that differ."""
    result = _registry(registry_uri).compare(ref_a, ref_b)
    if as_json:
        print_json(result)
        return
    table = Table(title=f"{result['a']}  vs  {result['b']}")
    for col in ("metric", "a", "b", "b - a"):
        table.add_column(col)

    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.4g}"

    for key, row in result["metrics"].items():
        table.add_row(key, fmt(row["a"]), fmt(row["b"]), fmt(row.get("delta")))
    console.print(table)
    for key, row in result["params_that_differ"].items():
        console.print(f"  param {key}: {row['a']} -> {row['b']}")


@app.command("export")
def export(ref: RefArg, out: Path, registry_uri: UriOpt = None, as_json: JsonFlag = False) -> None:
    """Write a folder ready for a hub: model.safetensors, config.json, lineage.json, README.md model card."""
    from iail_models.registry.hub_folder import export_model

    folder = export_model(_registry(registry_uri), ref, out)
    if as_json:
        print_json({"folder": folder, "files": sorted(p.name for p in folder.iterdir())})
    else:
        console.print(f"exported {ref} to {folder}")


@app.command("import")
def import_(
    folder: Path,
    name: Annotated[str | None, typer.Option("--name", help="Registered model name (default from the config).")] = None,
    alias: Annotated[list[str] | None, typer.Option("--alias", help="Alias(es) for the new version.")] = None,
    registry_uri: UriOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Register an exported folder (or one downloaded from a hub) as a new version."""
    from iail_models.registry.hub_folder import import_model

    info = import_model(_registry(registry_uri), folder, name, alias or [])
    if as_json:
        print_json({"name": info.name, "version": info.version, "aliases": info.aliases})
    else:
        console.print(f"registered {info.ref}")
