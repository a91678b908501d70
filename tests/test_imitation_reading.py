"""Reading a demonstration: the intent of the label nearest its embedding, among the intents it could have meant."""

from __future__ import annotations

import pytest
import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import Intent
from iail_data.sim.loader import load_world
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.imitation.reading import nearest_labels, read_demonstration


def _intents():
    catalogue = load_world("team").catalogue
    return {
        "blue block": Intent(phase="picking", place="I3", item=catalogue.get("blue_wood_block").ref()),
        "red block": Intent(phase="picking", place="I3", item=catalogue.get("red_wood_block").ref()),
        "paint": Intent(phase="picking", place="I3", item=catalogue.get("red_paint_can").ref()),
        "monitor": Intent(phase="monitoring", place="M2"),
    }


def test_a_label_is_read_as_its_own_intent_and_a_same_class_item_counts():
    # The real text path (all-MiniLM-L6-v2 from its package, a fresh projection): a label's own embedding is
    # nearest that label, whatever the projection has learned.
    encoder = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=32, width=64)).eval()
    labels = LabelGenerator(load_vocabulary(), variants=0)
    intents = _intents()
    options = [intents["blue block"], intents["paint"], intents["monitor"]]
    shown = labels.levels(intents["paint"])[1]
    reading = read_demonstration(encoder.encode([shown])[0], options, encoder.encode, labels)
    assert reading.intent == intents["paint"] and reading.label == shown
    assert reading.cosine == pytest.approx(1.0, abs=1e-5) and 0 < reading.margin < 2
    assert reading.names(intents["paint"]) and not reading.names(intents["blue block"])
    # Read as the blue block: what imitation accepts of a red block (the class), not of a paint can.
    as_block = read_demonstration(
        encoder.encode([labels.levels(intents["blue block"])[0]])[0], options, encoder.encode, labels
    )
    assert as_block.names(intents["red block"]) and not as_block.names(intents["paint"])


def test_every_level_counts_and_one_option_has_no_runner_up():
    labels = LabelGenerator(load_vocabulary(), variants=0)
    intents = _intents()
    texts = {t: k for k, intent in enumerate(intents.values()) for t in labels.levels(intent)}

    def one_hot(batch):  # each label its own axis: cosines are exactly 1 (same text) or 0
        out = torch.zeros(len(batch), len(texts))
        for row, text in enumerate(batch):
            out[row, list(texts).index(text)] = 1.0
        return out

    concise = labels.levels(intents["monitor"])[-1]
    reading = read_demonstration(one_hot([concise])[0], list(intents.values()), one_hot, labels)
    assert reading.intent == intents["monitor"] and reading.label == concise and reading.margin == 1.0
    alone = read_demonstration(one_hot([concise])[0], [intents["monitor"]], one_hot, labels)
    assert alone.margin == float("inf")
    with pytest.raises(ValueError, match="no intents"):
        read_demonstration(one_hot([concise])[0], [], one_hot, labels)


def test_nearest_labels_are_ordered_and_cut_at_top():
    texts = ["monitor M1", "monitor M2", "pick up a cup", "unknown"]
    vectors = torch.tensor([[1.0, 0.0], [0.8, 0.6], [0.0, 1.0], [-1.0, 0.0]])

    def encode(batch):
        return torch.stack([vectors[texts.index(t)] for t in batch])

    near = nearest_labels(torch.tensor([1.0, 0.0]), texts, encode, top=2)
    assert [t for t, _ in near] == ["monitor M1", "monitor M2"] and near[1][1] == pytest.approx(0.8)
    assert [t for t, _ in nearest_labels(torch.tensor([0.0, 1.0]), texts, encode, top=10)][:2] == [
        "pick up a cup",
        "monitor M2",
    ]
    assert nearest_labels(torch.tensor([1.0, 0.0]), [], encode) == []
