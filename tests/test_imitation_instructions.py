"""The instruction equivalent to a demonstration names what imitation accepts of its intent and nothing more."""

from __future__ import annotations

import pytest

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import Intent
from iail_models.evaluation.protocols import _same_intent
from iail_models.imitation.instructions import equivalent_instruction


@pytest.fixture(scope="module")
def vocab():
    return load_vocabulary()


@pytest.fixture(scope="module")
def labels(vocab):
    return LabelGenerator(vocab, variants=0)


def test_a_pick_is_asked_for_by_its_class_only(vocab, labels):
    pick = Intent("picking", place="I2", item=vocab.item_ref("natural_wood_block"))
    # The most detailed label names the instance and where the demonstrator took it from...
    assert labels.levels(pick)[0] == "pick up the natural wood block from the main table"
    # ...the equivalent instruction only the class (the text "{verb} a {material} {class}" also says here).
    assert equivalent_instruction(labels, pick) == "pick up a wood block"
    assert equivalent_instruction(labels, Intent("picking", item=vocab.item_ref("red_plastic_cup"))) == "pick up a cup"


def test_where_imitation_prefers_the_item_itself_a_pick_names_its_looks(vocab, labels):
    pick = Intent("picking", place="I2", item=vocab.item_ref("natural_wood_block"))
    # Colour and material tell the instance from the class's others; the place it was taken from is still left out.
    assert equivalent_instruction(labels, pick, item_itself=True) == "pick up a natural wood block"
    cup = vocab.item_ref("white_paper_cup")
    assert equivalent_instruction(labels, Intent("picking", item=cup), item_itself=True) == "pick up a white paper cup"
    # Only picks: a delivery or a handover still names the class, whatever was picked.
    delivery = Intent("delivery", place="D2", item=cup)
    assert equivalent_instruction(labels, delivery, item_itself=True) == "deliver a cup to D2"
    handover = Intent("prepare_handover", item=cup)
    assert equivalent_instruction(labels, handover, item_itself=True) == "prepare the handover of a cup"


def test_deliveries_keep_the_place_and_monitoring_its_place(vocab, labels):
    cup = vocab.item_ref("white_paper_cup")
    assert equivalent_instruction(labels, Intent("delivery", place="D2", item=cup)) == "deliver a cup to D2"
    assert equivalent_instruction(labels, Intent("monitoring", place="M1")) == "monitor the pool corner at M1"
    handover = Intent("prepare_handover", item=cup)
    assert equivalent_instruction(labels, handover) == "prepare the handover of a cup"
    # An intent whose every label names something else falls back to its most concise label.
    assert labels.level_naming_only(handover, set()) == labels.levels(handover)[-1]


def test_agreement_is_judged_at_imitations_acceptance_level(vocab):
    red, white = vocab.item_ref("red_plastic_cup"), vocab.item_ref("white_paper_cup")
    block = vocab.item_ref("natural_wood_block")
    assert _same_intent(Intent("picking", place="I1", item=red), Intent("picking", place="I2", item=white))
    assert not _same_intent(Intent("picking", item=red), Intent("picking", item=block))
    assert _same_intent(Intent("none"), Intent("none")) and not _same_intent(Intent("none"), None)
    assert _same_intent(None, None) and not _same_intent(Intent("picking", item=red), Intent("none"))
