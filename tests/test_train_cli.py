"""`iail train` end to end: config files, resume from the CLI, the intention bundle with unknown samples by alias."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from iail_data.trajectory import load_trajectories
from iail_models.bundle import BundleMismatchError
from iail_models.loading import load_bundle, load_generator
from tests.cli_runner import run_iail
from tests.goal_datasets import outcome_labels, write_goal_dataset, write_sampled_dataset


def test_generator_config_file_and_resume(tmp_path):
    data = write_goal_dataset(tmp_path / "boat", "cuboat", 5, seed=0)
    (tmp_path / "gen.yaml").write_text("steps: 20\nbatch_size: 16\ncheckpoint_every: 10\nseed: 4\n")
    (tmp_path / "bad.yaml").write_text("steps: 20\nbogus: 1\n")
    bad = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--config", tmp_path / "bad.yaml")
    assert bad.exit_code == 2 and "unknown field 'bogus'" in bad.stderr and bad.stderr.count("\n") == 1
    wrong = run_iail("train", "generator", "--robot", "diablo", "--data", data, "--no-register")
    assert wrong.exit_code == 2 and "holds robot 'cuboat', not 'diablo'" in wrong.stderr
    # Found inside the progress bar's stage: the bar is not left above the error line.
    assert wrong.stderr.startswith("error: ") and wrong.stderr.count("\n") == 1, wrong.stderr
    missing = run_iail("train", "intention", "--data", tmp_path / "nowhere", "--no-register")
    expected = f"error: {tmp_path / 'nowhere'}: not a LeRobot dataset (no meta/info.json)\n"
    assert missing.exit_code == 2 and missing.stderr == expected

    run_dir = tmp_path / "run"
    first = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--config", tmp_path / "gen.yaml",
                     "--run-dir", run_dir, "--no-register", "--json")  # fmt: skip
    assert first.exit_code == 0, first.stderr
    assert json.loads(first.stdout)["steps_done"] == 20
    more = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--config", tmp_path / "gen.yaml",
                    "--steps", "30", "--run-dir", run_dir, "--resume", "--no-register", "--json")  # fmt: skip
    assert more.exit_code == 0, more.stderr
    assert json.loads(more.stdout)["steps_done"] == 30
    assert load_generator(run_dir / "model").config.robot == "cuboat"
    assert load_generator(run_dir / "model").config.prior == "exemplar"  # the default: see iail_models.generator

    paper = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "5", "--prior", "standard",
                     "--run-dir", tmp_path / "paper", "--no-register", "--json")  # fmt: skip
    assert paper.exit_code == 0, paper.stderr
    assert load_generator(tmp_path / "paper" / "model").config.prior == "standard"
    wide = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "5", "--width", "32",
                    "--lr-schedule", "cosine", "--run-dir", tmp_path / "wide", "--no-register", "--json")  # fmt: skip
    assert wide.exit_code == 0, wide.stderr
    assert load_generator(tmp_path / "wide" / "model").config.width == 32
    bad_schedule = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--lr-schedule", "linear",
                            "--run-dir", tmp_path / "linear", "--no-register")  # fmt: skip
    assert bad_schedule.exit_code == 2 and "lr_schedule must be one of" in bad_schedule.stderr
    assert bad_schedule.stderr.count("\n") == 1 and not (tmp_path / "linear").exists()
    diablo = write_goal_dataset(tmp_path / "diablo", "diablo", 5, seed=1)
    body = run_iail("train", "generator", "--robot", "diablo", "--data", diablo, "--steps", "5", "--prior-kernel",
                    "body", "--run-dir", tmp_path / "body", "--no-register", "--json")  # fmt: skip
    assert body.exit_code == 0, body.stderr
    # Diablo's own state is x, y, theta, height and its basket's load; its perceived context follows.
    assert load_generator(tmp_path / "body" / "model").config.kernel_columns == 5
    assert load_generator(tmp_path / "wide" / "model").config.kernel_columns == 0  # the default: every column
    bad_kernel = run_iail("train", "generator", "--robot", "diablo", "--data", diablo, "--prior-kernel", "pose",
                          "--run-dir", tmp_path / "pose", "--no-register")  # fmt: skip
    assert bad_kernel.exit_code == 2 and bad_kernel.stderr.count("\n") == 1
    assert "prior_kernel must be one of state, body, got 'pose'" in bad_kernel.stderr
    assert not (tmp_path / "pose").exists()
    bad_prior = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "5", "--prior",
                         "flow", "--run-dir", tmp_path / "flow", "--no-register")  # fmt: skip
    assert bad_prior.exit_code == 2 and "prior must be one of" in bad_prior.stderr
    assert not (tmp_path / "flow" / "model").exists()


def test_intention_with_rollout_features(tmp_path):
    boat = write_goal_dataset(tmp_path / "boat", "cuboat", 6, seed=0)
    # --reach-features: the Cuboat has no hand, so its encoder reads the rollout alone (tests/test_reach_geometry.py
    # has the robots that do).
    result = run_iail("train", "intention", "--data", boat, "--steps", "5", "--batch-size", "8", "--rollout",
                      "--dynamics-from-samples", "--reach-features", "--alias", "rollout", "--json")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    lineage = json.loads((Path(json.loads(result.stdout)["model_dir"]) / "lineage.json").read_text())
    assert lineage["config"]["rollout"] and lineage["config"]["dynamics_from_samples"]
    assert lineage["config"]["reach_features"]
    bundle = load_bundle("models:/iail-intention@rollout")
    encoder = bundle.encoder("cuboat")
    assert encoder.dynamics is not None and encoder.config.dynamics.body_dim == 3  # x, y, heading
    assert encoder.config.reach is None
    no_rollout = run_iail("train", "intention", "--data", boat, "--steps", "5", "--reach-features")
    assert no_rollout.exit_code == 2 and no_rollout.stderr.count("\n") == 1
    assert "reach_features reads the dynamics rollout: turn rollout on too" in no_rollout.stderr
    starts, actions = load_trajectories(boat).states, load_trajectories(boat).actions
    assert bundle.encode_motion("cuboat", starts[:2], actions[:2]).shape == (2, 64)
    plain = run_iail("train", "intention", "--data", boat, "--steps", "5", "--batch-size", "8", "--alias", "plain")
    assert plain.exit_code == 0, plain.stderr
    assert load_bundle("models:/iail-intention@plain").encoder("cuboat").dynamics is None
    assert load_bundle("models:/iail-intention@plain").encoder("cuboat").config.action_stats == "per_dim"

    # Stop 41's options (the picking preset's): per-step action stats and the validity term; the Cuboat perceives no
    # items, so its encoder stays a flat MLP under --read-items.
    picking_like = run_iail("train", "intention", "--data", boat, "--steps", "5", "--batch-size", "8",
                            "--action-stats", "per_step", "--read-items", "--validity-weight", "2", "--lr-schedule",
                            "cosine", "--ema-decay", "0.9", "--label-positives", "each", "--alias", "stepwise",
                            "--json")  # fmt: skip
    assert picking_like.exit_code == 0, picking_like.stderr
    lineage = json.loads((Path(json.loads(picking_like.stdout)["model_dir"]) / "lineage.json").read_text())
    assert lineage["config"]["validity_weight"] == 2.0 and lineage["config"]["read_items"]
    assert lineage["config"]["lr_schedule"] == "cosine" and lineage["config"]["ema_decay"] == 0.9
    assert lineage["config"]["label_positives"] == "each"
    encoder = load_bundle("models:/iail-intention@stepwise").encoder("cuboat")
    assert encoder.config.action_stats == "per_step" and encoder.action_mean.shape == actions.shape[1:]
    assert encoder.reader is None and encoder.config.item_slots == ()
    bad = run_iail("train", "intention", "--data", boat, "--steps", "5", "--action-stats", "per_joint")
    assert bad.exit_code == 2 and bad.stderr.count("\n") == 1 and "action_stats must be one of" in bad.stderr
    bad_schedule = run_iail("train", "intention", "--data", boat, "--steps", "5", "--lr-schedule", "step")
    assert bad_schedule.exit_code == 2 and bad_schedule.stderr.count("\n") == 1
    assert "intention training: lr_schedule must be one of constant, cosine, got 'step'" in bad_schedule.stderr
    bad_decay = run_iail("train", "intention", "--data", boat, "--steps", "5", "--ema-decay", "1")
    assert bad_decay.exit_code == 2 and bad_decay.stderr.count("\n") == 1
    assert "ema_decay must be in [0, 1), got 1.0" in bad_decay.stderr
    bad_positives = run_iail("train", "intention", "--data", boat, "--steps", "5", "--label-positives", "all")
    assert bad_positives.exit_code == 2 and bad_positives.stderr.count("\n") == 1
    assert "label_positives must be one of any, each, got 'all'" in bad_positives.stderr


def test_intention_with_unknown_registers_a_bundle(tmp_path):
    boat = write_goal_dataset(tmp_path / "boat", "cuboat", 6, seed=0)
    diablo = write_goal_dataset(tmp_path / "diablo", "diablo", 6, seed=1)
    gen = run_iail("train", "generator", "--robot", "cuboat", "--data", boat, "--steps", "20", "--batch-size", "12",
                   "--alias", "production", "--json")  # fmt: skip
    assert gen.exit_code == 0, gen.stderr
    starts = load_trajectories(boat).states
    samples = load_generator("models:/iail-generator-cuboat@production").sample(starts, 1, seed=0)[:, 0]
    labels = outcome_labels(starts, samples)
    unknown = write_sampled_dataset(tmp_path / "boat-unknown", "cuboat", starts, samples, labels)

    result = run_iail("train", "intention", "--data", boat, "--data", diablo, "--unknown", unknown, "--steps", "20",
                      "--batch-size", "16", "--loss", "paper", "--alias", "candidate", "--json")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["model"] == "models:/iail-intention/1"
    bundle = load_bundle("models:/iail-intention@candidate", datasets=[boat, diablo])
    assert bundle.robots == ["cuboat", "diablo"] and bundle.loss == "paper" and bundle.logit_scale == 1.0
    assert bundle.extra["provenance"]["version"] == 1
    emb = bundle.encode_motion("cuboat", starts[:3], samples[:3])
    assert emb.shape == (3, 64) and np.allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    lineage = run_iail("registry", "lineage", "iail-intention@candidate", "--json")
    roles = sorted(d["role"] for d in json.loads(lineage.stdout)["datasets"])
    assert roles == ["expert", "expert", "unknown"]

    pepper = write_goal_dataset(tmp_path / "pepper", "pepper", 1, seed=2)
    with pytest.raises(BundleMismatchError, match="robot 'pepper' is not in the bundle"):
        load_bundle("models:/iail-intention@candidate", datasets=[boat, pepper])


def test_threads_are_recorded_and_a_training_repeats_bit_for_bit_at_the_same_count(tmp_path):
    """The weights depend on torch's intra-op thread count, so the lineage records it, and `--threads` trains at a
    given one (the quickstart's workers train on 1). The caller's count is restored afterwards."""
    import torch

    boat = write_goal_dataset(tmp_path / "boat", "cuboat", 6, seed=0)
    before = torch.get_num_threads()
    weights = []
    for run in ("a", "b"):
        result = run_iail("train", "intention", "--data", boat, "--steps", "5", "--batch-size", "8", "--threads", "1",
                          "--run-dir", tmp_path / run, "--no-register", "--json")  # fmt: skip
        assert result.exit_code == 0, result.stderr
        model = Path(json.loads(result.stdout)["model_dir"])
        assert json.loads((model / "lineage.json").read_text())["torch_threads"] == 1
        weights.append((model / "model.safetensors").read_bytes())
    assert weights[0] == weights[1]
    assert torch.get_num_threads() == before
    generator = run_iail("train", "generator", "--robot", "cuboat", "--data", boat, "--steps", "3", "--run-dir",
                         tmp_path / "gen", "--no-register", "--json")  # fmt: skip
    assert generator.exit_code == 0, generator.stderr
    lineage = json.loads((Path(json.loads(generator.stdout)["model_dir"]) / "lineage.json").read_text())
    assert lineage["torch_threads"] == before
    bad = run_iail("train", "generator", "--robot", "cuboat", "--data", boat, "--threads", "0", "--no-register")
    assert bad.exit_code == 2 and "--threads" in bad.stderr
