"""Train one robot's generator p_theta(a | s, z) on its dataset (Eq. 1), with checkpoints, resume and DDP."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch.nn.parallel import DistributedDataParallel

from iail_data.trajectory import Trajectories
from iail_models.angle_features import state_angle_columns
from iail_models.generator import PRIOR_KERNELS, Generator, GeneratorConfig, check_path_weight, check_prior
from iail_models.item_selection import ITEM_SLOT_WIDTH, item_slot_columns
from iail_models.model_files import ModelFileError
from iail_models.training.checkpoint import clear_checkpoints, load_checkpoint, save_checkpoint
from iail_models.training.distributed import DistContext
from iail_models.training.schedule import batch_indices, check_lr_schedule, learning_rate_schedule
from iail_models.training.tracker import MemoryTracker, Tracker


@dataclass
class GeneratorTrainConfig:
    steps: int = 3000
    batch_size: int = 128
    lr: float = 2e-3
    # `constant`, or `cosine`: annealed to LR_FLOOR x lr over the run, so that a long run ends with small steps
    # (the large quickstart's wider decoders use it; docs/lab-notebook.md, "Scale").
    lr_schedule: str = "constant"
    seed: int = 0
    latent_dim: int = 8
    width: int = 128
    layers: int = 3
    beta_kl: float = 1.0
    path_weight: float = 0.0  # the reconstruction's path term (`iail_models.generator.Generator.elbo_terms`)
    prior: str = "exemplar"  # or "standard", the paper's N(0, I); see iail_models.generator
    neighbours: int = 4
    # Which state columns the exemplar prior's kernel measures distance over (`iail_models.generator.PRIOR_KERNELS`):
    # `state`, every column, or `body`, the robot's own observation.state.
    prior_kernel: str = "state"
    # Give the networks sin and cos of the state's angle columns (`iail_models.angle_features`); False: the raw
    # state only, as in the paper.
    angle_features: bool = True
    # A decoder that selects one of the state's perceived items by attention from z (`iail_models.item_selection`);
    # needs an item block in the state (the simulated worlds' items_0, items_1, ... columns).
    select_items: bool = False
    checkpoint_every: int = 500
    log_every: int = 1

    def __post_init__(self) -> None:
        check_prior(self.prior, "generator training")
        check_path_weight(self.path_weight, "generator training")
        check_lr_schedule(self.lr_schedule, "generator training")
        if self.prior_kernel not in PRIOR_KERNELS:
            raise ModelFileError(
                f"generator training: prior_kernel must be one of {', '.join(PRIOR_KERNELS)}, got {self.prior_kernel!r}"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GeneratorTrainConfig:
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass
class GeneratorRun:
    model: Generator
    config: GeneratorTrainConfig
    steps_done: int
    losses: list[float] = field(default_factory=list)  # the global loss of every step run in this call
    final_metrics: dict[str, float] = field(default_factory=dict)


def build_generator(traj: Trajectories, config: GeneratorTrainConfig) -> Generator:
    item_slots: tuple[int, ...] = ()
    if config.select_items:
        found = item_slot_columns(traj.state_names)
        if found is None:
            raise ModelFileError(
                f"{traj.root}: select_items needs an item block in the state (columns items_0, items_1, ... in slots "
                f"of {ITEM_SLOT_WIDTH}); {traj.robot}'s state has none"
            )
        item_slots = found
    torch.manual_seed(config.seed)  # the initial weights
    gcfg = GeneratorConfig(
        robot=traj.robot,
        state_dim=traj.state_dim,
        horizon=traj.horizon,
        action_dim=traj.action_dim,
        latent_dim=config.latent_dim,
        width=config.width,
        layers=config.layers,
        beta_kl=config.beta_kl,
        path_weight=config.path_weight,
        neighbours=config.neighbours,
        kernel_columns=_kernel_columns(traj, config.prior_kernel),
        angles=state_angle_columns(traj.states, traj.state_frames) if config.angle_features else (),
        item_slots=item_slots,
    )
    return Generator(gcfg, traj.normalizer)


def _kernel_columns(traj: Trajectories, prior_kernel: str) -> int:
    """`GeneratorConfig.kernel_columns` for a kernel: 0 (every column) for `state`, the body's width for `body`."""
    if prior_kernel == "state":
        return 0
    if traj.state_frames is None:
        raise ModelFileError(f"{traj.root}: prior_kernel 'body' needs the dataset's per-frame observation.state")
    return int(traj.state_frames.shape[2])


def train_generator(
    traj: Trajectories,
    config: GeneratorTrainConfig,
    checkpoint_dir: Path | None = None,
    resume: bool = False,
    tracker: Tracker | None = None,
    dist: DistContext | None = None,
    on_step: Callable[[int, float], None] | None = None,
    stop_after: int | None = None,
) -> GeneratorRun:
    """Run `config.steps` optimiser steps (or stop after `stop_after`, as an interrupted run would).

    Every rank computes the same global batch and noise and takes its slice, so N processes follow 1 process.
    """
    dist = dist or DistContext()
    tracker = tracker or MemoryTracker()
    model = build_generator(traj, config)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    schedule = learning_rate_schedule(optimizer, config.lr_schedule, config.steps)
    noise_rng = torch.Generator().manual_seed(config.seed + 1)
    start = 0
    if resume and checkpoint_dir is not None:
        state = load_checkpoint(checkpoint_dir, asdict(config))
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        if "schedule" in state:
            schedule.load_state_dict(state["schedule"])
        noise_rng.set_state(state["noise_rng"])
        start = int(state["step"])
    else:
        if checkpoint_dir is not None and dist.is_main:
            clear_checkpoints(checkpoint_dir)
        tracker.log_params({f"train.{k}": v for k, v in asdict(config).items()} | {"robot": traj.robot})
    net = DistributedDataParallel(model) if dist.enabled else model

    states, actions = torch.as_tensor(traj.states), torch.as_tensor(traj.actions)
    n = states.shape[0]
    losses: list[float] = []
    end = config.steps if stop_after is None else min(config.steps, stop_after)
    model.train()
    for step in range(start, end):
        idx = batch_indices(step, n, config.batch_size, config.seed)
        noise = torch.randn(idx.shape[0], config.latent_dim, generator=noise_rng)
        local, local_noise = dist.shard(idx), dist.shard(noise)
        loss = net(states[local], actions[local], local_noise)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        value = dist.mean(loss)
        losses.append(value)
        if dist.is_main and (step + 1) % config.log_every == 0:
            tracker.log_metrics({"loss": value}, step + 1)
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
                    "noise_rng": noise_rng.get_state(),
                    "config": asdict(config),
                    "run_id": tracker.run_id or "",
                },
            )
    model.eval()
    if end == config.steps and config.prior == "exemplar":
        model.set_exemplars(states, actions)
    final = generator_metrics(model, traj) if end == config.steps else {}
    if final and dist.is_main:
        tracker.log_metrics(final, end)
    tracker.flush()
    return GeneratorRun(model, config, end, losses, final)


@torch.no_grad()
def generator_metrics(model: Generator, traj: Trajectories) -> dict[str, float]:
    """Held-in fit: ELBO terms at the posterior mean and the prior samples' distance to the nearest expert sequence."""
    states, actions = torch.as_tensor(traj.states), torch.as_tensor(traj.actions)
    terms = model.elbo_terms(states, actions, torch.zeros(states.shape[0], model.config.latent_dim))
    samples = torch.as_tensor(model.sample(states[:256], 8, seed=0))  # (N, 8, H, A)
    s_n = (samples - model.action_mean) / model.action_std
    a_n = (actions - model.action_mean) / model.action_std
    dist = torch.cdist(s_n.flatten(2).flatten(0, 1), a_n.flatten(1))  # (N*8, M)
    return {
        "final.recon": float(terms["recon"]),
        "final.kl": float(terms["kl"]),
        "final.sample_nearest_expert_rms": float((dist.min(1).values ** 2 / a_n[0].numel()).mean().sqrt()),
    }
