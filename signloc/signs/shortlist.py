"""Shortlisting frames (the paper's first step): keep a frame only if some spotted text
fuzzy-matches a place label of the graph, so that detection and parsing run only where
they can help. The threshold lives in the ``[signs]`` settings table."""

from __future__ import annotations

from dataclasses import dataclass, field

from signloc.config import register_section
from signloc.labels import LabelIndex, Match
from signloc.types import TextBox

#: ``[signs]`` settings (docs/signs.md).
SIGNS_DEFAULTS: dict[str, object] = {
    "shortlist_threshold": 0.75,   # a text line must match a place label this well (0..1)
    "snap_threshold": 0.6,         # a parsed label snaps to a place at this score or better
    "max_pixels": 100_000_000,     # larger images are refused (decompression bombs)
    "max_side": 1920,              # larger images are downscaled to this longer side
    "max_bytes": 64 * 1024 * 1024,  # larger files are refused
    "region_margin": 0.03,         # crop margin around a detected sign (fraction of its size)
    "min_text_chars": 3,           # shorter text lines never shortlist a frame
}
register_section("signs", SIGNS_DEFAULTS)


@dataclass
class ShortlistResult:
    """Whether a frame is kept, the text lines that matched (with their match), and why not."""

    keep: bool
    matches: list[tuple[TextBox, Match]] = field(default_factory=list)
    reason: str | None = None


_VERTICAL_WORDS = frozenset({"up", "down", "upstairs", "downstairs"})


def _strip_vertical(text: str) -> str:
    words = text.split()
    while len(words) > 1 and words[-1].lower().strip(".:") in _VERTICAL_WORDS:
        words.pop()
    return " ".join(words)


def _stacked_pairs(texts: list[TextBox]) -> list[tuple[TextBox, TextBox]]:
    """Pairs of text lines directly above one another (left- or centre-aligned)."""
    boxes = sorted(texts, key=lambda t: t.bbox[1])
    pairs = []
    for i, a in enumerate(boxes):
        ax0, ay0, ax1, ay1 = a.bbox
        h = ay1 - ay0
        for b in boxes[i + 1:]:
            bx0, by0, bx1, by1 = b.bbox
            if by0 - ay1 > 0.8 * h:
                break
            if by0 > ay0 + 0.5 * h and (abs(ax0 - bx0) < 1.5 * h or abs((ax0 + ax1) - (bx0 + bx1)) < 3 * h):
                pairs.append((a, b))
    return pairs


def shortlist(texts: list[TextBox], index: LabelIndex, threshold: float = 0.75,
              min_chars: int = 3) -> ShortlistResult:
    """Keep the frame when at least one text line matches a place label (score ≥ threshold)."""
    if not texts:
        return ShortlistResult(False, reason="no text found")
    if len(index) == 0:
        return ShortlistResult(False, reason="the graph has no place labels to match")
    matches = []
    for t in texts:
        if sum(c.isalnum() for c in t.text) < min_chars:
            continue
        m = index.best(t.text, threshold=threshold)
        if m is None:  # "Library Up": try again without the floor-change word (if any)
            stripped = _strip_vertical(t.text)
            if stripped != " ".join(t.text.split()):
                m = index.best(stripped, threshold=threshold)
        if m is not None:
            matches.append((t, m))
    if not matches:  # a long label written on two rows matches only as a whole
        for a, b in _stacked_pairs(texts):
            m = index.best(_strip_vertical(f"{a.text} {b.text}"), threshold=threshold)
            if m is not None:
                matches.append((a, m))
                break
    if matches:
        return ShortlistResult(True, matches)
    shown = ", ".join(repr(t.text) for t in texts[:4]) + (", ..." if len(texts) > 4 else "")
    return ShortlistResult(False, reason=f"no text matches a place label (read: {shown})")
