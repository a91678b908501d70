"""Blocks that run on one torch intra-op thread: where the MLPs are tiny, or another process has the other core,
more threads only contend.

Measured here (2 cores under load): 300 steps of the density baseline's translators took 7 s on one thread and 154 s
on two; the quickstart's team protocol beside two busy workers (the ablations, the generators' check) took 29 s on
two threads against 6 s alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def intra_op_threads(count: int | None) -> Iterator[None]:
    """Run the block with torch's intra-op thread count at `count` (None: as it is), restoring the caller's count
    afterwards. A training is bit-reproducible only at the thread count it ran with, which its lineage records."""
    before = torch.get_num_threads()
    if count is not None:
        torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def single_thread():
    """Run the block with torch's intra-op thread count at 1, restoring the caller's count afterwards."""
    return intra_op_threads(1)
