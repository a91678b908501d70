"""Eqs. 6-11 on constructed unit embeddings whose right answer is known."""

from __future__ import annotations

import math

import numpy as np
import torch

from iail_models.imitation.association import MOST_PASSING, associate, associate_rows
from iail_models.imitation.scoring import v_aligned, v_valid
from iail_models.imitation.thresholds import RobotCalibrationData, Thresholds, best_split, calibrate


def unit(*xs: float) -> torch.Tensor:
    v = torch.tensor(xs, dtype=torch.float32)
    return v / v.norm()


UNKNOWN = unit(0, 0, 1)
DEMO = unit(1, 0, 0)


def test_scores_are_the_papers_formulas():
    c = torch.stack([unit(1, 0, 0), unit(0, 1, 0), unit(0, 0, 1)])
    np.testing.assert_allclose(v_valid(c, UNKNOWN).numpy(), [-1.0, -1.0, -math.e], rtol=1e-6)
    np.testing.assert_allclose(v_aligned(c, DEMO).numpy(), [math.e, 1.0, 1.0], rtol=1e-6)


def test_single_learner_picks_the_aligned_valid_candidate():
    cands = torch.stack([unit(0, 1, 0), unit(0.9, 0.1, 0.1), unit(1, 0, 1)])  # other task, aligned, half unknown
    d = associate({"pepper": cands}, DEMO, UNKNOWN, Thresholds())
    assert d.robot == "pepper" and d.candidate == 1
    assert d.passing == {"pepper": 1}
    assert d.top["pepper"][0].index == 1 and d.top["pepper"][0].passed


def test_team_allocation_takes_the_best_over_all_learners():
    d = associate(
        {"cuboat": torch.stack([unit(0.7, 0.7, 0)]), "diablo": torch.stack([unit(0.95, 0.05, 0), unit(0, 1, 0)])},
        DEMO,
        UNKNOWN,
        Thresholds(),
    )
    assert d.robot == "diablo" and d.candidate == 0
    assert "cuboat" in d.reason  # the runner-up robot is named in the explanation


def test_inactive_when_nothing_passes_and_says_why():
    only_unknownish = torch.stack([unit(0.6, 0, 0.8)])
    d = associate({"spark": only_unknownish}, DEMO, UNKNOWN, Thresholds())
    assert d.inactive and "unknown" in d.reason
    misaligned = torch.stack([unit(0, 1, 0)])
    d = associate({"spark": misaligned}, DEMO, UNKNOWN, Thresholds())
    assert d.inactive and "aligned" in d.reason


def test_per_robot_thresholds_change_the_winner():
    cands = {"a": torch.stack([unit(1, 0.05, 0.2)]), "b": torch.stack([unit(1, 0.6, 0)])}
    assert associate(cands, DEMO, UNKNOWN, Thresholds()).robot == "a"
    strict_a = Thresholds(per_robot={"a": {"valid": -1.2}}, source="calibrated")
    assert associate(cands, DEMO, UNKNOWN, strict_a).robot == "b"


def test_best_split_separates_and_sits_between_classes():
    t = best_split(np.array([2.0, 3.0, 4.0]), np.array([0.0, 1.0]))
    assert 1.0 < t < 2.0
    t = best_split(np.array([1.0, 2.0, 0.5]), np.array([0.0, 0.6]))
    assert ((np.array([1.0, 2.0, 0.5]) > t).mean() + (np.array([0.0, 0.6]) <= t).mean()) / 2 >= 0.75


def test_calibrate_gives_each_robot_its_own_pair():
    rng = np.random.default_rng(0)
    data = {
        "tight": RobotCalibrationData(
            rng.uniform(-0.2, 0.1, 50), rng.uniform(0.5, 0.9, 50), rng.uniform(0.8, 1.0, 50), rng.uniform(-0.5, 0.6, 50)
        ),
        "loose": RobotCalibrationData(
            rng.uniform(-0.2, 0.5, 50), rng.uniform(0.7, 0.9, 50), rng.uniform(0.4, 0.7, 50), rng.uniform(-0.5, 0.3, 50)
        ),
    }
    th = calibrate(data)
    assert th.source == "calibrated"
    assert th.aligned_for("tight") > th.aligned_for("loose")
    assert math.log(th.aligned_for("tight")) > 0.6 and 0.3 < math.log(th.aligned_for("loose")) < 0.4
    assert Thresholds.from_dict(th.to_dict()) == th
    assert th.fixed().per_robot == {}


def test_thresholds_read_from_bundles_written_with_the_older_keys():
    legacy = {
        "epsilon_valid": -1.5,
        "epsilon_aligned": 1.7,
        "per_robot": {"pepper": {"epsilon_valid": -1.2, "epsilon_aligned": 1.9}},
        "source": "calibrated",
    }
    th = Thresholds.from_dict(legacy)
    assert (th.valid, th.aligned) == (-1.5, 1.7)
    assert (th.valid_for("pepper"), th.aligned_for("pepper")) == (-1.2, 1.9)
    assert th.valid_for("spark") == -1.5 and th.source == "calibrated"
    assert Thresholds.from_dict({"source": "default"}).source == "fixed"


def test_a_learner_with_too_few_passing_candidates_takes_no_part():
    """Pepper's 2 passing candidates are the best aligned, Diablo's 5 less so: with a minimum of 3 passing, Diablo
    wins and the decision says why Pepper did not; alone, Pepper leaves the team inactive."""
    aligned, near, off = unit(1, 0.05, 0), unit(1, 0.3, 0), unit(0, 1, 0)
    cands = {"pepper": torch.stack([aligned] * 2 + [off] * 6), "diablo": torch.stack([near] * 5 + [off] * 3)}
    assert associate(cands, DEMO, UNKNOWN, Thresholds()).robot == "pepper"  # the paper's rule: one will do
    d = associate(cands, DEMO, UNKNOWN, Thresholds(), top_k=8, min_passing=3)
    assert d.robot == "diablo" and d.passing == {"pepper": 2, "diablo": 5}
    assert d.set_aside == {"pepper": 2} and "fewer than 3): pepper (2)" in d.reason
    assert not any(c.passed for c in d.top["pepper"]) and not d.top["pepper"][0].supported
    assert sum(c.passed for c in d.top["diablo"]) == 5 and d.passing_mask.sum() == 5
    alone = associate({"pepper": cands["pepper"]}, DEMO, UNKNOWN, Thresholds(), min_passing=3)
    assert (
        alone.inactive
        and alone.reason == "inactive: too few passing candidates to take part (fewer than 3): pepper (2)"
    )
    # Exactly the minimum passing takes part.
    assert associate(cands, DEMO, UNKNOWN, Thresholds(), min_passing=2).robot == "pepper"


def test_most_passing_allocation_gives_the_step_to_the_learner_that_does_it_most_often():
    """Pepper's 2 passing candidates have the best V, Diablo's 5 less: the paper's Eq. 11 takes Pepper's best,
    `most-passing` gives the step to Diablo and executes its best; between equal counts, the best V decides."""
    aligned, near, nearer, off = unit(1, 0.05, 0), unit(1, 0.3, 0), unit(1, 0.2, 0), unit(0, 1, 0)
    cands = {
        "pepper": torch.stack([aligned] * 2 + [off] * 6),
        "diablo": torch.stack([off, near, near, nearer] + [near] * 2 + [off] * 2),
    }
    assert associate(cands, DEMO, UNKNOWN, Thresholds()).robot == "pepper"
    d = associate(cands, DEMO, UNKNOWN, Thresholds(), allocation=MOST_PASSING)
    assert (d.robot, d.candidate) == ("diablo", 3)  # its best V among its own passing candidates
    assert d.reason.startswith("diablo has the most passing candidates (5); next: pepper with 2; its candidate 3")
    tied = {"pepper": torch.stack([aligned] * 2 + [off] * 6), "diablo": torch.stack([near] * 2 + [off] * 6)}
    assert associate(tied, DEMO, UNKNOWN, Thresholds(), allocation=MOST_PASSING).robot == "pepper"
    # Set aside by the minimum, a learner's passing candidates do not count towards the most.
    few = associate(cands, DEMO, UNKNOWN, Thresholds(), min_passing=6, allocation=MOST_PASSING)
    assert few.inactive and few.set_aside == {"pepper": 2, "diablo": 5}


def test_rows_with_too_few_passing_candidates_stay_inactive():
    """The protocols' batched decisions apply the same minimum, row by row."""
    aligned, off = unit(1, 0.05, 0), unit(0, 1, 0)
    rows = torch.stack([torch.stack([aligned] * 2 + [off] * 2), torch.stack([aligned] * 3 + [off])])  # (2, 4, 3)
    demos = DEMO.expand(2, -1)
    th = Thresholds()
    paper = associate_rows(rows, demos, UNKNOWN, th.valid, th.aligned)
    assert (paper.chosen >= 0).all()
    least3 = associate_rows(rows, demos, UNKNOWN, th.valid, th.aligned, min_passing=3)
    assert least3.inactive.tolist() == [True, False] and least3.passing.sum(1).tolist() == [0, 3]


def test_top_candidates_are_ordered_the_same_for_equal_and_unequal_candidate_counts():
    g = torch.Generator().manual_seed(4)
    pool = torch.nn.functional.normalize(torch.randn(12, 3, generator=g), dim=1)
    th = Thresholds(valid=-2.0, aligned=1.2)
    equal = associate({"a": pool[:6], "b": pool[6:]}, DEMO, UNKNOWN, th, top_k=6)
    unequal = associate({"a": pool[:6], "b": pool[6:11]}, DEMO, UNKNOWN, th, top_k=6)
    for d, n_b in ((equal, 6), (unequal, 5)):
        for robot, n in (("a", 6), ("b", n_b)):
            top = d.top[robot]
            assert sorted(c.index for c in top) == list(range(n))  # every candidate, each once
            keys = [(not c.passed, -c.v) for c in top]
            assert keys == sorted(keys)  # passing first, then by V
    assert equal.top["a"] == unequal.top["a"]
