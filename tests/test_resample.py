"""Low-variance resampling and the angle wrap used on every particle update."""

import math

import numpy as np
import pytest

from signloc.directions import wrap_near
from signloc.localization.resample import low_variance, reciprocal_draw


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
