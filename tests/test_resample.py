"""Low-variance resampling and the angle wrap used on every particle update."""

import math

import numpy as np
import pytest

from signloc.directions import wrap_near
from signloc.localization.resample import (
    contradicts,
    low_variance,
    moved_share,
    reciprocal_draw,
)


@pytest.mark.parametrize("seed", range(20))
def test_low_variance_is_systematic(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5000))
    w = rng.random(n) ** float(rng.integers(1, 12))  # from flat to a few heavy particles
    w[rng.random(n) < 0.3] = 0.0
    w[0] += 1e-12
    m = int(rng.integers(1, 2 * n + 2))
    idx = low_variance(w, m, np.random.default_rng(seed))
    assert idx.shape == (m,) and idx.dtype == np.int64
    assert np.all(np.diff(idx) >= 0) and idx.min() >= 0 and idx.max() < n
    counts = np.bincount(idx, minlength=n)
    want = m * w / w.sum()
    # systematic resampling: every particle is drawn floor or ceil of its share
    assert np.all(counts >= np.floor(want - 1e-9)) and np.all(counts <= np.ceil(want + 1e-9))
    assert np.all(counts[w == 0] == 0)
    # the same draws as the textbook form: particle i gets the draws (r + j)/m below its
    # cumulative weight
    r = 1.0 - np.random.default_rng(seed).random()
    c = np.cumsum(w) * (m / np.cumsum(w)[-1])
    ref = np.minimum(np.searchsorted(c, np.arange(m) + 1.0 - r, side="right"), n - 1)
    assert np.array_equal(idx, ref)


def test_low_variance_edge_cases() -> None:
    rng = np.random.default_rng(0)
    assert low_variance(np.ones(3), 0, rng).size == 0
    assert np.array_equal(low_variance(np.array([0.0, 1.0, 0.0]), 4, rng), [1, 1, 1, 1])
    assert np.array_equal(low_variance(np.ones(4), 4, rng), [0, 1, 2, 3])


def test_reciprocal_draw_keeps_to_the_best_states() -> None:
    lik = np.array([0.0, 1.0, 0.2, 0.9, 0.6])
    idx = reciprocal_draw(lik, 1000, 0.5, np.random.default_rng(1))
    assert set(np.unique(idx)) == {1, 3, 4}
    assert abs(np.mean(idx == 1) - 1.0 / 2.5) < 0.01
    # nothing explains the sign: uniform draws, never NaN or an error
    idx = reciprocal_draw(np.zeros(5), 10, 0.5, np.random.default_rng(1))
    assert idx.size == 10 and idx.max() < 5


def test_wrap_near() -> None:
    a = np.array([-3 * math.pi + 1e-9, -math.pi, math.pi, 2.9 * math.pi, 0.0, -math.pi - 1e-12])
    out = wrap_near(a.copy())
    assert np.all(out >= -math.pi) and np.all(out < math.pi)
    assert np.allclose(np.cos(out), np.cos(a)) and np.allclose(np.sin(out), np.sin(a))


def test_moved_share_is_the_bayes_posterior_of_an_unreported_move() -> None:
    # off, a sign the belief explains as well as the uniform prior does, a far better and
    # a far worse explained one, and a belief that cannot explain the sign at all
    assert moved_share(0.2, 0.1, 0.0) == 0.0
    assert moved_share(0.3, 0.3, 0.1) == pytest.approx(0.1)
    assert moved_share(0.9, 0.1, 0.1) == pytest.approx(0.01 / (0.01 + 0.81))
    assert moved_share(0.01, 0.2, 0.1) > 0.5
    assert moved_share(0.0, 0.2, 0.1) == 1.0
    assert moved_share(0.0, 0.0, 0.1) == 0.0  # the sign explains nothing anywhere
    for b, u in ((1e-300, 1e300), (float("nan"), 0.1), (0.1, float("nan")), (5e-324, 5e-324),
                 (1e300, 5e-324)):  # both terms underflow; the ratio overflows
        assert 0.0 <= moved_share(b, u, 0.3) <= 1.0
    # monotone: the worse the belief explains the sign, the larger the share
    bs = np.linspace(0.01, 1.0, 50)
    shares = [moved_share(float(b), 0.2, 0.1) for b in bs]
    assert np.all(np.diff(shares) < 0)


def test_uncut_reciprocal_draw_follows_the_likelihood_over_all_states() -> None:
    rng = np.random.default_rng(0)
    lik = np.array([0.05, 0.05, 0.4, 0.0, 0.5])
    idx = reciprocal_draw(lik, 1000, 0.0, rng)  # the sign-only posterior
    counts = np.bincount(idx, minlength=5)
    # every state in proportion (not only those near the best, as a cut > 0 keeps)
    assert np.all(np.abs(counts - 1000 * lik / lik.sum()) <= 1)
    assert reciprocal_draw(lik, 0, 0.0, rng).size == 0
    flat = reciprocal_draw(np.zeros(4), 8, 0.0, rng)
    assert flat.size == 8 and flat.min() >= 0 and flat.max() < 4


def test_contradiction_is_a_likelihood_ratio_not_a_level() -> None:
    # B² < U·M: the belief (B) nearer, in log-likelihood, to the uniform prior (U) than
    # to the best state (M); the same at any likelihood scale
    for scale in (1.0, 1e-3, 1e-200):
        assert contradicts(0.1 * scale, 0.1 * scale, 0.9 * scale)      # no better than uniform
        assert not contradicts(0.5 * scale, 0.1 * scale, 0.9 * scale)  # 5x uniform, 0.55 of best
        assert contradicts(0.25 * scale, 0.1 * scale, 0.9 * scale)     # 2.5x uniform, 0.28 of best
    # a fit of 0.4 of the best state contradicts a sharp sign but not a vague one
    assert contradicts(0.4, 0.2, 1.0) and not contradicts(0.4, 0.1, 1.0)
    assert not contradicts(0.3, 0.3, 0.3)  # a sign that tells no state from another
    assert not contradicts(0.0, 0.0, 0.0) and not contradicts(float("nan"), 0.0, 1.0)
    assert contradicts(float("nan"), 0.1, 1.0)  # a belief that cannot be scored is in doubt
