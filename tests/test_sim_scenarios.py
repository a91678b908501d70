"""Team scenarios: the paper's variations, categories computed by execution, file round trip, five-step demos."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from iail_data.sim import CATEGORIES, demonstration, load_scenarios, load_world, sample_scenarios, save_scenarios
from iail_data.sim.scenarios import (
    CHAIN_TRIES,
    INFEASIBLE,
    SAME_CLASS,
    SAME_ITEM,
    ScenarioError,
    categorise,
    learner_chain,
)
from iail_data.sim.state import CARRIED, HELD, PLACED
from tests.cli_runner import run_iail


@pytest.fixture(scope="module")
def world():
    return load_world("team")


@pytest.fixture(scope="module")
def scenarios(world):
    return sample_scenarios(world, 30, seed=0)


def test_variations_follow_the_paper(world, scenarios):
    assert len(scenarios) == 30
    assert sum(s.removed is not None for s in scenarios) == 10
    assert {s.removed for s in scenarios if s.removed} <= set(world.file.teams["learner"])
    i3 = set(world.file.areas["I3"].items)
    for s in scenarios:
        assert s.user_location in {"M1", "M2", "M3", "M4"} and s.destination in {"D1", "D2"}
        assert s.demo_item in i3 and sorted(s.items["I3"]) == sorted(i3)
        assert len(s.items["I1"]) == 3 and set(s.items["I1"]) <= set(world.file.areas["I1"].items)
        assert len(s.items["I2"]) == 3 and set(s.items["I2"]) <= set(world.file.areas["I2"].items)
    counts = Counter(s.category for s in scenarios)
    assert set(counts) == set(CATEGORIES), counts
    assert sample_scenarios(world, 30, seed=0) == scenarios


def test_categories_agree_with_who_is_left_to_do_the_work(world, scenarios):
    cat = world.catalogue
    for s in scenarios:
        learner_items = s.items["I1"] + s.items["I2"]
        same_class = [i for i in learner_items if cat.same_class(i, s.demo_item)]
        assert set(s.deliverable) <= set(same_class)
        if s.category == SAME_ITEM:
            assert s.demo_item in s.deliverable
        elif s.category == SAME_CLASS:
            assert s.demo_item not in s.deliverable and s.deliverable
        else:
            assert s.category == INFEASIBLE and not s.deliverable
        # Items on I1 can only be fetched by Pepper, items on I2 only by Single-Arm with Diablo to carry them.
        for item in s.deliverable:
            if item in s.items["I1"] and item not in s.items["I2"]:
                assert s.removed != "pepper"
            if item in s.items["I2"] and item not in s.items["I1"]:
                assert s.removed not in ("single_arm", "diablo")


def test_removing_the_only_capable_robot_makes_it_infeasible(world, scenarios):
    # The I1 and I2 lists share no instance, so the demonstrated item lies on one table only.
    s = next(s for s in scenarios if s.category == SAME_ITEM and s.removed is None)
    holder = "pepper" if s.demo_item in s.items["I1"] else "single_arm"
    without = categorise(world, type(s)(**{**s.to_dict(), "removed": holder, "category": ""}))
    assert s.demo_item not in without.deliverable


def test_learner_chain_runs_each_step_from_the_world_the_last_one_left(world, scenarios):
    quiet = world.with_noise(sensor=0.0, actuator=0.0)
    for s in scenarios[:12]:
        chain = learner_chain(world, s)
        if s.category == INFEASIBLE:
            assert chain == []
            continue
        learners = set(world.file.teams["learner"]) - {s.removed}
        phases = [c.phase for c in chain]
        assert phases[-2:] == ["picking", "delivery"] or phases[-4:] == [
            "picking",
            "prepare_handover",
            "complete_handover",
            "delivery",
        ]
        assert phases[0] == "monitoring" or s.user_location in ("M3", "M4")  # only Diablo reaches those (see reach)
        if phases[0] == "monitoring":  # the next step starts where the monitoring robot went, not where it started
            mover = chain[0].robot
            assert not np.allclose(chain[1].before.robots[mover], chain[0].before.robots[mover])
        picked = next(c for c in chain if c.phase == "picking").intent.item
        assert world.catalogue.same_class(picked.instance, s.demo_item) and picked.instance in s.deliverable
        if SAME_ITEM == s.category:
            assert picked.instance == s.demo_item
        delivery = chain[-1]
        assert delivery.intent.place == s.destination
        # The delivery starts from a world where the item is already in the deliverer's hand or basket.
        carried = [it for it in delivery.before.items if it.instance == picked.instance and it.status != PLACED]
        assert carried and carried[0].status in (HELD, CARRIED) and carried[0].holder.startswith(delivery.robot)
        for c in chain:
            assert c.robot in learners
            # The step's expert achieves it from the world the chain hands it (within the categoriser's tries).
            done = (
                quiet.expert_episode(c.robot, c.before, np.random.default_rng([s.seed, k]), c.intent)[1].intent
                for k in range(CHAIN_TRIES)
            )  # lazily: the first draw that achieves it ends the search, as the categoriser's does
            assert any(d.to_dict() == c.intent.to_dict() for d in done), (s.id, c.phase)


@pytest.mark.parametrize("world_seed", [0, 1])  # the two that had a chain of the monitoring alone
def test_every_feasible_scenario_has_a_chain_to_the_delivery(world, world_seed):
    # Judged from the worlds the team's monitoring leaves, as the chain runs. Before, an item counted as deliverable
    # from the start, and a feasible scenario could have a chain of the monitoring alone (world seed 0's s021, seed
    # 1's s022 and s028, at the categoriser's 2 route draws then): no step past its monitoring was imitated on its own,
    # and the expert-plan ceiling counted it as lost.
    for s in sample_scenarios(world, 30, world_seed):
        chain = learner_chain(world, s)
        if s.category == INFEASIBLE:
            assert chain == [], s.id
        else:
            assert chain and chain[-1].phase == "delivery" and chain[-1].intent.place == s.destination, s.id
            assert chain[-1].intent.item.instance in s.deliverable, s.id


def test_save_and_load_round_trip(tmp_path, scenarios):
    path = save_scenarios(scenarios, tmp_path / "s.json")
    assert load_scenarios(path) == scenarios
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ScenarioError, match="field 'format'"):
        load_scenarios(tmp_path / "bad.json")


def test_five_step_demonstration_changes_the_world_step_by_step(world, scenarios):
    s = scenarios[0]
    steps = demonstration(world, s, np.random.default_rng(1))
    assert [st.robot for st in steps] == ["tello", "dual_arm", "spark", "dual_arm", "spark"]
    assert [st.intent.phase for st in steps] == [
        "monitoring",
        "picking",
        "prepare_handover",
        "complete_handover",
        "delivery",
    ]
    for st in steps:
        assert st.execution.intent == st.intent, (st.robot, st.execution.reason)
        assert st.episode.metadata["intent"] == st.intent.to_dict()
    final = steps[-1].execution.world_state
    delivered = [it for it in final.items if it.status == "delivered"]
    assert [(it.instance, it.place) for it in delivered] == [(s.demo_item, s.destination)]
    assert steps[1].before.items_at("I3") != steps[2].before.items_at("I3")


def test_cli_scenarios(tmp_path):
    out = tmp_path / "scen.json"
    result = run_iail("sim", "scenarios", "--world", "team", "--count", "6", "--seed", "2", "--out", str(out), "--json")
    assert result.exit_code == 0, result.stderr
    assert len(load_scenarios(out)) == 6
    shown = run_iail("sim", "scenarios", "--count", "6", "--seed", "2", "--out", str(out), "--chains", "--json")
    assert shown.exit_code == 0, shown.stderr
    doc = json.loads(shown.stdout)
    saved = load_scenarios(out)
    assert sorted(doc["chains"]) == [s.id for s in saved]
    for s in saved:
        chain = doc["chains"][s.id]
        if s.category == INFEASIBLE:
            assert chain == []
        else:
            assert chain[-1]["phase"] == "delivery" and chain[-1]["intent"].endswith(f"@{s.destination}")
    table = run_iail("sim", "scenarios", "--count", "6", "--seed", "2", "--out", str(out), "--chains")
    assert table.exit_code == 0 and "learner chain" in table.stdout and saved[0].id in table.stdout
    bad = run_iail("sim", "scenarios", "--world", "monitoring", "--count", "3", "--out", str(tmp_path / "m.json"))
    assert bad.exit_code == 2 and "team world only" in bad.stderr


def test_noise_free_answers_are_computed_once_and_hold_for_every_noise_level(world, scenarios):
    """Scenarios and learner chains are found by running experts noise-free: a fresh world computes the same ones,
    the world's noise and driver copies get them from the shared memo, and a caller changing its list changes
    nothing kept."""
    fresh = load_world("team")
    noisy = fresh.with_noise(sensor=3.0, actuator=3.0).with_driver(0.0)
    assert noisy.noise_free_memo is fresh.noise_free_memo
    drawn = sample_scenarios(noisy, 30, seed=0)
    assert drawn == scenarios  # computed in the noisy copy, the same as the module world's
    assert ("scenarios", 30, 0) in fresh.noise_free_memo
    feasible = next(s for s in drawn if s.category != INFEASIBLE)
    chain = learner_chain(noisy, feasible)
    assert chain and learner_chain(fresh, feasible) == chain
    assert [c.robot for c in chain] == [c.robot for c in learner_chain(world, feasible)]
    drawn.clear()
    chain.clear()
    assert sample_scenarios(fresh, 30, seed=0) == scenarios and learner_chain(fresh, feasible)
