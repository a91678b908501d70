"""Fig. 3D's situations: the shipped scenario file is what the world makes of them, each situation is the one the
figure shows, the report's checks count what they say, and a rollout starts where its scenario was judged.

The rollouts here use untrained models (weights from a seed): they check the protocol's contract. How often trained
models reproduce each situation is a number in the report (`iail eval team`); the situations that the shipped trained
models reproduce are tested with them in `test_situations_trained.py`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import INFEASIBLE, SAME_CLASS, SAME_ITEM, learner_start, save_scenarios
from iail_data.sim.situations import SITUATIONS, build_situations, load_situations, situations_path
from iail_data.sim.state import DELIVERED, PLACED, ItemState, WorldState
from iail_data.sim.world import Execution
from iail_models.evaluation.situations import CRITERIA, run_situations
from iail_models.imitation.association import Decision
from iail_models.imitation.imitator import Imitator
from iail_models.imitation.team import TeamRollout, TeamStep, imitate_scenario
from iail_models.imitation.thresholds import Thresholds
from tests.untrained_models import untrained_models


@pytest.fixture(scope="module")
def world():
    return load_world("team")


@pytest.fixture(scope="module")
def shipped():
    return {s.id: s for s in load_situations()}


def test_the_shipped_file_is_what_the_world_makes_of_the_situations(world, shipped):
    built = build_situations(world)
    assert [s.id for s in built] == [s.id for s in SITUATIONS] == list(shipped)
    assert [s.to_dict() for s in built] == [s.to_dict() for s in shipped.values()]
    assert [s.category for s in built] == [SAME_ITEM, SAME_CLASS, INFEASIBLE, SAME_ITEM]


def _cups(world, scenario, areas):
    return [i for a in areas for i in scenario.items[a] if world.catalogue.get(i).item_class == "cup"]


def test_each_situation_is_the_one_the_figure_shows(world, shipped):
    demo_class = world.catalogue.get("white_paper_cup").item_class
    assert all(world.catalogue.get(s.demo_item).item_class == demo_class for s in shipped.values())
    same = shipped["same-item"]
    assert same.demo_item in same.items["I2"] and same.deliverable == [same.demo_item]
    # Pepper's case: no cup on Single-Arm's table, one on Pepper's, and that one is what can be delivered.
    pepper = shipped["pepper-substitute"]
    assert _cups(world, pepper, ["I2"]) == [] and _cups(world, pepper, ["I1"]) == pepper.deliverable
    assert pepper.demo_item not in pepper.items["I1"] + pepper.items["I2"]
    start = learner_start(world, pepper)
    can_pick = {
        r: {i.key() for i, _ in world.intents_in(r, start) if i.phase == "picking"} for r in ("pepper", "single_arm")
    }
    assert "picking:red_plastic_cup@I1" in can_pick["pepper"]
    assert not any(k.startswith("picking:red_plastic_cup") for k in can_pick["single_arm"])
    assert _cups(world, shipped["no-item-of-class"], ["I1", "I2"]) == []
    removed = shipped["cuboat-removed"]
    cuboat_places = {p for task in world.file.robots["cuboat"].tasks for p in task.places}
    assert removed.removed == "cuboat" and removed.user_location in cuboat_places and removed.category == SAME_ITEM


def test_a_rollout_starts_where_its_scenario_was_judged(world, shipped):
    gens, encs, annotation = untrained_models(world)
    # Thresholds nothing passes: the team stays inactive, so the world it ends in is the one it started in.
    still = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=10.0, aligned=10.0))
    scenario = shipped["pepper-substitute"]
    start = learner_start(world, scenario)
    for seed in (0, 1, 2):
        rollout = imitate_scenario(world, still, scenario, seed=seed, candidates=4)
        assert all(s.decision.inactive for s in rollout.steps)
        assert rollout.final_state.robots.keys() == start.robots.keys()
        for robot, state in start.robots.items():
            np.testing.assert_array_equal(rollout.final_state.robots[robot], state)
    placed = [(it.instance, it.place) for it in start.items if it.status == PLACED]
    assert ("red_plastic_cup", "I1") in placed


def _step(phase, robot, achieved, ws=None):
    execution = None if achieved is None else Execution(robot, achieved, np.zeros((1, 1)), ws)
    return TeamStep("demo", Intent(phase=phase), Decision(robot, None if robot is None else 0, None), execution)


def _rollout(world, scenario, steps, delivered=()):
    """A rollout that ends with `delivered` ((instance, place) pairs) lying delivered, whatever the steps did."""
    start = learner_start(world, scenario)
    items = start.items + tuple(
        ItemState(f"{place}/{k}", instance, place, (0.0, 0.0, 0.0), status=DELIVERED)
        for k, (instance, place) in enumerate(delivered)
    )
    return TeamRollout(scenario, [], [], steps, WorldState(start.robots, items, start.info))


def test_the_checks_count_what_they_say(world, shipped):
    cup = Intent(phase="picking", place="I1", item=world.catalogue.get("red_plastic_cup").ref())
    pepper = shipped["pepper-substitute"]
    ws = learner_start(world, pepper)
    check = CRITERIA["pepper-substitute"][1]
    picked = [_step("monitoring", "cuboat", None), _step("picking", "pepper", cup, ws)]
    assert check(_rollout(world, pepper, picked, [("red_plastic_cup", pepper.destination)]))
    assert not check(
        _rollout(world, pepper, picked, [("red_plastic_cup", "D2" if pepper.destination == "D1" else "D1")])
    )
    by_someone_else = [_step("monitoring", "cuboat", None), _step("picking", "diablo", cup, ws)]
    assert not check(_rollout(world, pepper, by_someone_else, [("red_plastic_cup", pepper.destination)]))

    none = shipped["no-item-of-class"]
    check = CRITERIA["no-item-of-class"][1]
    watched = Intent(phase="monitoring", place=none.user_location)
    quiet = [_step("monitoring", "cuboat", watched, ws), _step("picking", None, None), _step("delivery", None, None)]
    assert check(_rollout(world, none, quiet))  # monitoring the user is still right: the figure's team does
    restless = quiet[:2] + [_step("delivery", "pepper", Intent(phase="none"), ws)]
    assert not check(_rollout(world, none, restless))  # a move that achieves nothing is not staying inactive

    gone = shipped["cuboat-removed"]
    check = CRITERIA["cuboat-removed"][1]
    assert check(_rollout(world, gone, [_step("monitoring", "diablo", Intent(phase="monitoring", place="M1"), ws)]))
    assert not check(_rollout(world, gone, [_step("monitoring", "diablo", Intent(phase="monitoring", place="M2"), ws)]))
    assert not check(_rollout(world, gone, [_step("monitoring", None, None)]))

    same = shipped["same-item"]
    check = CRITERIA["same-item"][1]
    assert check(_rollout(world, same, [], [(same.demo_item, same.destination)]))
    assert not check(_rollout(world, same, [], [("red_plastic_cup", same.destination)]))  # same class is not enough


def test_situations_run_under_every_seed_and_are_seeded(world, shipped):
    gens, encs, annotation = untrained_models(world)
    imitator = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    scenarios = list(shipped.values())
    results = run_situations(world, {0: imitator, 1: imitator}, scenarios, runs=2, candidates=4)
    assert [r.id for r in results] == list(shipped)
    for r in results:
        assert r.runs == 4 and 0 <= r.reproduced <= 4 and 0 <= r.task_success <= 4 and 1 <= r.chain_count <= 4
        assert len(r.chain.split(" > ")) == 5  # the team world's five demonstrated steps
    # Thresholds every candidate passes: the team acts at every step, so it never stays inactive.
    assert results[2].id == "no-item-of-class" and results[2].reproduced == 0 and "-" not in results[2].chain
    # Beside each, the learner team's experts with their own motions' plans, in as many runs: none where their
    # chain cannot deliver (no item of the class); without actuator noise they deliver in every run.
    ceilings = {r.id: r.expert_plan_ceiling for r in results}
    assert ceilings["no-item-of-class"] is None
    assert all(0 <= c <= 4 for k, c in ceilings.items() if k != "no-item-of-class")
    quiet = run_situations(world.with_noise(actuator=0.0), {0: imitator, 1: imitator}, scenarios, runs=2, candidates=4)
    assert [r.expert_plan_ceiling for r in quiet] == [4, 4, None, 4]
    again = run_situations(world, {0: imitator, 1: imitator}, scenarios, runs=2, candidates=4)
    assert again == results
    assert all(len(r.per_seed) == 2 and sum(r.per_seed) == r.reproduced for r in results)


def test_each_situations_runs_are_counted_under_the_training_that_ran_them(world, shipped):
    # One imitator whose thresholds pass every candidate (it acts at every step), one whose pass none (it stays
    # inactive): only the second reproduces the world without a cup, in each of its runs.
    gens, encs, annotation = untrained_models(world)
    acting = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    idle = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=-10.0, aligned=100.0))
    (result,) = run_situations(world, {3: acting, 7: idle}, [shipped["no-item-of-class"]], runs=2, candidates=4)
    assert result.runs == 4 and result.reproduced == 2 and result.per_seed == (0, 2)


def test_a_file_with_a_scenario_that_is_no_situation_is_refused(tmp_path, world, shipped):
    scenario = shipped["same-item"]
    path = save_scenarios([type(scenario)(**{**scenario.to_dict(), "id": "s000"})], tmp_path / "mine.json")
    with pytest.raises(IailError, match=r"mine.json: scenario 's000' is not a Fig. 3D situation"):
        load_situations(path)
    assert json.loads(situations_path().read_text())["format"] == "iail-sim-scenarios/1"
