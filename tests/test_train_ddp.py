"""torchrun with 2 gloo processes follows the same loss curve as 1 process on the same global batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import torch

from iail_data.annotation.auto import auto_annotate
from iail_data.paths import PROJECT_ROOT
from iail_data.sim.generate import generate_datasets
from tests.ddp_worker import GEN, INT, READING
from tests.goal_datasets import write_goal_dataset

ARMS = ("ur5_center", "ur5_left", "ur5_right")


def test_two_gloo_processes_match_one(tmp_path):
    boat = write_goal_dataset(tmp_path / "boat", "cuboat", 6, seed=0)
    diablo = write_goal_dataset(tmp_path / "diablo", "diablo", 6, seed=1)
    generate_datasets("picking", 8, seed=3, out_dir=tmp_path, robots=list(ARMS))
    arms = [tmp_path / arm for arm in ARMS]
    for root in arms:
        auto_annotate(root, seed=0)
    out = tmp_path / "ddp.json"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(PROJECT_ROOT)}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "tests/ddp_worker.py", str(out), str(boat), str(diablo), str(tmp_path / "runs"),
           *map(str, arms)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ddp = json.loads(out.read_text())

    from iail_models.training.runs import run_generator_training, run_intention_training

    torch.set_num_threads(1)
    single_gen = run_generator_training("cuboat", boat, GEN, run_dir=tmp_path / "one-gen", register=False)
    single_int = run_intention_training([boat, diablo], INT, run_dir=tmp_path / "one-int", register=False)
    single_read = run_intention_training(arms, READING, run_dir=tmp_path / "one-read", register=False)
    assert len(ddp["generator"]) == GEN.steps and len(ddp["intention"]) == INT.steps
    np.testing.assert_allclose(ddp["generator"], single_gen.losses, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(ddp["intention"], single_int.losses, rtol=1e-4, atol=1e-5)
    # Item readers train under DDP even when a rank's shard lacks an arm, on the one-process loss curve.
    np.testing.assert_allclose(ddp["reading"], single_read.losses, rtol=1e-4, atol=1e-5)
    assert single_gen.losses[-1] < single_gen.losses[0] and single_int.losses[-1] < single_int.losses[0]
