"""The intent check: a candidate passes only when it reads as what imitation accepts of the demonstration's reading.
A stand-in text encoder puts each acceptance key's labels on a known direction, so every reading is exact."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.robot_spec import get_robot_spec
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import learner_start, sample_scenarios
from iail_models.imitation.association import decide
from iail_models.imitation.calibration import acceptance_key
from iail_models.imitation.imitator import Demonstration, ImitationError, Imitator
from iail_models.imitation.intent_check import IntentCheck, known_intents
from iail_models.imitation.thresholds import Thresholds
from tests.test_imitation_batched import _robot
from tests.test_imitation_consensus import _reference, _texts

LABELS = LabelGenerator(load_vocabulary(), variants=0)


def _team_intents() -> list[Intent]:
    """Every intent the team world offers Single-Arm and Pepper at the first scenario's start: picks of several
    items (two of a class share a key), handovers, deliveries."""
    world = load_world("team")
    start = learner_start(world, sample_scenarios(world, 1, 0)[0])
    return [i for r in ("single_arm", "pepper") for i, _ in world.intents_in(r, start)]


class KeyTexts:
    """encode_texts for the labels of `intents`: every label of one acceptance key embeds as that key's direction
    (`directions[key]`, unit vectors of R^D)."""

    def __init__(self, intents, directions):
        self.by_text = {t: directions[acceptance_key(i)] for i in intents for t in LABELS.levels(i)}

    def __call__(self, texts):
        return torch.stack([self.by_text[t] for t in texts])


def _directions(keys, dim=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {k: torch.nn.functional.normalize(torch.randn(dim, generator=g), dim=0) for k in keys}


def test_a_reading_is_the_key_of_the_nearest_label_within_the_margin():
    intents = _team_intents()
    keys = {acceptance_key(i) for i in intents if i.is_task}
    assert len(keys) < len({i.key() for i in intents if i.is_task})  # some intents share what imitation accepts
    directions = _directions(keys)
    check = IntentCheck(intents, KeyTexts(intents, directions), LABELS, margin=0.1)
    assert sorted(check.keys, key=repr) == sorted(keys, key=repr)
    a, b = check.keys[0], check.keys[1]
    assert check.key_of(directions[a]) == a and check.key_of(directions[b]) == b
    # Between the two directions: it reads as the nearer, and as the other only within the margin.
    mixes = torch.stack([torch.nn.functional.normalize(w * directions[a] + (1 - w) * directions[b], dim=0)
                         for w in np.linspace(0, 1, 21)])  # fmt: skip
    cos_a, cos_b = mixes @ directions[a], mixes @ directions[b]
    others = torch.stack([directions[k] for k in check.keys[2:]])
    nearest = torch.maximum(torch.maximum(cos_a, cos_b), (mixes @ others.T).max(dim=1).values)
    expected = cos_a >= nearest - 0.1
    assert torch.equal(check.reads_as(mixes, 0), expected)
    assert expected.any() and not expected.all()  # the margin cuts somewhere between the two
    # Row by row against each row's own demonstration: the same answers.
    demos = torch.stack([directions[a], directions[b]])
    rows = check.reads_as_rows(torch.stack([mixes, mixes]), demos)
    assert torch.equal(rows[0], expected) and torch.equal(rows[1], check.reads_as(mixes, 1))


def test_a_pick_must_read_as_the_demonstrated_class_outright_while_other_phases_keep_the_margin():
    intents = _team_intents()
    keys = sorted({acceptance_key(i) for i in intents if i.is_task}, key=repr)
    # Orthonormal directions: a mix of two keys' directions is at cosine 0 to every other key, so what it reads as
    # is decided by those two alone.
    basis = torch.linalg.qr(torch.randn(64, len(keys), generator=torch.Generator().manual_seed(0)))[0].T
    directions = dict(zip(keys, basis, strict=True))
    check = IntentCheck(intents, KeyTexts(intents, directions), LABELS, margin=0.1)
    pick = next(k for k in check.keys if k[0] == "picking")
    carry = next(k for k in check.keys if k[0] != "picking")
    for wanted in (pick, carry):
        other = next(k for k in check.keys if k != wanted)
        mixes = torch.stack([torch.nn.functional.normalize(w * directions[wanted] + (1 - w) * directions[other], dim=0)
                             for w in np.linspace(0, 1, 81)])  # fmt: skip
        near = torch.stack([mixes @ directions[k] for k in check.keys], dim=1)
        own = mixes @ directions[wanted]
        margin = 0.0 if wanted[0] == "picking" else 0.1
        expected = own >= near.max(dim=1).values - margin
        clear = (own - (near.max(dim=1).values - margin)).abs() > 1e-5  # away from float ties at the cut
        got = check.reads_as(mixes, check.keys.index(wanted))
        assert torch.equal(got[clear], expected[clear])
        rows = check.reads_as_rows(mixes[None], directions[wanted][None])[0]
        assert torch.equal(rows, got)
        # Some mixes read as the other key by less than 0.1: a carrier's step passes them, a pick turns them away.
        within = (own < near.max(dim=1).values) & (own >= near.max(dim=1).values - 0.1)
        assert within.any()
        assert bool(got[within].all()) == (wanted[0] != "picking")
    # One margin for every phase when asked for.
    flat = IntentCheck(intents, KeyTexts(intents, directions), LABELS, margin=0.1, margin_by_phase={})
    mixes = torch.nn.functional.normalize(0.48 * directions[pick] + 0.52 * directions[carry], dim=0)[None]
    assert not check.reads_as(mixes, check.keys.index(pick))[0] and flat.reads_as(mixes, check.keys.index(pick))[0]


def test_known_intents_are_the_distinct_tasks_of_the_metadata():
    intents = _team_intents()
    metadata = [{INTENT_METADATA_KEY: i.to_dict()} for i in intents + intents] + [{"other": 1}]
    known = known_intents(metadata)
    assert [Intent.from_dict(d).key() for d in known] == sorted({i.key() for i in intents if i.is_task})


def test_a_bundle_without_calibration_intents_cannot_check():
    class Bare:
        extra: dict = {}

    with pytest.raises(ImitationError, match="iail calibrate"):
        IntentCheck.from_bundle(Bare())


def _two_robots():
    gens, encs, states = {}, {}, {}
    for i, name in enumerate(["cuboat", "diablo"]):
        gen, enc, s = _robot(name, seed=30 + i)
        gens[name], encs[name], states[name] = gen, enc, np.zeros(s, np.float32)
    spec = get_robot_spec("cuboat")
    demo = Demonstration("cuboat", np.zeros(spec.state_dim, np.float32), np.ones((spec.horizon, spec.action_dim)))
    return gens, encs, states, demo


def test_an_imitator_with_a_check_passes_only_candidates_read_as_the_demonstration():
    gens, encs, states, demo = _two_robots()
    imitator = Imitator(gens, encs, _texts, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    plain = imitator.step(demo, states, candidates=64, seed=3)
    robot, index = plain.decision.robot, plain.decision.candidate
    best = plain.candidates[robot][index]
    with torch.no_grad():
        best_emb = encs[robot].encode(torch.as_tensor(states[robot])[None], torch.as_tensor(best)[None])[0]
    target = imitator.embed_demonstration(demo)
    # Two intents: the demonstration's labels lie on the demonstration, the other's on the unchecked winner.
    intents = _team_intents()
    wanted, other = sorted({acceptance_key(i) for i in intents if i.is_task}, key=repr)[:2]
    chosen = [i for i in intents if acceptance_key(i) in (wanted, other)]
    texts = KeyTexts(chosen, {wanted: target, other: best_emb})

    # Each candidate reads as `other` by a cosine gap cos(own, other) - cos(own, demonstration); the winner's is
    # 1 - cos(winner, demonstration). A margin between the winner's gap and the smallest other gap turns the winner
    # away and lets some other candidate through (a margin of 0 would turn away every candidate here: untrained
    # encoders put all candidates nearer the winner than the demonstration).
    gaps = {}
    with torch.no_grad():
        for name in gens:
            emb = encs[name].encode(
                torch.as_tensor(states[name])[None].expand(64, -1), torch.as_tensor(plain.candidates[name])
            )
            gaps[name] = (emb @ best_emb - emb @ target).numpy()
    winner_gap = float(gaps[robot][index])
    others = min(float(g) for name in gens for k, g in enumerate(gaps[name]) if (name, k) != (robot, index))
    assert others < winner_gap
    imitator.intent_check = check = IntentCheck(chosen, texts, LABELS, margin=(others + winner_gap) / 2)
    checked = imitator.step(demo, states, candidates=64, seed=3, top_k=64)
    assert not checked.decision.inactive  # another candidate is chosen: the check turned the winner away only
    assert (checked.decision.robot, checked.decision.candidate) != (robot, index)
    for name, tops in checked.decision.top.items():
        for c in tops:
            with torch.no_grad():
                emb = encs[name].encode(
                    torch.as_tensor(states[name])[None], torch.as_tensor(checked.candidates[name][c.index])[None]
                )
            assert c.reads_as_demo == bool(check.reads_as(emb, check.keys.index(wanted))[0])
            assert c.passed == (c.passed_valid and c.passed_aligned and c.reads_as_demo)
    assert not [c for c in checked.decision.top[robot] if c.index == index][0].reads_as_demo
    # A consensus averages the chosen robot's best candidates that pass the check too, never one it turned away.
    imitator.consensus = 4
    mean4 = imitator.step(demo, states, candidates=64, seed=3)
    ranked = checked.decision.top[checked.decision.robot]
    own = checked.candidates[checked.decision.robot]
    total, passed = np.full(len(own), -np.inf), np.zeros(len(own), dtype=bool)
    for c in ranked:
        total[c.index], passed[c.index] = c.v, c.passed
    assert passed.sum() >= 8  # the consensus's pool: its 8 best passing
    np.testing.assert_allclose(mean4.actions, _reference(own, total, passed, 4), rtol=1e-5, atol=1e-6)
    imitator.consensus = 1
    # A margin wider than any cosine gap lets everything through: the paper's decision.
    imitator.intent_check = IntentCheck(chosen, texts, LABELS, margin=2.0)
    wide = imitator.step(demo, states, candidates=64, seed=3)
    assert (wide.decision.robot, wide.decision.candidate) == (robot, index)


def test_the_agent_to_agent_batch_applies_the_check_row_by_row():
    gens, encs, states, demo = _two_robots()
    imitator = Imitator(gens, encs, _texts, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    start = np.zeros((6, states["cuboat"].shape[0]), np.float32)
    start[:, 0] = np.linspace(-1, 1, 6)
    demos = torch.nn.functional.normalize(torch.randn(6, 32, generator=torch.Generator().manual_seed(4)), dim=1)
    plain = imitator.step_many("cuboat", start, demos, candidates=16, seed=2)
    intents = _team_intents()
    keys = sorted({acceptance_key(i) for i in intents if i.is_task}, key=repr)
    imitator.intent_check = IntentCheck(intents, KeyTexts(intents, _directions(keys, seed=5)), LABELS, margin=0.05)
    checked = imitator.step_many("cuboat", start, demos, candidates=16, seed=2)
    with torch.no_grad():
        actions = gens["cuboat"].sample(torch.as_tensor(start), 16, seed=2)
        emb = encs["cuboat"].encode(torch.as_tensor(start).repeat_interleave(16, 0), actions.flatten(0, 1))
    reads = imitator.intent_check.reads_as_rows(emb.reshape(6, 16, -1).float(), demos).numpy()
    assert np.array_equal(checked.decisions.passing, plain.decisions.passing & reads)
    assert 0 < reads.sum() < reads.size  # the check turned some candidates away, not all


def test_a_step_whose_valid_and_aligned_candidates_all_read_otherwise_is_inactive_and_says_so():
    exp_cos = np.array([[0.1, 3.0], [0.1, 2.5], [0.1, 2.0]])  # V_valid -0.1, all aligned
    thresholds = Thresholds(valid=-1.0, aligned=1.0)
    decision = decide(["cuboat"], [3], exp_cos, thresholds, reads_as_demo=np.array([False, False, False]))
    assert decision.inactive and "reads as another intent" in decision.reason
    some = decide(["cuboat"], [3], exp_cos, thresholds, reads_as_demo=np.array([False, True, False]))
    assert some.candidate == 1 and some.scores.reads_as_demo
