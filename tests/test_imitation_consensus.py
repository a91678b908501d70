"""Executing the consensus of the chosen robot's best passing candidates (`--consensus M`): the same decision as
Eqs. 8-11, and the executed motion is the mean of the M of its 2M best nearest their medoid; M = 1 is the paper's
argmax."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.errors import IailError
from iail_data.robot_spec import get_robot_spec
from iail_models.imitation.consensus import consensus_rows
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.thresholds import Thresholds
from tests.test_imitation_batched import _robot


def _reference(actions, total, passing, m):
    """One row's consensus, spelt out: of the 2m best passing candidates, the mean of the m nearest their medoid."""
    ranked = [k for k in np.argsort(-total, kind="stable") if passing[k]][: 2 * m]
    if not ranked:
        return np.full(actions.shape[1:], np.nan)
    flat = actions.reshape(len(actions), -1)
    x = flat[ranked] / (flat.std(0) + 1e-6)
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1)
    medoid = int(np.argmin(dist.sum(1)))
    near = np.argsort(dist[medoid], kind="stable")[:m]
    return actions[[ranked[j] for j in near]].mean(0)


def test_rows_average_the_best_passing_candidates():
    actions = np.arange(2 * 5 * 1 * 1, dtype=np.float64).reshape(2, 5, 1, 1)  # candidate k of row n acts 5n + k
    total = np.array([[0.1, 0.9, 0.5, 0.7, 0.3], [0.4, 0.2, 0.8, 0.6, 0.1]])
    passing = np.array([[True, False, True, True, True], [False, False, True, False, False]])
    out = consensus_rows(actions, total, passing, 2)
    # Row 0: candidate 1 has the highest V but does not pass; the best four passing are 3, 2, 4, 0 (acting 3, 2, 4, 0);
    # their medoid is 2 or 3 (tied; 3 has the higher V), and the two nearest it are 3 and one of 2 and 4.
    assert out[0, 0, 0] in (pytest.approx((3 + 2) / 2), pytest.approx((3 + 4) / 2))
    assert out[0, 0, 0] == pytest.approx(_reference(actions[0], total[0], passing[0], 2)[0, 0])
    # Row 1: one candidate passes, so the mean is that candidate alone.
    assert out[1, 0, 0] == pytest.approx(5 + 2)
    assert consensus_rows(actions, total, passing, 1)[0, 0, 0] == 3  # M = 1: the argmax among the passing
    assert consensus_rows(actions, total, passing, 50)[0, 0, 0] == pytest.approx((0 + 2 + 3 + 4) / 4)
    nothing = consensus_rows(actions, total, np.zeros_like(passing), 3)
    assert np.isnan(nothing).all()


def test_the_mean_stays_within_one_mode_of_the_best_candidates():
    """Eight best candidates, five passing an obstacle on the left (-1), three on the right (+1), the right ones
    ranked first: the plain mean of the four best would go through the obstacle (-0.5 + ...); the consensus keeps to
    the left, where most of the best are."""
    rng = np.random.default_rng(0)
    side = np.array([1, 1, 1, -1, -1, -1, -1, -1, 1, -1], dtype=float)  # candidates by V, best first
    actions = (side[:, None, None] + 0.05 * rng.normal(size=(10, 6, 2)))[None]  # (1, 10, H=6, A=2)
    total = np.linspace(1.0, 0.1, 10)[None]
    passing = np.ones((1, 10), dtype=bool)
    out = consensus_rows(actions, total, passing, 4)[0]
    assert (out < -0.8).all()  # all four averaged are left ones
    np.testing.assert_allclose(out, _reference(actions[0], total[0], passing[0], 4), rtol=1e-9)
    plain = actions[0, :4].mean(0)
    assert (np.abs(plain) < 0.7).all()  # what the mean of the four best would have executed: between the two sides
    # Random rows, some candidates not passing: the batched rows equal the spelt-out rule row by row.
    acts = rng.normal(size=(5, 12, 3, 2))
    tot = rng.normal(size=(5, 12))
    ok = rng.random((5, 12)) < 0.6
    ok[0] = False
    got = consensus_rows(acts, tot, ok, 3)
    for i in range(5):
        np.testing.assert_allclose(got[i], _reference(acts[i], tot[i], ok[i], 3), rtol=1e-9, equal_nan=True)


def _texts(batch):
    v = torch.ones(len(batch), 32)
    v[:, 0] = -5.0
    return v / v.norm(dim=1, keepdim=True)


def _two_learners_and_a_demo():
    """Cuboat and Diablo, untrained and seeded, at rest, and a demonstration by Cuboat."""
    gens, encs, states = {}, {}, {}
    for i, name in enumerate(["cuboat", "diablo"]):
        gen, enc, s = _robot(name, seed=30 + i)
        gens[name], encs[name], states[name] = gen, enc, np.zeros(s, np.float32)
    spec = get_robot_spec("cuboat")
    demo = Demonstration(
        "cuboat", np.zeros(spec.state_dim, np.float32), np.ones((spec.horizon, spec.action_dim), np.float32)
    )
    return gens, encs, states, demo


def test_step_keeps_the_decision_and_executes_the_mean_of_its_robots_best():
    gens, encs, states, demo = _two_learners_and_a_demo()
    thresholds = Thresholds(valid=-10.0, aligned=0.0)
    argmax = Imitator(gens, encs, _texts, "unknown", thresholds).step(demo, states, candidates=64, seed=3, top_k=6)
    mean6 = Imitator(gens, encs, _texts, "unknown", thresholds, consensus=6).step(demo, states, candidates=64, seed=3)
    assert (mean6.decision.robot, mean6.decision.candidate) == (argmax.decision.robot, argmax.decision.candidate)
    robot = argmax.decision.robot
    full = Imitator(gens, encs, _texts, "unknown", thresholds).step(demo, states, candidates=64, seed=3, top_k=64)
    ranked = full.decision.top[robot]  # every candidate of the chosen robot, best first
    assert all(c.passed for c in ranked) and ranked[0].index == argmax.decision.candidate
    own = argmax.candidates[robot]
    total = np.zeros(len(own))
    for c in ranked:
        total[c.index] = c.v
    expected = _reference(own, total, np.ones(len(own), dtype=bool), 6)
    np.testing.assert_allclose(mean6.actions, expected, rtol=1e-5, atol=1e-6)
    assert not np.allclose(mean6.actions, argmax.actions)
    assert "the mean of the 6 of its 12 best passing candidates nearest their medoid" in mean6.decision.reason


def _six_drone_runs():
    """An untrained, seeded drone; six random start states and demonstration embeddings; thresholds some pass."""
    gen, enc, s = _robot("monitor_drone", seed=4)
    rng = np.random.default_rng(0)
    states = rng.normal(size=(6, s)).astype(np.float32)
    demos = torch.nn.functional.normalize(torch.as_tensor(rng.normal(size=(6, 32)), dtype=torch.float32), dim=1)
    return gen, enc, states, demos, Thresholds(valid=-2.4, aligned=1.2)


def test_step_many_executes_each_rows_consensus():
    gen, enc, states, demos, th = _six_drone_runs()
    plain = Imitator({"monitor_drone": gen}, {"monitor_drone": enc}, _texts, "unknown", th)
    mean3 = Imitator({"monitor_drone": gen}, {"monitor_drone": enc}, _texts, "unknown", th, consensus=3)
    a = plain.step_many("monitor_drone", states, demos, candidates=32, seed=2)
    b = mean3.step_many("monitor_drone", states, demos, candidates=32, seed=2)
    np.testing.assert_array_equal(a.decisions.chosen, b.decisions.chosen)
    with torch.no_grad():
        actions = gen.sample(torch.as_tensor(states), 32, seed=2).numpy()
    total = a.decisions.v_valid + a.decisions.v_aligned
    for i in range(6):
        expected = _reference(actions[i], total[i], a.decisions.passing[i], 3)
        np.testing.assert_allclose(b.actions[i], expected, rtol=1e-5, atol=1e-6, equal_nan=True)
    assert np.isfinite(b.actions).any()  # some row acted


@pytest.mark.parametrize("bad", [0, -2, 2.5, True])
def test_bad_consensus_is_refused(bad):
    gen, enc, _ = _robot("monitor_drone", seed=4)
    with pytest.raises(IailError, match=r"consensus must be a whole number >= 1"):
        Imitator({"monitor_drone": gen}, {"monitor_drone": enc}, _texts, "unknown", Thresholds(), consensus=bad)


def test_a_single_passing_candidate_is_executed_as_it_is():
    gen, enc, s = _robot("cuboat", seed=40)
    spec = get_robot_spec("cuboat")
    demo = Demonstration(
        "cuboat", np.zeros(spec.state_dim, np.float32), np.ones((spec.horizon, spec.action_dim), np.float32)
    )
    states = {"cuboat": np.zeros(s, np.float32)}
    everything = Imitator({"cuboat": gen}, {"cuboat": enc}, _texts, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    ranked = everything.step(demo, states, candidates=32, seed=1, top_k=32).decision.top["cuboat"]
    aligned = sorted((c.v_aligned for c in ranked), reverse=True)
    # An aligned threshold between the two best lets exactly one candidate pass.
    one = Thresholds(valid=-10.0, aligned=(aligned[0] + aligned[1]) / 2)
    step = Imitator({"cuboat": gen}, {"cuboat": enc}, _texts, "unknown", one, consensus=4).step(
        demo, states, candidates=32, seed=1
    )
    assert step.decision.passing == {"cuboat": 1}
    np.testing.assert_array_equal(step.actions, step.candidates["cuboat"][step.decision.candidate])
    assert "its only passing candidate (a consensus of 4 had no others)" in step.decision.reason


def _checked(imitator, intent):
    """The imitator with an intent check that knows `intent` alone: every demonstration reads as it."""
    from iail_models.imitation.intent_check import IntentCheck

    imitator.intent_check = IntentCheck([intent], _texts, margin=0.0)
    return imitator


def test_a_pick_executes_the_pick_consensus_and_any_other_step_the_consensus():
    from iail_data.intent import Intent

    pick = Intent.from_dict({"phase": "picking", "place": "I1", "item": {"instance": "red_cup", "class": "cup"}})
    watch = Intent(phase="monitoring", place="M1")
    gens, encs, states, demo = _two_learners_and_a_demo()
    th = Thresholds(valid=-10.0, aligned=0.0)

    def run(intent, **kw):
        return _checked(Imitator(gens, encs, _texts, "unknown", th, **kw), intent).step(demo, states, 64, seed=3)

    at_pick = run(pick, consensus=6, pick_consensus=2)
    assert at_pick.decision.passing and not at_pick.decision.inactive
    np.testing.assert_array_equal(at_pick.actions, run(pick, consensus=2).actions)
    assert not np.allclose(at_pick.actions, run(pick, consensus=6).actions)
    assert "the mean of the 2 of its 4 best passing candidates" in at_pick.decision.reason
    # A demonstration read as a monitoring executes the consensus, whatever the pick consensus.
    np.testing.assert_array_equal(run(watch, consensus=6, pick_consensus=2).actions, run(watch, consensus=6).actions)
    # ...and the pick consensus may be the paper's argmax.
    np.testing.assert_array_equal(run(pick, consensus=6, pick_consensus=1).actions, run(pick).actions)


def test_step_many_executes_the_pick_consensus_in_the_rows_read_as_picks():
    gen, enc, states, demos, th = _six_drone_runs()
    both = Imitator({"monitor_drone": gen}, {"monitor_drone": enc}, _texts, "unknown", th, consensus=3)
    both.pick_consensus = 1
    decided = both.step_many("monitor_drone", states, demos, candidates=32, seed=2)
    with torch.no_grad():
        actions = gen.sample(torch.as_tensor(states), 32, seed=2).numpy()
    # Without an intent check nothing reads as a pick: every row executes the consensus.
    assert both.reads_as_pick(demos) is None
    picks = np.array([True, False, True, False, True, False])
    rows = both.executed_rows(actions, decided.decisions, picks)
    total = decided.decisions.v_valid + decided.decisions.v_aligned
    for i in range(6):
        m = 1 if picks[i] else 3
        expected = _reference(actions[i], total[i], decided.decisions.passing[i], m)
        if m == 1 and decided.decisions.chosen[i] >= 0:
            expected = actions[i, decided.decisions.chosen[i]]  # the argmax is the decision's own choice
        np.testing.assert_allclose(rows[i], expected, rtol=1e-5, atol=1e-6, equal_nan=True)
    np.testing.assert_array_equal(rows[~picks], decided.actions[~picks])
