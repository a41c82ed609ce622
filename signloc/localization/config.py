"""The ``[filter]`` settings table: every parameter of the localizer with its default and
its allowed range, as one pydantic model (`FilterParams`).

See docs/localization.md for what each one does and why it has its default.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from signloc.config import register_section

Unit = Annotated[float, Field(ge=0, le=1)]
Metres = Annotated[float, Field(ge=0, le=1e6)]


def _power_of_two(n: int) -> int:
    if n & (n - 1):
        raise ValueError(f"must be a power of two, got {n!r}")
    return n


def _not_infinite(v: float) -> float:
    if math.isinf(v):
        raise ValueError("must be finite (nan: unknown)")
    return v


class FilterParams(BaseModel):
    """The localizer's parameters (the ``[filter]`` table)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

    # --- particles and initialization
    particles: int = Field(0, ge=0, le=10**9, description="0: one particle per (traversable node, heading) state")
    headings: int = Field(16, ge=1, le=4096, description="heading bins of the global initialization and reciprocal sampling")
    # --- prior (empty: global initialization)
    prior_floor: str = Field("", description="a floor name (node attribute `floor`)")
    prior_building: str = Field("", description="a building label or node id")
    prior_node: str = Field("", description="a node id: known pose, with prior_sigma metres of uncertainty")
    prior_sigma: float = Field(5.0, gt=0, le=1e6)
    prior_heading: Annotated[float, Field(allow_inf_nan=True), AfterValidator(_not_infinite)] = Field(
        float("nan"), description="rad; nan: unknown")
    prior_heading_sigma: float = Field(0.3, ge=0, le=10)
    # --- observation model (docs/architecture.md §8)
    sigma: float = Field(0.5, gt=0, le=10, description="rad: angular tolerance of exp(-(dangle/sigma)^2)")
    sector_halfwidth: float = Field(0.0, ge=0, le=math.pi, description="rad: dangle counts from the sector edge (pi/8: 8-way quantization)")
    top_k: int = Field(5, ge=1, le=1000, description="label matches kept per cue")
    match_threshold: Unit = Field(0.6, description="minimum fuzzy score of a match")
    match_margin: Unit = Field(0.25, description="drop matches scoring more than this below the best one")
    match_temperature: float = Field(0.05, ge=0, le=10, description="p(u|label) ~ exp((score-best)/T); 0: proportional to score")
    match_min_weight: float = Field(0.02, ge=0, lt=1, description="drop candidates whose normalized weight is below this")
    match_full_score: Unit = Field(0.8, description="cues whose best match scores below this count less (0: off)")
    direction_confusion: Unit = Field(0.1, description="probability that a cue names a direction one sector (of 8) off the true one")
    likelihood_floor: float = Field(0.05, ge=0, lt=1, description="l = floor + (1-floor) * l: one bad cue cannot zero a state")
    combine: Literal["geometric", "product"] = Field("product", description="product (cues independent given the state) or geometric (mean of logs, the paper)")
    at_target: Unit = Field(0.5, description="planar likelihood where the particle stands at the place itself")
    vertical_miss: Unit = Field(0.02, description="UP/DOWN likelihood where the route does not go up/down")
    vertical_reach: Metres = Field(25.0, description="m: UP/DOWN means a vertical connector within this walk")
    locational_scale: float = Field(10.0, gt=0, le=1e6, description="m: LOCATIONAL likelihood exp(-walking distance / scale)")
    angle_bins: Annotated[int, AfterValidator(_power_of_two)] = Field(1024, ge=8, le=1 << 20, description="resolution of the tabulated angular likelihood (a power of two)")
    # --- resampling and recovery
    resample_ess: Unit = Field(0.5, description="resample when ESS < resample_ess * N")
    resample_fit: Unit = Field(0.5, description="... or when the belief explains the sign this much worse than the best state")
    reciprocal_share: Unit = Field(0.05, description="share of particles drawn from the best states at each resampling")
    reciprocal_max_share: Unit = Field(0.5, description="share when the belief does not explain the sign at all")
    reciprocal_candidates: int = Field(20000, ge=1, le=10**8, description="states scored for reciprocal sampling (all if fewer)")
    reciprocal_relative: Unit = Field(0.5, description="states within this fraction of the best likelihood qualify")
    lost_fit: Unit = Field(0.1, description="belief fit below this: lost flag, re-spread with the max share")
    contradiction_fit: Unit = Field(0.0, description="also lost: a converged estimate whose belief fits a sign below this (0: off; the likelihood-ratio test B² < U·M always applies)")
    kidnap_prior: float = Field(0.1, ge=0, lt=1, description="prior probability per sign that the robot moved unreported: that share of the Bayes posterior is re-seeded from the sign-only posterior, and a converged estimate is lost when it exceeds 1/2 (0: off)")
    heading_jitter: float = Field(0.03, ge=0, le=10, description="rad: noise on headings of resampled particles")
    xyz_jitter: float = Field(0.3, ge=0, le=100, description="m: noise on positions of resampled particles (topometric mode)")
    # --- estimate
    converged_mass: float = Field(0.5, gt=0, le=1, description="converged when the estimate's mass reaches this")

    @model_validator(mode="after")
    def _consistent(self) -> FilterParams:
        full = self.match_full_score
        if full and full <= self.match_threshold:
            raise ValueError(f"match_full_score ({full:g}) must be 0 (off) or above "
                             f"match_threshold ({self.match_threshold!r})")
        if self.reciprocal_max_share < self.reciprocal_share:
            raise ValueError("reciprocal_max_share must be at least reciprocal_share")
        return self


FILTER_DEFAULTS: dict[str, Any] = {k: f.default for k, f in FilterParams.model_fields.items()}

register_section("filter", FilterParams)


def filter_params(overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Defaults updated with `overrides` (a `Config.section("filter")` or a plain dict);
    ValueError naming ``filter.KEY`` for an unknown key or a value out of its range."""
    try:
        return FilterParams.model_validate(overrides or {}).model_dump()
    except ValidationError as exc:
        from signloc.validation import first_error, where

        loc, problem = first_error(exc)
        raise ValueError(f"filter.{where(loc)}: {problem}" if loc else f"filter: {problem}") from None
