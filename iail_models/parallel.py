"""One job per robot in worker processes, as many at a time as there are cores: the quickstart's per-robot stages
(training generators, drawing executed "unknown" samples) are independent of each other.

Why processes and one torch thread each: a generator is a small MLP whose steps torch cannot spread over two cores
(measured here: 1,500 Pepper steps took 7.3 s on one thread and 6.7 s on two), and the simulated executions are
plain Python; two robots side by side on one thread each finish in about the time of one. Workers must not write to
the model registry (a sqlite store takes one writer at a time): the caller registers what they return.

How workers start. On Linux they are forked: a forked worker has everything the caller imported, so it starts at
once. A spawned worker imports the job's module again, and `iail_models.quickstart` pulls in lerobot (20-30 s on
this 2-core machine, most of it lerobot's own imports of transformers, datasets and torchvision): two spawned workers
cost the quickstart's first per-robot stage about 25 s before any job ran. Forking after torch has run on several
threads is safe once the child sets one thread before its first parallel op, which the initializer does (torch's own
DataLoader workers do the same). Elsewhere (macOS, where forking is unsafe) and once CUDA is initialised in the
caller (a forked child cannot use it), workers are spawned; a spawned worker imports the caller's main module again,
so a script that calls this (or `run_quickstart`) there needs the usual `if __name__ == "__main__":` guard, or
`workers=1`; without it the pool breaks, and the error says so. `IAIL_WORKER_START=spawn` asks for spawned workers
anywhere.

Either way a caller with several stages opens one `worker_pool` and passes it to each `run_per_robot`, so that the
workers start once.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from iail_data.errors import IailError


def default_workers(jobs: int) -> int:
    """One process per core, never more than there are jobs."""
    return max(1, min(jobs, os.cpu_count() or 1))


def _one_torch_thread() -> None:
    import torch

    torch.set_num_threads(1)


START_METHODS = ("fork", "spawn")


def worker_start_method() -> str:
    """`fork` where it is safe and fast (Linux, CUDA not initialised here), else `spawn`; the module's docstring
    says why. `IAIL_WORKER_START` overrides it."""
    asked = os.environ.get("IAIL_WORKER_START", "").strip()
    if asked:
        if asked not in START_METHODS:
            raise IailError(f"IAIL_WORKER_START must be one of {', '.join(START_METHODS)}, got {asked!r}")
        return asked
    if not sys.platform.startswith("linux"):
        return "spawn"
    torch = sys.modules.get("torch")  # not imported: nothing of it to inherit
    if torch is not None and torch.cuda.is_initialized():
        return "spawn"
    return "fork"


@contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor | None]:
    """`workers` processes (one torch thread each) for several `run_per_robot` calls, started as jobs arrive (forked
    or spawned: `worker_start_method`) and shut down on leaving; None when `workers` <= 1, which runs every job in this
    process."""
    if workers <= 1:
        yield None
        return
    context = multiprocessing.get_context(worker_start_method())
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_one_torch_thread)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_per_robot[T](
    job: Callable[..., T],
    arguments: Sequence[tuple[Any, ...]],
    workers: int = 1,
    on_done: Callable[[int, T], None] | None = None,
    pool: Executor | None = None,
) -> list[T]:
    """`job(*arguments[i])` for every i, in order; in `pool`'s processes when given (`worker_pool`), else with
    `workers` > 1 in that many processes spawned for this call (`job` must be a module-level function and its
    arguments picklable). `on_done(i, result)` runs in this process as each one finishes, while the others still run
    (the quickstart registers each trained model there); the first job to fail raises here."""
    if len(arguments) <= 1 or (pool is None and workers <= 1):
        results = []
        for i, args in enumerate(arguments):
            results.append(job(*args))
            if on_done is not None:
                on_done(i, results[-1])
        return results
    if pool is not None:
        return _run_in(pool, job, arguments, on_done)
    with worker_pool(min(workers, len(arguments))) as own:
        assert own is not None
        return _run_in(own, job, arguments, on_done)


def _run_in[T](
    pool: Executor,
    job: Callable[..., T],
    arguments: Sequence[tuple[Any, ...]],
    on_done: Callable[[int, T], None] | None,
) -> list[T]:
    out: dict[int, T] = {}
    futures = {pool.submit(job, *args): i for i, args in enumerate(arguments)}
    try:
        for future in as_completed(futures):
            i = futures[future]
            out[i] = future.result()
            if on_done is not None:
                on_done(i, out[i])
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
