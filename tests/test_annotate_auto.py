"""Automatic annotation from simulated intents and from rule files; rule-file errors name the file and field."""

from __future__ import annotations

import json

import pytest

from iail_data.annotation import read_episode_labels
from iail_data.annotation.auto import auto_annotate
from iail_data.annotation.rules import RuleError, load_rules
from iail_data.annotation.store import AnnotationError
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import Intent
from iail_data.lerobot_io import LeRobotDataset
from iail_data.paths import descriptions_dir
from tests.cli_runner import run_iail
from tests.test_annotate_support import WHITE_CUP, YELLOW_TAPE, spark_dataset


@pytest.fixture(scope="module")
def vocab():
    return load_vocabulary()


def test_sim_intents_become_3_to_5_levels_plus_variants(tmp_path, vocab):
    intents = [Intent("delivery", "D1", YELLOW_TAPE), Intent("prepare_handover", "I3", WHITE_CUP), Intent("none")]
    root = spark_dataset(tmp_path / "spark", intents)
    result = auto_annotate(root, vocab, variants=2, seed=0, created_at="2026-01-01T00:00:00Z")
    assert result.version == "v0001" and result.labelled == 3 and result.by_source == {"sim": 3}
    labels = read_episode_labels(root)
    canonical = [lb for lb in labels[0] if lb.variant == 0]
    assert [lb.text for lb in canonical] == [
        "deliver the yellow plastic tape to the first drop-off at D1",
        "deliver a yellow tape to D1",
        "deliver a tape to D1",
        "deliver an item to D1",
    ]
    assert len(labels[0]) == 6 and {lb.source for lb in labels[0]} == {"sim"}
    assert [lb.text for lb in labels[2]] == ["unknown"]
    assert LeRobotDataset("local/spark", root=root)[0]["task"] == canonical[0].text
    again = spark_dataset(tmp_path / "again", intents)
    auto_annotate(again, vocab, variants=2, seed=0, created_at="2026-01-01T00:00:00Z")
    assert read_episode_labels(again) == labels


def test_rules_label_ingested_episodes_by_where_they_end(tmp_path, vocab):
    root = spark_dataset(
        tmp_path / "spark",
        [None, None, None, Intent("monitoring", "M1"), None],
        ends=[(3.0, 0.0), (3.0, 2.0), (9.0, 9.0), (0.0, 0.0), (3.0, 0.0)],
        loads=[1.0, 1.0, 1.0, 0.0, 0.0],
    )
    rules = load_rules(descriptions_dir() / "rules" / "spark_delivery.yaml", vocab)
    result = auto_annotate(root, vocab, rules=rules, variants=0)
    # Episode 4 ends in D1 with an empty basket: it delivered nothing, and no rule calls it a delivery.
    assert result.by_source == {"rule": 2, "sim": 1} and result.unlabelled == [2, 4]
    labels = read_episode_labels(root)
    assert [lb.text for lb in labels[0]] == [
        "deliver the item to the first drop-off at D1",
        "deliver an item to D1",
        "deliver to D1",
    ]
    assert labels[1][-1].text == "deliver to D2" and labels[1][0].source == "rule"
    assert labels[2][0].source == "dataset" and labels[2][0].text == "recorded episode 2"
    assert labels[3][0].text == "monitor the pool corner at M1"


def test_nothing_to_annotate_is_an_error(tmp_path, vocab):
    root = spark_dataset(tmp_path / "spark", [None, None])
    with pytest.raises(AnnotationError, match="nothing to annotate"):
        auto_annotate(root, vocab)


def _rule_file(tmp_path, body: str):
    path = tmp_path / "rules.yaml"
    path.write_text("areas:\n  D1: {x: [2.5, 3.5], y: [-0.5, 0.5]}\nrules:\n" + body)
    return path


def test_rule_files_are_checked_on_load(tmp_path, vocab):
    bad_word = _rule_file(tmp_path, "  - {name: r, when: {end_in: D1}, label: deliver the frobnicator to D1}\n")
    with pytest.raises(RuleError, match=r"rules.yaml: field rules.0.label .*unknown word frobnicator"):
        load_rules(bad_word, vocab)
    no_area = _rule_file(tmp_path, "  - {name: r, when: {end_in: D7}, label: deliver to D1}\n")
    with pytest.raises(RuleError, match=r"field rules.0.when.end_in: no area 'D7'"):
        load_rules(no_area, vocab)
    no_area_in_list = _rule_file(tmp_path, "  - {name: r, when: {start_in: [D1, full]}, label: deliver to D1}\n")
    with pytest.raises(RuleError, match=r"field rules.0.when.start_in: no area 'full'"):
        load_rules(no_area_in_list, vocab)
    both = _rule_file(tmp_path, "  - {name: r, label: deliver to D1, intent: {phase: delivery}}\n")
    with pytest.raises(RuleError, match=r"field rules.0: .*exactly one of label or intent"):
        load_rules(both, vocab)
    bad_place = _rule_file(tmp_path, "  - {name: r, intent: {phase: delivery, place: D9}}\n")
    with pytest.raises(RuleError, match=r"field rules.0.intent.place: 'D9' is not in the vocabulary"):
        load_rules(bad_place, vocab)


def test_rule_areas_must_use_the_robots_state_names(tmp_path, vocab):
    path = tmp_path / "rules.yaml"
    path.write_text("areas:\n  D1: {left_x: [0, 1]}\nrules:\n  - {name: a, when: {end_in: D1}, label: deliver to D1}\n")
    root = spark_dataset(tmp_path / "spark", [None])
    with pytest.raises(RuleError, match=r"area 'D1' bounds 'left_x', which robot spark does not have"):
        auto_annotate(root, vocab, rules=load_rules(path, vocab))


def test_sim_generate_then_auto_labels_every_episode_with_3_to_5_levels(tmp_path):
    out = tmp_path / "team"
    robots = ["--robot", "pepper", "--robot", "dual_arm", "--robot", "spark"]
    generated = run_iail("sim", "generate", "--world", "team", "-n", "6", "--seed", "4", "--out", out, *robots)
    assert generated.exit_code == 0, generated.stderr
    for robot in ("pepper", "dual_arm", "spark"):
        assert run_iail("annotate", "auto", out / robot).exit_code == 0
        result = run_iail("annotate", "stats", out / robot, "--json")
        stats = json.loads(result.stdout)
        assert stats["coverage"] == 1.0 and stats["unlabelled"] == []
        assert set(stats["levels_per_episode"]) <= {"3", "4", "5"}, (robot, stats["levels_per_episode"])
        human = run_iail("annotate", "stats", out / robot)
        assert "coverage: 6/6 episodes labelled (100%)" in human.stdout and "unlabelled: none" in human.stdout
