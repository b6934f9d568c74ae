"""The pre-registered tests (reproduction.statistics) against SciPy and brute force on known inputs."""

import itertools
import math

import numpy as np
import pytest

stats = pytest.importorskip("scipy.stats")

from reproduction.statistics import (  # noqa: E402
    bootstrap_interval,
    compare,
    exact_permutation_test,
    holm,
    mann_whitney_exact,
    noninferiority_test,
    t_interval,
    welch_test,
)

#: the first campaign's Predator-Prey 3 finals would do as well; these are fixed, unequal, unevenly spread arms
A = [45.0, 31.5, 52.25, 38.0, 29.75, 47.5, 40.0]
B = [27.0, 12.5, 33.25, 30.0, 19.0, 41.5]


def test_welch_matches_scipy_statistic_df_p_and_interval():
    t, df, p, difference = welch_test(A, B)
    reference = stats.ttest_ind(A, B, equal_var=False)
    assert t == pytest.approx(reference.statistic, rel=1e-12)
    assert df == pytest.approx(reference.df, rel=1e-12)
    assert p == pytest.approx(reference.pvalue, rel=1e-10)
    low, high = reference.confidence_interval(0.95)
    assert (difference.estimate, difference.low, difference.high) == pytest.approx(
        (np.mean(A) - np.mean(B), low, high), rel=1e-10
    )


@pytest.mark.parametrize("margin", [0.5, 5.0, 30.0])
def test_the_noninferiority_test_is_scipys_one_sided_welch_test_shifted_by_the_margin(margin):
    t, df, p = noninferiority_test(B, A, margin)
    reference = stats.ttest_ind(np.add(B, margin), A, equal_var=False, alternative="greater")
    assert (t, df, p) == pytest.approx((reference.statistic, reference.df, reference.pvalue), rel=1e-10)
    # B trails A by about 11: not shown within 0.5 or 5, shown within 30
    assert (p < 0.05) == (margin == 30.0)


def test_the_noninferiority_test_refuses_a_margin_that_is_not_positive():
    for margin in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="margin must be a finite number > 0"):
            noninferiority_test(A, B, margin)


def test_the_t_interval_of_a_mean_matches_scipy():
    interval = t_interval(A)
    low, high = stats.t.interval(0.95, len(A) - 1, loc=np.mean(A), scale=stats.sem(A))
    assert (interval.low, interval.high) == pytest.approx((low, high), rel=1e-12)


def _brute_force_two_sided(a, b):
    pooled, n_a = np.array(a + b), len(a)
    observed = abs(np.mean(a) - np.mean(b))
    hits = 0
    for chosen in itertools.combinations(range(len(pooled)), n_a):
        mask = np.zeros(len(pooled), bool)
        mask[list(chosen)] = True
        hits += abs(pooled[mask].mean() - pooled[~mask].mean()) >= observed * (1 - 1e-9)
    return hits / math.comb(len(pooled), n_a)


@pytest.mark.parametrize("a,b", [(A, B), (A[:5], B[:5]), ([1.0, 1.0, 2.0, 3.0], [1.0, 2.0, 2.0, 2.0, 5.0])])
def test_the_exact_permutation_test_counts_every_split(a, b):
    assert exact_permutation_test(a, b) == pytest.approx(_brute_force_two_sided(a, b), abs=1e-15)


@pytest.mark.parametrize("a,b", [(A, B), (A[:4], B[:5]), (B, A)])
def test_the_exact_permutation_test_matches_scipys_exact_test_of_the_absolute_difference(a, b):
    def statistic(x, y):
        return abs(np.mean(x) - np.mean(y))

    reference = stats.permutation_test((a, b), statistic, permutation_type="independent", n_resamples=np.inf,
                                       alternative="greater")  # fmt: skip
    assert exact_permutation_test(a, b) == pytest.approx(reference.pvalue, abs=1e-15)


def test_the_exact_permutation_test_scales_to_fifteen_seeds_per_arm():
    rng = np.random.default_rng(1)
    a, b = rng.normal(40, 10, 15), rng.normal(30, 13, 15)
    p = exact_permutation_test(a, b)
    # against a large Monte-Carlo estimate of the same p (standard error about 0.0016)
    pooled, hits = np.concatenate([a, b]), 0
    for _ in range(20):
        draws = np.argsort(rng.random((5000, 30)), axis=1)
        diff = pooled[draws[:, :15]].mean(axis=1) - pooled[draws[:, 15:]].mean(axis=1)
        hits += int((np.abs(diff) >= abs(a.mean() - b.mean()) * (1 - 1e-9)).sum())
    assert p == pytest.approx(hits / 100_000, abs=0.008)
    assert exact_permutation_test(a, a.copy()) == 1.0


def test_holm_against_hand_computed_adjustments():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 1.0, 0.001]) == pytest.approx([1.0, 1.0, 0.003])  # an unfinished comparison enters at 1
    with pytest.raises(ValueError, match=r"p-values must lie in \[0, 1\]"):
        holm([0.2, 1.5])


def test_bootstrap_intervals_are_percentiles_of_resampled_means():
    interval = bootstrap_interval(A, B, resamples=4000, seed=3)
    rng = np.random.default_rng(3)
    a, b = np.array(A), np.array(B)
    means = a[rng.integers(0, a.size, (4000, a.size))].mean(1) - b[rng.integers(0, b.size, (4000, b.size))].mean(1)
    assert (interval.low, interval.high) == pytest.approx(tuple(np.quantile(means, [0.025, 0.975])))
    assert interval.estimate == pytest.approx(a.mean() - b.mean())


def _brute_force_mann_whitney(a, b):
    """The exact two-sided Mann-Whitney p by enumeration: U counts each pair won by ``a`` as 1 and each tie
    as 1/2, and p is the share of splits of the pooled values whose ``|U - n_a n_b / 2|`` is at least the
    observed one."""
    pooled, n_a, n_b = list(a) + list(b), len(a), len(b)

    def u(first, second):
        return sum((x > y) + 0.5 * (x == y) for x in first for y in second)

    observed = abs(u(a, b) - n_a * n_b / 2)
    hits = 0
    for chosen in itertools.combinations(range(len(pooled)), n_a):
        first = [pooled[i] for i in chosen]
        second = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        hits += abs(u(first, second) - n_a * n_b / 2) >= observed - 1e-9
    return hits / math.comb(len(pooled), n_a)


def test_the_exact_mann_whitney_test_with_ties_by_hand():
    # mid-ranks of 1, 2, 2, 2, 3, 3: 1, 3, 3, 3, 5.5, 5.5; the first arm's rank sum 7 against 10.5 expected;
    # of the 20 splits, {1, 3, 3} (3 ways, sum 7) and {3, 5.5, 5.5} (3 ways, sum 14) are as extreme: 6 / 20
    assert mann_whitney_exact([1.0, 2.0, 2.0], [2.0, 3.0, 3.0]) == pytest.approx(0.3, abs=1e-15)
    # what the page printed before: SciPy's "auto" is asymptotic with ties, its "exact" assumes none
    assert stats.mannwhitneyu([1.0, 2.0, 2.0], [2.0, 3.0, 3.0], alternative="two-sided").pvalue != pytest.approx(0.3)


@pytest.mark.parametrize(
    "a,b",
    [
        ([1.0, 2.0, 2.0, 3.0], [2.0, 3.0, 4.0, 4.0, 5.0]),
        ([10.0, 10.0, 7.5, 12.0, 7.5], [7.5, 3.0, 10.0, 1.0, 3.0]),
        ([5.0, 5.0, 5.0], [5.0, 5.0, 6.0]),
    ],
)
def test_the_exact_mann_whitney_test_with_ties_is_the_enumerated_distribution_of_u(a, b):
    assert mann_whitney_exact(a, b) == pytest.approx(_brute_force_mann_whitney(a, b), abs=1e-12)


def test_the_exact_mann_whitney_test_without_ties_is_scipys_exact_test():
    assert mann_whitney_exact(A, B) == pytest.approx(
        stats.mannwhitneyu(A, B, alternative="two-sided", method="exact").pvalue, abs=1e-12
    )


def test_compare_gathers_every_figure_and_refuses_bad_input():
    result = compare(A, B)
    assert result.p_mann_whitney == mann_whitney_exact(A, B)
    tied = compare([1.0, 2.0, 2.0], [2.0, 3.0, 3.0])
    assert tied.p_mann_whitney == pytest.approx(0.3)  # exact, not SciPy's asymptotic 0.157
    assert result.p_welch == pytest.approx(stats.ttest_ind(A, B, equal_var=False).pvalue)
    assert (result.n_a, result.n_b) == (7, 6)
    with pytest.raises(ValueError, match="a: expected at least two per-seed values"):
        compare([1.0], B)
    with pytest.raises(ValueError, match="b: every per-seed value must be finite"):
        compare(A, [1.0, float("nan")])
