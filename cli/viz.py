"""`iail viz`: Rerun recordings of what the toolkit holds, saved headless as .rrd or shown in a viewer."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from cli.common import (
    AllocationOpt,
    ChainCheckOpt,
    ConsensusOpt,
    ExactFirstOpt,
    GeneratorsOpt,
    IailTyper,
    IntentCheckOpt,
    JsonFlag,
    MinPassingOpt,
    PickConsensusOpt,
    console,
    generator_refs,
    print_json,
)
from iail_data.errors import IailError
from iail_data.paths import home_subdir

app = IailTyper(help="Rerun views: --save FILE.rrd (the default, headless), --spawn a viewer, or --serve one.")


@app.command()
def episode(
    dataset: Annotated[Path, typer.Argument(help="A LeRobot v3 dataset directory.")],
    episode: Annotated[int, typer.Option("--episode", "-e", help="Episode index.")] = 0,
    save: Annotated[Path | None, typer.Option(help="Write the recording here (.rrd).")] = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open a native Rerun viewer instead.")] = False,
    serve: Annotated[bool, typer.Option("--serve", help="Serve a web viewer until Ctrl-C instead.")] = False,
    as_json: JsonFlag = False,
) -> None:
    """State and action curves, the robot's path and every label with its level, on `frame` and `time`."""
    from iail_models.viz.episode import save_episode_view, serve_episode_view, spawn_episode_view

    if sum([save is not None, spawn, serve]) > 1:
        raise IailError("choose one of --save FILE, --spawn, --serve")
    if spawn:
        summary = spawn_episode_view(dataset, episode)
    elif serve:
        rec, url, summary = serve_episode_view(dataset, episode)
        console.print(
            f"serving {summary.robot} episode {episode} at {url} (web viewer on http://localhost:9090); Ctrl-C to stop"
        )
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            rec.disconnect()
        return
    else:
        out = save or home_subdir("recordings") / f"{dataset.resolve().name}-episode-{episode}.rrd"
        summary = save_episode_view(dataset, episode, out)
    if as_json:
        print_json(summary)
        return
    where = f"saved {summary.path}" if summary.path else "sent to the viewer"
    console.print(
        f"{where}: {summary.robot} episode {summary.episode}, {summary.frames} frames, "
        f"{len(summary.entities)} entities, {len(summary.labels)} label(s), "
        f"path(s): {', '.join(summary.paths) or 'none'}"
    )


@app.command()
def embeddings(
    model: Annotated[str, typer.Option("--model", help="Intention bundle: registry ref or exported folder.")],
    data: Annotated[list[Path], typer.Option("--data", help="Datasets to embed, one per robot (repeat).")],
    method: Annotated[str, typer.Option(help="Projection to 3D: pca or tsne.")] = "pca",
    seed: Annotated[int, typer.Option(help="Seed of the t-SNE projection.")] = 0,
    save: Annotated[Path | None, typer.Option(help="Write the recording here (.rrd).")] = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open a native Rerun viewer instead.")] = False,
    serve: Annotated[bool, typer.Option("--serve", help="Serve a web viewer until Ctrl-C instead.")] = False,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", help="MLflow URI of the registry.")] = None,
    as_json: JsonFlag = False,
) -> None:
    """The intention space: trajectories coloured by robot, label texts and "unknown" as anchors, latent metrics."""
    from iail_models.loading import load_bundle
    from iail_models.viz.embeddings import METHODS, embed_datasets, save_embedding_view, show_embedding_view

    if sum([save is not None, spawn, serve]) > 1:
        raise IailError("choose one of --save FILE, --spawn, --serve")
    if method not in METHODS:
        raise IailError(f"--method {method!r} is not one of {', '.join(METHODS)}")
    es = embed_datasets(load_bundle(model, data, registry_uri=registry_uri), list(data))
    if spawn or serve:
        rec, summary = show_embedding_view(es, method, seed, serve=serve)
        if serve:
            console.print("serving the web viewer on http://localhost:9090; Ctrl-C to stop")
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                rec.disconnect()
            return
    else:
        summary = save_embedding_view(es, save or home_subdir("recordings") / "embeddings.rrd", method, seed)
    if as_json:
        print_json(summary)
        return
    where = f"saved {summary.path}" if summary.path else "sent to the viewer"
    console.print(
        f"{where}: {summary.trajectories} trajectories of {', '.join(summary.robots)} "
        f"({summary.unknown_samples} unknown), {summary.anchors} label anchors, {summary.method}"
    )


@app.command()
def rollout(
    model: Annotated[str, typer.Option("--model", help="Intention bundle: models:/iail-intention@production, ...")],
    scenario: Annotated[str, typer.Option("--scenario", help="FILE:N, a scenario file from `iail sim scenarios`.")],
    world: Annotated[str, typer.Option("--world", help="The world (team).")] = "team",
    generator: GeneratorsOpt = None,
    candidates: Annotated[int, typer.Option("--candidates", min=1)] = 256,
    consensus: ConsensusOpt = 1,
    intent_check: IntentCheckOpt = False,
    exact_first: ExactFirstOpt = False,
    chain_check: ChainCheckOpt = False,
    pick_consensus: PickConsensusOpt = None,
    min_passing: MinPassingOpt = 1,
    allocation: AllocationOpt = "best-v",
    seed: Annotated[int, typer.Option("--seed")] = 0,
    save: Annotated[Path | None, typer.Option(help="Write the recording here (.rrd).")] = None,
    registry_uri: Annotated[str | None, typer.Option("--registry-uri", envvar="IAIL_REGISTRY_URI")] = None,
    as_json: JsonFlag = False,
) -> None:
    """The world map and every robot's motion for the demonstration, then for the imitation, on `step` and `time`
    timelines, with each step's decision (chosen robot, top candidates, or why the team stayed inactive)."""
    from iail_models.imitation.decision_rules import DecisionRules
    from iail_models.viz.rollout import save_rollout_view

    if world != "team":
        raise IailError(f"--world {world!r}: team rollouts exist for the team world only")
    path, _, index = scenario.rpartition(":")
    if not path or not index.isdigit():
        raise IailError(f"--scenario {scenario!r}: expected FILE:N")
    rules = DecisionRules(consensus, intent_check, min_passing, allocation, exact_first, chain_check, pick_consensus)
    generators = generator_refs(generator)
    out = save or home_subdir("recordings") / f"rollout-{Path(path).stem}-{index}.rrd"
    summary = save_rollout_view(model, path, int(index), out, generators or None, registry_uri, candidates, seed, rules)
    if as_json:
        print_json(summary)
        return
    console.print(
        f"saved {summary.path}: {summary.steps} steps (demonstration + imitation), {len(summary.entities)} entities"
    )
    for text in summary.decisions:
        console.print(f"  {text}")
