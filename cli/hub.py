"""`iail push` / `iail pull`: publish datasets to a Hugging Face-compatible hub and fetch them into the local cache."""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path
from typing import Annotated

import typer

from cli.common import IailTyper, JsonFlag, console, err_console, print_json
from iail_data.hub import pull_dataset, push_dataset

push_app = IailTyper(help="Publish to a Hugging Face-compatible hub (token: HF_TOKEN or `hf auth login`).")
pull_app = IailTyper(help="Fetch from a Hugging Face-compatible hub into the local cache.")

Endpoint = Annotated[
    str | None,
    typer.Option("--endpoint", help="Hub URL for a self-hosted hub; default HF_ENDPOINT, else huggingface.co."),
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
    with err_console.status(f"pushing {path} to {repo_id}", spinner="dots") if not as_json else nullcontext():
        result = push_dataset(path, repo_id, endpoint=endpoint, branch=branch, private=private, license=license)
    if as_json:
        print_json(result)
        return
    console.print(f"pushed {result.episodes} episodes ({result.frames} frames) to {result.url}")
    console.print(f"commit {result.commit}, tag {result.tag}; {result.files_sent} file(s) sent, "
                  f"{result.files_deleted} removed")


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
    result = pull_dataset(repo_id, revision=revision, dest=output, endpoint=endpoint)
    if as_json:
        print_json(result)
        return
    console.print(f"pulled {result.repo_id}@{result.revision} (commit {result.commit[:12]}): robot "
                  f"{result.robot_type or '-'}, {result.episodes} episodes, {result.frames} frames")
    console.print(f"into {result.root}")
