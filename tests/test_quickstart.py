"""`iail quickstart --fast`, the README's main command at smoke-test sizes: every stage runs, the report has every
part, `production` points at the calibrated bundle, and a second run reuses everything."""

from __future__ import annotations

import json
from dataclasses import asdict, fields, replace

import pytest

from iail_data.errors import IailError
from iail_models.imitation.chain_check import ROBOT_PHASES
from iail_models.loading import load_bundle
from iail_models.quickstart import STAGE_INPUTS, QuickstartSettings, record_inputs_of_older_runs, run_quickstart
from iail_models.registry.models import ModelRegistry
from iail_models.registry.refs import INTENTION_MODEL
from tests.cli_runner import run_iail

STAGES = (
    "generate",
    "annotate",
    "generators",
    "unknown",
    "intention",
    "calibrate",
    "paper_loss",
    "evaluate",
    "rollout",
)


def test_fast_quickstart_end_to_end_then_reused(tmp_path):
    out, uri = tmp_path / "qs", f"sqlite:///{tmp_path / 'registry.db'}"
    first = run_iail("quickstart", "--fast", "--out", str(out), "--registry-uri", uri, "--json")
    assert first.exit_code == 0, first.stderr
    stages = json.loads(first.stdout)["stages"]
    assert set(STAGES) <= set(stages)
    # Every stage ran, in order, and says how long it took.
    assert json.loads(first.stdout)["ran"] == list(STAGES) and all(stages[s]["seconds"] > 0 for s in STAGES)

    text = (out / "report" / "report.md").read_text()
    for section in (
        "## Team world (Tables 1 and 2)",
        "### Each step on its own",
        "### Fig. 3D's situations",
        "## Latent",
        "## Ablations (team world)",
        "## Generators at held-out states",
        "## Goals (issues 6 and 8)",
    ):
        assert section in text
    results = json.loads((out / "report" / "results.json").read_text())
    # The thresholds the team used, per seed and learner, beside the models.
    assert "Association thresholds used for the team" in text
    used = results["thresholds"]["0"]
    assert used["source"] == "calibrated on decisions" and used["learners"] == [
        "cuboat",
        "single_arm",
        "pepper",
        "diablo",
    ]
    # The ablations and the generators' check ran in a worker process beside the protocols: their results came back.
    assert len(results["generators"]) == 7 and {g["robot"] for g in results["generators"]} >= {"pepper", "tello"}
    # Each row says where its samples' z came from: the default preset's exemplar prior over every state column
    # (Pepper's 8 own columns and 37 of context).
    pepper = next(g for g in results["generators"] if g["robot"] == "pepper")
    assert pepper["prior"] == "exemplar: 4 nearest of 60 starts, over all 45 columns" and pepper["prior"] in text
    names = [r["name"] for r in results["ablations"]][:6]
    # The bundle is calibrated, so it carries the intents to check by: the ablations try the intent check.
    assert names == [
        "reference", "fixed thresholds", "pair-calibrated thresholds", "consensus of 4", "intent check", "paper loss"
    ]  # fmt: skip
    summary = stages["evaluate"]["summary"]
    assert 0.0 <= summary["team.task_success"] <= 1.0 and "latent.separation_ratio" in summary
    # Every counted step is imitated from its label as an instruction too; the share agreeing is a goal of issue 8.
    assert summary["team.instruction_agreement"] == pytest.approx(results["team"]["instruction_agreement"], abs=1e-4)
    assert "instruction agrees" in text and any("(issue 8)" in g["goal"] for g in results["goals"])
    # Beside Table 1, what a perfect imitator executing its experts' plans would reach in the same scenarios.
    ceiling = results["team"]["expert_plan_ceiling"]
    assert summary["team.expert_plan_ceiling"] == pytest.approx(ceiling["rate"], abs=1e-4)
    assert f"succeeds in {ceiling['succeeded']} of {ceiling['runs']} runs" in text
    # Table 1 gives each seed's count beside the mean, so that one seed can be compared with another run's.
    task = next(r for r in results["team"]["table1"] if r["name"] == "Task success")
    assert len(task["per_seed"]) == len(results["team"]["seeds"])
    assert sum(task["per_seed"]) == round(task["rate"] * task["scenarios"] * len(task["per_seed"]))
    assert "per seed" in text
    # The team world's robots run chosen motions through its tracking driver, and the report says so.
    assert results["team"]["tracking_gain"] == 0.5 and "through a tracking driver, gain 0.5" in text
    # Fig. 3D's four situations, rolled out twice each at this size; the summary carries each one's rate.
    situations = results["team"]["situations"]
    assert [s["id"] for s in situations] == ["same-item", "pepper-substitute", "no-item-of-class", "cuboat-removed"]
    assert all(s["runs"] == 2 and summary[f"team.situation.{s['id']}"] == s["rate"] for s in situations)
    assert all(s["per_seed"] == [s["reproduced"]] for s in situations)  # one training seed
    assert "| situation | the paper (Fig. 3D) | reproduced when | reproduced | per seed | task success |" in text

    registry = ModelRegistry(uri=uri)
    production = registry.version_info(f"models:/{INTENTION_MODEL}@production")
    assert production.ref == stages["calibrate"]["ref"] and "production" in production.aliases
    # Aligned thresholds calibrated on decisions in the team world, the pair-calibrated ones kept for the ablation.
    calibrated = stages["calibrate"]["thresholds"]
    assert calibrated["source"] == "calibrated on decisions"
    assert any("aligned_pairs" in entry for entry in calibrated["per_robot"].values())
    # It carries what each robot's held-out episodes show it doing, which the chain check reads.
    phases = load_bundle(production.ref, registry_uri=uri).extra[ROBOT_PHASES]
    assert len(phases) == 7 and "picking" in phases["single_arm"] and "delivery" not in phases["single_arm"]
    assert registry.version_info(stages["paper_loss"]["ref"]).version != production.version
    # Trained in worker processes, registered here: each run carries what a live run logs.
    intention = registry.version_info(stages["intention"]["ref"])
    assert {"loss", "logit_scale"} <= set(intention.metrics) and intention.params["train.loss"] == "improved"
    pepper = registry.version_info(stages["generators"]["refs"]["pepper"])
    assert "loss" in pepper.metrics and pepper.params["robot"] == "pepper"
    assert (out / "team-rollout.rrd").stat().st_size > 0

    # `--size fast` is the same run as `--fast`: everything is reused.
    again = run_iail("quickstart", "--size", "fast", "--out", str(out), "--registry-uri", uri, "--json")
    assert again.exit_code == 0, again.stderr
    reused = json.loads(again.stdout)["stages"]
    assert all(reused[s]["finished"] == stages[s]["finished"] for s in STAGES)  # nothing was redone
    assert json.loads(again.stdout)["ran"] == []

    # A second training seed: its own generators, "unknown" samples and intention spaces, seed 0's stages kept; the
    # report pools both seeds, each with its own generators.
    two = run_iail("quickstart", "--fast", "--seeds", "2", "--out", str(out), "--registry-uri", uri, "--json")
    assert two.exit_code == 0, two.stderr
    grown = json.loads(two.stdout)["stages"]
    assert all(grown[s]["finished"] == stages[s]["finished"] for s in STAGES if s != "evaluate")
    for name in ("generators", "unknown", "intention", "calibrate", "paper_loss"):
        assert f"{name}@seed1" in grown
    assert set(grown["generators@seed1"]["refs"].values()).isdisjoint(grown["generators"]["refs"].values())
    assert grown["calibrate@seed1"]["ref"] != production.ref
    pooled = json.loads((out / "report" / "results.json").read_text())
    assert pooled["seeds"] == [0, 1] and pooled["team"]["seeds"] == [0, 1]
    assert pooled["models"]["seed 1 generator pepper"] == grown["generators@seed1"]["refs"]["pepper"]
    assert pooled["models"]["seed 1 intention bundle"] == grown["calibrate@seed1"]["ref"]
    assert all(s["runs"] == 4 for s in pooled["team"]["situations"])  # 2 runs x 2 seeds
    assert all(len(s["per_seed"]) == 2 and sum(s["per_seed"]) == s["reproduced"] for s in pooled["team"]["situations"])
    assert registry.version_info(f"models:/{INTENTION_MODEL}@production").ref == production.ref  # still seed 0's

    # A run recorded before calibration stored the held-out intents (the intent check's), before seed 1's
    # instruction cuts were fitted on every label level, and before each stage kept the settings it was made from:
    # seed 0's two bundles and seed 1's are calibrated again and the report and the recording redone with them;
    # nothing trained is, and nothing starts over.
    state_file = out / "quickstart.json"
    state = json.loads(state_file.read_text())
    for name in ("calibrate", "paper_loss"):
        del state[name]["known_intents"]
    del state["calibrate@seed1"]["instruction_levels"]
    for record in state.values():
        record.pop("inputs", None)
    state_file.write_text(json.dumps(state))
    upgraded = run_iail("quickstart", "--fast", "--seeds", "2", "--out", str(out), "--registry-uri", uri, "--json")
    assert upgraded.exit_code == 0, upgraded.stderr
    now = json.loads(upgraded.stdout)["stages"]
    redone = {s for s in now if now[s]["finished"] != grown[s]["finished"]}
    # The recording too: of the new bundle.
    assert redone == {"calibrate", "paper_loss", "calibrate@seed1", "evaluate", "rollout"}
    assert now["calibrate"]["known_intents"] and now["calibrate"]["ref"] != production.ref
    assert now["calibrate@seed1"]["instruction_levels"]
    assert now["calibrate@seed1"]["ref"] != grown["calibrate@seed1"]["ref"]
    assert (
        json.loads((out / "report" / "results.json").read_text())["models"]["seed 0 intention bundle"]
        == now["calibrate"]["ref"]
    )
    assert now["generators@seed1"]["inputs"] == QuickstartSettings.fast().inputs("generators")

    # A setting only the evaluation and the recording read: those two are redone, and the log says why.
    messages: list[str] = []
    fewer = replace(QuickstartSettings.fast(), seeds=2, scenarios=3)
    result = run_quickstart(out, fewer, registry_uri=uri, log=messages.append)
    assert result.ran == ["evaluate", "rollout"]
    assert messages == [
        f"{name}: settings changed (scenarios 4 -> 3): redone, and every stage after it" for name in result.ran
    ]
    assert " --scenarios 3 " in (out / "report" / "report.md").read_text()  # the command that reproduces it


def test_size_presets_and_the_settings_each_stage_is_made_from():
    large = QuickstartSettings.named("large")
    default = QuickstartSettings.named("default")
    assert large.rollout and not default.rollout
    assert large.episodes_per_robot == 16 * default.episodes_per_robot
    assert (large.generator_width, large.generator_lr_schedule) == (256, "cosine")
    assert (default.generator_width, default.generator_lr_schedule) == (128, "constant")
    assert QuickstartSettings.named("fast") == QuickstartSettings.fast()
    with pytest.raises(IailError, match="'huge' is not one of fast, default, large"):
        QuickstartSettings.named("huge")
    assert large.candidates == 4096 and default.candidates == 256
    assert (large.consensus, default.consensus) == (16, 1)
    assert (large.intent_check, default.intent_check) == (True, False)
    assert (large.min_passing, default.min_passing) == (8, 1)
    assert (large.allocation, default.allocation) == ("most-passing", "best-v")
    assert large.exact_first and not default.exact_first  # stop 50: the item itself first, at the large size
    assert large.chain_check and not default.chain_check  # stop 51: a pick only where it can reach the delivery
    # Pepper draws more "unknown" samples than the others at the large size.
    assert (large.unknown_count("pepper"), large.unknown_count("diablo")) == (16000, 4000)
    assert default.unknown_count("pepper") == default.unknown_per_robot == 300

    # Every setting is read by some stage, so that no change goes unnoticed.
    assert set().union(*STAGE_INPUTS.values()) == {f.name for f in fields(QuickstartSettings)}
    # What only the evaluation reads (seeds to pool, scenarios, candidates, the decision rules) redoes no training.
    evaluation_only = {"candidates": 4096, "seeds": 3, "situation_runs": 1, "consensus": 4, "intent_check": True,
                       "min_passing": 8, "allocation": "most-passing", "exact_first": True,
                       "chain_check": True, "pick_consensus": 2,
                       "scenarios": 12}  # fmt: skip
    changed = replace(default, **evaluation_only)
    trained = ("generate", "annotate", "generators", "unknown", "intention", "paper_loss", "calibrate")
    assert all(changed.inputs(s) == default.inputs(s) for s in trained)
    assert changed.inputs("evaluate") != default.inputs("evaluate") and changed.inputs("rollout")["scenarios"] == 12
    assert default.inputs("evaluate")["seeds"] == 1 and "seeds" not in default.inputs("rollout")
    # Pepper's count is the samples' setting alone.
    assert [s for s in STAGE_INPUTS if large.inputs(s) != replace(large, unknown_for={}).inputs(s)] == ["unknown"]


def test_stages_recorded_by_an_older_quickstart_get_the_settings_they_were_made_from():
    default, large = QuickstartSettings(), QuickstartSettings.large()
    # Recorded before `rollout`, the generators' width, schedule and prior kernel, `unknown_for`, the reach features,
    # the weights' average and the dynamics' frame and schedule were settings: that run used their defaults (no
    # rollouts, 128 wide, constant, every state column, one count for every robot, no reach, the last step's weights,
    # the world frame at a constant rate).
    older = {k: v for k, v in asdict(large).items()
             if k not in ("rollout", "generator_width", "generator_lr_schedule", "generator_prior_kernel",
                          "unknown_for", "intention_reach_features", "intention_ema_decay",
                          "intention_dynamics_body_frame", "intention_dynamics_lr_schedule")}  # fmt: skip
    state = {
        "settings": {"value": older},
        "generators@seed1": {"refs": {}},
        "unknown": {"datasets": []},
        "intention": {"ref": "models:/iail-intention/1"},
        "evaluate": {"settings": {"candidates": 1024}},  # the evaluation kept its own
        "rollout": {"inputs": {"scenarios": 5}},  # recorded since: what it recorded is kept
        # Recorded with its inputs before the encoders' options of stop 41 were settings: those are their defaults.
        "intention@seed1": {"inputs": {"intention_steps": 12000, "rollout": True, "seed": 0}},
        # Recorded before the prior's bandwidth and kernel were settings: those generators drew from 4 neighbours
        # over every state column, the defaults.
        "generators@seed2": {
            "inputs": {
                k: v
                for k, v in large.inputs("generators").items()
                if k not in ("generator_neighbours", "generator_prior_kernel")
            }
        },
    }
    record_inputs_of_older_runs(state)
    assert state["generators@seed1"]["inputs"] == replace(
        large, generator_width=128, generator_lr_schedule="constant", generator_prior_kernel="state"
    ).inputs("generators")
    assert state["unknown"]["inputs"] == replace(large, unknown_for={}).inputs("unknown") != large.inputs("unknown")
    world_frame = dict(intention_dynamics_body_frame=False, intention_dynamics_lr_schedule="constant")
    made_then = replace(large, rollout=False, intention_reach_features=False, intention_ema_decay=0.0, **world_frame)
    assert state["intention"]["inputs"] == made_then.inputs("intention")
    assert state["evaluate"]["inputs"] == replace(large, candidates=1024).inputs("evaluate")
    assert state["rollout"]["inputs"] == {**large.inputs("rollout"), "scenarios": 5}
    assert state["intention@seed1"]["inputs"] == replace(
        large, intention_reach_features=False, intention_ema_decay=0.0, **world_frame
    ).inputs("intention")
    assert state["intention@seed1"]["inputs"]["intention_action_stats"] == "per_dim"
    # The large preset reads the reach (stop 47) and ends on the weights' average (stop 48) now, so such a home
    # redoes its intention spaces.
    assert large.inputs("intention")["intention_reach_features"] is True
    assert large.inputs("intention")["intention_ema_decay"] == 0.999
    # ... and fits the mobile bases' dynamics in their own frame, annealed, four times as long (stop 52).
    assert {
        k: large.inputs("intention")[f"intention_dynamics_{k}"] for k in ("body_frame", "lr_schedule", "steps")
    } == {"body_frame": True, "lr_schedule": "cosine", "steps": 12000}
    # Not redone for the bandwidth, but for the kernel: those generators measured nearness over every state column,
    # and the large preset's is the body's (`generator_prior_kernel`).
    assert state["generators@seed2"]["inputs"] == replace(large, generator_prior_kernel="state").inputs("generators")
    assert large.inputs("generators")["generator_neighbours"] == 4
    assert large.inputs("generators")["generator_prior_kernel"] == "body"
    # Nothing recorded at all (a first run): nothing to fill in.
    empty: dict = {}
    record_inputs_of_older_runs(empty)
    assert empty == {} and default.inputs("annotate") == {"seed": 0}


def test_bad_size_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "qs"
    bad = run_iail("quickstart", "--size", "huge", "--out", str(out))
    assert bad.exit_code != 0 and bad.stderr.strip().splitlines() == [
        "error: quickstart size 'huge' is not one of fast, default, large"
    ]
    both = run_iail("quickstart", "--fast", "--size", "large", "--out", str(out))
    assert both.exit_code != 0 and "--fast and --size large" in both.stderr
    assert not out.exists()
