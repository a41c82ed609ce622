"""The prompt of ``vlm-http``: instructions, OCR lines (with boxes), map labels,
and the offline parser's draft cues in hybrid mode."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from signloc.labels import normalize
from signloc.types import Cue, TextBox

log = logging.getLogger(__name__)

DEFAULT_INSTRUCTIONS = """\
The image shows a navigational (wayfinding) sign. List every destination named on the \
sign together with the direction its arrow points, as seen by a person standing in \
front of the sign and facing it.
Use exactly one of these directions for each destination:
- STRAIGHT: arrow pointing up (go straight ahead)
- STRAIGHT-LEFT / STRAIGHT-RIGHT: arrow pointing diagonally up to the left / right
- LEFT / RIGHT: arrow pointing left / right
- BACK-LEFT / BACK-RIGHT: arrow pointing diagonally down to the left / right
- BACK: arrow pointing down or backwards (go back)
- UP / DOWN: take the stairs, lift or escalator to a higher / lower floor
- LOCATIONAL: no arrow; the sign names the place where it stands ("you are here")
Several destinations may share one arrow. Copy each destination's name as written on \
the sign (without arrows, floor numbers or icons). Do not list text that is not a \
destination (opening hours, warnings, logos).
Answer with JSON only, in this form:
{"cues": [{"label": "Central Library", "direction": "LEFT"}]}
If the sign names no destination, answer {"cues": []}."""


def _labels_by_norm(labels: Any) -> dict[str, str]:
    """The place labels given in context (a list, a set, a mapping's keys, a LabelIndex),
    by normal form: normalized label -> the first label (whitespace collapsed) with it."""
    if labels is None:
        return {}
    if hasattr(labels, "texts") and not isinstance(labels, str | bytes):
        labels = labels.texts
    if isinstance(labels, Mapping):
        labels = labels.keys()
    if isinstance(labels, str) or not isinstance(labels, Iterable):
        return {}
    out: dict[str, str] = {}
    for lab in labels:
        if isinstance(lab, str) and lab.strip():
            out.setdefault(normalize(lab), " ".join(lab.split()))
    out.pop("", None)
    return out


def candidate_labels(labels: Any, texts: list[str], limit: int) -> list[str]:
    """Up to `limit` place labels, those most similar to the OCR text first."""
    by_norm = _labels_by_norm(labels)
    pool = list(by_norm.values())
    if limit <= 0 or not pool:
        return []
    if not texts:
        return pool[:limit]
    from rapidfuzz import fuzz, process

    queries = [q for q in (normalize(t) for t in texts) if len(q) >= 3]  # "2", "B" match anything
    if not queries:
        return pool[:limit]
    normed = list(by_norm)  # the normal form of each label of `pool`
    # whole-string similarity, plus WRatio's partial matching for lines holding a label and more
    scores = (process.cdist(queries, normed, scorer=fuzz.ratio, workers=1)
              + process.cdist(queries, normed, scorer=fuzz.WRatio, workers=1)).max(axis=0)
    order = np.argsort(-scores, kind="stable")[:limit]
    return [pool[i] for i in order]


def build_prompt(texts: list[str], candidates: list[str], instructions: str = DEFAULT_INSTRUCTIONS,
                 draft: list[Cue] | None = None, size: tuple[int, int] | None = None) -> str:
    """The text part of the request (the image goes beside it): instructions, the OCR
    lines (with their boxes, if `size` (width, height) of the image is given), the
    map's candidate names, and the offline parser's `draft` cues to check (hybrid)."""
    parts = [instructions.strip()]
    if texts:
        lines = "\n".join(f"- {t}" for t in texts)
        where = (f" (boxes are [x0, y0, x1, y1] in pixels of the {size[0]}x{size[1]} image; "
                 "use them to tell which arrow belongs to which line)" if size else "")
        parts.append(f"A text detector read these lines inside the sign (they may contain errors){where}:\n"
                     + lines)
    if candidates:
        lines = "\n".join(f"- {c}" for c in candidates)
        parts.append("Place names on the map (the sign may name some of them, or others; "
                     "copy what the sign says):\n" + lines)
    if draft is not None:
        found = "\n".join(f"- {c.label}: {max(c.directions, key=lambda d: c.directions[d])}" for c in draft) or "- (none)"
        parts.append("An offline reader (OCR and arrow shapes) found these cues; it often misses "
                     "arrows, misreads small text and takes adverts for destinations. Check each "
                     "against the image: fix its label and direction, drop it if it is not a "
                     "destination, and add the destinations it missed:\n" + found)
    return "\n\n".join(parts)


def reading_order(texts: list[TextBox], scale: float | None = None) -> list[str]:
    """OCR lines top to bottom, left to right; with `scale`, each with its box in the
    pixels of the image as sent (``"Hall A" [12, 40, 96, 58]``)."""
    boxes = []
    for t in texts or []:
        s = getattr(t, "text", None)
        if not isinstance(s, str) or not s.strip():
            continue
        try:
            x0, y0, x1, y1 = (float(v) for v in t.bbox)
        except (TypeError, ValueError, AttributeError) as exc:
            log.warning("OCR line %r has no usable box (%s); listed without its place", s, exc)
            x0 = y0 = x1 = y1 = 0.0
        text = " ".join(s.split())
        if scale is not None:
            box = ", ".join(str(max(0, round(v * scale))) for v in (x0, y0, x1, y1))
            text = f"{json.dumps(text, ensure_ascii=False)} [{box}]"
        boxes.append((round((y0 + y1) / 2 / 8), x0, text))
    boxes.sort()
    return list(dict.fromkeys(b[2] for b in boxes))
