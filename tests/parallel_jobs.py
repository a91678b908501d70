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
