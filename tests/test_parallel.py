"""Per-robot stages in worker processes, and a generator trained in one registered afterwards by the caller."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from iail_data.errors import IailError
from iail_data.paths import PROJECT_ROOT
from iail_models.generator import Generator
from iail_models.loading import load_generator
from iail_models.parallel import default_workers, run_per_robot, worker_pool, worker_start_method
from iail_models.registry.models import ModelRegistry
from iail_models.registry.store import Registry
from iail_models.training.generator_training import GeneratorTrainConfig
from iail_models.training.runs import TrainingDataError, register_trained, run_generator_training
from tests.goal_datasets import write_goal_dataset
from tests.parallel_jobs import fails_on_two, where


def test_jobs_run_in_other_processes_and_come_back_in_order():
    """Two stages share one `worker_pool`, as the quickstart's do: the second runs in the processes the first started
    (each worker imports the jobs' module once), and they are gone once the pool is left."""
    jobs = [(i, 0.5) for i in range(4)]
    finished = []
    with worker_pool(2) as pool:
        results = run_per_robot(where, jobs, on_done=lambda i, result: finished.append((i, result)), pool=pool)
        again = run_per_robot(where, [(i, 2.0) for i in range(4)], pool=pool)
        processes = list(pool._processes.values())  # the executor's own record of the workers it started
    assert [r[0] for r in results] == [0.0, 0.5, 1.0, 1.5] and [r[0] for r in again] == [0.0, 2.0, 4.0, 6.0]
    assert os.getpid() not in {r[1] for r in results} and {r[2] for r in results} == {1}  # one torch thread each
    assert len({r[1] for r in results + again}) <= 2 and not any(p.is_alive() for p in processes)
    assert sorted(finished) == list(enumerate(results))  # each job's own result, as it finished
    with worker_pool(1) as none:
        assert none is None  # one worker: every job runs in this process
    sequential = run_per_robot(where, jobs, workers=1)
    assert [r[0] for r in sequential] == [r[0] for r in results] and {r[1] for r in sequential} == {os.getpid()}
    assert default_workers(1) == 1 and 1 <= default_workers(64) <= (os.cpu_count() or 1)


def test_a_failing_job_raises_in_the_caller():
    with pytest.raises(ValueError, match="job 2 failed"):
        run_per_robot(fails_on_two, [(i,) for i in range(4)], workers=2)


def test_a_generator_trained_without_the_registry_is_registered_like_a_live_run(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    data = write_goal_dataset(tmp_path / "cuboat-goals", "cuboat", 6, seed=3)
    config = GeneratorTrainConfig(steps=30, batch_size=16)
    outcome = run_generator_training("cuboat", data, config, run_dir=tmp_path / "run", register=False)
    assert outcome.version is None and outcome.model_dir is not None
    register_trained(outcome, uri, aliases=["production"])
    assert outcome.model_ref == "models:/iail-generator-cuboat/1"
    registry = ModelRegistry(uri=uri)
    info = registry.version_info("models:/iail-generator-cuboat@production")
    assert info.params["train.steps"] == "30" and info.params["robot"] == "cuboat"
    assert info.metrics["final.recon"] == pytest.approx(outcome.metrics["final.recon"])
    history = Registry(uri).client.get_metric_history(outcome.run_id, "loss")
    assert [m.step for m in history] == list(range(1, 31))
    np.testing.assert_allclose([m.value for m in history], outcome.losses, rtol=1e-6)
    assert registry.lineage(info.ref)["datasets"][0]["robot"] == "cuboat"
    registered, trained = load_generator(info.ref, registry_uri=uri), Generator.load(outcome.model_dir)
    states = np.zeros((2, trained.config.state_dim), np.float32)
    np.testing.assert_array_equal(registered.sample(states, 3, seed=0), trained.sample(states, 3, seed=0))
    unfinished = run_generator_training("cuboat", data, config, run_dir=tmp_path / "cut", register=False, stop_after=5)
    with pytest.raises(TrainingDataError, match="did not finish"):
        register_trained(unfinished, uri)


def test_a_script_without_a_main_guard_runs_with_forked_workers_and_spawned_ones_say_what_it_needs(tmp_path):
    """On Linux workers are forked and need no `__main__` guard; spawned ones (macOS, or `IAIL_WORKER_START=spawn`)
    import the script again, and without the guard the caller gets one line saying what to add."""
    script = tmp_path / "unguarded.py"
    script.write_text(
        "import os\n"
        "from iail_models.parallel import run_per_robot\n"
        "from tests.parallel_jobs import where\n"
        "results = run_per_robot(where, [(1, 1.0), (2, 1.0)], workers=2)\n"
        "print([r[0] for r in results], os.getpid() in {r[1] for r in results})\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    env.pop("IAIL_WORKER_START", None)
    forked = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300)
    assert forked.returncode == 0, forked.stderr
    assert forked.stdout.strip() == "[1.0, 2.0] False"  # each job's result, computed in another process
    spawned = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env={**env, "IAIL_WORKER_START": "spawn"},
        timeout=300,
    )  # fmt: skip
    assert spawned.returncode != 0
    # The broken children leave semaphores behind, and multiprocessing's resource tracker may warn about them after
    # the traceback (its own process, racing this one's exit): the error is the traceback's last line.
    ours = [line for line in spawned.stderr.strip().splitlines() if "resource_tracker" not in line]
    assert ours[-1].startswith("iail_data.errors.IailError: worker processes died"), spawned.stderr
    assert 'if __name__ == "__main__":' in ours[-1]


def test_the_start_method_is_fork_on_linux_unless_asked_and_a_bad_request_is_one_line(monkeypatch):
    monkeypatch.delenv("IAIL_WORKER_START", raising=False)
    assert worker_start_method() == ("fork" if sys.platform.startswith("linux") else "spawn")
    monkeypatch.setenv("IAIL_WORKER_START", "spawn")
    assert worker_start_method() == "spawn"
    monkeypatch.setenv("IAIL_WORKER_START", "forkserver")
    with pytest.raises(IailError, match="IAIL_WORKER_START must be one of fork, spawn, got 'forkserver'"):
        worker_start_method()
