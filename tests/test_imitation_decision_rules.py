"""The decision rules as one value: checked where they are made, stated back as the options that ask for them."""

from __future__ import annotations

from dataclasses import replace

import pytest

from iail_data.errors import IailError
from iail_models.imitation.association import BEST_V, MOST_PASSING
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.quickstart import QuickstartSettings


def test_the_papers_rules_are_the_defaults_and_ask_for_nothing_but_the_executed_motion():
    assert PAPERS == DecisionRules(consensus=1, intent_check=False, min_passing=1, allocation=BEST_V)
    assert PAPERS.options() == ["--consensus", "1"]
    assert PAPERS.describe() == "executing the best candidate"


def test_every_rule_that_is_not_the_papers_is_stated_as_its_option_and_in_words():
    rules = DecisionRules(consensus=4, intent_check=True, min_passing=8, allocation=MOST_PASSING)
    assert rules.options() == ["--consensus", "4", "--intent-check", "--min-passing", "8", "--allocation", MOST_PASSING]
    words = rules.describe()
    assert words.startswith("executing the mean of the best 4 candidates, with the intent check")
    assert "at least 8 passing candidates" in words and "the most passing candidates" in words
    assert replace(rules, min_passing=1).options() == [
        "--consensus",
        "4",
        "--intent-check",
        "--allocation",
        MOST_PASSING,
    ]


@pytest.mark.parametrize(
    ("change", "line"),
    [
        ({"consensus": 0}, "--consensus: consensus must be a whole number >= 1"),
        ({"min_passing": 0}, "--min-passing: min passing must be a whole number >= 1"),
        ({"allocation": "nearest"}, "--allocation: allocation 'nearest' is not one of best-v, most-passing"),
    ],
)
def test_a_bad_rule_is_refused_where_it_is_made_naming_its_option(change, line):
    with pytest.raises(IailError) as err:
        DecisionRules(**change)
    assert line in str(err.value)
    with pytest.raises(IailError):
        replace(PAPERS, **change)  # a changed copy is checked too


def test_the_quickstart_presets_carry_their_rules_as_one_value():
    assert QuickstartSettings().rules == PAPERS
    large = DecisionRules(16, True, 8, MOST_PASSING, exact_first=True, chain_check=True)
    assert QuickstartSettings.large().rules == large


def test_a_pick_consensus_is_stated_as_its_option_and_checked():
    rules = DecisionRules(16, True, 8, MOST_PASSING, exact_first=True, chain_check=True, pick_consensus=4)
    assert rules.options()[-2:] == ["--pick-consensus", "4"]
    assert rules.describe().endswith(", at a pick the mean of 4")
    assert replace(rules, pick_consensus=1).describe().endswith(", at a pick its best candidate")
    with pytest.raises(IailError, match="--pick-consensus tells a pick by the intent check's reading: add --intent"):
        DecisionRules(consensus=4, pick_consensus=2)
    with pytest.raises(IailError, match="--pick-consensus: consensus must be a whole number >= 1"):
        DecisionRules(consensus=4, intent_check=True, pick_consensus=0)
