"""Robust aggregate statistics for RL results: interquartile mean and stratified-bootstrap CIs.

The definitions follow Agarwal et al. (2021), "Deep RL at the edge of the statistical
precipice" (the `rliable` library), implemented with numpy alone:

- IQM: the mean of the scores left after dropping `floor(n / 4)` of the lowest and as many of
  the highest (scipy's `trim_mean(x, 0.25)`); with fewer than 4 scores it is the plain mean.
- Stratified bootstrap: each replicate resamples the runs (seeds) with replacement within
  every stratum (task) separately, keeping each stratum's size; the 95 % interval is the
  2.5th and 97.5th percentile of the statistic over the replicates (percentile method).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence

import numpy as np

Scores = Sequence[Sequence[float]]  # one sequence of run scores per stratum (task)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and population standard deviation (0 for a single value), as the paper's tables."""
    return statistics.fmean(values), statistics.pstdev(values) if len(values) > 1 else 0.0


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
