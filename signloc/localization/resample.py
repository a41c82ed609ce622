"""Resampling: effective sample size, low-variance resampling, reciprocal sampling.

The filter resamples when the effective sample size drops under ``resample_ess · N``, or
when the belief explains the current sign much worse than the best states do (its *fit*,
see `ParticleFilter.update_sign`). A share of the new particles is then drawn from the
(node, heading) states that best explain the current sign (reciprocal sampling, after
Prorok et al.), the rest by low-variance resampling of the posterior, so that a wrong early
convergence can recover. The share grows from ``reciprocal_share`` toward
``reciprocal_max_share`` as the fit falls.
"""

from __future__ import annotations

import numpy as np


def effective_sample_size(weight: np.ndarray) -> float:
    """1 / Σ w² of normalized weights (N for uniform weights, 1 for a single particle)."""
    s = float(np.dot(weight, weight))
    return 1.0 / s if s > 0 else 0.0


def low_variance(weight: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of `m` draws by systematic (low-variance) resampling of normalized weights."""
    if m <= 0:
        return np.zeros(0, dtype=np.int64)
    c = np.cumsum(weight)
    c *= m / c[-1]
    # draws u_j = (r + j): particle i is drawn once per integer step its cumsum crosses
    k = np.floor(c - rng.random()).astype(np.int64) + 1
    k = np.clip(k, 0, m)
    k[-1] = m
    counts = np.diff(k, prepend=0)
    return np.repeat(np.arange(weight.shape[0]), np.maximum(counts, 0))


def reciprocal_draw(likelihood: np.ndarray, m: int, relative: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Indices of `m` candidate states drawn ∝ likelihood among those within `relative`
    of the best likelihood (the states that best explain the current sign)."""
    if m <= 0 or likelihood.size == 0:
        return np.zeros(0, dtype=np.int64)
    best = float(likelihood.max())
    good = np.nonzero(likelihood >= relative * best)[0]
    w = likelihood[good]
    tot = float(w.sum())
    if not np.isfinite(tot) or tot <= 0:
        return rng.integers(0, likelihood.size, size=m)
    return good[low_variance(w / tot, m, rng)]


def reciprocal_share(fit: float, base: float, maximum: float, fit_ref: float) -> float:
    """Share of reciprocal particles: `base` when fit >= fit_ref, rising linearly to
    `maximum` as fit falls to 0."""
    if fit_ref <= 0:
        return base
    short = min(max(1.0 - fit / fit_ref, 0.0), 1.0)
    return base + (maximum - base) * short
