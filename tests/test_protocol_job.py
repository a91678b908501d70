"""`iail protocol monitoring|picking`: an agent-to-agent protocol end to end at smoke-test sizes. Every stage runs,
the report is the protocol's with both baselines, the models carry the world's alias (never the team's
`production`), a re-run reuses everything, a changed evaluation setting re-runs the evaluation alone, and a second
training seed adds its own stages."""

from __future__ import annotations

import json

import pytest

from iail_data.errors import IailError
from iail_models.evaluation.report import highlighted_pairs
from iail_models.generator import Generator
from iail_models.loading import load_bundle, model_folder
from iail_models.protocol_job import ProtocolSettings, record_inputs_of_older_runs
from iail_models.registry.models import ModelRegistry
from iail_models.registry.refs import INTENTION_MODEL
from tests.cli_runner import run_iail

STAGES = ["generate", "annotate", "generators", "unknown", "intention", "evaluate"]
MONITORS = ["monitor_pepper", "monitor_drone", "monitor_carter", "monitor_biped"]


def test_fast_monitoring_protocol_end_to_end_then_reused(tmp_path):
    out, uri = tmp_path / "mon", f"sqlite:///{tmp_path / 'registry.db'}"
    args = ("protocol", "monitoring", "--size", "fast", "--out", str(out), "--registry-uri", uri, "--json")
    first = run_iail(*args)
    assert first.exit_code == 0, first.stderr
    result = json.loads(first.stdout)
    stages = result["stages"]
    assert result["ran"] == STAGES and all(stages[s]["seconds"] >= 0 for s in STAGES)

    # The "unknown" samples were executed in the monitoring world and labelled by what they did.
    for robot, unknown in zip(MONITORS, stages["unknown"]["datasets"], strict=True):
        assert unknown.endswith(f"{robot}-unknown") and (out / "datasets" / f"{robot}-unknown" / "meta").is_dir()

    text = (out / "report" / "report.md").read_text()
    for section in ("## Monitoring world", "(table S3)", "(table S4)", "## Goals"):
        assert section in text
    results = json.loads((out / "report" / "results.json").read_text())
    scores = results["monitoring"]
    assert scores["runs_per_pair"] == 6 and len(scores["pairs"]) == 16
    assert all({"iail", "density", "description"} <= set(pair) for pair in scores["pairs"])
    assert set(scores["statistics"]) == {"density", "description"}
    summary = stages["evaluate"]["summary"]
    assert summary["monitoring.density.paper_mean_delta"] == 1.4
    # Every candidate of the first seed executed, pair by pair: what the generators offered and how IAIL ranked it.
    assert "### Every candidate executed (where IAIL's score is lost; first seed, 6 runs per pair" in text
    audit = scores["candidate_audit"]
    assert [(a["demonstrator"], a["learner"]) for a in audit] == [
        (p["demonstrator"], p["learner"]) for p in scores["pairs"]
    ]
    for a in audit:
        assert a["runs"] == 6 and a["candidates"] == 256 and 0.0 <= a["right"] <= a["offered"] <= 1.0
        assert -1.0 <= a["chosen"] <= 1.0 and (a["chosen"] <= 0 or a["offered"] > 0)  # a right choice was offered
        assert 0 <= a["passing_right"] + a["passing_wrong"] <= 256
        assert all(v is None or 0.0 <= v <= 1.0 for v in (a["auc_aligned"], a["auc_valid"]))
    # What a perfect ranking of those candidates would average over each baseline: the offered share as IAIL's score.
    offered = {(a["demonstrator"], a["learner"]): a["offered"] for a in audit}
    means = {(p["demonstrator"], p["learner"]): p for p in scores["pairs"]}
    for baseline in ("density", "description"):
        marked = [(p.demonstrator, p.learner) for p in highlighted_pairs("monitoring", baseline)]
        expected = sum(offered[k] - means[k][baseline]["mean"] for k in marked) / len(marked)
        assert scores["ranking_ceiling"][baseline] == pytest.approx(expected)
        assert f"(a perfect ranking of the candidates: {expected:.2f})" in text
        assert f"would average Δ {expected:.3f} over {baseline} on its highlighted pairs" in text

    # Seed 0's models carry the world's alias; the team world's `production` is left alone.
    registry = ModelRegistry(uri=uri)
    bundle = registry.version_info(f"models:/{INTENTION_MODEL}@monitoring")
    assert bundle.ref == stages["intention"]["ref"] and "production" not in bundle.aliases
    # Its motion encoders read their robot's learned-dynamics rollout, fitted on the executed samples' runs too.
    intention = load_bundle(bundle.ref, registry_uri=uri)
    assert all(intention.encoder(robot).config.dynamics is not None for robot in MONITORS)
    pepper = registry.version_info("models:/iail-generator-monitor_pepper@monitoring")
    assert pepper.ref == stages["generators"]["refs"]["monitor_pepper"]
    # The generators were trained with the preset's path term and sample from its wider exemplar prior.
    trained = Generator.load(model_folder(pepper.ref, uri)[0]).config
    assert (trained.path_weight, trained.neighbours, trained.prior) == (3.0, 16, "exemplar")
    assert results["models"]["seed 0 generator monitor_pepper"] == pepper.ref

    again = run_iail(*args)
    assert again.exit_code == 0, again.stderr
    assert json.loads(again.stdout)["ran"] == []

    # Fewer runs per pair change what is evaluated, not what is trained: the evaluation alone is redone.
    fewer = run_iail(*args, "--runs", "4")
    assert fewer.exit_code == 0, fewer.stderr
    assert json.loads(fewer.stdout)["ran"] == ["evaluate"]
    assert json.loads((out / "report" / "results.json").read_text())["monitoring"]["runs_per_pair"] == 4

    # A second training seed: its own generators, samples and intention space, seed 0's stages kept; pooled.
    two = run_iail(*args, "--runs", "4", "--seeds", "2")
    assert two.exit_code == 0, two.stderr
    grown = json.loads(two.stdout)
    assert grown["ran"] == ["generators@seed1", "unknown@seed1", "intention@seed1", "evaluate"]
    assert set(grown["stages"]["generators@seed1"]["refs"].values()).isdisjoint(stages["generators"]["refs"].values())
    assert json.loads((out / "report" / "results.json").read_text())["seeds"] == [0, 1]
    seed1 = registry.version_info(f"models:/{INTENTION_MODEL}@monitoring-seed1")
    assert seed1.ref == grown["stages"]["intention@seed1"]["ref"] != bundle.ref

    # More "unknown" samples keep the data and the generators of both seeds; what is made from the samples is redone.
    more = run_iail(*args, "--runs", "4", "--seeds", "2", "--unknown", "60")
    assert more.exit_code == 0, more.stderr
    assert "unknown: settings changed (unknown_per_robot 48 -> 60): redone, and every stage after it" in more.stderr
    assert json.loads(more.stdout)["ran"] == [
        "unknown", "intention", "unknown@seed1", "intention@seed1", "evaluate"
    ]  # fmt: skip

    # The folder holds the monitoring protocol: asking it for another world's is one line, and nothing is touched.
    other = run_iail("protocol", "picking", "--size", "fast", "--out", str(out), "--registry-uri", uri)
    assert other.exit_code == 2
    assert (
        other.stderr.strip()
        == f"error: {out}: holds the monitoring protocol, not picking's: give another --out, or --force"
    )
    assert json.loads((out / "protocol.json").read_text())["world"] == {"name": "monitoring"}


def test_the_presets_are_the_measured_settings():
    monitoring, picking = ProtocolSettings.for_world("monitoring"), ProtocolSettings.for_world("picking")
    assert (monitoring.episodes_per_robot, monitoring.unknown_per_robot, monitoring.runs) == (300, 30_000, 500)
    assert not monitoring.generator_select_items
    # The monitoring generators' path term and wider prior offer the rare boxes (bench_monitoring_generators.py).
    assert (monitoring.generator_path_weight, monitoring.generator_neighbours) == (3.0, 16)
    assert picking.generator_neighbours == 4
    assert (picking.episodes_per_robot, picking.unknown_per_robot) == (10_000, 30_000)
    assert picking.generator_select_items and (picking.generator_path_weight, picking.generator_beta_kl) == (3.0, 10.0)
    # The picking world's encoders read which item a motion goes for (docs/lab-notebook.md, "Stop 41").
    assert (picking.intention_steps, picking.intention_action_stats) == (8000, "per_step")
    assert picking.intention_read_items and picking.intention_validity_weight == 1.0
    assert (monitoring.intention_action_stats, monitoring.intention_read_items) == ("per_step", False)
    assert monitoring.intention_validity_weight == 1.0
    for preset in (monitoring, picking):  # both read their robots' learned-dynamics rollouts (lab notebook, "Stop 42")
        assert preset.rollout and preset.intention_dynamics_from_samples and preset.intention_dynamics_steps == 3000
    assert ProtocolSettings.for_world("monitoring", "fast").intention_dynamics_steps == 60
    fast = ProtocolSettings.for_world("picking", "fast")
    assert fast.generator_select_items and fast.episodes_per_robot < picking.episodes_per_robot
    with pytest.raises(IailError, match="'team' is not one of monitoring, picking"):
        ProtocolSettings.for_world("team")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["protocol", "team"], "protocol world 'team' is not one of monitoring, picking (the team world: quickstart)"),
        (["protocol", "picking", "--size", "large"], "protocol size 'large' is not one of fast, default"),
    ],
)
def test_bad_world_or_size_is_one_line_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "never"
    result = run_iail(*args, "--out", str(out))
    assert result.exit_code == 2
    assert result.stderr.strip() == f"error: {message}"
    assert not out.exists()


def test_an_older_runs_intention_space_keeps_what_it_was_trained_with():
    """A protocol.json written before the encoders' reading and validity term existed: its intention stages are
    taken as made with the settings of then, so an upgrade redoes them (and the evaluation) because the presets
    changed them, and keeps the data, generators and samples."""
    older = {"intention_steps": 2000, "seed": 0}
    state = {
        "world": {"name": "monitoring"},
        "generators": {"inputs": {"generator_steps": 3000, "generator_path_weight": 0.0, "seed": 0}},
        "unknown": {"inputs": {"unknown_per_robot": 30_000, "seed": 0}},
        "intention": {"inputs": dict(older), "ref": "models:/iail-intention/1"},
        "intention@seed1": {"inputs": {**older, "seed": 1}},
    }
    record_inputs_of_older_runs(state)
    assert state["intention"]["inputs"] == ProtocolSettings(300, 30_000).inputs("intention")  # the old preset
    assert state["intention"]["inputs"]["intention_action_stats"] == "per_dim"
    assert state["intention@seed1"]["inputs"]["intention_read_items"] is False
    assert state["unknown"]["inputs"] == {"unknown_per_robot": 30_000, "seed": 0}
    # Generators from before the prior's bandwidth was a setting sampled from 4 neighbours: the preset's 16 redoes them.
    assert state["generators"]["inputs"]["generator_neighbours"] == 4
    assert state["generators"]["inputs"] != ProtocolSettings.for_world("monitoring").inputs("generators")
