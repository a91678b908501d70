"""Training checkpoints: model, optimiser, RNG and step in one file, written atomically, read without pickled code."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from iail_data.errors import IailError

CHECKPOINT_PREFIX = "step-"
RESUMABLE_CHANGES = ("steps", "checkpoint_every", "log_every")  # may differ between a run and its resumption


class CheckpointError(IailError):
    """A checkpoint folder holds nothing to resume from, or a checkpoint of a different run."""


def checkpoint_path(directory: Path, step: int) -> Path:
    return directory / f"{CHECKPOINT_PREFIX}{step:08d}.pt"


def save_checkpoint(directory: Path, step: int, state: dict[str, Any], keep: int = 2) -> Path:
    """Write `state` for `step` (temp file + rename) and keep only the newest `keep` checkpoints."""
    directory.mkdir(parents=True, exist_ok=True)
    target = checkpoint_path(directory, step)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        torch.save({"step": step, **state}, tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for old in sorted(directory.glob(f"{CHECKPOINT_PREFIX}*.pt"))[:-keep]:
        old.unlink()
    return target


def clear_checkpoints(directory: Path) -> None:
    """A fresh (not resumed) run starts without the checkpoints of an earlier run in the same folder."""
    if directory.exists():
        for old in directory.glob(f"{CHECKPOINT_PREFIX}*.pt"):
            old.unlink()


def latest_checkpoint(directory: Path) -> Path | None:
    found = sorted(directory.glob(f"{CHECKPOINT_PREFIX}*.pt")) if directory.exists() else []
    return found[-1] if found else None


def load_checkpoint(directory: Path, expected_config: dict[str, Any]) -> dict[str, Any]:
    """The newest checkpoint in `directory`; its training config must equal this run's (same seed, same data...)."""
    path = latest_checkpoint(directory)
    if path is None:
        raise CheckpointError(f"{directory}: no checkpoint to resume from")
    # weights_only: torch's restricted unpickler, which accepts tensors and plain containers but no code.
    state = torch.load(path, map_location="cpu", weights_only=True)
    saved = state.get("config", {})
    for key, value in expected_config.items():
        if key in saved and saved[key] != value and key not in RESUMABLE_CHANGES:
            raise CheckpointError(f"{path}: was trained with {key}={saved[key]!r}, this run asks for {value!r}")
    return state
