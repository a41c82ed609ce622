"""The direction vocabulary of signs and the 8-way quantization of angles.

Conventions (docs/architecture.md §3): heading 0 faces +x (east), counter-clockwise positive,
wrapped to [-pi, pi). Sign directions are relative to the reader's heading.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, overload

import numpy as np

if TYPE_CHECKING:
    from signloc.types import Cue

#: The eight planar directions, in the order of increasing relative angle (index k -> k*pi/4).
PLANAR: tuple[str, ...] = (
    "STRAIGHT",
    "STRAIGHT-LEFT",
    "LEFT",
    "BACK-LEFT",
    "BACK",
    "BACK-RIGHT",
    "RIGHT",
    "STRAIGHT-RIGHT",
)
UP = "UP"
DOWN = "DOWN"
LOCATIONAL = "LOCATIONAL"
VERTICAL: tuple[str, ...] = (UP, DOWN)
#: Every name a cue may use.
ALL: tuple[str, ...] = PLANAR + VERTICAL + (LOCATIONAL,)

#: Relative angle of each planar direction (radians, wrapped to [-pi, pi)).
ANGLE: dict[str, float] = {
    name: float(math.remainder(k * math.pi / 4, 2 * math.pi)) for k, name in enumerate(PLANAR)
}
ANGLE["BACK"] = -math.pi  # [-pi, pi) convention

_ALIASES = {
    "FORWARD": "STRAIGHT",
    "AHEAD": "STRAIGHT",
    "FRONT": "STRAIGHT",
    "STRAIGHT_LEFT": "STRAIGHT-LEFT",
    "STRAIGHT LEFT": "STRAIGHT-LEFT",
    "FORWARD-LEFT": "STRAIGHT-LEFT",
    "STRAIGHT_RIGHT": "STRAIGHT-RIGHT",
    "STRAIGHT RIGHT": "STRAIGHT-RIGHT",
    "FORWARD-RIGHT": "STRAIGHT-RIGHT",
    "BACK_LEFT": "BACK-LEFT",
    "BACK LEFT": "BACK-LEFT",
    "BACK_RIGHT": "BACK-RIGHT",
    "BACK RIGHT": "BACK-RIGHT",
    "BACKWARD": "BACK",
    "BEHIND": "BACK",
    "HERE": LOCATIONAL,
    "YOU ARE HERE": LOCATIONAL,
}


def normalize_name(name: str) -> str | None:
    """Canonical direction name for `name` (case and separators forgiven), or None."""
    key = name.strip().upper()
    if key in ALL:
        return key
    return _ALIASES.get(key) or _ALIASES.get(key.replace("-", " "))


@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...
@overload
def wrap_angle(a: float) -> float: ...
def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi if isinstance(a, np.ndarray) else (
        (a + math.pi) % (2 * math.pi) - math.pi
    )


def wrap_near(a: np.ndarray) -> np.ndarray:
    """Wrap angles in (-3π, 3π) to [-π, π), in place (two masked passes: cheaper than
    the float modulo of `wrap_angle` on large arrays); returns `a`."""
    # masked ufuncs: no boolean-index gather/scatter, no branch per element
    np.subtract(a, 2 * math.pi, out=a, where=a >= math.pi)
    np.add(a, 2 * math.pi, out=a, where=a < -math.pi)
    return a


@overload
def quantize8(angle: np.ndarray) -> np.ndarray: ...
@overload
def quantize8(angle: float) -> int: ...
def quantize8(angle: np.ndarray | float) -> np.ndarray | int:
    """Index 0..7 of the nearest multiple of pi/4 (0 = +x/east or STRAIGHT, 2 = north or LEFT)."""
    k = np.rint(np.asarray(angle, dtype=float) / (np.pi / 4)).astype(np.int64) % 8
    return int(k) if np.ndim(k) == 0 else k


def relative_name(relative_angle: float) -> str:
    """Name of the planar direction nearest to a relative angle."""
    return PLANAR[int(quantize8(relative_angle))]


def distribution_vector(directions: dict[str, float]) -> np.ndarray:
    """A cue's direction distribution as a length-11 vector over ALL, normalized to sum 1.

    Raises ValueError on unknown names, negative or non-finite values, or an all-zero total.
    """
    acc = [0.0] * len(ALL)  # Python floats: an overflow gives inf, not a warning
    for name, p in directions.items():
        canon = normalize_name(str(name))
        if canon is None:
            raise ValueError(f"unknown direction {name!r} (expected one of {', '.join(ALL)})")
        try:
            p = float(p)
        except (TypeError, ValueError):
            raise ValueError(f"probability of {name!r} is not a number: {p!r}") from None
        if not math.isfinite(p) or p < 0:
            raise ValueError(f"probability of {name!r} must be finite and >= 0, got {p}")
        acc[ALL.index(canon)] += p
    peak = max(acc)
    if not math.isfinite(peak):
        raise ValueError("direction probabilities are too large to add up")
    if not math.isfinite(sum(acc)):  # weights near the float limit: scale before adding up
        acc = [v / peak for v in acc]
    vec = np.array(acc)
    total = vec.sum()
    if total <= 0:
        raise ValueError("direction probabilities are all zero")
    return vec / total


def top_direction(cue: Cue) -> str:
    """The most probable direction of a cue."""
    return ALL[int(np.argmax(distribution_vector(cue.directions)))]
