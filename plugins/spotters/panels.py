"""The sign panel around a line of text, for the spotter's second read.

A sign's small text seldom comes alone: the line read surely (a header, a name) sits on a
panel of one colour that carries the rest of the sign. `panel_around` finds that panel
(the region of the line's background colour connected to the line, within a window), so
that the second read can enlarge the panel alone: a tight crop reads better than the same
text in a window full of scene (the detector's thresholds follow what is around it), and
it costs far less than the window, so that more panels can be read per frame.
"""

from __future__ import annotations

import numpy as np

#: Colour distance still "panel background": this share of the line's text contrast, at
#: most MAX_COLOUR_DIST BGR units (the sign detector's defaults).
COLOUR_TOL = 0.4
MAX_COLOUR_DIST = 60.0


def panel_around(image: np.ndarray, line: tuple[float, float, float, float], height: float,
                 window: tuple[int, int, int, int]) -> tuple[int, int, int, int] | None:
    """The bounding box (x0, y0, x1, y1, in `image` pixels, within `window`) of the panel
    behind a text line (`line`: its box; `height`: its text height): the region of the
    line's background colour connected to it, closed over the glyphs it carries. None when
    the line has no panel of its own (text on a photo, on a poster's texture)."""
    import cv2

    wx0, wy0, wx1, wy1 = window
    win = image[wy0:wy1, wx0:wx1]
    lx0, ly0, lx1, ly1 = (int(round(v)) for v in line)
    lx0, ly0 = max(lx0 - wx0, 0), max(ly0 - wy0, 0)
    lx1, ly1 = min(lx1 - wx0, win.shape[1]), min(ly1 - wy0, win.shape[0])
    if lx1 - lx0 < 2 or ly1 - ly0 < 2 or win.size == 0:
        return None
    px = win[ly0:ly1, lx0:lx1].reshape(-1, 3).astype(np.float32)
    bg = np.median(px, axis=0)
    contrast = max(float(np.percentile(np.linalg.norm(px - bg, axis=1), 96)), 30.0)
    dist = np.linalg.norm(win.astype(np.float32) - bg, axis=2)
    same = (dist < min(COLOUR_TOL * contrast, MAX_COLOUR_DIST)).astype(np.uint8)
    if height >= 12:  # at a few pixels a text height the opening would cut the panel apart
        same = cv2.morphologyEx(same, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(same, connectivity=4)
    lab = labels[ly0:ly1, lx0:lx1].ravel()
    lab = lab[lab > 0]
    if not lab.size:
        return None
    key = int(np.bincount(lab).argmax())
    x, y, w, h = (int(v) for v in stats[key, :4])
    area = float(stats[key, cv2.CC_STAT_AREA])
    # a panel is mostly its own colour; a region that snakes through the scene (the gaps of
    # a photo's texture) is no panel
    if area < 0.35 * w * h:
        return None
    x0, y0 = min(x, lx0), min(y, ly0)
    x1, y1 = max(x + w, lx1), max(y + h, ly1)
    return x0 + wx0, y0 + wy0, x1 + wx0, y1 + wy0
