"""Sign-centric Monte Carlo localization (the paper's Sec. "Sign-Centric Localization").

`ParticleFilter` (filter.py) over (node, heading) states; `SignObservation`
(observation.py) the sign likelihood of docs/architecture.md §8; resample.py the ESS-triggered
low-variance + reciprocal resampling; estimate.py the pose estimate. Parameters live in
the ``[filter]`` config table (config.py, documented in docs/localization.md).
"""

from signloc.localization.config import FILTER_DEFAULTS, filter_params
from signloc.localization.estimate import Estimate, estimate
from signloc.localization.filter import ParticleFilter, SignUpdate
from signloc.localization.observation import SignObservation

__all__ = ["FILTER_DEFAULTS", "Estimate", "ParticleFilter", "SignObservation", "SignUpdate",
           "estimate", "filter_params"]
