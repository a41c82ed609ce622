"""The ``[filter]`` settings table: every parameter of the localizer with its default.

See docs/localization.md for what each one does and why it has its default.
"""

from __future__ import annotations

import math
from typing import Any

from signloc.config import register_section

FILTER_DEFAULTS: dict[str, Any] = {
    # --- particles and initialization
    "particles": 0,  # 0: one particle per (traversable node, heading) state
    "headings": 16,  # heading bins of the global initialization and reciprocal sampling
    # --- prior (empty: global initialization)
    "prior_floor": "",  # a floor name (node attribute `floor`)
    "prior_building": "",  # a building label or node id
    "prior_node": "",  # a node id: known pose, with prior_sigma metres of uncertainty
    "prior_sigma": 5.0,
    "prior_heading": float("nan"),  # rad; nan: unknown
    "prior_heading_sigma": 0.3,
    # --- observation model (DESIGN.md §8)
    "sigma": 0.5,  # rad: angular tolerance of exp(-(dangle/sigma)^2)
    "sector_halfwidth": 0.0,  # rad: dangle counts from the sector edge (pi/8: 8-way quantization)
    "top_k": 5,  # label matches kept per cue
    "match_threshold": 0.6,  # minimum fuzzy score of a match
    "match_margin": 0.25,  # drop matches scoring more than this below the best one
    "match_temperature": 0.05,  # p(u|label) ~ exp((score-best)/T); 0: proportional to score
    "match_min_weight": 0.02,  # drop candidates whose normalized weight is below this
    "match_full_score": 0.8,  # cues whose best match scores below this count less (0: off)
    "likelihood_floor": 0.05,  # l = floor + (1-floor) * l: one bad cue cannot zero a state
    "combine": "geometric",  # geometric (mean of logs, the paper) or product
    "at_target": 0.5,  # planar likelihood where the particle stands at the place itself
    "vertical_miss": 0.02,  # UP/DOWN likelihood where the route does not go up/down
    "vertical_reach": 25.0,  # m: UP/DOWN means a vertical connector within this walk
    "locational_scale": 10.0,  # m: LOCATIONAL likelihood exp(-walking distance / scale)
    "angle_bins": 1024,  # resolution of the tabulated angular likelihood
    # --- resampling and recovery
    "resample_ess": 0.5,  # resample when ESS < resample_ess * N
    "resample_fit": 0.5,  # ... or when the belief explains the sign this much worse than the best state
    "reciprocal_share": 0.05,  # share of particles drawn from the best states at each resampling
    "reciprocal_max_share": 0.5,  # share when the belief does not explain the sign at all
    "reciprocal_candidates": 20000,  # states scored for reciprocal sampling (all if fewer)
    "reciprocal_relative": 0.5,  # states within this fraction of the best likelihood qualify
    "lost_fit": 0.1,  # belief fit below this: lost flag, re-spread with the max share
    "contradiction_fit": 0.35,  # a converged estimate whose belief fits a sign below this is lost
    "heading_jitter": 0.03,  # rad: noise on headings of resampled particles
    "xyz_jitter": 0.3,  # m: noise on positions of resampled particles (topometric mode)
    # --- estimate
    "converged_mass": 0.5,  # converged when the estimate's mass reaches this
}

register_section("filter", FILTER_DEFAULTS)


#: Allowed ranges (inclusive unless the flag says open): key → (low, high, low_open, high_open).
FILTER_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "particles": (0, 1e9, False, False),
    "headings": (1, 4096, False, False),
    "prior_sigma": (0, 1e6, True, False),
    "prior_heading_sigma": (0, 10, False, False),
    "sigma": (0, 10, True, False),
    "sector_halfwidth": (0, math.pi, False, False),
    "top_k": (1, 1000, False, False),
    "match_threshold": (0, 1, False, False),
    "match_margin": (0, 1, False, False),
    "match_temperature": (0, 10, False, False),
    "match_min_weight": (0, 1, False, True),
    "match_full_score": (0, 1, False, False),
    "likelihood_floor": (0, 1, False, True),
    "at_target": (0, 1, False, False),
    "vertical_miss": (0, 1, False, False),
    "vertical_reach": (0, 1e6, False, False),
    "locational_scale": (0, 1e6, True, False),
    "angle_bins": (8, 1 << 20, False, False),
    "resample_ess": (0, 1, False, False),
    "resample_fit": (0, 1, False, False),
    "reciprocal_share": (0, 1, False, False),
    "reciprocal_max_share": (0, 1, False, False),
    "reciprocal_candidates": (1, 1e8, False, False),
    "reciprocal_relative": (0, 1, False, False),
    "lost_fit": (0, 1, False, False),
    "contradiction_fit": (0, 1, False, False),
    "heading_jitter": (0, 10, False, False),
    "xyz_jitter": (0, 100, False, False),
    "converged_mass": (0, 1, True, False),
}


def _range_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def check_range(table: str, key: str, value: Any, lo: float, hi: float,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """`value` as a float when it is a finite number within the range, else ValueError
    naming ``table.key`` and the range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{table}.{key} must be a number, got {value!r}") from None
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise ValueError(f"{table}.{key} must be in {_range_text(lo, hi, lo_open, hi_open)}, "
                         f"got {value!r}")
    return v


def filter_params(overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Defaults updated with `overrides` (a `Config.section("filter")` or a plain dict);
    ValueError for an unknown key or a value out of its range."""
    p = dict(FILTER_DEFAULTS)
    if overrides:
        unknown = set(overrides) - set(FILTER_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown filter parameter(s): {', '.join(sorted(unknown))}")
        p.update(overrides)
    if p["combine"] not in ("geometric", "product"):
        raise ValueError(f"filter.combine must be 'geometric' or 'product', got {p['combine']!r}")
    for key, rng in FILTER_RANGES.items():
        check_range("filter", key, p[key], *rng)
    bins = int(p["angle_bins"])
    if bins != p["angle_bins"] or bins & (bins - 1):
        raise ValueError(f"filter.angle_bins must be a power of two, got {p['angle_bins']!r}")
    for key in ("particles", "headings", "top_k", "reciprocal_candidates"):
        if int(p[key]) != p[key]:
            raise ValueError(f"filter.{key} must be a whole number, got {p[key]!r}")
    full = float(p["match_full_score"])
    if full and full <= float(p["match_threshold"]):
        raise ValueError(f"filter.match_full_score ({full:g}) must be 0 (off) or above "
                         f"filter.match_threshold ({p['match_threshold']!r})")
    if float(p["reciprocal_max_share"]) < float(p["reciprocal_share"]):
        raise ValueError("filter.reciprocal_max_share must be at least filter.reciprocal_share")
    ph = float(p["prior_heading"])
    if math.isinf(ph):
        raise ValueError("filter.prior_heading must be finite (nan: unknown)")
    return p
