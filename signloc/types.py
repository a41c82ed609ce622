"""Data types passed between the pipeline stages (map → graph → signs → cues → filter)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class TextBox:
    """One line of text found in an image: a quadrilateral (4×2, pixels), its text and score."""

    quad: np.ndarray
    text: str
    score: float

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """Axis-aligned box (x0, y0, x1, y1)."""
        q = np.asarray(self.quad, dtype=float)
        return float(q[:, 0].min()), float(q[:, 1].min()), float(q[:, 0].max()), float(q[:, 1].max())


@dataclass
class SignRegion:
    """A candidate sign in an image: its box (x0, y0, x1, y1), a score, and the text inside."""

    box: tuple[float, float, float, float]
    score: float = 1.0
    texts: list[TextBox] = field(default_factory=list)


@dataclass
class Cue:
    """A navigational cue: a place label and a probability over directions (docs/architecture.md §3).

    ``directions`` maps names of `signloc.directions.ALL` to probabilities summing to 1.
    ``raw`` is the text as read; ``place`` the node id the label snapped to (if any).
    """

    label: str
    directions: dict[str, float]
    raw: str | None = None
    place: Any = None

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "raw": self.raw, "place": self.place,
                "directions": dict(self.directions)}
