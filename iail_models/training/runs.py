"""A training run end to end: load the data, train (alone or under torchrun), save the model, register it with lineage.

These are the functions `iail train generator|intention` call; on DDP ranks other than 0 they only train.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from iail_data.paths import home_subdir
from iail_data.trajectory import load_trajectories
from iail_models.bundle import IntentionBundle, spec_or_none
from iail_models.data import TrainingDataError, build_corpus, load_labelled_dataset
from iail_models.imitation.thresholds import Thresholds
from iail_models.registry.lineage import LINEAGE_FILE, code_version, dataset_lineage
from iail_models.registry.models import ModelRegistry, replace_folder, stage_folder
from iail_models.registry.refs import INTENTION_MODEL, generator_model_name
from iail_models.registry.store import Registry
from iail_models.registry.tracking import MlflowTracker
from iail_models.training.checkpoint import latest_checkpoint
from iail_models.training.distributed import DistContext, init_distributed
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from iail_models.training.tracker import MemoryTracker, Tracker

GENERATOR_EXPERIMENT = "iail-generators"
INTENTION_EXPERIMENT = "iail-intention"


@dataclass
class TrainingOutcome:
    kind: str
    steps_done: int
    steps_total: int
    final_loss: float | None
    metrics: dict[str, float]
    run_dir: Path
    model_dir: Path | None = None
    model_name: str | None = None
    version: int | None = None
    run_id: str | None = None
    losses: list[float] = field(default_factory=list)
    # Trained without the registry: the params and metric history a live run would have logged, kept so that
    # `register_trained` can log them when it registers the model (a plain dict: it crosses process boundaries).
    recorded: dict[str, Any] | None = None

    @property
    def complete(self) -> bool:
        return self.steps_done >= self.steps_total

    @property
    def model_ref(self) -> str | None:
        return f"models:/{self.model_name}/{self.version}" if self.model_name and self.version else None


def default_run_dir(kind: str, key: str, seed: int) -> Path:
    return home_subdir("runs") / f"{kind}-{key}-seed{seed}"


def _resumed_run_id(run_dir: Path) -> str | None:
    path = latest_checkpoint(run_dir / "checkpoints")
    if path is None:
        return None
    return str(torch.load(path, map_location="cpu", weights_only=True).get("run_id") or "") or None


def _tracker(
    dist: DistContext, registry: Registry | None, experiment: str, run_name: str, run_dir: Path, resume: bool
) -> Tracker:
    if not dist.is_main or registry is None:
        return MemoryTracker()
    run_id = _resumed_run_id(run_dir) if resume else None
    return MlflowTracker(registry, experiment, run_name=run_name, run_id=run_id)


def _save_model(run_dir: Path, save: Callable[[Path], Any], lineage: dict[str, Any]) -> Path:
    """Build the model folder in a scratch sibling and rename it to run_dir/model."""
    staged = stage_folder(run_dir, "model")
    save(staged)
    (staged / LINEAGE_FILE).write_text(json.dumps(lineage, indent=2, sort_keys=True))
    return replace_folder(staged, run_dir / "model")


def _lineage_tags(lineage: dict[str, Any]) -> dict[str, str]:
    datasets = ",".join(f"{d['repo_id']}@{d['content_sha256'][:12]}" for d in lineage["datasets"])
    sets = sorted({d["annotation_set_version"] for d in lineage["datasets"] if d["annotation_set_version"]})
    return {
        "iail.kind": lineage["kind"],
        "iail.seed": str(lineage["seed"]),
        "iail.datasets": datasets[:4900],
        "iail.annotation_sets": ",".join(sets)[:4900],
        "iail.git_commit": str(lineage["code"].get("git_commit")),
    }


def run_generator_training(
    robot: str,
    data: Path,
    config: GeneratorTrainConfig,
    registry_uri: str | None = None,
    run_dir: Path | None = None,
    resume: bool = False,
    register: bool = True,
    aliases: Sequence[str] = (),
    on_step: Callable[[int, float], None] | None = None,
    stop_after: int | None = None,
) -> TrainingOutcome:
    dist = init_distributed()
    traj = load_trajectories(data)
    if traj.robot != robot:
        raise TrainingDataError(f"{data}: holds robot {traj.robot!r}, not {robot!r}")
    run_dir = Path(run_dir or default_run_dir("generator", robot, config.seed))
    registry = Registry(registry_uri) if register and dist.is_main else None
    tracker = _tracker(dist, registry, GENERATOR_EXPERIMENT, f"generator-{robot}", run_dir, resume)
    run = train_generator(traj, config, run_dir / "checkpoints", resume, tracker, dist, on_step, stop_after)
    outcome = TrainingOutcome(
        "generator", run.steps_done, config.steps, run.losses[-1] if run.losses else None, run.final_metrics,
        run_dir, run_id=tracker.run_id, losses=run.losses, recorded=_recorded(tracker),
    )  # fmt: skip
    if not outcome.complete or not dist.is_main:
        return outcome
    lineage = {
        "kind": "generator",
        "robot": robot,
        "datasets": [dataset_lineage(data, "expert")],
        "config": asdict(config),
        "seed": config.seed,
        "torch_threads": torch.get_num_threads(),  # bit-identical weights need the same count (`--threads`)
        "code": code_version(),
    }
    outcome.model_dir = _save_model(run_dir, run.model.save, lineage)
    if registry is not None and isinstance(tracker, MlflowTracker):
        _register(registry, tracker, outcome, lineage, aliases)
    return outcome


def _register(
    registry: Registry,
    tracker: MlflowTracker,
    outcome: TrainingOutcome,
    lineage: dict[str, Any],
    aliases: Sequence[str],
) -> None:
    """Close the training's run and register its model folder, named, tagged and described by kind."""
    if outcome.kind == "generator":
        robot = lineage["robot"]
        name, identity, extra = generator_model_name(robot), {"iail.robot": robot}, {}
        description = f"state-conditioned VAE generator for robot {robot}"
    else:
        name, identity = INTENTION_MODEL, {"iail.robots": ",".join(lineage["robots"])}
        extra, description = (
            {"iail.loss": lineage["config"]["loss"]},
            f"intention space for {', '.join(lineage['robots'])}",
        )
    tracker.set_tags({"iail.kind": outcome.kind} | identity)
    tracker.finish()
    info = ModelRegistry(registry).register(
        name, outcome.model_dir, tracker.run_id, tags=_lineage_tags(lineage) | identity | extra,
        aliases=list(aliases), description=description,
    )  # fmt: skip
    outcome.model_name, outcome.version, outcome.run_id = info.name, info.version, tracker.run_id


def _recorded(tracker: Tracker) -> dict[str, Any] | None:
    if not isinstance(tracker, MemoryTracker):
        return None
    return {"params": dict(tracker.params), "history": {k: list(v) for k, v in tracker.history.items()}}


def register_trained(
    outcome: TrainingOutcome, registry_uri: str | None = None, aliases: Sequence[str] = ()
) -> TrainingOutcome:
    """Register a model trained without the registry (`register=False`, say in another process: the registry's
    sqlite store takes one writer at a time): an MLflow run with the params and every metric the training recorded,
    as a live run would have logged them, then the model version with its lineage and tags."""
    if outcome.model_dir is None or not outcome.complete or outcome.recorded is None:
        raise TrainingDataError(f"{outcome.run_dir}: {outcome.kind} training did not finish, nothing to register")
    lineage = json.loads((outcome.model_dir / LINEAGE_FILE).read_text())
    registry = Registry(registry_uri)
    experiment, name = {
        "generator": (GENERATOR_EXPERIMENT, f"generator-{lineage.get('robot')}"),
        "intention": (INTENTION_EXPERIMENT, "intention"),
    }[outcome.kind]
    tracker = MlflowTracker(registry, experiment, run_name=name)
    tracker.log_params(outcome.recorded["params"])
    by_step: dict[int, dict[str, float]] = {}
    for key, points in outcome.recorded["history"].items():
        for step, value in points:
            by_step.setdefault(int(step), {})[key] = value
    for step in sorted(by_step):
        tracker.log_metrics(by_step[step], step)
    _register(registry, tracker, outcome, lineage, aliases)
    return outcome


def run_intention_training(
    data: Sequence[Path],
    config: IntentionTrainConfig,
    unknown: Sequence[Path] = (),
    registry_uri: str | None = None,
    run_dir: Path | None = None,
    resume: bool = False,
    register: bool = True,
    aliases: Sequence[str] = (),
    on_step: Callable[[int, float], None] | None = None,
    stop_after: int | None = None,
) -> TrainingOutcome:
    dist = init_distributed()
    datasets = [load_labelled_dataset(p) for p in data] + [load_labelled_dataset(p, unknown=True) for p in unknown]
    corpus = build_corpus(datasets, config.holdout_fraction, config.seed, config.unknown_text)
    run_dir = Path(run_dir or default_run_dir("intention", "-".join(corpus.robots)[:80], config.seed))
    registry = Registry(registry_uri) if register and dist.is_main else None
    tracker = _tracker(dist, registry, INTENTION_EXPERIMENT, "intention", run_dir, resume)
    run = train_intention(corpus, config, run_dir / "checkpoints", resume, tracker, dist, on_step, stop_after)
    outcome = TrainingOutcome(
        "intention", run.steps_done, config.steps, run.losses[-1] if run.losses else None, run.final_metrics,
        run_dir, run_id=tracker.run_id, losses=run.losses, recorded=_recorded(tracker),
    )  # fmt: skip
    if not outcome.complete or not dist.is_main:
        return outcome
    bundle = bundle_from_run(run.model, corpus.vocabulary, config)
    lineage = {
        "kind": "intention",
        "robots": corpus.robots,
        "datasets": [
            dataset_lineage(d.root, "unknown" if d.unknown else "expert", d.annotation_version) for d in datasets
        ],
        "config": asdict(config),
        "seed": config.seed,
        "torch_threads": torch.get_num_threads(),  # bit-identical weights need the same count (`--threads`)
        "code": code_version(),
    }
    outcome.model_dir = _save_model(run_dir, bundle.save, lineage)
    if registry is not None and isinstance(tracker, MlflowTracker):
        _register(registry, tracker, outcome, lineage, aliases)
    return outcome


def bundle_from_run(model, vocabulary: list[str], config: IntentionTrainConfig) -> IntentionBundle:
    return IntentionBundle(
        motion_encoders=model.motion,
        annotation_encoder=model.annotation,
        unknown_text=config.unknown_text,
        thresholds=Thresholds(),
        specs={r: spec_or_none(r) for r in model.robots},
        loss=config.loss,
        logit_scale=model.loss_fn.scale,
        vocabulary=list(vocabulary),
    )
