"""Joint training of all motion encoders with the annotation encoder on the union of all robots' labelled data."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import torch
from torch.nn.parallel import DistributedDataParallel

from iail_data.trajectory import Normalizer
from iail_models.angle_features import state_angle_columns
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.data import IntentionCorpus, RobotTrajectories, TrainingDataError
from iail_models.dynamics import DynamicsConfig, ForwardModel, angle_columns, fit_forward_model, pose_columns
from iail_models.intention_model import IntentionBatch, IntentionModel, ValidityTerm
from iail_models.item_selection import item_slot_columns
from iail_models.latent_metrics import latent_metrics
from iail_models.losses import LABEL_POSITIVES, LOSS_NAMES, make_loss
from iail_models.motion_encoder import ACTION_STATS, MotionEncoder, MotionEncoderConfig, with_per_step_action_stats
from iail_models.reach_geometry import ReachGeometry, holding_columns, reach_geometry_of
from iail_models.stacked_encoders import StackedMotionEncoders
from iail_models.training.checkpoint import clear_checkpoints, load_checkpoint, save_checkpoint
from iail_models.training.distributed import DistContext
from iail_models.training.schedule import batch_indices, check_lr_schedule, learning_rate_schedule
from iail_models.training.tracker import MemoryTracker, Tracker

# The most the reach geometry's camera fit may leave the experts' grasps from their items (median): a grasp closes
# within centimetres, so more means the state's columns are not what their names say.
MAX_CAMERA_RESIDUAL = 0.05


@dataclass
class IntentionTrainConfig:
    steps: int = 2000
    batch_size: int = 256
    lr: float = 1e-3
    # `constant` (what every run before stop 46 used), or `cosine`: annealed to LR_FLOOR x lr over the run
    # (`iail_models.training.schedule`), so that the weights a run ends with are not one noisy step of a constant rate.
    lr_schedule: str = "constant"
    seed: int = 0
    embed_dim: int = 64
    width: int = 128
    layers: int = 3
    text_layers: int = 2
    loss: str = "improved"
    init_temperature: float = 0.1
    # How the improved loss scores a row against its 3-5 labels (`iail_models.losses.LABEL_POSITIVES`): `any`, the
    # softmax mass on all of them together; `each`, every label against the negatives on its own.
    label_positives: str = "any"
    finetune_backbone: bool = False
    backbone_lr: float = 1e-5
    holdout_fraction: float = 0.1
    unknown_text: str = "unknown"
    checkpoint_every: int = 500
    log_every: int = 1
    # Rollout features: fit each robot's one-step dynamics on its expert episodes' recorded frames first, and let its
    # motion encoder read the states predicted for the actions (`iail_models.dynamics`).
    rollout: bool = False
    dynamics_steps: int = 3000
    # Fit the dynamics on the executed "unknown" samples' recorded runs too, not only the experts' (`_fit_dynamics`).
    dynamics_from_samples: bool = False
    # Learn a mobile base's position increments in its own frame (`iail_models.dynamics.DynamicsConfig.pose`).
    dynamics_body_frame: bool = False
    dynamics_lr_schedule: str = "constant"  # the dynamics fit's learning rate (`DynamicsConfig.lr_schedule`)
    # Give the encoders sin and cos of the state's angle columns (`iail_models.angle_features`); False: the paper's
    # raw state only.
    angle_features: bool = True
    # How the motion encoders normalise actions (`iail_models.motion_encoder.ACTION_STATS`): per_step over the
    # training rows, or per_dim from the expert dataset (before stop 41).
    action_stats: str = "per_dim"
    # Give the motion encoders of robots whose state has an item block the reading of which item a motion goes for
    # (`iail_models.item_reading`); the others stay flat MLPs.
    read_items: bool = False
    # Give the motion encoders of robots with an effector and an item block the distance from each effector to each
    # item after every action, where the rollout puts it (`iail_models.reach_geometry`); needs `rollout`.
    reach_features: bool = False
    # Weight of the loss's validity term (`iail_models.intention_model.ValidityTerm`): each row's cosine to "unknown"
    # on its label's side of the valid threshold's; 0: the contrastive loss alone, the paper's.
    validity_weight: float = 0.0
    # Keep an exponential moving average of the trained weights at this decay per step and end on it (0: the last
    # step's weights). Why: at a constant rate the last step's weights are one draw from where SGD wanders, and one
    # training's imitation numbers move by several points between draws (docs/lab-notebook.md, "Stop 45"); on the
    # same trainings ending on the average, the team world's task success rose by 3-5 points ("Stop 48").
    ema_decay: float = 0.0

    def __post_init__(self) -> None:
        if self.loss not in LOSS_NAMES:
            raise ValueError(f"loss must be one of {', '.join(LOSS_NAMES)}, got {self.loss!r}")
        if self.label_positives not in LABEL_POSITIVES:
            raise ValueError(
                f"label_positives must be one of {', '.join(LABEL_POSITIVES)}, got {self.label_positives!r}"
            )
        if self.validity_weight < 0:
            raise ValueError(f"validity_weight must be at least 0, got {self.validity_weight}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.action_stats not in ACTION_STATS:
            raise ValueError(f"action_stats must be one of {', '.join(ACTION_STATS)}, got {self.action_stats!r}")
        check_lr_schedule(self.lr_schedule, "intention training")
        check_lr_schedule(self.dynamics_lr_schedule, "the rollout's dynamics fit")
        if self.reach_features and not self.rollout:
            raise ValueError("reach_features reads the dynamics rollout: turn rollout on too")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> IntentionTrainConfig:
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass
class IntentionRun:
    model: IntentionModel
    corpus: IntentionCorpus
    config: IntentionTrainConfig
    steps_done: int
    losses: list[float] = field(default_factory=list)
    final_metrics: dict[str, float] = field(default_factory=dict)


class JointBatcher:
    """The training rows of all robots as one index space (robots in sorted order) and the step's label draws.

    Motion inputs are normalised once here (the normalisers are fixed), so a step only gathers rows.
    """

    def __init__(self, rows: dict[str, RobotTrajectories], stack: StackedMotionEncoders):
        self.robots = sorted(rows)
        parts = [rows[r] for r in self.robots]
        with torch.no_grad():
            self.inputs = torch.cat([stack.normalized_inputs(p.robot, p.states, p.actions) for p in parts])
        self.robot_of = torch.cat([torch.full((len(p),), stack.index[p.robot], dtype=torch.long) for p in parts])
        ids = [ids for p in parts for ids in p.label_ids]
        self.label_count = torch.tensor([len(x) for x in ids])
        self.label_start = torch.cat([torch.zeros(1, dtype=torch.long), self.label_count.cumsum(0)[:-1]])
        self.label_flat = torch.tensor([i for x in ids for i in x], dtype=torch.long)
        # Every label id of each row, padded with -1 (rows x the most labels of a row): the loss's positive sets. A
        # rows x vocabulary mask was 560 MB at the large quickstart's 86,000 training rows and 6,500 texts, and its
        # per-step gather a tenth of the step.
        owner = torch.repeat_interleave(torch.arange(self.size), self.label_count)
        slot = torch.arange(len(self.label_flat)) - self.label_start[owner]
        self.row_labels = torch.full((self.size, int(self.label_count.max())), -1, dtype=torch.long)
        self.row_labels[owner, slot] = self.label_flat

    @property
    def size(self) -> int:
        return int(self.inputs.shape[0])

    def draw(self, step: int, batch_size: int, seed: int, rng: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """The global batch's rows (sorted, so robots form contiguous groups) and one label id per row."""
        rows = batch_indices(step, self.size, batch_size, seed).sort().values
        pick = (torch.rand(rows.shape[0], generator=rng) * self.label_count[rows]).long()
        return rows, self.label_flat[self.label_start[rows] + pick]

    def batch(self, rows: torch.Tensor, text_ids: torch.Tensor, texts: list[str] | None) -> IntentionBatch:
        return IntentionBatch(self.inputs[rows], self.robot_of[rows], text_ids, texts, self.row_labels[rows])


def build_intention_model(corpus: IntentionCorpus, config: IntentionTrainConfig) -> IntentionModel:
    torch.manual_seed(config.seed)
    encoders = {}
    for robot in corpus.robots:
        rows = corpus.train[robot]
        mcfg = MotionEncoderConfig(
            robot=robot,
            state_dim=int(rows.states.shape[1]),
            horizon=int(rows.actions.shape[1]),
            action_dim=int(rows.actions.shape[2]),
            embed_dim=config.embed_dim,
            width=config.width,
            layers=config.layers,
            angles=_angles(rows) if config.angle_features else (),
            action_stats=config.action_stats,
            item_slots=_item_slots(corpus, robot) if config.read_items else (),
        )
        dynamics = _fit_dynamics(rows, _state_names(corpus, robot), config) if config.rollout else None
        if dynamics is not None:
            reach = _reach(corpus, rows, dynamics.config.body_dim) if config.reach_features else None
            mcfg = replace(mcfg, dynamics=dynamics.config, reach=reach)
        encoders[robot] = MotionEncoder(mcfg, _encoder_normalizer(rows, config))
        if dynamics is not None:
            encoders[robot].dynamics.load_state_dict(dynamics.state_dict())
    acfg = AnnotationEncoderConfig(
        embed_dim=config.embed_dim,
        width=config.width,
        layers=config.text_layers,
        finetune_backbone=config.finetune_backbone,
    )
    annotation = AnnotationEncoder(acfg)
    annotation.cache_texts(corpus.vocabulary)  # once per vocabulary; also what the bundle ships
    vocab = None if config.finetune_backbone else annotation.cached_embeddings(corpus.vocabulary)
    validity = None
    if config.validity_weight > 0:
        validity = ValidityTerm(corpus.vocabulary.index(corpus.unknown_text), config.validity_weight)
    loss = make_loss(config.loss, config.init_temperature, config.label_positives)
    return IntentionModel(encoders, annotation, loss, vocab, validity)


def _state_names(corpus: IntentionCorpus, robot: str) -> list[str]:
    """The robot's state column names, from its expert dataset."""
    return list(next(d.trajectories.state_names for d in corpus.datasets if d.robot == robot and not d.unknown))


def _item_slots(corpus: IntentionCorpus, robot: str) -> tuple[int, ...]:
    """(first, slots, width) of the robot's item block, from its expert dataset's state names; () if it has none."""
    return item_slot_columns(_state_names(corpus, robot)) or ()


def _reach(corpus: IntentionCorpus, rows: RobotTrajectories, body_dim: int) -> ReachGeometry | None:
    """The robot's reach geometry from its expert dataset's state names, its camera fitted on the experts' recorded
    grasps; None where it has no effector or items. One line when the fit does not explain the grasps."""
    names = _state_names(corpus, rows.robot)
    geometry = reach_geometry_of(names, body_dim)
    if geometry is None:
        return None
    experts = torch.as_tensor(~rows.unknown)
    try:
        fitted, residual = geometry.calibrated(
            rows.states[experts], rows.state_frames[experts], holding_columns(names, body_dim)
        )
    except ValueError as err:
        raise TrainingDataError(f"robot {rows.robot!r}: --reach-features: {err}") from err
    if residual > MAX_CAMERA_RESIDUAL:
        raise TrainingDataError(
            f"robot {rows.robot!r}: --reach-features: the camera fit leaves the experts' grasps {residual:.3f} m "
            f"from their items (median; at most {MAX_CAMERA_RESIDUAL} m expected)"
        )
    return fitted


def _encoder_normalizer(rows: RobotTrajectories, config: IntentionTrainConfig) -> Normalizer:
    """The expert dataset's normalizer, with per-step action stats over every training row when asked for."""
    if config.action_stats == "per_dim":
        return rows.normalizer
    return with_per_step_action_stats(rows.normalizer, rows.actions)


def _angles(rows: RobotTrajectories) -> tuple[int, ...]:
    frames = None if rows.state_frames is None else rows.state_frames.numpy()
    return state_angle_columns(rows.states.numpy(), frames)


def _fit_dynamics(rows, names: list[str], config: IntentionTrainConfig) -> ForwardModel:
    """The robot's dynamics from its expert episodes' recorded frames and, with `dynamics_from_samples`, from the
    executed "unknown" samples' too (a sample drawn without running has none).

    The samples make a better model: experts only show grasps that close on an item, so a model fitted on them alone
    predicts a hold after every closing of the hand (`bench/bench_encoder_inputs.py`: Pepper's final-state error on
    `holding` 0.28 -> 0.10 and on its position 7 -> 3 cm; a classifier's success AUC 0.913 -> 0.929, Diablo 0.900 ->
    0.920). Yet the encoders trained on it imitated no better in the team world (the large quickstart's three
    trainings retrained so, 1,024 candidates, consensus of 4: task success 34.8% -> 33.3% and 38.9% -> 31.5% on world
    seeds 0 and 1), so it is an option."""
    if rows.state_frames is None:
        raise TrainingDataError(f"robot {rows.robot!r}: --rollout needs the datasets' per-frame states")
    recorded = torch.as_tensor(rows.recorded_rows() if config.dynamics_from_samples else ~rows.unknown)
    frames, actions = rows.state_frames[recorded].numpy(), rows.actions[recorded].numpy()
    angles = angle_columns(frames)
    pose = pose_columns(names[: frames.shape[2]], angles) if config.dynamics_body_frame else ()
    dcfg = DynamicsConfig(
        frames.shape[2], actions.shape[2], angles, pose=pose, steps=config.dynamics_steps,
        lr_schedule=config.dynamics_lr_schedule,
    )  # fmt: skip
    model, _ = fit_forward_model(frames, actions, dcfg, seed=config.seed)
    return model


def _optimizer(model: IntentionModel, config: IntentionTrainConfig) -> torch.optim.Optimizer:
    backbone = list(model.annotation.backbone.parameters()) if model.annotation.backbone is not None else []
    backbone_ids = {id(p) for p in backbone}
    rest = [p for p in model.parameters() if id(p) not in backbone_ids and p.requires_grad]
    groups = [{"params": rest, "lr": config.lr}]
    if backbone:
        groups.append({"params": backbone, "lr": config.backbone_lr})
    # fused: one kernel per step over all parameters instead of a loop of small ops per tensor (2-3x faster here).
    return torch.optim.Adam(groups, fused=True)


class WeightAverage:
    """An exponential moving average of a model's trained parameters, e_t = decay e_(t-1) + (1 - decay) w_t from
    e_0 = the initial weights (`IntentionTrainConfig.ema_decay`). Not `torch.optim.swa_utils.AveragedModel`: that
    deep-copies the whole model, frozen dynamics and cached text embeddings included, where only the trained
    parameters move."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = decay
        self.trained = [p for p in model.parameters() if p.requires_grad]
        self.kept = [p.detach().clone() for p in self.trained]

    @torch.no_grad()
    def update(self) -> None:
        """After an optimizer step."""
        for kept, p in zip(self.kept, self.trained, strict=True):
            kept.lerp_(p, 1.0 - self.decay)

    @torch.no_grad()
    def load(self, saved: list[torch.Tensor]) -> None:
        """From a checkpoint's `kept`, so that a resumed run ends where an uninterrupted one does."""
        for kept, value in zip(self.kept, saved, strict=True):
            kept.copy_(value)

    @torch.no_grad()
    def apply(self) -> None:
        """Put the average into the model, at the end of training."""
        for kept, p in zip(self.kept, self.trained, strict=True):
            p.copy_(kept)


def train_intention(
    corpus: IntentionCorpus,
    config: IntentionTrainConfig,
    checkpoint_dir: Path | None = None,
    resume: bool = False,
    tracker: Tracker | None = None,
    dist: DistContext | None = None,
    on_step: Callable[[int, float], None] | None = None,
    stop_after: int | None = None,
) -> IntentionRun:
    """Symmetric contrastive training (the `paper` or `improved` loss) of every encoder at once."""
    dist = dist or DistContext()
    tracker = tracker or MemoryTracker()
    model = build_intention_model(corpus, config)
    optimizer = _optimizer(model, config)
    schedule = learning_rate_schedule(optimizer, config.lr_schedule, config.steps)
    label_rng = torch.Generator().manual_seed(config.seed + 2)
    average = WeightAverage(model, config.ema_decay) if config.ema_decay > 0 else None
    start = 0
    if resume and checkpoint_dir is not None:
        state = load_checkpoint(checkpoint_dir, asdict(config))
        model.load_state_dict(state["model"], strict=False)
        if average is not None:
            average.load(state["average"])
        optimizer.load_state_dict(state["optimizer"])
        if "schedule" in state:
            schedule.load_state_dict(state["schedule"])
        label_rng.set_state(state["label_rng"])
        start = int(state["step"])
    else:
        if checkpoint_dir is not None and dist.is_main:
            clear_checkpoints(checkpoint_dir)
        tracker.log_params(
            {f"train.{k}": v for k, v in asdict(config).items()}
            | {"robots": ",".join(corpus.robots), "vocabulary_size": len(corpus.vocabulary)}
        )
    net = DistributedDataParallel(model) if dist.enabled else model
    batcher = JointBatcher(corpus.train, model.stack)
    texts = corpus.vocabulary if config.finetune_backbone else None
    losses: list[float] = []
    end = config.steps if stop_after is None else min(config.steps, stop_after)
    model.train()
    for step in range(start, end):
        rows, text_ids = batcher.draw(step, config.batch_size, config.seed, label_rng)
        rows, text_ids = dist.shard(rows), dist.shard(text_ids)
        loss = net(batcher.batch(rows, text_ids, texts), dist)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        if average is not None:
            average.update()
        value = float(loss.detach())  # every rank computed the loss of the whole global batch
        losses.append(value)
        if dist.is_main and (step + 1) % config.log_every == 0:
            tracker.log_metrics({"loss": value, "logit_scale": model.loss_fn.scale}, step + 1)
        if on_step is not None:
            on_step(step + 1, value)
        if checkpoint_dir is not None and dist.is_main and (step + 1) % config.checkpoint_every == 0:
            save_checkpoint(
                checkpoint_dir,
                step + 1,
                {
                    "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "schedule": schedule.state_dict(),
                    "label_rng": label_rng.get_state(),
                    "average": average.kept if average is not None else [],
                    "config": asdict(config),
                    "run_id": tracker.run_id or "",
                },
            )
    if average is not None and end == config.steps:
        average.apply()
    model.eval()
    final: dict[str, float] = {}
    if end == config.steps:
        final = latent_metrics(model, corpus)
        if dist.is_main:
            tracker.log_metrics(final, end)
    tracker.flush()
    return IntentionRun(model, corpus, config, end, losses, final)
