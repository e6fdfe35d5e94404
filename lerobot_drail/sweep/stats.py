"""Robust aggregate statistics for RL results: interquartile mean and stratified-bootstrap CIs.

The definitions follow Agarwal et al. (2021), "Deep RL at the edge of the statistical
precipice" (the `rliable` library), implemented with numpy alone:

- IQM: the mean of the scores left after dropping `floor(n / 4)` of the lowest and as many of
  the highest (scipy's `trim_mean(x, 0.25)`); with fewer than 4 scores it is the plain mean.
- Stratified bootstrap: each replicate resamples the runs (seeds) with replacement within
  every stratum (task) separately, keeping each stratum's size; the 95 % interval is the
  2.5th and 97.5th percentile of the statistic over the replicates (percentile method).

The spread over seeds is the sample standard deviation (ddof=1), none for a single seed. With
fewer than `MIN_BOOTSTRAP_RUNS` runs in a stratum a bootstrap interval says little (3 seeds
have 10 distinct resamples), so `iqm_interval` gives the range of the scores instead, and says so.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

Scores = Sequence[Sequence[float]]  # one sequence of run scores per stratum (task)
MIN_BOOTSTRAP_RUNS = 5  # runs per stratum below which `iqm_interval` is the range
BOOTSTRAP = "bootstrap"
RANGE = "range"


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (ddof=1) of `values`; the std is None for one value."""
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else None


@dataclass(frozen=True)
class Interval:
    """A point estimate with its interval; `method` is `BOOTSTRAP` (a confidence interval) or
    `RANGE` (the smallest and largest score)."""

    point: float
    low: float
    high: float
    method: str


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean of all `values` (flattened)."""
    x = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if x.size == 0:
        raise ValueError("iqm of no values")
    cut = x.size // 4
    return float(x[cut : x.size - cut].mean())


def stratified_bootstrap_ci(
    scores: Scores,
    statistic: Callable[[np.ndarray], float] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point estimate, CI low, CI high) of `statistic` over all scores of all strata."""
    strata = [np.asarray(s, dtype=np.float64).ravel() for s in scores]
    strata = [s for s in strata if s.size]
    if not strata:
        raise ValueError("bootstrap of no scores")
    point = statistic(np.concatenate(strata))
    rng = np.random.default_rng(seed)
    samples = np.empty(reps)
    for r in range(reps):
        samples[r] = statistic(np.concatenate([s[rng.integers(0, s.size, s.size)] for s in strata]))
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(samples, [tail, 100 - tail])
    return point, float(low), float(high)


def iqm_interval(scores: Scores, reps: int = 2000, seed: int = 0, confidence: float = 0.95) -> Interval:
    """The IQM of all scores with its stratified-bootstrap confidence interval where every
    stratum holds at least `MIN_BOOTSTRAP_RUNS` runs, else with the range of the scores."""
    strata = [np.asarray(s, dtype=np.float64).ravel() for s in scores]
    strata = [s for s in strata if s.size]
    if not strata:
        raise ValueError("iqm_interval of no scores")
    if min(s.size for s in strata) >= MIN_BOOTSTRAP_RUNS:
        return Interval(*stratified_bootstrap_ci(strata, iqm, reps, confidence, seed), BOOTSTRAP)
    values = np.concatenate(strata)
    return Interval(iqm(values), float(values.min()), float(values.max()), RANGE)
