"""Fig. 3D with trained models: the large preset's seed-0 intention bundle and the team learners' generators, shipped
in `tests/trained_models/` (how they were made, and how to remake them: its README), imitating the team world.

Each test rolls its situation out RUNS times, as the report's "Fig. 3D's situations" does (fresh demonstration,
sensing, candidates and execution noise each run; the preset's 4,096 candidates and decision rules), and asserts the
figure's outcome in at least 9 of 10 runs: issue 8's 90%. Rollouts are seeded, so a test either always passes on a
machine or always fails there.

Over 20 runs, with the team world's tracking driver and the preset's consensus of 16 (the models shipped at stop 47:
the reach features and the exemplar kernel over the body): the same item 19, Pepper's substitute 17, no cup 19,
Cuboat removed 20; in the 10 the tests run, 9, 9, 9 and 10 (tests/trained_models/README.md). The models shipped
before did 18, 19, 16 and 20, and their no-cup test asserted 8 of 10."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import demonstration, learner_start
from iail_data.sim.situations import load_situations
from iail_models.evaluation.protocols import run_team_step_protocol, team_cases
from iail_models.evaluation.situations import run_situations
from iail_models.evaluation.team_metrics import instruction_agreement_by_scenario
from iail_models.imitation.from_registry import build_imitator
from iail_models.imitation.team import demonstration_of, imitate_scenario, observe_learners
from iail_models.quickstart import QuickstartSettings

MODELS = Path(__file__).parent / "trained_models" / "team-large-seed0"
LEARNERS = ["cuboat", "single_arm", "pepper", "diablo"]
RUNS = 10
PRESET = QuickstartSettings.large()  # the models' preset: its candidates and decision rules
CANDIDATES = PRESET.candidates


@pytest.fixture(scope="module")
def world():
    return load_world("team")


@pytest.fixture(scope="module")
def imitator():
    generators = {r: MODELS / f"generator-{r}" for r in LEARNERS}
    built, _ = build_imitator(MODELS / "intention", LEARNERS, generators, rules=PRESET.rules)
    return built


@pytest.fixture(scope="module")
def situations():
    return {s.id: s for s in load_situations()}


@pytest.fixture(scope="module")
def team_protocol_cases(world):
    """The team protocol's 30 scenarios at world seed 0 with their demonstrations, as the report draws them."""
    return team_cases(world, 30, 0)


def _reproduced(world, imitator, scenario) -> int:
    (result,) = run_situations(world, {0: imitator}, [scenario], runs=RUNS, candidates=CANDIDATES)
    return result.reproduced


def test_fig3d_the_exact_item_available_is_the_item_delivered(world, imitator, situations):
    """Single-Arm picks the demonstrated cup and the team brings that cup, not another, to the user."""
    assert _reproduced(world, imitator, situations["same-item"]) >= 9


def test_fig3d_with_the_exact_item_removed_pepper_is_given_the_substitute_and_delivers_it(world, imitator, situations):
    """The cup Single-Arm would pick is gone; the only other cup lies where only Pepper reaches. Pepper, not an arm
    that cannot reach it, is given the pick (Eq. 11 over embodiments), picks the cup and brings it to the user."""
    assert _reproduced(world, imitator, situations["pepper-substitute"]) >= 9


def test_fig3d_with_no_cup_anywhere_the_team_stays_inactive(world, imitator, situations):
    """No cup lies anywhere the learners reach: from the picking step on, no learner acts. The learners' best picks
    are of other classes (Pepper's of the white paint can, Single-Arm's of the silver duct tape) and read as what
    they pick (with the 0.15 margin picks had before, they passed in every run); Diablo's preparations of a handover
    with nothing held pass in a few of its 4,096 candidates, short of the preset's minimum of 8 (without it, the team
    stayed inactive in 6 of 20 runs with the models shipped before)."""
    assert _reproduced(world, imitator, situations["no-item-of-class"]) >= 9


def test_fig3d_with_cuboat_removed_another_robot_monitors_the_user(world, imitator, situations):
    """The team without Cuboat still watches the user's place: a robot left in the team monitors it."""
    assert _reproduced(world, imitator, situations["cuboat-removed"]) >= 9


def test_a_demonstration_no_learner_can_realise_leaves_every_learner_inactive(world, imitator, situations):
    """Tello's monitoring shown to the two arms, Dual-Arm's pick and Spark's delivery shown to Cuboat: none of them
    can do it, so none acts, in every run."""
    scenario = situations["same-item"]
    start = learner_start(world, scenario)
    cases = {0: ["single_arm", "pepper"], 1: ["cuboat"], 4: ["cuboat"]}  # step index -> learners who cannot do it
    for run in range(3):
        demo = demonstration(world, scenario, np.random.default_rng(run))
        assert [demo[k].intent.phase for k in cases] == ["monitoring", "picking", "delivery"]
        for k, learners in cases.items():
            target = demonstration_of(demo[k], world.spec(demo[k].robot).horizon)
            states = observe_learners(world, start, learners, np.random.default_rng(100 + run))
            result = imitator.step(target, states, candidates=CANDIDATES, seed=run)
            assert result.decision.inactive, (run, demo[k].intent.key(), learners, result.decision.reason)


def test_an_instruction_chooses_the_demonstrations_robot_and_outcome_in_90_percent_of_the_scenarios(world, imitator):
    """Issue 8's instruction check, on the team protocol's scenarios (world seed 0): each step of every feasible
    scenario imitated on its own from the demonstration, then from the equivalent instruction with the same learner
    states and candidate draws (the preset prefers the item itself, so a pick's names it: "pick up a white paper
    cup"; "deliver a cup to D2"). A scenario agrees when at every step the
    instruction chose the demonstration's robot and achieved the same thing (or both stayed inactive)."""
    steps = run_team_step_protocol(world, {0: imitator}, scenarios=30, world_seed=0, candidates=CANDIDATES)
    assert len(steps) == 22  # the feasible scenarios
    assert instruction_agreement_by_scenario(steps) >= 0.9


def test_without_a_robot_to_take_the_item_from_an_arm_the_pick_goes_to_one_that_delivers_itself(
    world, imitator, team_protocol_cases
):
    """The team protocol's s001 (world seed 0): Diablo, the only learner that takes an item from an arm, is out of
    the team, and only a glue gun of another colour is in reach. Single-Arm has the most passing candidates for the
    pick; the chain check gives it to Pepper, which delivers its own pick. Without the check Single-Arm picks, and
    nobody can carry the item on (under each of the large quickstart's three trainings)."""
    case = team_protocol_cases[1]
    assert case.scenario.removed == "diablo" and case.scenario.category == "same_class"
    checked = imitate_scenario(world, imitator, case.scenario, seed=0, candidates=CANDIDATES, demo_steps=case.demo)
    picks = [s for s in checked.steps if s.demo_intent.phase == "picking"]
    assert [s.decision.robot for s in picks] == ["pepper"], picks[0].decision.reason
    unchecked = copy.copy(imitator)
    unchecked.chain_check = None
    free = imitate_scenario(world, unchecked, case.scenario, seed=0, candidates=CANDIDATES, demo_steps=case.demo)
    assert [s.decision.robot for s in free.steps if s.demo_intent.phase == "picking"] == ["single_arm"]
    assert not free.outcome(world.catalogue)["success"]


def test_where_no_learner_can_carry_a_pick_on_the_team_stays_inactive_at_the_pick(world, imitator, team_protocol_cases):
    """The team protocol's s017 (world seed 0): completion is infeasible (Diablo is out, no cup lies where Pepper
    reaches), so the best adaptation is to do nothing. Single-Arm could pick the cup; the chain check holds it back,
    and Pepper finds no cup. With Single-Arm and Cuboat alone nobody may take the pick, and the decision says why."""
    case = team_protocol_cases[17]
    assert case.scenario.removed == "diablo" and case.scenario.category == "infeasible"
    rollout = imitate_scenario(world, imitator, case.scenario, seed=0, candidates=CANDIDATES, demo_steps=case.demo)
    (pick,) = [s for s in rollout.steps if s.demo_intent.phase == "picking"]
    assert pick.decision.inactive and pick.decision.passing["single_arm"] == 0, pick.decision.reason
    assert "held back by the chain check (could not carry the pick on): cuboat, single_arm" in pick.decision.reason
    assert rollout.outcome(world.catalogue)["best_adaptation"]

    k = next(i for i, d in enumerate(case.demo) if d.intent.phase == "picking")
    targets = [demonstration_of(d, world.spec(d.robot).horizon) for d in case.demo]
    states = observe_learners(
        world, learner_start(world, case.scenario), ["cuboat", "single_arm"], np.random.default_rng(0)
    )
    alone = imitator.step_in_chain(targets[k], targets[k + 1 :], states, candidates=256, seed=0)
    assert alone.decision.inactive and "no learner could carry the pick on" in alone.decision.reason
    assert imitator.step_in_chain(targets[k], [], states, candidates=256, seed=0).decision.robot == "single_arm"
