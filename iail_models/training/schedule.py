"""Which rows make up step k's batch: a pure function of (seed, step), so a resumed run sees the same data order."""

from __future__ import annotations

import torch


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
