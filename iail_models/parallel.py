"""One job per robot in worker processes, as many at a time as there are cores: the quickstart's per-robot stages
(training generators, drawing executed "unknown" samples) are independent of each other.

Why processes and one torch thread each: a generator is a small MLP whose steps torch cannot spread over two cores
(measured here: 1,500 Pepper steps took 7.3 s on one thread and 6.7 s on two), and the simulated executions are
plain Python; two robots side by side on one thread each finish in about the time of one. Workers are spawned, not
forked, so that no torch thread pool of the parent is copied into them. Workers must not write to the model
registry (a sqlite store takes one writer at a time): the caller registers what they return.

Spawned workers import the caller's main module again, so a script that calls this (or `run_quickstart`) needs the
usual `if __name__ == "__main__":` guard, or `workers=1`; without it the pool breaks, and the error says so.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from iail_data.errors import IailError


def default_workers(jobs: int) -> int:
    """One process per core, never more than there are jobs."""
    return max(1, min(jobs, os.cpu_count() or 1))


def _one_torch_thread() -> None:
    import torch

    torch.set_num_threads(1)


def run_per_robot[T](
    job: Callable[..., T],
    arguments: Sequence[tuple[Any, ...]],
    workers: int = 1,
    on_done: Callable[[int], None] | None = None,
) -> list[T]:
    """`job(*arguments[i])` for every i, in order; with `workers` > 1 in that many spawned processes (`job` must be
    a module-level function and its arguments picklable). `on_done(i)` runs in this process as each one finishes;
    the first job to fail raises here, after the pool has shut down."""
    if workers <= 1 or len(arguments) <= 1:
        results = []
        for i, args in enumerate(arguments):
            results.append(job(*args))
            if on_done is not None:
                on_done(i)
        return results
    context = multiprocessing.get_context("spawn")
    out: dict[int, T] = {}
    with ProcessPoolExecutor(min(workers, len(arguments)), mp_context=context, initializer=_one_torch_thread) as pool:
        futures = {pool.submit(job, *args): i for i, args in enumerate(arguments)}
        try:
            for future in as_completed(futures):
                out[futures[future]] = future.result()
                if on_done is not None:
                    on_done(futures[future])
        except BrokenProcessPool:
            raise IailError(
                "worker processes died before finishing (out of memory, or a script without "
                '`if __name__ == "__main__":` around its call; workers=1 runs everything in this process)'
            ) from None
        except BaseException:
            for future in futures:  # jobs not started yet are dropped; running ones finish before the pool closes
                future.cancel()
            raise
    return [out[i] for i in range(len(arguments))]
