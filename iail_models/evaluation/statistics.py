"""Welch's t-test per demonstrator-learner pair, Cohen's d, and the unweighted average difference over pairs.

Conventions, as in the paper's tables S3-S6:

- Delta = mean(IAIL) - mean(baseline); its 95% CI uses Welch's standard error sqrt(s1^2/n1 + s2^2/n2) with the
  Welch-Satterthwaite degrees of freedom. t, df and the two-sided P come from `scipy.stats.ttest_ind(equal_var=False)`.
- Cohen's d ("unequal variance"): d = Delta / sqrt((s1^2 + s2^2) / 2), the average of the two sample variances
  (ddof=1) rather than the n-weighted pooled one. Its 95% CI is d +- z_0.975 * SE with the usual large-sample
  (Hedges & Olkin) standard error SE = sqrt((n1 + n2) / (n1 n2) + d^2 / (2 (n1 + n2))).
- When both score sets are (near) constant (each variance <= `constant_tol`), t, df and d are ill defined: they are
  None (printed "-"), the CI collapses to Delta, and P is 0 when the means differ (a deterministic difference) and 1
  when they are equal.
- The average over a set of highlighted pairs is the unweighted mean of their Deltas, with SD (ddof=1), range, and a
  95% CI from the t distribution with k - 1 degrees of freedom over the k per-pair Deltas.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from iail_data.errors import IailError

CONSTANT_TOL = 1e-12


@dataclass(frozen=True)
class PairComparison:
    """IAIL against one baseline on one pair: the row of tables S3-S6."""

    n_iail: int
    n_baseline: int
    mean_iail: float
    mean_baseline: float
    sd_iail: float
    sd_baseline: float
    delta: float
    ci_low: float
    ci_high: float
    t: float | None
    df: float | None
    p: float
    cohens_d: float | None
    d_ci_low: float | None
    d_ci_high: float | None

    @property
    def degenerate(self) -> bool:
        """True when both score sets were (near) constant, so t, df and d are reported as '-'."""
        return self.t is None


@dataclass(frozen=True)
class AverageDifference:
    """The unweighted mean of per-pair Deltas over highlighted pairs, as in "Delta-bar = 1.40, 95% CI (1.01, 1.79)"."""

    n_pairs: int
    mean: float
    ci_low: float
    ci_high: float
    sd: float
    minimum: float
    maximum: float


def _scores(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.size < 2:
        raise IailError(f"{name}: need at least 2 scores for a t-test, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise IailError(f"{name}: scores contain NaN or infinity")
    return arr


def cohens_d(iail: np.ndarray, baseline: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Cohen's d with the average-variance denominator and its large-sample CI: (d, low, high)."""
    n1, n2 = iail.size, baseline.size
    v1, v2 = iail.var(ddof=1), baseline.var(ddof=1)
    d = float((iail.mean() - baseline.mean()) / math.sqrt((v1 + v2) / 2.0))
    se = math.sqrt((n1 + n2) / (n1 * n2) + d * d / (2.0 * (n1 + n2)))
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    return d, d - z * se, d + z * se


def compare_scores(
    iail: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    confidence: float = 0.95,
    constant_tol: float = CONSTANT_TOL,
) -> PairComparison:
    """Welch's unequal-variance t-test of IAIL's scores against a baseline's on one pair (see the module docstring)."""
    a, b = _scores(iail, "IAIL scores"), _scores(baseline, "baseline scores")
    va, vb = float(a.var(ddof=1)), float(b.var(ddof=1))
    delta = float(a.mean() - b.mean())
    common = dict(
        n_iail=a.size,
        n_baseline=b.size,
        mean_iail=float(a.mean()),
        mean_baseline=float(b.mean()),
        sd_iail=math.sqrt(va),
        sd_baseline=math.sqrt(vb),
        delta=delta,
    )
    if va <= constant_tol and vb <= constant_tol:
        p = 1.0 if abs(delta) <= math.sqrt(constant_tol) else 0.0
        return PairComparison(
            **common, ci_low=delta, ci_high=delta, t=None, df=None, p=p, cohens_d=None, d_ci_low=None, d_ci_high=None
        )
    # scipy's Welch test gives t, df, P and the CI of the mean difference; we do not re-derive them.
    with warnings.catch_warnings():
        # One constant side (e.g. all 1500 runs scored 1) is a valid Welch test; scipy warns about its moments anyway.
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        result = stats.ttest_ind(a, b, equal_var=False)
    ci = result.confidence_interval(confidence_level=confidence)
    d, d_low, d_high = cohens_d(a, b, confidence)
    return PairComparison(
        **common,
        ci_low=float(ci.low),
        ci_high=float(ci.high),
        t=float(result.statistic),
        df=float(result.df),
        p=float(result.pvalue),
        cohens_d=d,
        d_ci_low=d_low,
        d_ci_high=d_high,
    )


def average_difference(
    deltas: Sequence[float] | Sequence[PairComparison], confidence: float = 0.95
) -> AverageDifference:
    """The unweighted average of per-pair Deltas with its t-based CI, SD (ddof=1) and range."""
    values = np.asarray([x.delta if isinstance(x, PairComparison) else float(x) for x in deltas], dtype=np.float64)
    if values.size < 2:
        raise IailError(f"average difference: need at least 2 pairs, got {values.size}")
    mean, sd = float(values.mean()), float(values.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, values.size - 1)) * sd / math.sqrt(values.size)
    return AverageDifference(
        n_pairs=int(values.size),
        mean=mean,
        ci_low=mean - half,
        ci_high=mean + half,
        sd=sd,
        minimum=float(values.min()),
        maximum=float(values.max()),
    )


def format_number(value: float | None, decimals: int = 3) -> str:
    """Three decimals as in the paper's tables; '-' for an ill-defined value."""
    return "-" if value is None else f"{value:.{decimals}f}"


def format_p(p: float) -> str:
    """P with three decimals, '<0.001' below that, as the paper prints it."""
    return "<0.001" if p < 0.001 else f"{p:.3f}"
