"""The candidate audit's ranking figure: the within-run AUC equals counting every pair of a run's candidates (ties
one half), runs without both kinds are left out, and none at all gives None."""

from __future__ import annotations

import numpy as np
import pytest

from iail_models.evaluation.candidate_audit import within_run_auc


def test_within_run_auc_counts_every_pair_of_a_runs_candidates():
    rng = np.random.default_rng(0)
    values = rng.integers(0, 4, size=(5, 12)).astype(float)  # few distinct values: many ties
    positive = rng.random((5, 12)) < 0.4
    positive[3] = False  # a run with no right candidate takes no part
    expected = []
    for v, pos in zip(values, positive, strict=True):
        if pos.any() and (~pos).any():
            p, n = v[pos][:, None], v[~pos][None, :]
            expected.append((p > n).mean() + 0.5 * (p == n).mean())
    assert within_run_auc(values, positive) == pytest.approx(np.mean(expected), abs=1e-12)
    assert within_run_auc(np.array([[1.0, 2.0, 3.0]]), np.array([[False, False, True]])) == 1.0
    assert within_run_auc(values[:1], np.zeros((1, 12), bool)) is None
