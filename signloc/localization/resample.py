"""Resampling: effective sample size, low-variance resampling, reciprocal sampling.

The filter resamples when the effective sample size drops under ``resample_ess · N``, or
when the belief explains the current sign much worse than the best states do (its *fit*,
see `ParticleFilter.update_sign`). A share of the new particles is then drawn from the
(node, heading) states that best explain the current sign (reciprocal sampling, after
Prorok et al.), the rest by low-variance resampling of the posterior, so that a wrong early
convergence can recover. The share grows from ``reciprocal_share`` toward
``reciprocal_max_share`` as the fit falls. Kidnapping: `contradicts` tells a sign that
contradicts the belief by a likelihood ratio, `moved_share` is the posterior probability
of an unreported move, and `reciprocal_draw` (with no cut) re-seeds that share from the sign-only
posterior over all candidate states.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def effective_sample_size(weight: np.ndarray) -> float:
    """1 / Σ w² of normalized weights (N for uniform weights, 1 for a single particle)."""
    s = float(np.dot(weight, weight))
    return 1.0 / s if s > 0 else 0.0


def low_variance(weight: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (sorted) of `m` draws by systematic (low-variance) resampling of weights
    (need not be normalized): one random offset r, draws at (r + j)/m of the total,
    j = 0..m-1."""
    if m <= 0:
        return np.zeros(0, dtype=np.int64)
    c = np.cumsum(weight)
    c *= m / c[-1]
    # k_i = floor(c_i - r) + 1 draws fall up to particle i (c_i - r + 1 > 0, so truncation
    # is the floor); values past m (the last particle, rounding) only count as "all of them"
    c += 1.0 - rng.random()
    k = c.astype(np.int64)
    k[-1] = m
    # draw j goes to the number of particles with k_i <= j: a count and a prefix sum, with
    # no branch per particle (np.repeat over the counts mispredicts on every particle)
    return np.cumsum(np.bincount(k, minlength=m + 1)[:m])


class NormalPool:
    """Standard normal numbers for jitter, drawn in bulk: each call returns a window at a
    random offset into a pool that is redrawn after `reuse` calls (drawing 4448 normals
    costs more than the rest of a resampling)."""

    def __init__(self, rng: np.random.Generator, reuse: int = 32) -> None:
        self.rng = rng
        self.reuse = reuse
        self._pool = np.zeros(0)
        self._uses = 0
        self._drawn_at: Mapping[str, Any] | None = None  # the generator's state when the pool was drawn

    def normal(self, n: int) -> np.ndarray:
        if self._pool.size < 4 * n or self._uses >= self.reuse:
            self._drawn_at = self.rng.bit_generator.state
            self._pool = self.rng.standard_normal(max(4 * n, 1 << 16))
            self._uses = 0
        self._uses += 1
        o = int(self.rng.integers(0, self._pool.size - n + 1))
        return self._pool[o:o + n]

    def get_state(self) -> dict:
        """What `set_state` needs to continue exactly (small: no pool numbers)."""
        return {"drawn_at": self._drawn_at, "size": int(self._pool.size), "uses": self._uses}

    def set_state(self, state: dict) -> None:
        """Continue from `get_state`: the pool is drawn again from the saved generator state."""
        self._drawn_at, self._uses = state.get("drawn_at"), int(state.get("uses", 0))
        if self._drawn_at is None or not state.get("size"):
            self._pool, self._uses = np.zeros(0), 0
            return
        g = np.random.Generator(type(self.rng.bit_generator)())
        g.bit_generator.state = self._drawn_at
        self._pool = g.standard_normal(int(state["size"]))


def reciprocal_draw(likelihood: np.ndarray, m: int, relative: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Indices of `m` candidate states drawn ∝ likelihood among those within `relative`
    of the best likelihood (the states that best explain the current sign)."""
    if m <= 0 or likelihood.size == 0:
        return np.zeros(0, dtype=np.int64)
    best = float(likelihood.max())
    good = np.flatnonzero(likelihood >= relative * best)
    w = likelihood.take(good)
    tot = float(w.sum())
    if not (math.isfinite(tot) and tot > 0):
        return rng.integers(0, likelihood.size, size=m)
    w /= tot
    return good.take(low_variance(w, m, rng))


def reciprocal_share(fit: float, base: float, maximum: float, fit_ref: float) -> float:
    """Share of reciprocal particles: `base` when fit >= fit_ref, rising linearly to
    `maximum` as fit falls to 0."""
    if fit_ref <= 0:
        return base
    short = min(max(1.0 - fit / fit_ref, 0.0), 1.0)
    return base + (maximum - base) * short


def contradicts(belief: float, uniform: float, best: float) -> bool:
    """Whether a sign contradicts the belief: its mean likelihood under the belief (B) is
    nearer, in log-likelihood, to its mean under the uniform prior (U) than to the best
    state's (M): ln(B/U) < ln(M/B), i.e. B² < U·M. Scale-free (no absolute likelihood or
    fit threshold): a sign that hardly tells places apart (M ≈ U) contradicts nothing."""
    if not (uniform > 0 and best > 0):
        return False
    if not belief > 0:
        return True
    return not belief / uniform >= best / belief  # as ratios: B² underflows at tiny scales


def moved_share(belief: float, uniform: float, prior: float) -> float:
    """Posterior probability that the robot is no longer where the belief says (moved
    unreported, a kidnapping), given a sign's mean likelihood under the belief (`belief`,
    Σ w·l) and under the uniform prior over all states (`uniform`, mean l), with a prior
    probability `prior` of such a move per sign: prior·U / (prior·U + (1-prior)·B).
    The belief posterior mixed with this share of the sign-only posterior is the Bayes
    posterior of "belief or anywhere" (augmented MCL's random injection, normalized by
    the sign's own evidence rather than by a running average of raw likelihoods)."""
    if prior <= 0 or not uniform > 0:
        return 0.0
    if not belief > 0:
        return 1.0
    return float(1.0 / (1.0 + (1.0 - prior) / prior * (belief / uniform)))

