"""The chain check's rule (`iail_models/imitation/chain_check.py`): which learners may take a demonstrated pick, given
what each can do and what the demonstration shows after the pick. The trained models' cases (the team protocol's
s001 and s017) are in tests/test_situations_trained.py."""

from __future__ import annotations

import pytest

from iail_data.errors import IailError
from iail_data.intent import INTENT_METADATA_KEY
from iail_models.bundle import IntentionBundle
from iail_models.imitation.chain_check import ROBOT_PHASES, ChainCheck, robot_phases
from iail_models.imitation.decision_rules import DecisionRules
from iail_models.imitation.imitator import ImitationError

# What the team world's held-out data shows each learner doing (the large quickstart's calibration stores this).
TEAM = ChainCheck.from_dict(
    {
        "cuboat": ["monitoring"],
        "diablo": ["delivery", "monitoring", "prepare_handover"],
        "pepper": ["delivery", "picking"],
        "single_arm": ["complete_handover", "picking"],
    }
)
HANDOVER_THEN_DELIVERY = ["prepare_handover", "complete_handover", "delivery"]


def test_an_arm_may_pick_only_where_a_learner_in_the_team_takes_the_item_from_it_and_delivers():
    """Only those that could not carry a pick on are held back: Diablo, which delivers, stays in (it has no pick
    among its candidates anyway), Cuboat, which neither delivers nor hands over, does not."""
    full = ["cuboat", "single_arm", "pepper", "diablo"]
    assert TEAM.pickers(full, HANDOVER_THEN_DELIVERY) == ["single_arm", "pepper", "diablo"]
    without_diablo = ["cuboat", "single_arm", "pepper"]
    assert TEAM.pickers(without_diablo, HANDOVER_THEN_DELIVERY) == ["pepper"]
    assert TEAM.pickers(["cuboat", "single_arm"], HANDOVER_THEN_DELIVERY) == []


def test_a_handover_the_demonstration_does_not_show_is_no_way_on():
    """Imitation does what the demonstration shows: with a delivery but no handover after the pick, only a learner
    that delivers itself may pick."""
    assert TEAM.pickers(["single_arm", "pepper", "diablo"], ["delivery"]) == ["pepper", "diablo"]


def test_with_no_delivery_shown_later_every_learner_may_pick():
    team = ["cuboat", "single_arm", "pepper"]
    assert TEAM.pickers(team, []) == team
    assert TEAM.pickers(team, ["prepare_handover", "complete_handover"]) == team


def test_a_learner_the_bundle_knows_nothing_of_is_not_held_back_nor_counted_out_as_a_receiver():
    assert TEAM.pickers(["spot", "single_arm"], HANDOVER_THEN_DELIVERY) == ["spot", "single_arm"]


def test_each_robots_phases_come_from_its_episodes_tasks_alone():
    def meta(phase, **more):
        return {INTENT_METADATA_KEY: {"phase": phase, **more}}

    phases = robot_phases(
        [
            ("single_arm", [meta("picking", place="I2"), meta("complete_handover"), meta("none")]),
            ("pepper", [meta("delivery", place="D1"), {"no": "intent"}, meta("invalid")]),
        ]
    )
    assert phases == {"pepper": ["delivery"], "single_arm": ["complete_handover", "picking"]}
    assert ChainCheck.from_dict(phases).to_dict() == phases


def test_a_bundle_without_robot_phases_says_to_calibrate_it_again():
    bundle = IntentionBundle.__new__(IntentionBundle)
    bundle.extra = {}
    with pytest.raises(ImitationError, match="chain check needs each robot's phases.*calibrate"):
        ChainCheck.from_bundle(bundle)
    bundle.extra = {ROBOT_PHASES: TEAM.to_dict()}
    assert ChainCheck.from_bundle(bundle) == TEAM


def test_the_chain_check_needs_the_intent_check_and_is_named_in_the_reproduce_command():
    with pytest.raises(IailError, match="--chain-check .*--intent-check"):
        DecisionRules(chain_check=True)
    rules = DecisionRules(consensus=16, intent_check=True, chain_check=True)
    assert rules.options()[-1] == "--chain-check"
    assert "carry it on to the delivery" in rules.describe()
