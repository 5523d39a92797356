"""The statistics of seeded ablation grids against hand-computable cases: the hierarchical bootstrap
(one seed is the trial bootstrap, agreeing seeds pool, disagreeing seeds widen it), the exact
sign-flip test (McNemar's exact test with one seed each, brute-force enumeration otherwise) and the
minimum detectable effect (Fleiss' textbook sample size)."""

from __future__ import annotations

import itertools
import math

import pytest

from gdbench.report.stats import (
    fisher_exact,
    hierarchical_bootstrap_mean,
    mcnemar_exact,
    minimum_detectable_effect,
    sign_flip_exact,
    stratified_bootstrap_mean,
    two_proportion_power,
    wilson_interval,
)


def binomial_quantile(n: int, p: float, q: float) -> float:
    """The smallest k / n with P(X <= k) >= q for X ~ Binomial(n, p)."""
    total = 0.0
    for k in range(n + 1):
        total += math.comb(n, k) * p**k * (1 - p) ** (n - k)
        if total >= q:
            return k / n
    return 1.0


# ----------------------------------------------------------------------------- hierarchical bootstrap


def test_one_seed_one_task_is_the_binomial_percentile_interval() -> None:
    # one seed, one task of 100 trials with 50 successes: the replicates are Binomial(100, 0.5) / 100,
    # whose 2.5% and 97.5% quantiles are 0.40 and 0.60
    lo, hi = hierarchical_bootstrap_mean([[(50, 100)]], n_boot=20000)
    assert (binomial_quantile(100, 0.5, 0.025), binomial_quantile(100, 0.5, 0.975)) == (0.40, 0.60)
    assert lo == pytest.approx(0.40, abs=0.011) and hi == pytest.approx(0.60, abs=0.011)


def test_one_seed_is_the_stratified_trial_bootstrap() -> None:
    tasks = [(45, 50), (30, 50), (10, 50)]
    one = hierarchical_bootstrap_mean([tasks], n_boot=20000, seed=1)
    plain = stratified_bootstrap_mean(tasks, n_boot=20000, seed=2)
    assert one == pytest.approx(plain, abs=0.008)


def test_seeds_that_agree_give_the_interval_of_their_trials_pooled() -> None:
    # four seeds with the same 50/100: only trials vary, 400 of them; the interval is that of 200/400
    lo, hi = hierarchical_bootstrap_mean([[(50, 100)]] * 4, n_boot=20000)
    wlo, whi = wilson_interval(200, 400)
    assert lo == pytest.approx(wlo, abs=0.006) and hi == pytest.approx(whi, abs=0.006)
    one = hierarchical_bootstrap_mean([[(50, 100)]], n_boot=20000)
    assert (hi - lo) < 0.6 * (one[1] - one[0])  # half the width of one seed's (1 / sqrt(4))


def test_seeds_that_disagree_widen_the_interval() -> None:
    # two seeds at 10% and 90%: a replicate draws both seeds equal a quarter of the time each, so the
    # interval reaches out to nearly each seed's own rate, far wider than the pooled trials' interval
    lo, hi = hierarchical_bootstrap_mean([[(10, 100)], [(90, 100)]], n_boot=20000)
    assert lo < 0.15 and hi > 0.85
    pooled = wilson_interval(100, 200)
    assert hi - lo > 5 * (pooled[1] - pooled[0])


def test_weights_make_the_mean_of_suite_means() -> None:
    # suite a has 2 tasks, suite b 1: the seed's rate is (mean(a) + mean(b)) / 2, weights 1/4, 1/4, 1/2
    seeds = [[(10, 10), (10, 10), (0, 10)]]
    lo, hi = hierarchical_bootstrap_mean(seeds, weights=[0.25, 0.25, 0.5])
    assert lo == hi == 0.5  # no trial varies (all or nothing in every task)
    lo, hi = hierarchical_bootstrap_mean(seeds)
    assert lo == hi == pytest.approx(2 / 3)


def test_the_bootstrap_is_deterministic_and_checks_its_input() -> None:
    seeds = [[(3, 10), (7, 10)], [(5, 10), (9, 10)]]
    assert hierarchical_bootstrap_mean(seeds, seed=7) == hierarchical_bootstrap_mean(seeds, seed=7)
    assert hierarchical_bootstrap_mean([]) == (0.0, 1.0)
    with pytest.raises(ValueError, match="same, non-empty strata"):
        hierarchical_bootstrap_mean([[(1, 2)], [(1, 2), (1, 2)]])
    with pytest.raises(ValueError, match="0 <= successes <= trials"):
        hierarchical_bootstrap_mean([[(3, 2)]])


# ----------------------------------------------------------------------------- sign-flip test


@pytest.mark.parametrize("b, c", [(0, 6), (3, 10), (7, 7), (0, 0), (1, 25), (40, 60)])
def test_with_one_seed_each_the_sign_flip_test_is_exact_mcnemar(b: int, c: int) -> None:
    diffs = [-1] * b + [1] * c + [0] * 17  # concordant scenes differ by 0
    assert sign_flip_exact(diffs) == pytest.approx(mcnemar_exact(b, c), rel=1e-12, abs=1e-15)


def test_known_sign_flip_values() -> None:
    assert sign_flip_exact([1] * 6) == pytest.approx(2 / 64)  # all six flips one way: 2 of 64 assignments
    assert sign_flip_exact([]) == 1.0 and sign_flip_exact([0, 0]) == 1.0


@pytest.mark.parametrize("diffs", [[1, 2, -1, 2, 2, 1], [4, -2, 2, 2, 0, 4, 4, -4, 2], [3, 1, 1, -1]])
def test_sign_flip_against_enumerating_every_assignment(diffs: list[int]) -> None:
    mags = [abs(d) for d in diffs]
    t = abs(sum(diffs))
    hits = sum(abs(sum(s * m for s, m in zip(signs, mags, strict=True))) >= t
               for signs in itertools.product((1, -1), repeat=len(mags)))
    assert sign_flip_exact(diffs) == pytest.approx(hits / 2 ** len(mags), rel=1e-12)


# ----------------------------------------------------------------------------- minimum detectable effect


def test_mde_matches_fleiss_textbook_sample_size() -> None:
    # Fleiss, Levin and Paik (2003), eq. 4.14 without continuity correction: 50% vs 60% at two-sided
    # alpha 0.05 and power 0.8 needs 387.3 per group; 388 per group detect 10 points
    assert two_proportion_power(388, 388, 0.5, 0.6) == pytest.approx(0.8, abs=0.002)
    assert minimum_detectable_effect(388, 388, 0.5) == pytest.approx(0.10, abs=0.001)
    # 4 x the trials: half the effect (nearly; the variance changes with the rate)
    assert minimum_detectable_effect(4 * 388, 4 * 388, 0.5) == pytest.approx(0.05, abs=0.002)


def test_mde_near_the_ceiling_and_with_few_trials() -> None:
    # at a 98% base, 1,900 trials per arm detect about 1 point (the figure)
    assert minimum_detectable_effect(1900, 1900, 0.98) == pytest.approx(0.011, abs=0.001)
    assert minimum_detectable_effect(10, 10, 0.95) is None  # not even 100% would be detected
    with pytest.raises(ValueError, match="base_rate"):
        minimum_detectable_effect(10, 10, 1.5)


def test_fisher_exact_matches_known_tables():
    # SciPy's fisher_exact on [[8, 2], [1, 5]], [[3, 1], [1, 3]] and [[5, 0], [0, 5]]
    assert fisher_exact(8, 10, 1, 6) == pytest.approx(0.0349650349650)
    assert fisher_exact(3, 4, 1, 4) == pytest.approx(0.4857142857142)
    assert fisher_exact(5, 5, 0, 5) == pytest.approx(1 / 126)
    assert fisher_exact(0, 5, 0, 5) == 1.0
    # symmetric in the two runs, and the p-value of equal rates is 1
    assert fisher_exact(1, 6, 8, 10) == pytest.approx(fisher_exact(8, 10, 1, 6))
    assert fisher_exact(7, 20, 7, 20) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="0..trials"):
        fisher_exact(6, 5, 0, 5)
