"""Exact first: where a demonstration picks an item, the candidates read as picking that item itself are preferred
over those of its class. Readings by item need the labels that several items share left out; the decision falls
back to the class where no learner has enough candidates of the item."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_models.imitation.association import MOST_PASSING, associate_rows, decide, decide_exact_first
from iail_models.imitation.calibration import acceptance_key, exact_key
from iail_models.imitation.decision_rules import DecisionRules
from iail_models.imitation.instructions import equivalent_instruction
from iail_models.imitation.intent_check import IntentCheck
from iail_models.imitation.thresholds import Thresholds
from tests.test_imitation_intent_check import _team_intents

LABELS = LabelGenerator(load_vocabulary(), variants=0)


def _two_of_a_class(intents: list[Intent]) -> tuple[Intent, Intent]:
    """Two picks of different items of one class among `intents`."""
    picks = [i for i in intents if i.phase == "picking"]
    for a in picks:
        for b in picks:
            if a.item.item_class == b.item.item_class and a.item.instance != b.item.instance:
                return a, b
    raise AssertionError("the team world's start offers no two items of a class")


class LabelTexts:
    """encode_texts with one chosen direction per label text."""

    def __init__(self, directions: dict[str, torch.Tensor]):
        self.directions = directions

    def __call__(self, texts):
        return torch.stack([self.directions[t] for t in texts])


def test_the_labels_items_share_are_left_out_so_a_motion_reads_as_its_own_item():
    intents = _team_intents()
    a, b = _two_of_a_class(intents)
    shared = set(LABELS.levels(a)) & set(LABELS.levels(b))
    assert shared  # the class's own labels ("pick up a wood block") are levels of both items
    basis = torch.linalg.qr(torch.randn(64, 3, generator=torch.Generator().manual_seed(1)))[0].T
    own_a, own_b, of_class = basis
    # Every other intent's labels lie far off, on the negated class direction.
    directions = {t: -of_class for i in intents if i.is_task for t in LABELS.levels(i)}
    directions.update({t: own_a for t in LABELS.levels(a)})
    directions.update({t: own_b for t in LABELS.levels(b)})
    directions.update({t: of_class for t in shared})
    texts = LabelTexts(directions)
    chosen = [a, b]

    exact = IntentCheck(chosen, texts, LABELS, key=exact_key)
    assert set(exact.keys) == {exact_key(a), exact_key(b)} and exact_key(a) != exact_key(b)
    assert not shared & set(exact.texts)
    # A motion nearest the class's label, and nearer b's own labels than a's, reads as b. With the shared labels
    # kept, it read as whichever item claimed them first.
    motion = torch.nn.functional.normalize(of_class + 0.3 * own_b, dim=0)
    assert exact.key_of(motion) == exact_key(b)
    # A motion acts on one item, so it names b. An instruction there names the class only, and no item is meant:
    # nor for the class's own label; nearer b's own labels than the class's, it names b.
    assert exact.item_reading(motion) == exact.keys.index(exact_key(b))
    assert exact.item_reading(motion, text=True) is None
    assert exact.item_reading(of_class, text=True) is None
    named = torch.nn.functional.normalize(own_b + 0.3 * of_class, dim=0)
    assert exact.item_reading(named, text=True) == exact.keys.index(exact_key(b))
    # The equivalent instructions: the class's names no item, the one naming the item's looks (what the team
    # protocol says where imitation prefers the item itself) names b.
    said_class, said_item = (equivalent_instruction(LABELS, b, item_itself=i) for i in (False, True))
    assert exact.item_reading(texts([said_class])[0], text=True) is None
    assert exact.item_reading(texts([said_item])[0], text=True) == exact.keys.index(exact_key(b))
    # Row by row (demonstrations are motions): each row keeps only the candidates of the item it names.
    rows = exact.reads_as_item_rows(torch.stack([own_a, own_b])[None].expand(2, -1, -1), torch.stack([motion, own_a]))
    assert rows.tolist() == [[False, True], [True, False]]
    # On acceptance keys both items are one key and the class's labels stay: the class check is unchanged.
    by_class = IntentCheck(chosen, texts, LABELS)
    assert by_class.keys == [acceptance_key(a)] and shared <= set(by_class.texts)


def test_only_a_pick_has_an_item_to_prefer():
    intents = _team_intents()
    a, _ = _two_of_a_class(intents)
    other = next(i for i in intents if i.is_task and i.phase != "picking")
    assert exact_key(other) == acceptance_key(other)
    assert exact_key(a) == ("picking", a.item.instance)
    g = torch.Generator().manual_seed(2)
    directions = {t: torch.nn.functional.normalize(torch.randn(32, generator=g), dim=0)
                  for i in (a, other) for t in LABELS.levels(i)}  # fmt: skip
    check = IntentCheck([a, other], LabelTexts(directions), LABELS, key=exact_key)
    on_pick = directions[LABELS.levels(a)[0]]
    on_other = directions[LABELS.levels(other)[0]]
    assert check.item_reading(on_pick) == check.keys.index(exact_key(a))
    assert check.item_reading(on_other) is None
    # Row by row: a row whose demonstration is not a pick keeps every candidate; a pick's row only its item's.
    candidates = torch.stack([on_pick, on_other])[None].expand(2, -1, -1)
    rows = check.reads_as_item_rows(candidates, torch.stack([on_pick, on_other]))
    assert rows.tolist() == [[True, False], [True, True]]


def _scored(passing_by_robot: list[int], k: int = 20) -> np.ndarray:
    """(R * k, 2) exp-cosines where robot r's first passing_by_robot[r] candidates pass thresholds of 0 and the rest
    do not; V rises with the index, so within a robot the last passing candidate has the best V."""
    rows = []
    for n in passing_by_robot:
        aligned = np.where(np.arange(k) < n, 1.5 + 0.01 * np.arange(k), 0.5)
        rows.append(np.stack([np.full(k, 0.5), aligned], axis=1))  # V_valid -0.5 > -1
    return np.concatenate(rows).astype(np.float32)


def test_candidates_of_the_item_itself_win_the_step_over_more_of_its_class():
    robots, k = ["pepper", "single_arm"], 20
    exp_cos = _scored([12, 6], k)
    th = Thresholds(valid=-1.0, aligned=1.0)
    reads_class = np.ones(2 * k, bool)
    reads_item = np.zeros(2 * k, bool)
    reads_item[k : k + 6] = True  # Single-Arm's six passing candidates pick the item itself, none of Pepper's
    plain = decide(robots, [k, k], exp_cos, th, 3, reads_class, min_passing=4, allocation=MOST_PASSING)
    assert plain.robot == "pepper"
    first = decide_exact_first(robots, [k, k], exp_cos, th, 3, reads_class, reads_item, 4, MOST_PASSING)
    assert first.robot == "single_arm" and first.candidate == 5
    assert first.passing == {"pepper": 0, "single_arm": 6}
    assert "only candidates read as picking the demonstrated item itself" in first.reason
    assert first.passing_mask.sum() == 6  # what a consensus averages: the item's candidates only
    # Fewer of the item's than the minimum: the class's candidates take part, as without the rule.
    reads_item[k + 3 : k + 6] = False
    fallback = decide_exact_first(robots, [k, k], exp_cos, th, 3, reads_class, reads_item, 4, MOST_PASSING)
    assert (fallback.robot, fallback.candidate) == (plain.robot, plain.candidate)
    assert "its class's took part" in fallback.reason
    # Nothing of the class passes: inactive, with the plain decision's reason.
    none = decide_exact_first(robots, [k, k], exp_cos, th, 3, np.zeros(2 * k, bool), reads_item, 4, MOST_PASSING)
    assert none.inactive and "exact first" not in none.reason


def test_the_agent_to_agent_rows_prefer_the_item_where_a_row_has_enough_of_it():
    g = torch.Generator().manual_seed(5)
    emb = torch.nn.functional.normalize(torch.randn(3, 8, 16, generator=g), dim=-1)
    demos = torch.nn.functional.normalize(emb[:, :4].mean(1), dim=-1)
    unknown = torch.nn.functional.normalize(-demos.mean(0), dim=0)
    loose = dict(eps_valid=-10.0, eps_aligned=0.0)
    plain = associate_rows(emb, demos, unknown, **loose, min_passing=2)
    item = torch.zeros(3, 8, dtype=torch.bool)
    item[0, [1, 6]] = True  # row 0: two of the item's candidates (enough), row 1: one (too few), row 2: none
    item[1, 2] = True
    first = associate_rows(emb, demos, unknown, **loose, min_passing=2, reads_as_item=item)
    assert first.passing[0].tolist() == (plain.passing[0] & item[0].numpy()).tolist()
    assert first.chosen[0] in (1, 6)
    np.testing.assert_array_equal(first.passing[1:], plain.passing[1:])
    np.testing.assert_array_equal(first.chosen[1:], plain.chosen[1:])


def test_exact_first_refines_the_intent_check_and_says_so():
    with pytest.raises(IailError, match="--exact-first.*--intent-check"):
        DecisionRules(intent_check=False, exact_first=True)
    rules = DecisionRules(consensus=16, intent_check=True, min_passing=8, allocation=MOST_PASSING, exact_first=True)
    assert rules.options()[-1] == "--exact-first"
    assert "the demonstrated item itself" in rules.describe()
    assert "--exact-first" not in DecisionRules(intent_check=True).options()


def test_an_instruction_naming_the_item_falls_back_on_its_class_own_instruction():
    intents = _team_intents()
    a, b = _two_of_a_class(intents)
    basis = torch.linalg.qr(torch.randn(64, 3, generator=torch.Generator().manual_seed(3)))[0].T
    own_a, own_b, of_class = basis
    shared = set(LABELS.levels(a)) & set(LABELS.levels(b))
    directions = {t: own_a for t in LABELS.levels(a)} | {t: own_b for t in LABELS.levels(b)}
    directions.update({t: of_class for t in shared})
    by_class = IntentCheck([a, b], LabelTexts(directions), LABELS)
    # The class's own instruction ("pick up a wood block") is the label the fallback is scored against.
    said = equivalent_instruction(LABELS, a)
    assert said == equivalent_instruction(LABELS, b) and said in shared
    assert torch.equal(by_class.class_instruction(by_class.keys.index(acceptance_key(a))), of_class)
    # On items, that label names neither: no instruction of an item's own.
    exact = IntentCheck([a, b], LabelTexts(directions), LABELS, key=exact_key)
    assert all(exact.class_instruction(k) is None for k in range(len(exact.keys)))

    # Asked for b, which no learner can pick: Single-Arm's candidates pick a, far from b's own text but right for
    # its class. Scored against the instruction alone none passes; against the class's instruction they take part.
    robots, k = ["pepper", "single_arm"], 20
    th = Thresholds(valid=-1.0, aligned=1.0)
    reads_class = np.zeros(2 * k, bool)
    reads_class[k : k + 10] = True
    no_item = np.zeros(2 * k, bool)
    said_b = _scored([0, 0], k)
    class_scores = _scored([0, 10], k)
    alone = decide_exact_first(robots, [k, k], said_b, th, 3, reads_class, no_item, 4, MOST_PASSING)
    assert alone.inactive and not alone.class_fallback
    fallback = decide_exact_first(robots, [k, k], said_b, th, 3, reads_class, no_item, 4, MOST_PASSING, class_scores)
    assert (fallback.robot, fallback.candidate) == ("single_arm", 9) and fallback.class_fallback
    assert "its class's took part" in fallback.reason
    # Where the item's own candidates are enough, the class's scores play no part.
    of_item = np.zeros(2 * k, bool)
    of_item[:6] = True
    item_scores = _scored([6, 0], k)
    first = decide_exact_first(robots, [k, k], item_scores, th, 3, np.ones(2 * k, bool), of_item, 4, MOST_PASSING,
                               class_scores)  # fmt: skip
    assert first.robot == "pepper" and not first.class_fallback
