"""Jobs for `tests/test_parallel.py`'s worker processes, in a module of their own: a spawned worker imports the job's
module, and the test module pulls in the registry (mlflow) and training code, which no job here needs. Kept to os
and torch, a worker starts in a few seconds instead of a quarter of a minute."""

from __future__ import annotations

import os

import torch


def where(i: int, scale: float) -> tuple[float, int, int]:
    """The job's result, the process it ran in and that process's torch threads."""
    return i * scale, os.getpid(), torch.get_num_threads()


def fails_on_two(i: int) -> int:
    if i == 2:
        raise ValueError(f"job {i} failed")
    return i


def store_texts(path: str, texts: list[str], value: float) -> int:
    """Store one constant vector per text in the text embedding cache at `path` (`tests/test_text_cache.py`)."""
    from pathlib import Path

    from iail_models import text_cache

    text_cache.store(Path(path), texts, torch.full((len(texts), 384), value))
    return len(texts)
