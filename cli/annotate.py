"""`iail annotate`: language labels for trajectory datasets (auto, review sheets, interactive, show, stats, unknown)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from iail_data.annotation.rules import RuleSet
    from iail_data.annotation.vocabulary import Vocabulary
from rich.table import Table

from cli.common import IailTyper, JsonFlag, console, print_json, progress_bar

RANKED_CANDIDATES = 1024  # --rank-with's default: Pepper's best of 1,024 misses 24-37% of its picks (lab notebook)

app = IailTyper(help="Language labels for trajectories: 3-5 levels, detailed -> concise; review; 'unknown' samples.")

DatasetPath = Annotated[Path, typer.Argument(help="A LeRobot v3 dataset directory (one robot).")]
RulesOption = Annotated[
    Path | None, typer.Option("--rules", help="Rule file (YAML) for episodes without a structured intent.")
]
VocabOption = Annotated[
    list[Path] | None, typer.Option("--vocab", help="Vocabulary file(s); default: every datasets/vocab/*.yaml.")
]
AnnotatorOption = Annotated[str, typer.Option("--annotator", help="Who is labelling (default: $USER).")]


def _vocab(paths: list[Path] | None) -> Vocabulary:
    from iail_data.annotation.vocabulary import load_vocabulary

    return load_vocabulary(list(paths) if paths else None)


def _rules(path: Path | None, vocab: Vocabulary) -> RuleSet | None:
    from iail_data.annotation.rules import load_rules

    return load_rules(path, vocab) if path is not None else None


@app.command()
def auto(
    path: DatasetPath,
    rules: RulesOption = None,
    variants: Annotated[int, typer.Option(help="Synonym/phrasing variants per episode.", min=0)] = 2,
    seed: Annotated[int, typer.Option(help="Seed of the variants.")] = 0,
    vocab: VocabOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Label episodes from their simulated intents (and rules for the rest) as a new annotation set."""
    from iail_data.annotation.auto import auto_annotate

    v = _vocab(vocab)
    result = auto_annotate(path, v, _rules(rules, v), variants=variants, seed=seed)
    if as_json:
        print_json(result)
        return
    sources = ", ".join(f"{n} from {s}" for s, n in sorted(result.by_source.items()))
    console.print(
        f"{result.root}: annotation set {result.version}: {result.labelled}/{result.episodes} episodes "
        f"labelled ({sources}), {result.labels} labels"
    )
    if result.unlabelled:
        console.print(f"{len(result.unlabelled)} episodes kept their previous labels: {_id_list(result.unlabelled)}")


@app.command("export")
def export_(
    path: DatasetPath,
    sheet: Annotated[Path, typer.Argument(help="Sheet to write: .csv or .jsonl.")],
    rules: RulesOption = None,
    unlabelled: Annotated[bool, typer.Option("--unlabelled", help="Only episodes without labels yet.")] = False,
    vocab: VocabOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Write an editable review sheet: summary, current labels and suggestions per episode; edit the labels column."""
    from iail_data.annotation.sheet import export_sheet

    v = _vocab(vocab)
    result = export_sheet(path, sheet, v, _rules(rules, v), only_unlabelled=unlabelled)
    if as_json:
        print_json(result)
        return
    console.print(
        f"{result.path}: {result.rows} episodes, {result.with_suggestions} with suggestions; "
        f"edit the 'labels' column (labels separated by ' | ', most detailed first), then "
        f"`iail annotate import {result.path}`"
    )


@app.command("import")
def import_(
    sheets: Annotated[list[Path], typer.Argument(help="Edited sheet(s), one per dataset.")],
    dataset: Annotated[
        Path | None, typer.Option("--dataset", help="Dataset to import into (default: the one the sheet names).")
    ] = None,
    annotator: AnnotatorOption = "",
    vocab: VocabOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Validate the whole sheet, then store every changed row as one new annotation set (all or nothing)."""
    from iail_data.annotation.sheet import import_sheets

    results = import_sheets(sheets, dataset, _vocab(vocab), annotator=annotator)
    if as_json:
        print_json(results)
        return
    for r in results:
        if r.version:
            console.print(
                f"{r.root}: annotation set {r.version}: {len(r.changed)} episodes changed, {r.unchanged} unchanged"
            )
        else:
            console.print(f"{r.root}: no changes ({r.unchanged} rows as exported); nothing written")


@app.command()
def label(
    path: DatasetPath,
    rules: RulesOption = None,
    annotator: AnnotatorOption = "",
    vocab: VocabOption = None,
) -> None:
    """Go through unlabelled episodes in the terminal: accept the suggestion, edit, skip, or quit (and resume later)."""
    from iail_data.annotation.labeller import run_labeller

    v = _vocab(vocab)
    run_labeller(path, v, _rules(rules, v), annotator=annotator, say=typer.echo)


@app.command()
def show(
    path: DatasetPath,
    episode: Annotated[int | None, typer.Option("--episode", "-e", help="Only this episode.")] = None,
    version: Annotated[str | None, typer.Option("--version", help="Annotation set (default: current).")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Labels per episode with their level, source and annotator."""
    from iail_data.annotation.store import read_episode_labels

    labels = read_episode_labels(path, version)
    if episode is not None:
        if episode not in labels:
            raise typer.BadParameter(f"{path}: no episode {episode} (it has {len(labels)})", param_hint="--episode")
        labels = {episode: labels[episode]}
    if as_json:
        print_json({str(i): [lb.to_dict() for lb in lbs] for i, lbs in labels.items()})
        return
    table = Table()
    for col in ("episode", "level", "variant", "label", "source", "annotator"):
        table.add_column(col, overflow="fold")
    for i, lbs in labels.items():
        for k, lb in enumerate(lbs):
            table.add_row(
                str(i) if k == 0 else "", str(lb.level), str(lb.variant), lb.text, lb.source, lb.annotator or "-"
            )
    console.print(table)


@app.command()
def stats(
    path: DatasetPath,
    version: Annotated[str | None, typer.Option("--version", help="Annotation set (default: current).")] = None,
    top: Annotated[int, typer.Option(help="How many of the most frequent labels to list.")] = 10,
    as_json: JsonFlag = False,
) -> None:
    """Coverage, labels per level and source, labels per episode, the most frequent labels, unlabelled episodes."""
    from iail_data.annotation.report import annotation_stats

    s = annotation_stats(path, version, top=top)
    if as_json:
        print_json({**s.__dict__, "coverage": s.coverage})
        return
    console.print(
        f"{s.root}: annotation set {s.version or 'none (dataset tasks only)'}"
        f" (versions: {', '.join(s.versions) or '-'})"
    )
    console.print(f"coverage: {s.labelled}/{s.episodes} episodes labelled ({100 * s.coverage:.0f}%), {s.labels} labels")
    console.print("per level: " + ", ".join(f"{lvl}: {n}" for lvl, n in s.per_level.items()))
    console.print("per source: " + ", ".join(f"{src}: {n}" for src, n in s.per_source.items()))
    per_episode = ", ".join(f"{k} levels: {n} episodes" for k, n in s.levels_per_episode.items())
    console.print(f"levels per episode: {per_episode}")
    console.print("labels per episode: " + ", ".join(f"{k}: {n}" for k, n in s.labels_per_episode.items()))
    console.print("most frequent:")
    for text, n in s.most_frequent:
        console.print(f"  {n:6d}  {text}")
    console.print(f"unlabelled: {_id_list(s.unlabelled) if s.unlabelled else 'none'}")


def _id_list(ids: list[int], limit: int = 20) -> str:
    shown = ", ".join(str(i) for i in ids[:limit])
    return shown + (f" ... ({len(ids)} in all)" if len(ids) > limit else "")


@app.command()
def unknown(
    path: DatasetPath,
    model: Annotated[str, typer.Option("--model", help="The robot's generator: models:/NAME@ALIAS or a folder.")],
    count: Annotated[int, typer.Option("--count", help="How many samples to draw.", min=1)] = 256,
    mode: Annotated[
        str | None, typer.Option(help="paper | executed | novelty (default: executed where a simulated world exists).")
    ] = None,
    robot: Annotated[str | None, typer.Option("--robot", help="Check dataset and generator are this robot's.")] = None,
    world: Annotated[str | None, typer.Option("--world", help="World executing samples (default: spec's).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the state picks and of z.")] = 0,
    quantile: Annotated[
        float,
        typer.Option(
            help="novelty: keep samples beyond this quantile of the data's own nearest-neighbour distances.",
            min=0.0,
            max=1.0,
        ),
    ] = 0.95,
    out: Annotated[Path | None, typer.Option("--out", help="Companion dataset (default: PATH-unknown).")] = None,
    replace: Annotated[bool, typer.Option("--replace", help="Replace an existing companion dataset.")] = False,
    take_away: Annotated[
        bool,
        typer.Option(
            "--take-away",
            help="executed: draw where each pick's item is gone, its class taken away (hard negatives: reaches for "
            "what is not there).",
        ),
    ] = False,
    rank_with: Annotated[
        str | None,
        typer.Option(
            "--rank-with",
            help="An intention bundle: at each state keep the best of --candidates by Eq. 10 against the episode's "
            "own motion (hard negatives: what imitation would execute).",
        ),
    ] = None,
    candidates: Annotated[
        int | None, typer.Option("--candidates", help="With --rank-with: candidates drawn per state [1024].", min=1)
    ] = None,
    phase: Annotated[
        list[str] | None, typer.Option("--phase", help="Draw only at episodes of this phase (repeatable): picking.")
    ] = None,
    misses_only: Annotated[
        bool,
        typer.Option("--misses-only", help="executed: store only samples that do not achieve their episode's intent."),
    ] = False,
    as_json: JsonFlag = False,
) -> None:
    """Draw action sequences from the robot's generator (z from the prior) at dataset states; store them labelled."""
    from iail_data.annotation.unknown import draw_unknown_samples
    from iail_data.dataset_inspect import dataset_info
    from iail_data.errors import IailError
    from iail_models.loading import GeneratorSampler

    info = dataset_info(path)
    if robot is not None and info.robot_type != robot:
        raise IailError(f"{path}: holds robot {info.robot_type!r}, not {robot!r}")
    try:
        sampler = GeneratorSampler.from_ref(model)
    except Exception as exc:  # registry and file errors of every kind: the user needs the reference and the reason
        raise IailError(f"{model}: cannot load the generator ({exc})") from None
    if sampler.robot != info.robot_type:
        raise IailError(f"{model}: is the generator of {sampler.robot!r}, the dataset holds {info.robot_type!r}")
    if candidates is not None and rank_with is None:
        raise IailError("--candidates: is the number of candidates --rank-with ranks; name a bundle with --rank-with")
    candidates = candidates or RANKED_CANDIDATES
    executor = _executor(path, info.robot_type, world, mode)
    ranking = f"ranking {candidates} candidates at each start"
    with progress_bar(ranking, count, enabled=rank_with is not None and not as_json) as bar:
        if rank_with is not None:
            sampler = _ranked(sampler, rank_with, candidates, path, bar.advance)
        result = draw_unknown_samples(
            path,
            sampler,
            count,
            seed=seed,
            mode=mode,
            executor=executor,
            out=out,
            novelty_quantile=quantile,
            replace=replace,
            take_away=take_away,
            phases=tuple(phase or ()),
            misses_only=misses_only,
        )
    if as_json:
        print_json({**result.__dict__, "valid_rate": result.valid_rate})
        return
    console.print(
        f"{result.out}: {result.stored}/{result.drawn} samples stored ({result.mode}), "
        f"{result.unknown} labelled 'unknown', annotation set {result.version}"
    )
    if result.mode == "executed":
        console.print(
            f"valid (achieved a task): {100 * result.valid_rate:.0f}%; achieved: "
            + (", ".join(f"{k} {n}" for k, n in result.achieved.items()) or "-")
            + "; each stored with the run it made"
        )
    if result.missed is not None:
        console.print(f"kept the {result.missed} of {result.drawn} samples that missed their episode's intent")
    if result.novelty_threshold is not None:
        console.print(f"novelty threshold {result.novelty_threshold:.3f} (quantile {quantile})")


def _ranked(sampler, bundle_ref: str, candidates: int, path: Path, progress):
    """The generator's candidates ranked by the intention bundle `bundle_ref` (`iail_models.hard_negatives`),
    checked against the dataset at `path`."""
    from iail_data.errors import IailError
    from iail_models.hard_negatives import RankedSampler
    from iail_models.loading import load_bundle

    try:
        bundle = load_bundle(bundle_ref)
    except Exception as exc:  # registry and file errors of every kind, as for the generator
        raise IailError(f"{bundle_ref}: cannot load the intention bundle ({exc})") from None
    bundle.check_dataset(path)
    return RankedSampler(
        sampler.generator, bundle, candidates, sampler.provenance(), bundle.extra.get("provenance", {}), progress
    )


def _executor(path: Path, robot: str, world: str | None, mode: str | None):
    """The simulated world's executor when the mode wants one (executed, or the default for simulated data)."""
    from iail_data.annotation.sim_executor import WorldExecutor
    from iail_data.episode_metadata import read_episode_metadata
    from iail_data.robot_spec import get_robot_spec

    if mode in ("paper", "novelty"):
        return None
    world = world or get_robot_spec(robot).world
    records = read_episode_metadata(path)
    simulated = bool(records) and all("episode_seed" in r for r in records)
    if world is None or (mode is None and not simulated):
        return None
    return WorldExecutor(world, robot)
