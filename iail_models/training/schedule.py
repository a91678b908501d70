"""What a training step sees: which rows make up step k's batch, a pure function of (seed, step) so that a resumed
run sees the same data order, and the learning rate's schedule over the run."""

from __future__ import annotations

import math

import torch

LR_SCHEDULES = ("constant", "cosine")
LR_FLOOR = 0.01  # the cosine schedule's last learning rate, as a share of the first


def check_lr_schedule(name: str, where: str) -> None:
    if name not in LR_SCHEDULES:
        raise ValueError(f"{where}: lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {name!r}")


def learning_rate_schedule(optimizer: torch.optim.Optimizer, name: str, steps: int):
    """A factor on the learning rate per step, as torch's LambdaLR. The cosine is written in closed form over `steps`
    rather than as CosineAnnealingLR, whose restored period would stay the old run's when a resumed run asks for
    more steps (and whose rate rises again past its period); `constant` is a factor of 1, so that every run steps and
    checkpoints one schedule."""
    if name == "cosine":

        def factor(step: int) -> float:
            done = min(step, steps) / max(steps, 1)
            return LR_FLOOR + (1.0 - LR_FLOOR) * 0.5 * (1.0 + math.cos(math.pi * done))

        return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda _step: 1.0)


def _epoch_permutation(n: int, seed: int, epoch: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(int(seed) * 1_000_003 + int(epoch))
    return torch.randperm(n, generator=gen)


def batch_indices(step: int, n: int, batch_size: int, seed: int) -> torch.Tensor:
    """Rows [step*B, (step+1)*B) of an endless stream of per-epoch shuffles of range(n); works for any B and n."""
    if n <= 0:
        raise ValueError("cannot draw batches from an empty dataset")
    start, stop = step * batch_size, (step + 1) * batch_size
    parts = []
    for epoch in range(start // n, (stop - 1) // n + 1):
        perm = _epoch_permutation(n, seed, epoch)
        lo, hi = max(start - epoch * n, 0), min(stop - epoch * n, n)
        parts.append(perm[lo:hi])
    return torch.cat(parts)
