"""`iail eval`: help, one-line errors, and a reduced IAIL-only monitoring run on saved model folders."""

from __future__ import annotations

import json

import torch

from iail_data.sim.describe import describe_intent
from iail_data.sim.loader import load_world
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.bundle import IntentionBundle
from iail_models.evaluation.protocols import demonstrations
from iail_models.generator import Generator, GeneratorConfig
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig
from tests.cli_runner import run_iail


def _folders(tmp_path, world_name="monitoring"):
    world = load_world(world_name)
    torch.manual_seed(0)
    texts = ["monitor M1", "pick up a cup"]
    if world_name == "monitoring":
        texts = sorted({describe_intent(i) for r in world.robots for i in demonstrations(world, r, 3, 5).intents})
    annotation = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=16, width=32))
    annotation.load_cache(texts + ["unknown"], torch.randn(len(texts) + 1, 384))
    encoders, gen_args = {}, []
    for r in world.robots:
        spec = world.spec(r)
        s = spec.state_dim + spec.context_dim
        encoders[r] = MotionEncoder(
            MotionEncoderConfig(
                robot=r, state_dim=s, horizon=spec.horizon, action_dim=spec.action_dim, embed_dim=16, width=32, layers=2
            )
        )
        gen = Generator(
            GeneratorConfig(robot=r, state_dim=s, horizon=spec.horizon, action_dim=spec.action_dim, width=32, layers=2)
        )
        gen.save(tmp_path / f"gen-{r}")
        gen_args += ["--generator", f"{r}={tmp_path / f'gen-{r}'}"]
    IntentionBundle(encoders, annotation, unknown_text="unknown", vocabulary=texts).save(tmp_path / "bundle")
    return tmp_path / "bundle", gen_args


def test_help_lists_every_protocol():
    result = run_iail("eval", "--help")
    assert result.exit_code == 0
    for name in ("monitoring", "picking", "team", "latent", "ablations", "all"):
        assert name in result.stdout


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    for args, needle in (
        (["--methods", "density"], "must include iail"),
        (["--generator", "oops"], "use ROBOT=REF"),
        (["--runs", "1"], "--runs must be >= 2"),
        (["--situation-runs", "0"], "--situation-runs must be >= 1"),
        (["--consensus", "0"], "--consensus: consensus must be a whole number >= 1"),
        (["--min-passing", "0"], "--min-passing: min passing must be a whole number >= 1"),
        (["--allocation", "nearest"], "--allocation: allocation 'nearest' is not one of best-v, most-passing"),
        (["--exact-first"], "--exact-first refines the intent check: add --intent-check"),
        (["--chain-check"], "--chain-check reads the demonstration through the intent check: add --intent-check"),
        (["--generator", "x:monitor_drone=g"], "SEED:ROBOT=REF for one seed"),
        (["--generator", "3:monitor_drone=g"], "seed 3 is not the seed of any --model"),
        (["--paper-loss-model", "a", "--paper-loss-model", "b"], "2 --paper-loss-model references for 1"),
    ):
        result = run_iail(
            "eval", "monitoring", "--model", str(tmp_path / "nothing"), "--out", str(tmp_path / "o"), *args
        )
        assert result.exit_code == 2, result.stdout
        assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1
    result = run_iail("eval", "monitoring", "--model", str(tmp_path / "nothing"), "--out", str(tmp_path / "o"))
    assert result.exit_code == 2 and result.stderr.startswith("error: ")
    assert not (tmp_path / "o").exists()


def test_reduced_monitoring_run_writes_the_report(tmp_path):
    bundle, gen_args = _folders(tmp_path)
    out = tmp_path / "report"
    result = run_iail(
        "eval",
        "monitoring",
        "--model",
        str(bundle),
        *gen_args,
        "--methods",
        "iail",
        "--runs",
        "2",
        "--candidates",
        "8",
        "--out",
        str(out),
        "--no-attach",
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["report"] == str(out.resolve() / "report.md")
    text = (out / "report.md").read_text()
    assert "## Monitoring world" in text and "--methods iail" in text
    scores = json.loads((out / "monitoring_scores.json").read_text())
    assert len(scores["runs"]) == 16 and all(len(r["scores"]) == 2 for r in scores["runs"])
    assert "--consensus 1" in text and "best passing candidates" not in text  # the argmax: no note
    again = run_iail("eval", "monitoring", "--model", str(bundle), *gen_args, "--methods", "iail", "--runs", "2",
                     "--candidates", "8", "--consensus", "3", "--out", str(tmp_path / "c3"), "--no-attach")  # fmt: skip
    assert again.exit_code == 0, again.stderr
    noted = (tmp_path / "c3" / "report.md").read_text()
    assert "--consensus 3" in noted and "the mean of 3 of the chosen robot's best passing candidates" in noted


def test_each_seed_can_bring_its_own_generators(tmp_path):
    bundle, gen_args = _folders(tmp_path)
    torch.manual_seed(1)
    spec = load_world("monitoring").spec("monitor_drone")
    own = tmp_path / "gen-drone-seed-1"
    Generator(
        GeneratorConfig(
            robot="monitor_drone", state_dim=spec.state_dim + spec.context_dim, horizon=spec.horizon,
            action_dim=spec.action_dim, width=32, layers=2,
        )
    ).save(own)  # fmt: skip
    out = tmp_path / "report"
    result = run_iail(
        "eval", "monitoring", "--model", str(bundle), "--model", str(bundle), "--seed", "0", "--seed", "1",
        *gen_args, "--generator", f"1:monitor_drone={own}", "--methods", "iail", "--runs", "2", "--candidates", "8",
        "--out", str(out), "--no-attach", "--json",
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["models"]["seed 1 generator monitor_drone"] == str(own)
    assert results["models"]["seed 0 generator monitor_drone"] == str(tmp_path / "gen-monitor_drone")
    shared = str(tmp_path / "gen-monitor_carter")
    assert results["models"]["seed 1 generator monitor_carter"] == shared  # the one given for every seed
    assert f"--generator 1:monitor_drone={own}" in results["command"]  # the report says how to ask for it again


def test_reduced_ablations_write_one_row_per_variant(tmp_path):
    bundle, gen_args = _folders(tmp_path, "team")
    out = tmp_path / "ablations"
    result = run_iail(
        "eval",
        "ablations",
        "--model",
        str(bundle),
        "--paper-loss-model",
        str(bundle),
        *gen_args,
        "--scenarios",
        "1",
        "--candidates",
        "8",
        "--out",
        str(out),
        "--no-attach",
        "--json",
        "--workers",
        "1",
    )
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    results = json.loads((out / "results.json").read_text())
    names = [row["name"] for row in results["ablations"]]
    assert names == [
        "reference",
        "fixed thresholds",
        "pair-calibrated thresholds",
        "consensus of 4",
        "paper loss",
        "open-loop driver",
        "noise x0",
        "noise x2",
    ]
    for name in names:
        key = name.replace(" ", "_")
        assert 0.0 <= summary[f"ablation.{key}.task_success"] <= 1.0
    text = (out / "report.md").read_text()
    assert "## Ablations (team world)" in text and "--paper-loss-model" in text
    assert "## Team world" not in text  # only what was asked for

    # By default (2 workers on these 2-core machines) the ablations run in a worker process beside the protocols;
    # --workers 1 above ran them here: the same rows come back.
    beside = tmp_path / "ablations-in-a-worker"
    again = run_iail(
        "eval", "ablations", "--model", str(bundle), "--paper-loss-model", str(bundle), *gen_args, "--scenarios", "1",
        "--candidates", "8", "--out", str(beside), "--no-attach", "--json",
    )  # fmt: skip
    assert again.exit_code == 0, again.stderr
    assert json.loads((beside / "results.json").read_text())["ablations"] == results["ablations"]
