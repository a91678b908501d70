"""Welch's test, Cohen's d and the average difference equal scipy's and hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from iail_data.errors import IailError
from iail_models.evaluation.statistics import average_difference, compare_scores, format_number, format_p


def _score_sets(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    iail = rng.choice([1.0, 0.0, -1.0], size=1500, p=[0.85, 0.1, 0.05])
    base = rng.choice([1.0, 0.0, -1.0], size=1200, p=[0.3, 0.2, 0.5])
    return iail, base


def test_welch_equals_scipy_ttest_ind():
    a, b = _score_sets()
    row = compare_scores(a, b)
    ref = stats.ttest_ind(a, b, equal_var=False)
    assert row.t == pytest.approx(ref.statistic, rel=1e-12)
    assert row.p == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-300)
    assert row.df == pytest.approx(ref.df, rel=1e-12)
    ci = ref.confidence_interval(0.95)
    assert (row.ci_low, row.ci_high) == pytest.approx((ci.low, ci.high), rel=1e-12)


def test_welch_by_hand():
    a = np.array([1.0, 1.0, 0.0, 1.0, -1.0, 1.0])
    b = np.array([0.0, -1.0, -1.0, 1.0, -1.0])
    v1, v2, n1, n2 = a.var(ddof=1), b.var(ddof=1), a.size, b.size
    se = math.sqrt(v1 / n1 + v2 / n2)
    df = se**4 / ((v1 / n1) ** 2 / (n1 - 1) + (v2 / n2) ** 2 / (n2 - 1))
    delta = a.mean() - b.mean()
    half = stats.t.ppf(0.975, df) * se
    row = compare_scores(a, b)
    assert row.delta == pytest.approx(delta)
    assert row.df == pytest.approx(df)
    assert row.t == pytest.approx(delta / se)
    assert row.p == pytest.approx(2 * stats.t.sf(abs(delta / se), df))
    assert (row.ci_low, row.ci_high) == pytest.approx((delta - half, delta + half))
    d = delta / math.sqrt((v1 + v2) / 2)
    se_d = math.sqrt((n1 + n2) / (n1 * n2) + d * d / (2 * (n1 + n2)))
    assert row.cohens_d == pytest.approx(d)
    assert (row.d_ci_low, row.d_ci_high) == pytest.approx((d - 1.959963985 * se_d, d + 1.959963985 * se_d))
    assert row.sd_iail == pytest.approx(math.sqrt(v1)) and row.sd_baseline == pytest.approx(math.sqrt(v2))


def test_both_constant_gives_dash_convention():
    row = compare_scores(np.ones(1500), -np.ones(1500))
    assert row.degenerate and row.t is None and row.df is None and row.cohens_d is None
    assert row.delta == 2.0 and (row.ci_low, row.ci_high) == (2.0, 2.0) and row.p == 0.0
    same = compare_scores(np.ones(10), np.ones(10))
    assert same.delta == 0.0 and same.p == 1.0
    assert format_number(row.t) == "-" and format_p(row.p) == "<0.001" and format_p(0.0123) == "0.012"


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")
def test_one_constant_side_is_still_a_welch_test():
    a = np.ones(100)
    b = np.array([1.0, -1.0] * 50)
    row = compare_scores(a, b)
    ref = stats.ttest_ind(a, b, equal_var=False)
    assert not row.degenerate
    assert row.t == pytest.approx(ref.statistic) and row.df == pytest.approx(99.0)


def test_average_difference_by_hand():
    avg = average_difference([1.0, 2.0, 3.0])
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert avg.mean == pytest.approx(2.0) and avg.sd == pytest.approx(1.0)
    assert (avg.ci_low, avg.ci_high) == pytest.approx((2 - half, 2 + half))
    assert (avg.minimum, avg.maximum, avg.n_pairs) == (1.0, 3.0, 3)


def test_average_difference_reproduces_papers_interval():
    # Eight Deltas with the paper's mean 1.40 and SD 0.47 give its CI (1.01, 1.79).
    z = np.array([-1.0, 1.0] * 4)
    deltas = 1.40 + 0.47 * z / z.std(ddof=1)
    avg = average_difference(deltas)
    assert round(avg.ci_low, 2) == 1.01 and round(avg.ci_high, 2) == 1.79


def test_average_takes_pair_rows():
    a, b = _score_sets(1)
    rows = [compare_scores(a, b), compare_scores(b, a)]
    avg = average_difference(rows)
    assert avg.mean == pytest.approx(0.0, abs=1e-12)


def test_bad_input_is_one_line_error():
    with pytest.raises(IailError, match="at least 2"):
        compare_scores([1.0], [0.0, 1.0])
    with pytest.raises(IailError, match="NaN"):
        compare_scores([1.0, float("nan")], [0.0, 1.0])
