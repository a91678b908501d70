"""Vocabulary loading, the label generator's levels and variants, and the parser that maps labels back to intents."""

from __future__ import annotations

import pytest

from iail_data.annotation.labels import UNKNOWN_LABEL, LabelGenerator
from iail_data.annotation.parser import parse_label
from iail_data.annotation.vocabulary import VocabularyError, load_vocabulary
from iail_data.intent import INVALID, NO_OUTCOME, PHASES, Intent
from iail_data.paths import descriptions_dir

PLACE_OF = {"picking": "I1", "prepare_handover": "I3", "complete_handover": "I2", "delivery": "D2"}


@pytest.fixture(scope="module")
def vocab():
    return load_vocabulary()


def _team_intents(vocab) -> list[Intent]:
    intents = [Intent("monitoring", m) for m in ("M1", "M2", "M3", "M4")]
    intents += [Intent("monitoring", target=t) for t in vocab.targets]
    for phase, place in PLACE_OF.items():
        intents += [Intent(phase, place, vocab.item_ref(i)) for i in vocab.items]
    for phase in ("picking", "prepare_handover", "complete_handover"):  # the picking world and handovers: no place
        intents += [Intent(phase, None, vocab.item_ref(i)) for i in vocab.items]
    intents += [Intent("delivery", "D1"), Intent("prepare_handover"), Intent("complete_handover")]
    return intents


def test_vocabulary_covers_the_team_phases_places_and_catalogue(vocab):
    assert set(vocab.phases) == set(PHASES)
    assert {"M1", "M2", "M3", "M4", "I1", "I2", "I3", "D1", "D2"} <= set(vocab.places)
    assert len(vocab.items) == 18 and len(vocab.classes) == 5
    assert vocab.items["white_paper_cup"].attributes == {"colour": "white", "material": "paper", "shape": "tapered"}
    assert vocab.lexicon["the pool corner"].value == "M1"
    assert set(vocab.targets) == {"blue_box", "red_box"}


@pytest.mark.parametrize("phase", PHASES)
def test_every_phase_gives_3_to_5_levels_and_a_concise_level_shared_by_its_class(vocab, phase):
    gen = LabelGenerator(vocab, variants=0)
    intents = [i for i in _team_intents(vocab) if i.phase == phase]
    assert intents
    for intent in intents:
        levels = gen.labels(intent)
        assert 3 <= len(levels) <= 5
        assert [lb.level for lb in levels] == list(range(len(levels)))
        assert len({lb.text for lb in levels}) == len(levels)
        # detailed -> concise: each level says no more than the one before it
        lengths = [len(lb.text.split()) for lb in levels]
        assert lengths[0] == max(lengths)
    if phase != "monitoring":
        for cls in vocab.classes:
            place = PLACE_OF[phase]
            per_instance = [gen.levels(Intent(phase, place, vocab.item_ref(i))) for i in vocab.instances_of(cls)]
            concise = {levels[-1] for levels in per_instance}
            detailed = {levels[0] for levels in per_instance}
            assert len(concise) == 1, (cls, concise)
            assert len(detailed) == len(vocab.instances_of(cls))


def test_the_papers_cup_example(vocab):
    levels = LabelGenerator(vocab, variants=0).levels(Intent("picking", "I1", vocab.item_ref("white_paper_cup")))
    assert levels[1:] == ["pick up a white paper cup", "pick up a paper cup", "pick up a white cup", "pick up a cup"]


def test_variants_are_seeded_keep_levels_and_never_repeat(vocab):
    intent = Intent("delivery", "D1", vocab.item_ref("yellow_tape"))
    a = LabelGenerator(vocab, variants=4, seed=7).labels(intent, salt=3)
    b = LabelGenerator(vocab, variants=4, seed=7).labels(intent, salt=3)
    c = LabelGenerator(vocab, variants=4, seed=8).labels(intent, salt=3)
    assert a == b
    assert [lb.text for lb in a] != [lb.text for lb in c]
    variants = [lb for lb in a if lb.variant > 0]
    assert len(variants) == 4 and [lb.variant for lb in variants] == [1, 2, 3, 4]
    assert len({lb.text for lb in a}) == len(a)
    canonical = LabelGenerator(vocab, variants=0).levels(intent)
    for lb in variants:
        assert 0 <= lb.level < len(canonical)
        assert lb.text.split()[-1] == canonical[lb.level].split()[-1]  # the place stays: a rephrasing, not a new level


def test_non_tasks_are_unknown(vocab):
    gen = LabelGenerator(vocab, variants=3)
    for phase in (NO_OUTCOME, INVALID):
        assert [lb.text for lb in gen.labels(Intent(phase))] == [UNKNOWN_LABEL]


def test_parser_maps_every_generated_label_back_to_its_intent(vocab):
    gen = LabelGenerator(vocab, variants=4, seed=1)
    checked = 0
    for intent in _team_intents(vocab):
        for lb in gen.labels(intent, salt=2):
            result = parse_label(lb.text, vocab)
            assert result.ok, (lb.text, result.describe_failure())
            assert result.consistent_with(intent), (lb.text, result.intent)
            checked += 1
        top = parse_label(gen.levels(intent)[0], vocab).intent
        assert top == intent  # the most detailed label says everything: exactly the intent
    assert checked > 500


def test_parser_understands_a_human_and_reports_what_it_cannot_place(vocab):
    result = parse_label("Grab the yellow tape from the drawer!", vocab)
    assert result.ok and result.intent == Intent("picking", "I3", vocab.item_ref("yellow_tape"))
    result = parse_label("grab the frobnicator from the drawer quickly", vocab)
    assert not result.ok and result.unknown_words == ("frobnicator", "quickly")
    assert "unknown words frobnicator, quickly" in result.describe_failure()
    result = parse_label("pick up a green cup", vocab)
    assert not result.ok and "no catalogue item is a green cup" in result.problems
    result = parse_label("pick up a cup", vocab)
    assert result.ok and result.intent.item.item_class == "cup" and result.intent.item.instance == ""
    assert set(result.candidates) == set(vocab.instances_of("cup"))
    assert parse_label("deliver the cup and monitor M1", vocab).problems[0].startswith("names two phases")
    assert parse_label("unknown", vocab).intent == Intent(NO_OUTCOME)


def _write(tmp_path, text: str):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


def test_vocabulary_errors_name_the_file_and_field(tmp_path):
    catalogue = descriptions_dir() / "worlds" / "items.yaml"
    short = _write(
        tmp_path,
        f"catalogue: {catalogue}\nphases:\n  picking:\n    verbs: [pick]\n    templates:\n"
        "      item: ['{verb} a {class}']\n",
    )
    with pytest.raises(VocabularyError, match=r"bad.yaml: field phases.picking.templates: .*needs 3 to 6"):
        load_vocabulary([short])
    slot = _write(
        tmp_path,
        "phases:\n  picking:\n    verbs: [pick]\n    templates:\n"
        "      item: ['{verb} a {size}', '{verb} b', '{verb} c']\n",
    )
    with pytest.raises(VocabularyError, match=r"unknown slot \{size\}"):
        load_vocabulary([slot])
    phase = _write(tmp_path, "phases:\n  dancing:\n    verbs: [dance]\n")
    with pytest.raises(VocabularyError, match=r"bad.yaml: field phases.dancing: not a phase"):
        load_vocabulary([phase])
    clash = _write(tmp_path, f"catalogue: {catalogue}\nclasses:\n  cup: [tapered]\n")
    with pytest.raises(VocabularyError, match=r"phrase 'tapered' means both"):
        load_vocabulary([clash])
    unknown_class = _write(tmp_path, f"catalogue: {catalogue}\nclasses:\n  spoon: [teaspoon]\n")
    with pytest.raises(VocabularyError, match=r"field classes.spoon: not a class of the item catalogue"):
        load_vocabulary([unknown_class])
    with pytest.raises(VocabularyError, match="not valid YAML"):
        load_vocabulary([_write(tmp_path, "phases: [\n")])
