"""`iail imitate` and `iail calibrate` on saved model folders: a scenario rollout, an instruction, demonstrations,
thresholds calibrated on held-out data, and one-line errors.

The models are untrained (weights from a seed): these tests check the command's contract -- every step decided and
explained, decisions executed in the world, the same seed giving the same choices -- not imitation quality, which
the evaluation reports measure."""

from __future__ import annotations

import json
import re

import pytest
import torch

from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import sample_scenarios, save_scenarios
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.bundle import IntentionBundle
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.thresholds import Thresholds
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig
from tests.cli_runner import run_iail

TEXTS = ["unknown", "deliver a cup to D2", "monitor M1"]


@pytest.fixture(scope="module")
def team_models(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("imitate")
    world = load_world("team")
    torch.manual_seed(0)
    encoders = {}
    for r in world.robots:
        spec = world.spec(r)
        s = spec.state_dim + spec.context_dim
        encoders[r] = MotionEncoder(
            MotionEncoderConfig(r, s, spec.horizon, spec.action_dim, embed_dim=16, width=32, layers=2)
        )
        Generator(GeneratorConfig(r, s, spec.horizon, spec.action_dim, width=32, layers=2)).save(tmp / f"gen-{r}")
    annotation = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=16, width=32))
    annotation.load_cache(TEXTS, torch.randn(len(TEXTS), 384, generator=torch.Generator().manual_seed(1)))
    # Thresholds that let every candidate pass, so that decisions are made and executed.
    bundle = IntentionBundle(encoders, annotation, vocabulary=TEXTS, thresholds=Thresholds(valid=-10.0, aligned=0.0))
    bundle.save(tmp / "bundle")
    registry = f"sqlite:///{tmp / 'registry.db'}"
    for r in world.robots:  # the generators the command finds: registered as each robot's production model
        result = run_iail("registry", "import", str(tmp / f"gen-{r}"), "--name", f"iail-generator-{r}",
                          "--alias", "production", "--registry-uri", registry)  # fmt: skip
        assert result.exit_code == 0, result.stderr
    scenarios = save_scenarios(sample_scenarios(world, 3, 0), tmp / "scenarios.json")
    generate_datasets(world, 4, 3, tmp / "data", robots=["tello", "cuboat"])
    return tmp, registry, scenarios


def _imitate(team_models, *args):
    tmp, registry, _ = team_models
    return run_iail("imitate", "--model", str(tmp / "bundle"), "--registry-uri", registry, "--candidates", "8", *args)


def test_scenario_rollout_is_decided_step_by_step_and_reproducible(team_models):
    _, _, scenarios = team_models
    first = _imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0", "--json")
    assert first.exit_code == 0, first.stderr
    out = json.loads(first.stdout)
    assert len(out["steps"]) == 5 and out["outcome"]["scenario"] == "s000"
    for step in out["steps"]:
        assert step["reason"]  # every step says why
        chosen = [row for row in step["decision"] if row["chosen"]]
        assert len(chosen) == 1 and chosen[0]["passed"]  # pass-everything thresholds: always a choice
        assert step["achieved"] is not None  # ... executed in the world
        # ... and what the demonstration was read as: one of the demonstrator's options, through one of its labels.
        read = step["read_as"]
        assert read["intent"]["phase"] and read["label"] and -1.0 <= read["cosine"] <= 1.0 and read["margin"] >= 0
    text = _imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0")
    assert text.exit_code == 0 and text.stdout.count("demonstration read as") == 5
    again = _imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0", "--json")
    assert json.loads(again.stdout) == out
    # With --consensus the same robots are chosen, and each step says which motion it executed.
    mean4 = json.loads(_imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0", "--consensus", "4",
                                "--json").stdout)  # fmt: skip
    assert [s["decision"] for s in mean4["steps"]][:1] == [s["decision"] for s in out["steps"]][:1]
    told = r"the mean of the 4 of its (\d+) best passing candidates nearest their medoid \(consensus\)"
    pools = [re.search(told, s["reason"]) for s in mean4["steps"]]
    assert all(p is not None and 4 <= int(p.group(1)) <= 8 for p in pools), [s["reason"] for s in mean4["steps"]]
    # Asking each learner for more passing candidates than it draws leaves every step inactive, and says why.
    short = _imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0", "--candidates", "8",
                     "--min-passing", "9", "--json")  # fmt: skip
    assert short.exit_code == 0, short.stderr
    for step in json.loads(short.stdout)["steps"]:
        assert step["achieved"] is None and "too few passing candidates to take part (fewer than 9)" in step["reason"]
        assert all(not row["passed"] and not row["supported"] for row in step["decision"])
    table = _imitate(team_models, "--world", "team", "--scenario", f"{scenarios}:0", "--candidates", "8",
                     "--min-passing", "9")  # fmt: skip
    assert table.stdout.count("no: too few pass") == 4 * 3 * 5  # 4 learners, top 3 each, 5 steps


def test_instruction_and_demonstrations_as_the_demo(team_models):
    tmp, _, _ = team_models
    by_text = _imitate(team_models, "--world", "team", "--learners", "pepper,diablo", "--instruction",
                       "deliver a cup to D2", "--json")  # fmt: skip
    assert by_text.exit_code == 0, by_text.stderr
    [step] = json.loads(by_text.stdout)
    assert step["demonstration"] == "instruction 'deliver a cup to D2'"
    assert step["chosen_robot"] in ("pepper", "diablo")
    demos = f"{tmp / 'data' / 'tello'}:0,{tmp / 'data' / 'tello'}:1"
    by_demo = _imitate(team_models, "--world", "team", "--learners", "cuboat", "--demo", demos, "--json")
    assert by_demo.exit_code == 0, by_demo.stderr
    steps = json.loads(by_demo.stdout)
    assert [s["demonstration"] for s in steps] == ["demonstration by tello"] * 2
    # Each demonstration is also read in words: the nearest texts of the bundle's training vocabulary, nearest first.
    for s in steps:
        cosines = [row["cosine"] for row in s["read_as"]]
        assert len(cosines) == 3 and cosines == sorted(cosines, reverse=True)
        assert {row["label"] for row in s["read_as"]} == set(TEXTS)  # the bundle's vocabulary has three
    assert step["read_as"] is None  # an instruction is already words


def test_a_learner_can_sample_from_a_generator_other_than_its_production_one(team_models):
    """`--generator ROBOT=REF`: another training of a learner's generator (another seed's, a candidate not yet
    promoted) proposes the candidates; the production one, named explicitly, changes nothing."""
    tmp, _, _ = team_models
    spec = load_world("team").spec("cuboat")
    torch.manual_seed(7)
    other = tmp / "gen-cuboat-other"
    Generator(GeneratorConfig("cuboat", spec.state_dim + spec.context_dim, spec.horizon, spec.action_dim, width=32,
                              layers=2)).save(other)  # fmt: skip
    args = ("--world", "team", "--learners", "cuboat", "--instruction", "monitor M1", "--json")

    def rows(*extra):
        result = _imitate(team_models, *args, *extra)
        assert result.exit_code == 0, result.stderr
        return json.loads(result.stdout)[0]["decision"]

    default = rows()
    assert rows("--generator", f"cuboat={tmp / 'gen-cuboat'}") == default
    assert rows("--generator", f"cuboat={other}") != default


def test_bad_input_is_one_line_and_exit_2(team_models):
    tmp, _, scenarios = team_models
    for args, needle in (
        (["--world", "team", "--scenario", f"{scenarios}:9"], "N < 3"),
        (["--world", "team", "--learners", "r2d2", "--instruction", "x"], "'r2d2' is not a robot of the team world"),
        # A demonstrator is not a learner in a scenario (it was a KeyError traceback)
        (
            ["--world", "team", "--scenario", f"{scenarios}:0", "--learners", "cuboat,tello", "--instruction", "x"],
            "'tello' is not in scenario s000's learner team (cuboat, single_arm, pepper, diablo)",
        ),
        (["--learners", "pepper", "--demo", "nowhere"], "expected DATASET:EPISODE"),
        (["--world", "team", "--learners", "cuboat", "--demo", f"{tmp / 'data' / 'tello'}:7"], "has no episode 7"),
        (["--learners", "pepper", "--instruction", "x", "--demo", f"{tmp / 'data' / 'tello'}:0"], "not both"),
        (["--world", "team", "--instruction", "x", "--consensus", "0"], "consensus must be a whole number >= 1"),
        (["--world", "team", "--instruction", "x", "--min-passing", "0"], "min passing must be a whole number >= 1"),
        (["--world", "team", "--instruction", "x", "--allocation", "nearest"], "'nearest' is not one of best-v"),
        (["--world", "team", "--instruction", "x", "--exact-first"], "--exact-first refines the intent check"),
        (["--world", "team", "--instruction", "x", "--chain-check"], "--chain-check reads the demonstration through"),
        (["--world", "team", "--learners", "cuboat", "--instruction", "x", "--generator", "cuboat"], "ROBOT=REF"),
        (["--world", "team", "--learners", "cuboat", "--instruction", "x", "--generator", "cubot=g"], "'cubot' is not"),
    ):
        result = _imitate(team_models, *args)
        assert result.exit_code == 2, (args, result.stdout)
        assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_calibrate_registers_per_robot_thresholds_with_the_bundle(team_models):
    from iail_data.trajectory import load_trajectories
    from iail_models.imitation.from_registry import bundle_thresholds
    from iail_models.imitation.intent_check import known_intents
    from iail_models.loading import load_bundle, model_folder

    tmp, registry, _ = team_models
    data = tmp / "data"
    drawn = run_iail("annotate", "unknown", str(data / "cuboat"), "--model", str(tmp / "gen-cuboat"), "--count", "6",
                     "--mode", "executed", "--world", "team", "--replace", "--json")  # fmt: skip
    assert drawn.exit_code == 0, drawn.stderr
    result = run_iail("calibrate", "--model", str(tmp / "bundle"), "--heldout", str(data / "tello"), "--heldout",
                      str(data / "cuboat"), "--unknown", str(data / "cuboat-unknown"), "--alias", "calibrated",
                      "--registry-uri", registry, "--json")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    th = out["thresholds"]
    assert th["source"] == "calibrated" and out["aliases"] == ["calibrated"]
    assert set(th["per_robot"]["cuboat"]) == {"valid", "aligned"}  # it has unknown samples and a partner robot
    assert set(th["per_robot"]["tello"]) == {"aligned"}  # no unknown samples: the default valid threshold stays
    calibrated_bundle = load_bundle("models:/iail-intention@calibrated", registry_uri=registry)
    assert bundle_thresholds(calibrated_bundle).to_dict() == th
    # The held-out intents are stored with it: what the intent check reads candidates against.
    held_out = [m for r in ("tello", "cuboat") for m in load_trajectories(data / r).metadata]
    assert calibrated_bundle.extra["known_intents"] == known_intents(held_out) and held_out
    scenario = ("--world", "team", "--scenario", f"{team_models[2]}:0", "--candidates", "8", "--json")
    checked = run_iail("imitate", "--model", "models:/iail-intention@calibrated", "--intent-check", *scenario,
                       "--registry-uri", registry)  # fmt: skip
    assert checked.exit_code == 0, checked.stderr
    steps = json.loads(checked.stdout)["steps"]
    rows = [row for step in steps for row in step["decision"]]
    assert all(step["reason"] for step in steps) and rows
    assert all(row["reads_as_demo"] for row in rows if row["passed"])  # a passing candidate reads as the demo
    bare = _imitate(team_models, "--intent-check", *scenario)  # the uncalibrated folder has no intents to read by
    assert bare.exit_code == 2 and "iail calibrate" in bare.stderr and len(bare.stderr.strip().splitlines()) == 1

    on_decisions = run_iail("calibrate", "--model", str(tmp / "bundle"), "--heldout", str(data / "tello"),
                            "--heldout", str(data / "cuboat"), "--world", "team", "--candidates", "8",
                            "--alias", "decisions", "--registry-uri", registry, "--json")  # fmt: skip
    assert on_decisions.exit_code == 0, on_decisions.stderr
    decided = json.loads(on_decisions.stdout)["thresholds"]
    assert decided["source"] == "calibrated on decisions"
    folder, _ = model_folder("models:/iail-intention@decisions", registry)
    lineage = json.loads((folder / "lineage.json").read_text())["calibrated_on_decisions"]
    assert lineage["world"] == "team" and lineage["candidates"] == 8
    assert lineage["generators"] == {r: f"models:/iail-generator-{r}@production" for r in ("tello", "cuboat")}
    for args, needle in (
        (["--generator", "tello=x"], "--generator is for calibrating on decisions: give --world too"),
        (["--world", "team", "--generator", "tello"], "--generator 'tello': write ROBOT=REF"),
    ):
        bad = run_iail("calibrate", "--model", str(tmp / "bundle"), "--heldout", str(data / "tello"),
                       "--registry-uri", registry, *args)  # fmt: skip
        assert bad.exit_code == 2 and needle in bad.stderr and len(bad.stderr.strip().splitlines()) == 1, bad.stderr

    missing = run_iail("calibrate", "--model", str(tmp / "bundle"), "--heldout", str(tmp / "nowhere"),
                       "--registry-uri", registry)  # fmt: skip
    assert missing.exit_code == 2 and len(missing.stderr.strip().splitlines()) == 1, missing.stderr
    assert "nowhere" in missing.stderr
