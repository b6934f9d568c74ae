"""The pre-registered tests of two arms' per-seed values (docs/preregistration.md).

A comparison's evidence is :func:`compare`: the two-sided Welch t-test with its t-interval
of the difference, the exact permutation test beside it, each arm's mean with its t-interval
and percentile-bootstrap interval, and the exact Mann-Whitney U test as a secondary measure.
:func:`holm` corrects a family of comparisons' p-values together. The t distribution and the
mid-ranks come from SciPy (the ``sweeps`` extra, with the aggregation). Both exact tests
enumerate every split of the pooled values (in halves, so that 15 seeds per arm, about 1.6e8
splits, take well under a second): the permutation test of the values' means
(:func:`exact_permutation_test`), and the same test of their mid-ranks, which is the exact
Mann-Whitney test also where values tie (:func:`mann_whitney_exact`). SciPy's own
``mannwhitneyu`` is not used: its ``method="auto"`` is asymptotic wherever the pooled values
tie, and its ``"exact"`` assumes there are no ties.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Comparison",
    "Interval",
    "bootstrap_interval",
    "compare",
    "exact_permutation_test",
    "holm",
    "mann_whitney_exact",
    "noninferiority_test",
    "t_interval",
    "welch_test",
]


@dataclass(frozen=True)
class Interval:
    """A 95 % (or other) interval around an estimate."""

    estimate: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.estimate:.2f} [{self.low:.2f}, {self.high:.2f}]"


@dataclass(frozen=True)
class Comparison:
    """Arm ``a`` against arm ``b`` (the difference is ``mean(a) - mean(b)``).

    Attributes:
        n_a, n_b (int): the seeds per arm.
        mean_a, mean_b (Interval): each arm's mean with its t-interval (n - 1 degrees of freedom).
        bootstrap_a, bootstrap_b (Interval): each arm's mean with its percentile-bootstrap interval.
        difference (Interval): the difference with its Welch t-interval.
        difference_bootstrap (Interval): the difference with its percentile-bootstrap interval
            (resampled within each arm).
        t, df, p_welch (float): the Welch t statistic, its Welch-Satterthwaite degrees of
            freedom and its two-sided p-value.
        p_permutation (float): the exact two-sided permutation test's p-value.
        p_mann_whitney (float): the exact two-sided Mann-Whitney U test's p-value, ties
            included (:func:`mann_whitney_exact`).
    """

    n_a: int
    n_b: int
    mean_a: Interval
    mean_b: Interval
    bootstrap_a: Interval
    bootstrap_b: Interval
    difference: Interval
    difference_bootstrap: Interval
    t: float
    df: float
    p_welch: float
    p_permutation: float
    p_mann_whitney: float


def _values(values: Sequence[float], name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1 or array.size < 2:
        raise ValueError(f"{name}: expected at least two per-seed values in a flat sequence, got {values!r}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name}: every per-seed value must be finite, got {values!r}")
    return array


def t_interval(values: Sequence[float], confidence: float = 0.95) -> Interval:
    """The mean with its t-interval (``n - 1`` degrees of freedom).

    Examples:
        >>> print(t_interval([1.0, 2.0, 3.0, 4.0]))
        2.50 [0.45, 4.55]
    """
    from scipy import stats

    x = _values(values, "values")
    mean, sem = float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1)) * sem
    return Interval(mean, mean - half, mean + half)


def welch_test(
    a: Sequence[float], b: Sequence[float], confidence: float = 0.95
) -> tuple[float, float, float, Interval]:
    """The two-sided Welch t-test of ``mean(a) - mean(b)``: ``(t, df, p, difference with its t-interval)``.

    Examples:
        >>> t, df, p, difference = welch_test([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0])
        >>> round(t, 3), round(df, 2), round(p, 4), str(difference)
        (-1.732, 4.41, 0.1516, '-2.50 [-6.36, 1.36]')
    """
    from scipy import stats

    x, y = _values(a, "a"), _values(b, "b")
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    difference, se = float(x.mean() - y.mean()), math.sqrt(va + vb)
    if se == 0:
        raise ValueError("welch_test: both arms have zero variance; the t statistic is undefined")
    df = float((va + vb) ** 2 / (va**2 / (x.size - 1) + vb**2 / (y.size - 1)))
    t = difference / se
    p = float(2 * stats.t.sf(abs(t), df))
    half = float(stats.t.ppf(0.5 + confidence / 2, df)) * se
    return t, df, p, Interval(difference, difference - half, difference + half)


def _subset_sums(values: np.ndarray) -> list[np.ndarray]:
    """``sums[k]``: the sums of every ``k``-subset of ``values``, sorted."""
    sums = [np.zeros(1)]
    for k in range(1, values.size + 1):
        combos = np.array(list(itertools.combinations(range(values.size), k)), dtype=np.int64)
        sums.append(np.sort(values[combos].sum(axis=1)))
    return sums


def exact_permutation_test(a: Sequence[float], b: Sequence[float], rtol: float = 1e-9) -> float:
    """The exact two-sided permutation test of the difference of the means.

    Every split of the pooled values into groups of the arms' sizes is enumerated; the
    p-value is the share of splits whose ``|mean(first) - mean(second)|`` is at least the
    observed one (within ``rtol`` of it, relative, counting as equal). The enumeration meets
    in the middle: the pooled values are cut in two halves, and each half's subset sums,
    sorted per size, are matched by binary search, so that ``2 * 2**(n/2)`` sums stand for the
    ``C(n, n_a)`` splits.

    Args:
        a, b (sequence of float): the two arms' per-seed values.
        rtol (float): the relative tolerance within which a split's difference counts as equal
            to the observed one (float sums of the same values in another order).

    Examples:
        >>> exact_permutation_test([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])  # 2 of the 20 splits are as extreme
        0.1
    """
    x, y = _values(a, "a"), _values(b, "b")
    pooled, n_a, n_b = np.concatenate([x, y]), x.size, y.size
    observed = abs(float(x.mean() - y.mean()))
    if observed == 0:
        return 1.0
    total, scale = float(pooled.sum()), 1 / n_a + 1 / n_b
    # difference(S) = sum(S) * (1/n_a + 1/n_b) - total / n_b, increasing in sum(S): extreme sums past these
    threshold = observed * (1 - rtol)
    high, low = (threshold + total / n_b) / scale, (-threshold + total / n_b) / scale
    left, right = pooled[: pooled.size // 2], pooled[pooled.size // 2 :]
    left_sums, right_sums = _subset_sums(left), _subset_sums(right)
    extreme = 0
    for k in range(max(0, n_a - right.size), min(n_a, left.size) + 1):
        ours, theirs = left_sums[k], right_sums[n_a - k]
        extreme += int((theirs.size - np.searchsorted(theirs, high - ours, side="left")).sum())
        extreme += int(np.searchsorted(theirs, low - ours, side="right").sum())
    return extreme / math.comb(pooled.size, n_a)


def mann_whitney_exact(a: Sequence[float], b: Sequence[float]) -> float:
    """The exact two-sided Mann-Whitney U test, ties included: the exact permutation test
    (:func:`exact_permutation_test`) of the pooled values' mid-ranks.

    The pooled values are ranked, tied values sharing the mean of their ranks (mid-ranks).
    ``U = R_a - n_a (n_a + 1) / 2`` (``R_a`` the first arm's rank sum) and the difference of the
    arms' mean ranks are both linear in ``R_a``, so the share of splits whose mean ranks differ at
    least as much as observed is the share whose ``|U - n_a n_b / 2|`` is at least the observed
    one: the exact distribution of U under every split, with the ties as they are, not the normal
    approximation that SciPy's ``mannwhitneyu`` uses wherever values tie.

    Args:
        a, b (sequence of float): the two arms' per-seed values.

    Examples:
        Mid-ranks of 1, 2, 2, 2, 3, 3 are 1, 3, 3, 3, 5.5, 5.5; the first arm's rank sum is 7 of an
        expected 10.5, and 6 of the 20 splits (rank sums 7 or 14) lie as far from it:

        >>> mann_whitney_exact([1.0, 2.0, 2.0], [2.0, 3.0, 3.0])
        0.3
    """
    from scipy import stats

    x, y = _values(a, "a"), _values(b, "b")
    ranks = stats.rankdata(np.concatenate([x, y]), method="average")
    return exact_permutation_test(ranks[: x.size], ranks[x.size :])


def bootstrap_interval(values: Sequence[float], others: Sequence[float] | None = None, *, resamples: int = 10_000,
                       seed: int = 0, confidence: float = 0.95) -> Interval:  # fmt: skip
    """The mean (or, with ``others``, ``mean(values) - mean(others)``) with its percentile-bootstrap interval.

    Each arm is resampled with replacement within itself, ``resamples`` times, from
    ``numpy.random.default_rng(seed)``.

    Examples:
        >>> print(bootstrap_interval([1.0, 2.0, 3.0, 4.0]))
        2.50 [1.50, 3.50]
    """
    rng = np.random.default_rng(seed)
    x = _values(values, "values")
    means = x[rng.integers(0, x.size, (resamples, x.size))].mean(axis=1)
    estimate = float(x.mean())
    if others is not None:
        y = _values(others, "others")
        means = means - y[rng.integers(0, y.size, (resamples, y.size))].mean(axis=1)
        estimate -= float(y.mean())
    low, high = np.quantile(means, [0.5 - confidence / 2, 0.5 + confidence / 2])
    return Interval(estimate, float(low), float(high))


def noninferiority_test(a: Sequence[float], b: Sequence[float], margin: float) -> tuple[float, float, float]:
    """The one-sided Welch t-test of "``a`` is not worse than ``b`` by more than ``margin``":
    H0 ``mean(a) - mean(b) <= -margin`` against H1 ``mean(a) - mean(b) > -margin``. Returns
    ``(t, df, p)``, ``t`` being ``(mean(a) - mean(b) + margin) / se`` with Welch's standard error
    and degrees of freedom (those of :func:`welch_test`).

    Args:
        a, b (sequence of float): the per-seed values of the arm tested and of the reference.
        margin (float): the largest shortfall of ``a`` still counted as "not worse" (> 0, in the
            values' units).

    Examples:
        >>> t, df, p = noninferiority_test([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0], margin=3.0)
        >>> round(t, 3), round(df, 2), round(p, 4)
        (0.346, 4.41, 0.3725)
    """
    from scipy import stats

    if not (math.isfinite(margin) and margin > 0):
        raise ValueError(f"noninferiority_test: margin must be a finite number > 0, got {margin!r}")
    x, y = _values(a, "a"), _values(b, "b")
    t, df, _, _ = welch_test(x + margin, y)
    return t, df, float(stats.t.sf(t, df))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given.

    Examples:
        >>> holm([0.01, 0.04, 0.03])
        [0.03, 0.06, 0.06]
    """
    p = [float(value) for value in p_values]
    if any(not 0 <= value <= 1 for value in p):
        raise ValueError(f"holm: p-values must lie in [0, 1], got {p}")
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted, running = [0.0] * len(p), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def compare(a: Sequence[float], b: Sequence[float]) -> Comparison:
    """Every figure the results page gives for arm ``a`` against arm ``b`` (docs/preregistration.md).

    Examples:
        >>> result = compare([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0])
        >>> round(result.p_welch, 4), result.p_permutation, round(result.p_mann_whitney, 4), str(result.mean_b)
        (0.1516, 0.2, 0.2286, '5.00 [0.89, 9.11]')
    """
    t, df, p, difference = welch_test(a, b)
    return Comparison(
        n_a=len(a),
        n_b=len(b),
        mean_a=t_interval(a),
        mean_b=t_interval(b),
        bootstrap_a=bootstrap_interval(a),
        bootstrap_b=bootstrap_interval(b),
        difference=difference,
        difference_bootstrap=bootstrap_interval(a, b),
        t=t,
        df=df,
        p_welch=p,
        p_permutation=exact_permutation_test(a, b),
        p_mann_whitney=mann_whitney_exact(a, b),
    )
