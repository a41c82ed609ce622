"""Scale from a drawn scale bar: a text such as "10 m" (or "0 5 10 m") beside a long
horizontal stroke; the stroke's length in pixels over the number gives pixels per metre."""

from __future__ import annotations

import re

import numpy as np
from scipy import ndimage as ndi

_LABEL = re.compile(r"^\s*(?:0\s+)?(?:\d+(?:[.,]\d+)?\s+)*(\d+(?:[.,]\d+)?)\s*(m|meter|meters|metre|metres)\s*$",
                    re.I)


def scale_bar_value(text: str) -> float | None:
    """The length a scale-bar label names, in metres ("10 m" → 10, "0 5 10 m" → 10)."""
    m = _LABEL.match(str(text))
    if not m:
        return None
    v = float(m.group(1).replace(",", "."))
    return v if v > 0 else None


def find_scale_bar(lines: np.ndarray, texts: list, min_len_px: int = 20) -> tuple[float, dict] | None:
    """(pixels per metre in `lines`' pixels, details) from the best scale bar, or None.

    For each label naming a length, the horizontal strokes (opened with a `min_len_px`
    line) that end within
    two label heights of one end (beside it), or centred above/below within 2.5 label
    heights, are candidates; the nearest wins.
    """
    import cv2

    horiz = cv2.morphologyEx(lines.astype(np.uint8), cv2.MORPH_OPEN,
                             np.ones((1, max(3, min_len_px)), np.uint8))
    lab, n = ndi.label(horiz, structure=np.ones((3, 3)))
    if n == 0:
        return None
    boxes = ndi.find_objects(lab)
    best = None
    for tb in texts:
        value = scale_bar_value(getattr(tb, "text", ""))
        if value is None:
            continue
        q = np.asarray(tb.quad, np.float64)
        tx0, ty0 = q.min(axis=0)
        tx1, ty1 = q.max(axis=0)
        h = max(4.0, ty1 - ty0)
        cy = (ty0 + ty1) / 2
        for sl in boxes:
            if sl is None:
                continue
            by0, by1 = sl[0].start, sl[0].stop
            bx0, bx1 = sl[1].start, sl[1].stop
            if by1 - by0 > 2.5 * h:  # a bar is thin
                continue
            bcy = (by0 + by1) / 2
            dy = abs(bcy - cy)
            length = float(bx1 - bx0) - float(by1 - by0)  # minus the caps of the stroke
            if length < min_len_px:
                continue
            # the label sits at one end of the bar, or centred above or below it
            end_gap = min(abs(bx1 - tx0), abs(tx1 - bx0))
            beside = dy <= h and end_gap <= 2 * h
            centred = dy <= 2.5 * h and abs((bx0 + bx1) / 2 - (tx0 + tx1) / 2) <= 0.25 * length
            if not (beside or centred):
                continue
            dist = dy + (end_gap if beside else 0.0)
            if best is None or dist < best[2]:
                best = (length / value, {"length_px": length, "metres": value, "text": tb.text,
                                         "box": [int(bx0), int(by0), int(bx1), int(by1)]}, dist)
    if best is None:
        return None
    return best[0], best[1]
