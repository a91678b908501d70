"""`iail train`: the generators, then the intention space, each run logged and registered in the model registry.

Data-parallel: `torchrun --standalone --nproc-per-node N -m cli.app train ...` (gloo on CPU, NCCL on GPUs).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from iail_models.training.runs import TrainingOutcome

from cli.common import IailTyper, JsonFlag, console, print_json, progress_bar

app = IailTyper(help="Train generators and the intention space; every run is logged and registered.")

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="YAML/JSON file of config fields; flags win.")]
StepsOpt = Annotated[int | None, typer.Option("--steps", help="Optimiser steps.")]
BatchOpt = Annotated[int | None, typer.Option("--batch-size", help="Global batch size (split over DDP ranks).")]
LrOpt = Annotated[float | None, typer.Option("--lr", help="Learning rate.")]
LrScheduleOpt = Annotated[
    str | None, typer.Option("--lr-schedule", help="constant (default) or cosine (annealed to 1% over the run).")
]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Seed of initial weights, data order and noise.")]
CkptOpt = Annotated[int | None, typer.Option("--checkpoint-every", help="Write a checkpoint every N steps.")]
RunDirOpt = Annotated[
    Path | None, typer.Option("--run-dir", help="Checkpoints and the saved model (default under IAIL_HOME/runs).")
]  # noqa: E501
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue from the newest checkpoint in the run dir.")]
UriOpt = Annotated[
    str | None, typer.Option("--registry-uri", help="MLflow URI (default $IAIL_REGISTRY_URI or SQLite).")
]  # noqa: E501


def _aliases(values: list[str] | None) -> list[str] | None:
    """Every --alias checked before training starts: a name MLflow refuses would fail only at registration."""
    from iail_models.registry.models import check_alias
    from iail_models.registry.store import RegistryError

    try:
        return None if values is None else [check_alias(a) for a in values]
    except RegistryError as exc:
        raise typer.BadParameter(str(exc)) from None


AliasOpt = Annotated[
    list[str] | None, typer.Option("--alias", help="Alias(es) for the new version.", callback=_aliases)
]
NoRegOpt = Annotated[bool, typer.Option("--no-register", help="Train and save only; log nothing to the registry.")]
AnglesOpt = Annotated[
    bool | None,
    typer.Option(
        "--angle-features/--raw-angles",
        help="Read the state's angle columns (found from the data) as sin and cos too (default), or raw only.",
    ),
]


def _is_main_rank() -> bool:
    return int(os.environ.get("RANK", "0")) == 0


def _report(outcome: TrainingOutcome, as_json: bool) -> None:
    if not _is_main_rank():
        return
    if as_json:
        print_json(
            {
                "kind": outcome.kind,
                "steps_done": outcome.steps_done,
                "final_loss": outcome.final_loss,
                "metrics": outcome.metrics,
                "model": outcome.model_ref,
                "model_dir": outcome.model_dir,
                "run_id": outcome.run_id,
                "run_dir": outcome.run_dir,
            }
        )
        return
    loss = "-" if outcome.final_loss is None else f"{outcome.final_loss:.4f}"
    console.print(f"{outcome.kind}: {outcome.steps_done} steps, final loss {loss}")
    for key, value in sorted(outcome.metrics.items()):
        console.print(f"  {key} = {value:.4g}")
    if outcome.model_ref:
        console.print(f"registered {outcome.model_ref}")
    if outcome.model_dir:
        console.print(f"saved {outcome.model_dir}")


ThreadsOpt = Annotated[
    int | None,
    typer.Option(
        "--threads",
        min=1,
        help="torch's intra-op threads for the training (default: torch's own). The weights come out bit for bit "
        "only at the thread count a model's lineage records (torch_threads; the quickstart's workers train on 1).",
    ),
]


@app.command()
def generator(
    robot: Annotated[str, typer.Option("--robot", help="The robot whose dataset this is.")],
    data: Annotated[Path, typer.Option("--data", help="The robot's LeRobot dataset.")],
    config: ConfigOpt = None,
    steps: StepsOpt = None,
    batch_size: BatchOpt = None,
    lr: LrOpt = None,
    seed: SeedOpt = None,
    beta_kl: Annotated[float | None, typer.Option("--beta-kl", help="Weight of the KL term (Eq. 1).")] = None,
    latent_dim: Annotated[int | None, typer.Option("--latent-dim", help="Size of z.")] = None,
    path_weight: Annotated[
        float | None,
        typer.Option(
            "--path-weight",
            help="Weight of the reconstruction's path term: the squared error of the commands' running sums "
            "(0: per-step error only, as in the paper).",
        ),
    ] = None,
    width: Annotated[int | None, typer.Option("--width", help="Hidden units per layer of both networks.")] = None,
    select_items: Annotated[
        bool | None,
        typer.Option(
            "--select-items/--plain-decoder",
            help="A decoder that selects one perceived item (the state's items_* slots) by attention from z.",
        ),
    ] = None,
    lr_schedule: LrScheduleOpt = None,
    prior: Annotated[
        str | None,
        typer.Option(
            "--prior",
            help="z at sampling time: exemplar (the training episodes' posteriors near the state; default) or "
            "standard (the paper's N(0, I)).",
        ),
    ] = None,
    neighbours: Annotated[
        int | None, typer.Option("--neighbours", help="The exemplar prior's bandwidth, in nearest start states.")
    ] = None,
    prior_kernel: Annotated[
        str | None,
        typer.Option(
            "--prior-kernel",
            help="What 'nearest start state' measures for the exemplar prior: state (every column; default) or body "
            "(the robot's own observation.state, the perceived context left out).",
        ),
    ] = None,
    angle_features: AnglesOpt = None,
    checkpoint_every: CkptOpt = None,
    run_dir: RunDirOpt = None,
    resume: ResumeOpt = False,
    registry_uri: UriOpt = None,
    alias: AliasOpt = None,
    no_register: NoRegOpt = False,
    threads: ThreadsOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Train one robot's state-conditioned VAE generator p(a | s, z) and register it as iail-generator-ROBOT."""
    from iail_models.threads import intra_op_threads
    from iail_models.training.config_file import load_train_config
    from iail_models.training.generator_training import GeneratorTrainConfig
    from iail_models.training.runs import run_generator_training

    overrides = dict(steps=steps, batch_size=batch_size, lr=lr, seed=seed, beta_kl=beta_kl, latent_dim=latent_dim,
                     path_weight=path_weight, width=width, select_items=select_items, lr_schedule=lr_schedule,
                     prior=prior, neighbours=neighbours, prior_kernel=prior_kernel, angle_features=angle_features,
                     checkpoint_every=checkpoint_every)  # fmt: skip
    cfg = load_train_config(GeneratorTrainConfig, config, overrides)
    bar_enabled = not as_json and _is_main_rank()
    with intra_op_threads(threads), progress_bar(f"generator {robot}", cfg.steps, enabled=bar_enabled) as bar:
        outcome = run_generator_training(
            robot, data, cfg, registry_uri, run_dir, resume, not no_register, alias or [],
            on_step=lambda step, loss: bar.advance(1),
        )  # fmt: skip
    _report(outcome, as_json)


@app.command()
def intention(
    data: Annotated[list[Path], typer.Option("--data", help="Labelled datasets, one per robot (repeat).")],
    unknown: Annotated[list[Path] | None, typer.Option("--unknown", help="Companion 'unknown' datasets.")] = None,
    config: ConfigOpt = None,
    steps: StepsOpt = None,
    batch_size: BatchOpt = None,
    lr: LrOpt = None,
    seed: SeedOpt = None,
    loss: Annotated[str | None, typer.Option("--loss", help="paper (Eqs. 2-5) or improved.")] = None,
    lr_schedule: LrScheduleOpt = None,
    embed_dim: Annotated[int | None, typer.Option("--embed-dim", help="Size of the intention space.")] = None,
    finetune_backbone: Annotated[
        bool | None, typer.Option("--finetune-backbone/--frozen-backbone", help="Train the text backbone too.")
    ] = None,
    rollout: Annotated[
        bool | None,
        typer.Option(
            "--rollout/--no-rollout",
            help="Fit each robot's dynamics on its recorded frames; its encoder also reads the predicted states.",
        ),
    ] = None,
    dynamics_from_samples: Annotated[
        bool | None,
        typer.Option(
            "--dynamics-from-samples/--dynamics-from-experts",
            help="With --rollout: fit the dynamics on the executed 'unknown' samples' runs too, not only the experts'.",
        ),
    ] = None,
    dynamics_body_frame: Annotated[
        bool | None,
        typer.Option(
            "--dynamics-body-frame/--dynamics-world-frame",
            help="With --rollout: learn a mobile base's position increments in its own frame (x, y and a heading "
            "named theta or heading).",
        ),
    ] = None,
    dynamics_lr_schedule: Annotated[
        str | None,
        typer.Option(
            "--dynamics-lr-schedule", help="With --rollout: the dynamics fit's learning rate, constant or cosine."
        ),
    ] = None,
    angle_features: AnglesOpt = None,
    action_stats: Annotated[
        str | None,
        typer.Option(
            "--action-stats",
            help="per_step: normalise the encoders' actions per step over every training row; per_dim: one mean and "
            "std per action dimension, the expert dataset's.",
        ),
    ] = None,
    read_items: Annotated[
        bool | None,
        typer.Option(
            "--read-items/--flat-encoders",
            help="Encoders of robots that perceive items also read which item a motion goes for (attention over "
            "the state's item slots).",
        ),
    ] = None,
    reach_features: Annotated[
        bool | None,
        typer.Option(
            "--reach-features/--no-reach-features",
            help="Encoders of robots with a hand and perceived items also read each hand's distance to each item "
            "after every action, where the rollout puts it (needs --rollout; the camera is fitted on the experts' "
            "grasps).",
        ),
    ] = None,
    validity_weight: Annotated[
        float | None,
        typer.Option(
            "--validity-weight",
            min=0.0,
            help="Weight of a loss term putting each row's cosine to 'unknown' on its label's side of the valid "
            "threshold's (0: the contrastive loss alone, the paper's).",
        ),
    ] = None,
    label_positives: Annotated[
        str | None,
        typer.Option(
            "--label-positives",
            help="How the improved loss scores a trajectory against its labels: 'any' (the softmax mass on all of "
            "them together) or 'each' (every label, the detailed ones too, against the negatives on its own).",
        ),
    ] = None,
    ema_decay: Annotated[
        float | None,
        typer.Option(
            "--ema-decay",
            min=0.0,
            help="End on an exponential moving average of the weights at this decay per step, below 1 (0: the last "
            "step's weights; the large quickstart's 0.999).",
        ),
    ] = None,
    checkpoint_every: CkptOpt = None,
    run_dir: RunDirOpt = None,
    resume: ResumeOpt = False,
    registry_uri: UriOpt = None,
    alias: AliasOpt = None,
    no_register: NoRegOpt = False,
    threads: ThreadsOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Train all motion encoders with the annotation encoder and register the bundle as iail-intention."""
    from iail_models.threads import intra_op_threads
    from iail_models.training.config_file import load_train_config
    from iail_models.training.intention_training import IntentionTrainConfig
    from iail_models.training.runs import run_intention_training

    overrides = dict(steps=steps, batch_size=batch_size, lr=lr, seed=seed, loss=loss, lr_schedule=lr_schedule,
                     embed_dim=embed_dim,
                     finetune_backbone=finetune_backbone, checkpoint_every=checkpoint_every,
                     rollout=rollout, dynamics_from_samples=dynamics_from_samples,
                     dynamics_body_frame=dynamics_body_frame, dynamics_lr_schedule=dynamics_lr_schedule,
                     angle_features=angle_features, action_stats=action_stats, read_items=read_items,
                     reach_features=reach_features, validity_weight=validity_weight,
                     label_positives=label_positives, ema_decay=ema_decay)  # fmt: skip
    cfg = load_train_config(IntentionTrainConfig, config, overrides)
    bar_enabled = not as_json and _is_main_rank()
    with intra_op_threads(threads), progress_bar("intention space", cfg.steps, enabled=bar_enabled) as bar:
        outcome = run_intention_training(
            data, cfg, unknown or [], registry_uri, run_dir, resume, not no_register, alias or [],
            on_step=lambda step, loss: bar.advance(1),
        )  # fmt: skip
    _report(outcome, as_json)
