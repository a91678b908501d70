"""`iail push` / `iail pull`: publish datasets to a Hugging Face-compatible hub and fetch them into the local cache."""

from __future__ import annotations

import shutil
import tempfile
from contextlib import nullcontext
from pathlib import Path
from typing import Annotated

import typer

from cli.common import IailTyper, JsonFlag, console, err_console, print_json

push_app = IailTyper(help="Publish to a Hugging Face-compatible hub (token: HF_TOKEN or `hf auth login`).")
pull_app = IailTyper(help="Fetch from a Hugging Face-compatible hub into the local cache.")

Endpoint = Annotated[
    str | None,
    typer.Option("--endpoint", help="Hub URL for a self-hosted hub; default HF_ENDPOINT, else huggingface.co."),
]


RegistryUri = Annotated[
    str | None, typer.Option("--registry-uri", help="MLflow URI (default $IAIL_REGISTRY_URI or the SQLite file).")
]


def register(app: typer.Typer) -> None:
    """Add the `push` and `pull` groups to the root app."""
    app.add_typer(push_app, name="push")
    app.add_typer(pull_app, name="pull")


@push_app.command("dataset")
def push_dataset_cmd(
    path: Annotated[Path, typer.Argument(help="A LeRobot v3 dataset directory.")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="Target repo on the hub, ORG/NAME.")],
    endpoint: Endpoint = None,
    branch: Annotated[str | None, typer.Option(help="Push to this branch (created if missing), not main.")] = None,
    private: Annotated[bool | None, typer.Option("--private/--public", help="Visibility of a new repo.")] = None,
    license: Annotated[str, typer.Option(help="License id for the dataset card.")] = "apache-2.0",
    as_json: JsonFlag = False,
) -> None:
    """Upload a dataset with its card (robot spec, label levels, provenance) in one commit; tag it v3.0."""
    from iail_data.hub import push_dataset

    with err_console.status(f"pushing {path} to {repo_id}", spinner="dots") if not as_json else nullcontext():
        result = push_dataset(path, repo_id, endpoint=endpoint, branch=branch, private=private, license=license)
    if as_json:
        print_json(result)
        return
    console.print(f"pushed {result.episodes} episodes ({result.frames} frames) to {result.url}")
    console.print(
        f"commit {result.commit}, tag {result.tag}; {result.files_sent} file(s) sent, {result.files_deleted} removed"
    )


@pull_app.command("dataset")
def pull_dataset_cmd(
    repo_id: Annotated[str, typer.Argument(help="Dataset repo on the hub, ORG/NAME.")],
    revision: Annotated[str | None, typer.Option(help="Branch, tag or commit (default: main).")] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Directory to write (default: IAIL_HOME/datasets/ORG/NAME).")
    ] = None,
    endpoint: Endpoint = None,
    as_json: JsonFlag = False,
) -> None:
    """Download one revision of a LeRobot v3 dataset; every `iail` command can then use it by path."""
    from iail_data.hub import pull_dataset

    with err_console.status(f"pulling {repo_id}", spinner="dots") if not as_json else nullcontext():
        result = pull_dataset(repo_id, revision=revision, dest=output, endpoint=endpoint)
    if as_json:
        print_json(result)
        return
    console.print(
        f"pulled {result.repo_id}@{result.revision} (commit {result.commit[:12]}): robot "
        f"{result.robot_type or '-'}, {result.episodes} episodes, {result.frames} frames"
    )
    console.print(f"into {result.root}")


@push_app.command("model")
def push_model_cmd(
    ref: Annotated[str, typer.Argument(help="Registered model: NAME, NAME@ALIAS, NAME/VERSION or models:/...")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="Target model repo on the hub, ORG/NAME.")],
    endpoint: Endpoint = None,
    registry_uri: RegistryUri = None,
    private: Annotated[bool | None, typer.Option("--private/--public", help="Visibility of a new repo.")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Export the version from the registry (safetensors, config, lineage, model card) and push it in one commit."""
    from iail_data.hub import push_folder
    from iail_models.registry.hub_folder import export_model
    from iail_models.registry.models import ModelRegistry

    scratch = Path(tempfile.mkdtemp(prefix="iail-push-model-"))
    try:
        folder = export_model(ModelRegistry(uri=registry_uri), ref, scratch / "model")
        with err_console.status(f"pushing {ref} to {repo_id}", spinner="dots") if not as_json else nullcontext():
            result = push_folder(
                folder, repo_id, repo_type="model", endpoint=endpoint, private=private, message=f"iail push: {ref}"
            )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    if as_json:
        print_json(result)
        return
    console.print(
        f"pushed {ref} to {result.url}: commit {result.commit}, {result.files_sent} file(s) sent, "
        f"{result.files_deleted} removed"
    )


@pull_app.command("model")
def pull_model_cmd(
    repo_id: Annotated[str, typer.Argument(help="Model repo on the hub, ORG/NAME.")],
    revision: Annotated[str | None, typer.Option(help="Branch, tag or commit (default: main).")] = None,
    name: Annotated[str | None, typer.Option("--name", help="Registered model name (default from the config).")] = None,
    alias: Annotated[list[str] | None, typer.Option("--alias", help="Alias(es) for the new version.")] = None,
    endpoint: Endpoint = None,
    registry_uri: RegistryUri = None,
    as_json: JsonFlag = False,
) -> None:
    """Download a model repo into IAIL_HOME/hub/models/ORG/NAME/COMMIT and register it as a new version."""
    from iail_data.hub import pull_folder
    from iail_models.registry.hub_folder import import_model
    from iail_models.registry.models import ModelRegistry

    with err_console.status(f"pulling {repo_id}", spinner="dots") if not as_json else nullcontext():
        pulled = pull_folder(repo_id, repo_type="model", revision=revision, endpoint=endpoint)
    try:
        info = import_model(ModelRegistry(uri=registry_uri), pulled.root, name, alias or [])
    except Exception:
        if pulled.fresh:  # a download the registry refuses is not kept in the cache either
            shutil.rmtree(pulled.root, ignore_errors=True)
        raise
    if as_json:
        print_json(
            {
                "repo_id": pulled.repo_id,
                "revision": pulled.revision,
                "commit": pulled.commit,
                "model": info.ref,
                "name": info.name,
                "version": info.version,
                "aliases": info.aliases,
            }
        )
        return
    console.print(
        f"pulled {pulled.repo_id}@{pulled.revision} (commit {pulled.commit[:12]}) and registered "
        f"{info.ref}" + (f" as {', '.join(info.aliases)}" if info.aliases else "")
    )
