"""Statistics for success rates: Wilson intervals, paired differences, the exact McNemar test.

- :func:`wilson_interval`: the Wilson score interval of ``k`` successes in ``n`` trials.
- :func:`paired_difference`: for two policies run on the same trials, the difference of success
  rates ``B - A`` with Newcombe's (1998, method 10) interval for paired proportions, built from
  the two Wilson intervals and the phi correlation of the paired outcomes.
- :func:`mcnemar_exact`: the exact (binomial) two-sided McNemar test on the discordant trials
  (A succeeded and B failed: ``b``; A failed and B succeeded: ``c``).
- :func:`holm`: Holm's (1979) step-down adjustment of a family of p-values.
- :func:`stratified_bootstrap_mean`: a percentile bootstrap interval for the mean of per-task rates,
  resampling trials within each task (seeded: the same interval on every machine).
- :func:`hierarchical_bootstrap_mean`: the same for the mean over training seeds, resampling the seeds
  and then the trials within each drawn seed (ablation grids with ``seeds``).
- :func:`sign_flip_exact`: the exact two-sided paired permutation (sign-flip) test of integer paired
  differences; with 0/1 outcomes of one run per side it is the exact McNemar test.
- :func:`minimum_detectable_effect`: the smallest increase over a base rate that a two-sided test at
  ``alpha`` detects with the given power on the given trials (normal approximation, Fleiss).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for ``k`` successes in ``n`` trials (95 % by default); ``n=0`` -> (0, 1)."""
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, center - half)
    hi = 1.0 if k == n else min(1.0, center + half)
    return (lo, hi)


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value: ``2 * P(X <= min(b, c))`` for ``X ~ Binomial(b + c, 1/2)``,
    capped at 1 (1.0 when there are no discordant trials)."""
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0, got b={b}, c={c}")
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1))
    return min(1.0, 2.0 * tail / 2.0**n)


def fisher_exact(k_a: int, n_a: int, k_b: int, n_b: int) -> float:
    """Two-sided Fisher exact p-value for two success rates measured on different trials (``k_a`` of ``n_a``
    against ``k_b`` of ``n_b``): the probability, with the margins fixed, of every table no more likely than
    the one observed (relative tolerance 1e-7, as SciPy's ``fisher_exact``). For unpaired runs; paired runs
    use :func:`mcnemar_exact`."""
    if not (0 <= k_a <= n_a and 0 <= k_b <= n_b):
        raise ValueError(f"success counts must lie in 0..trials, got {k_a}/{n_a} and {k_b}/{n_b}")
    successes, total = k_a + k_b, n_a + n_b
    if total == 0:
        return 1.0
    denom = math.comb(total, successes)

    def prob(x: int) -> float:
        return math.comb(n_a, x) * math.comb(n_b, successes - x) / denom

    observed = prob(k_a)
    lo, hi = max(0, successes - n_b), min(n_a, successes)
    return min(1.0, sum(q for q in map(prob, range(lo, hi + 1)) if q <= observed * (1 + 1e-7)))


@dataclass(frozen=True)
class Paired:
    """Paired outcomes of runs A and B on the same ``n`` trials."""

    both: int  # a: both succeeded
    only_a: int  # b: A succeeded, B failed
    only_b: int  # c: A failed, B succeeded
    neither: int  # d

    @property
    def n(self) -> int:
        return self.both + self.only_a + self.only_b + self.neither

    @property
    def rate_a(self) -> float:
        return (self.both + self.only_a) / self.n if self.n else 0.0

    @property
    def rate_b(self) -> float:
        return (self.both + self.only_b) / self.n if self.n else 0.0

    @property
    def difference(self) -> float:
        """``rate_b - rate_a``."""
        return (self.only_b - self.only_a) / self.n if self.n else 0.0

    @property
    def ci(self) -> tuple[float, float]:
        return paired_difference(self.both, self.only_a, self.only_b, self.neither)

    @property
    def p_value(self) -> float:
        return mcnemar_exact(self.only_a, self.only_b)

    def __add__(self, other: Paired) -> Paired:
        return Paired(self.both + other.both, self.only_a + other.only_a, self.only_b + other.only_b,
                      self.neither + other.neither)


def paired_difference(a: int, b: int, c: int, d: int, z: float = Z95) -> tuple[float, float]:
    """Newcombe's interval (method 10) for ``rate_B - rate_A`` from the paired 2x2 counts
    (``a`` both succeed, ``b`` only A, ``c`` only B, ``d`` neither); ``n = 0`` -> (-1, 1)."""
    n = a + b + c + d
    if min(a, b, c, d) < 0:
        raise ValueError(f"counts must be >= 0, got {a, b, c, d}")
    if n == 0:
        return (-1.0, 1.0)
    pa, pb = (a + b) / n, (a + c) / n
    la, ua = wilson_interval(a + b, n, z)
    lb, ub = wilson_interval(a + c, n, z)
    denom = (a + b) * (c + d) * (a + c) * (b + d)
    phi = (a * d - b * c) / math.sqrt(denom) if denom else 0.0
    theta = pb - pa
    lower = theta - math.sqrt(max(0.0, (pb - lb) ** 2 - 2 * phi * (pb - lb) * (ua - pa) + (ua - pa) ** 2))
    upper = theta + math.sqrt(max(0.0, (ub - pb) ** 2 - 2 * phi * (ub - pb) * (pa - la) + (pa - la) ** 2))
    return (max(-1.0, lower), min(1.0, upper))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given: with the ``m`` p-values sorted
    ascending, ``p_(i)`` becomes ``max_{j <= i} min(1, (m - j + 1) p_(j))`` (``j`` from 1). Rejecting
    where the adjusted value is below ``alpha`` keeps the family-wise error rate at ``alpha``."""
    if any(not 0.0 <= p <= 1.0 for p in p_values):
        raise ValueError(f"p-values must lie in [0, 1], got {list(p_values)}")
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        out[i] = running
    return out


def stratified_bootstrap_mean(counts: Sequence[tuple[int, int]], n_boot: int = 2000, seed: int = 0,
                              level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval for the mean over tasks of the task success rates.

    ``counts`` holds each task's ``(successes, trials)``. Each replicate resamples every task's trials
    with replacement (for 0/1 outcomes: a Binomial(trials, successes / trials) draw), takes each task's
    rate and averages them; the interval is the replicates' ``(1 - level) / 2`` and ``(1 + level) / 2``
    quantiles. Seeded (``numpy`` PCG64 from ``seed``): the same counts give the same interval anywhere.
    No tasks -> ``(0, 1)``."""
    import numpy as np

    if any(n <= 0 or not 0 <= k <= n for k, n in counts):
        raise ValueError(f"need 0 <= successes <= trials and trials > 0 per task, got {list(counts)}")
    if not counts:
        return (0.0, 1.0)
    k = np.array([c[0] for c in counts], dtype=np.int64)
    n = np.array([c[1] for c in counts], dtype=np.int64)
    rng = np.random.Generator(np.random.PCG64(seed))
    draws = rng.binomial(n, k / n, size=(n_boot, len(counts))) / n
    means = draws.mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def hierarchical_bootstrap_mean(seeds: Sequence[Sequence[tuple[int, int]]], weights: Sequence[float] | None = None,
                                n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Two-stage percentile bootstrap interval for a mean over training seeds of (weighted) stratum rates.

    ``seeds`` holds, per training seed, each stratum's ``(successes, trials)`` (a stratum: one task of
    one suite; every seed has the same strata in the same order). A seed's rate is the weighted mean
    of its stratum rates (``weights``, default equal; they are normalised), the estimate the mean of
    the seed rates. Each replicate (Davison and Hinkley 1997, section 3.8: resample the clusters, then
    within each cluster)

    1. draws as many seeds as there are, with replacement, from the seeds (the variation between
       training runs);
    2. for each drawn seed (a seed drawn twice is resampled twice, independently) resamples the trials
       of each stratum with replacement: for 0/1 outcomes a Binomial(trials, successes / trials) draw
       (the variation between evaluation trials);
    3. averages the drawn seeds' rates.

    The interval is the replicates' ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles. With one
    seed it is :func:`stratified_bootstrap_mean`'s interval (the same distribution, other draws); with
    seeds that agree exactly only the trials vary, and it is the interval of all their trials pooled;
    the more the seeds disagree, the wider it is. With few seeds the first stage sees only a few
    distinct draws and tends to be too narrow (its spread is ``(S - 1) / S`` of the seeds' variance):
    two seeds show how far apart two training runs land, not a calibrated interval over all of them.
    A stratum with no (or only) successes in every seed adds no width: the bootstrap does not see
    variation it never observed. Seeded (``numpy`` PCG64 from ``seed``): the same outcomes give the same
    interval on every machine. No seeds -> ``(0, 1)``."""
    import numpy as np

    if not seeds:
        return (0.0, 1.0)
    shape = {len(s) for s in seeds}
    if len(shape) != 1 or not seeds[0]:
        raise ValueError(f"every seed needs the same, non-empty strata; got {[len(s) for s in seeds]} per seed")
    if any(n <= 0 or not 0 <= k <= n for s in seeds for k, n in s):
        raise ValueError(f"need 0 <= successes <= trials and trials > 0 per stratum, got {[list(s) for s in seeds]}")
    k = np.array([[c[0] for c in s] for s in seeds], dtype=np.int64)  # (seeds, strata)
    n = np.array([[c[1] for c in s] for s in seeds], dtype=np.int64)
    w = np.full(k.shape[1], 1.0) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (k.shape[1],) or (w < 0).any() or w.sum() <= 0:
        raise ValueError(f"need one non-negative weight per stratum, got {weights}")
    w = w / w.sum()
    rng = np.random.Generator(np.random.PCG64(seed))
    drawn = rng.integers(0, len(seeds), size=(n_boot, len(seeds)))  # stage 1: seeds, with replacement
    nn = n[drawn]  # (replicates, drawn seeds, strata)
    rates = rng.binomial(nn, k[drawn] / nn) / nn  # stage 2: trials within each drawn seed and stratum
    means = (rates @ w).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def sign_flip_exact(differences: Sequence[int]) -> float:
    """Exact two-sided p-value of the paired sign-flip (permutation) test of integer differences.

    Under the null hypothesis each pair's two sides are exchangeable, so each difference ``d_i`` is as
    likely ``-d_i``: the statistic ``T = sum d_i`` is compared with its distribution over all ``2^n``
    sign assignments, computed exactly (the convolution of each magnitude's Binomial(count, 1/2)
    distribution), and ``p = P(|T| >= |t|)``. Zero differences carry no information (their flips
    change nothing). With 0/1 outcomes of one run per side the differences are -1, 0, 1 and this is
    :func:`mcnemar_exact` (``p = 2 P(X <= min(b, c))`` for the discordant counts). No non-zero
    difference -> 1.0."""
    import numpy as np

    mags = Counter(abs(int(d)) for d in differences if d)
    if not mags:
        return 1.0
    dist = np.ones(1)  # dist[j] = P(T = j - offset), offset the largest |T| so far
    offset = 0
    for m, c in sorted(mags.items()):
        # m * (2X - c) for X ~ Binomial(c, 1/2): support -m*c .. m*c in steps of 2m
        part = np.zeros(2 * m * c + 1)
        log_half = c * math.log(2.0)
        for x in range(c + 1):
            part[2 * m * x] = math.exp(math.lgamma(c + 1) - math.lgamma(x + 1) - math.lgamma(c - x + 1) - log_half)
        dist = np.convolve(dist, part)
        offset += m * c
    t = abs(sum(int(d) for d in differences))
    values = np.abs(np.arange(len(dist)) - offset)
    return float(min(1.0, dist[values >= t].sum()))


def normal_quantile(p: float) -> float:
    """The standard normal quantile (``normal_quantile(0.975) = 1.95996...``)."""
    return NormalDist().inv_cdf(p)


def two_proportion_power(n_a: float, n_b: float, p_a: float, p_b: float, alpha: float = 0.05) -> float:
    """Power of the two-sided test of equal rates at level ``alpha`` with ``n_a`` and ``n_b`` trials when
    the true rates are ``p_a`` and ``p_b`` (normal approximation without continuity correction, the
    pooled variance under the null: Fleiss, Levin and Paik 2003, section 4.2; the far tail ignored)."""
    if n_a <= 0 or n_b <= 0:
        return 0.0
    delta = abs(p_b - p_a)
    pbar = (n_a * p_a + n_b * p_b) / (n_a + n_b)
    null_sd = math.sqrt(pbar * (1 - pbar) * (1 / n_a + 1 / n_b))
    alt_sd = math.sqrt(p_a * (1 - p_a) / n_a + p_b * (1 - p_b) / n_b)
    if alt_sd == 0:
        return 1.0 if delta > normal_quantile(1 - alpha / 2) * null_sd else 0.0
    return NormalDist().cdf((delta - normal_quantile(1 - alpha / 2) * null_sd) / alt_sd)


def minimum_detectable_effect(n_base: float, n_variant: float, base_rate: float, alpha: float = 0.05,
                              power: float = 0.8) -> float | None:
    """The smallest increase ``delta`` over ``base_rate`` that the two-sided test at ``alpha`` detects with
    ``power``, with ``n_base`` and ``n_variant`` trials (:func:`two_proportion_power`, solved by bisection
    to 1e-6); None when not even a variant at 100% would be detected that often.

    It treats the two sides as independent samples: for paired trials whose outcomes agree more often
    than chance (the same scene is easy or hard for both) the paired test needs fewer trials, so this is
    an upper bound on the paired test's MDE. Textbook check: 388 trials per arm detect 50% -> 60%
    (Fleiss' formula without continuity correction gives n = 387.3)."""
    if not 0.0 <= base_rate <= 1.0:
        raise ValueError(f"base_rate must lie in [0, 1], got {base_rate}")
    if two_proportion_power(n_base, n_variant, base_rate, 1.0, alpha) < power:
        return None
    lo, hi = 0.0, 1.0 - base_rate
    while hi - lo > 1e-6:
        mid = (lo + hi) / 2
        if two_proportion_power(n_base, n_variant, base_rate, base_rate + mid, alpha) >= power:
            hi = mid
        else:
            lo = mid
    return hi
