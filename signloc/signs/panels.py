"""The sign panel around a line of text, and what counts as a panel's own colour.

A sign's small text seldom comes alone: the line read surely (a header, a name) sits on a
panel of one colour that carries the rest of the sign. `panel_around` finds that panel
(the region of the line's background colour connected to the line, within a window), so
that the second read can enlarge the panel alone: a tight crop reads better than the same
text in a window full of scene (the detector's thresholds follow what is around it), and
it costs far less than the window, so that more panels can be read per frame.

`ColourRule` is the one rule for "panel background" that the sign detector
(`text_cluster`) and `panel_around` share: a user's ``[sign_detector] color_tol`` reaches
the spotter's second read through the detector's `panel_around`, which the sign pipeline
hands to the spotter's ``refine``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Unread glyphs count as small text under this share of the line's height.
SMALL_TEXT = 0.6


@dataclass(frozen=True)
class ColourRule:
    """What counts as a panel's own colour around text: a line's background is the median
    colour of its box, its contrast how far its ink lies from that (the 96th percentile of
    the colour distances, at least `MIN_CONTRAST`); a pixel is background when it lies
    within `tol` of that contrast of the background colour, at most `cap` BGR units."""

    tol: float = 0.4
    cap: float = 60.0

    def __post_init__(self) -> None:
        if not (self.tol >= 0 and self.cap >= 0):  # also rejects NaN
            raise ValueError(f"colour tolerance and cap must be >= 0, got tol={self.tol}, cap={self.cap}")

    @staticmethod
    def background(px: np.ndarray) -> tuple[np.ndarray, float]:
        """(background colour, text contrast) of pixels (N×3) sampled in text boxes."""
        px = np.asarray(px, dtype=np.float32).reshape(-1, 3)
        bg = np.median(px, axis=0)
        return bg, max(float(np.percentile(np.linalg.norm(px - bg, axis=1), 96)), MIN_CONTRAST)

    def limit(self, contrast: float) -> float:
        """The largest colour distance that is still background, for text of `contrast`."""
        return min(self.tol * contrast, self.cap)

    def same(self, image: np.ndarray, bg: np.ndarray, contrast: float) -> np.ndarray:
        """The background mask (uint8 0/1) of an image (H×W×3) for that background."""
        dist = np.linalg.norm(np.asarray(image, dtype=np.float32) - bg, axis=2)
        return (dist < self.limit(contrast)).astype(np.uint8)


#: Text contrast is taken as at least this (BGR units): blurred text on its panel.
MIN_CONTRAST = 30.0


@dataclass
class Panel:
    """A sign panel around a text line: its box (x0, y0, x1, y1, image pixels) and the
    height of the smallest row of glyphs on it that no line read covers (pixels; None when
    every glyph row on it was read)."""

    box: tuple[int, int, int, int]
    unread_height: float | None


def panel_around(image: np.ndarray, line: tuple[float, float, float, float], height: float,
                 window: tuple[int, int, int, int], read: list[tuple[float, float, float, float]] | None = None,
                 norm_height: float = 48.0, rule: ColourRule | None = None) -> Panel | None:
    """The panel behind a text line (`line`: its box; `height`: its text height): the
    region of the line's background colour connected to it, within `window`, closed over
    the glyphs it carries. None when the line has no panel of its own (text on a photo, on
    a poster's texture). With `read` (the boxes of every line read), the panel's glyphs
    outside them that stand in a row of three or more (a word the first read missed: a
    small name under a big one) give `Panel.unread_height`. Analysed at a scale where the
    line is at most `norm_height` pixels high; `rule`: what is the panel's colour (the
    default `ColourRule`)."""
    import cv2

    f = min(1.0, norm_height / max(height, 1e-6))
    wx0, wy0, wx1, wy1 = window
    win = image[wy0:wy1, wx0:wx1]
    if win.size == 0 or win.ndim != 3 or min(win.shape[:2]) * f < 1:
        return None
    if f < 1.0:
        win = cv2.resize(win, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    lx0, ly0, lx1, ly1 = _local(line, window, f, win.shape)
    if lx1 - lx0 < 2 or ly1 - ly0 < 2:
        return None
    rule = rule or ColourRule()
    same = rule.same(win, *rule.background(win[ly0:ly1, lx0:lx1]))
    if height * f >= 12:  # at a few pixels a text height the opening would cut the panel apart
        same = cv2.morphologyEx(same, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(same, connectivity=4)
    lab = labels[ly0:ly1, lx0:lx1].ravel()
    lab = lab[lab > 0]
    if not lab.size:
        return None
    key = int(np.bincount(lab).argmax())
    x, y, w, h = (int(v) for v in stats[key, :4])
    # a panel is mostly its own colour; a region that snakes through the scene (the gaps of
    # a photo's texture) is no panel
    if float(stats[key, cv2.CC_STAT_AREA]) < 0.35 * w * h:
        return None
    x0, y0, x1, y1 = min(x, lx0), min(y, ly0), max(x + w, lx1), max(y + h, ly1)
    unread = None
    if read is not None:
        ink = (labels[y0:y1, x0:x1] != key).astype(np.uint8)
        m = int(np.ceil(0.15 * height * f))  # the read glyphs' edges outside their box
        for box in read:  # what was read is no unread glyph
            bx0, by0, bx1, by1 = _local(box, window, f, win.shape)
            ink[max(0, by0 - y0 - m):max(0, by1 - y0 + m), max(0, bx0 - x0 - m):max(0, bx1 - x0 + m)] = 0
        unread = _row_height(ink, height * f)
        unread = None if unread is None else unread / f
    return Panel((int(x0 / f) + wx0, int(y0 / f) + wy0, int(np.ceil(x1 / f)) + wx0, int(np.ceil(y1 / f)) + wy0), unread)


def _local(box: tuple[float, float, float, float], window: tuple[int, int, int, int], f: float,
           shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    """A box of image pixels in the (scaled) window's pixels, clipped to it."""
    x0, y0, x1, y1 = ((v - o) * f for v, o in zip(box, window[:2] * 2, strict=True))
    return (max(int(round(x0)), 0), max(int(round(y0)), 0),
            min(int(round(x1)), shape[1]), min(int(round(y1)), shape[0]))


def _row_height(ink: np.ndarray, line_height: float) -> float | None:
    """The glyph height of the smallest unread word on a panel, none when there is none:
    a word is a row of three or more glyph-like blobs side by side, or one blob of a
    word's shape (at least twice as wide as high, partly filled: blurred letters run
    together). Only text well under the line's height counts (an arrow or a pictogram
    beside the line is about its size)."""
    import cv2

    if ink.size == 0:
        return None
    _, _, stats, cent = cv2.connectedComponentsWithStats(ink, connectivity=8)
    w, h = stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT]
    x, y, area = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP], stats[1:, cv2.CC_STAT_AREA]
    # a blob touching the panel's edge is the scene around it (a hole in the panel's outline)
    inner = (x > 0) & (y > 0) & (x + w < ink.shape[1]) & (y + h < ink.shape[0])
    small = inner & (h >= 3) & (h < SMALL_TEXT * line_height)
    fill = area / np.maximum(w * h, 1)
    words = small & (w >= 2 * h) & (fill >= 0.25) & (fill <= 0.8)
    heights = [float(v) for v in h[words]]
    # rows of separate glyphs: about a glyph's height, on its row, close; the glyphs sorted
    # top to bottom, so that each one's row is a slice of them (a wall directory's
    # hundreds of glyphs are no all-pairs scan)
    idx = np.nonzero(small & (w <= 2.5 * h))[0]
    idx = idx[np.argsort(cent[idx + 1, 1], kind="stable")]
    cy = cent[idx + 1, 1]
    lo = np.searchsorted(cy, cy - 0.5 * h[idx], side="right")
    up = np.searchsorted(cy, cy + 0.5 * h[idx], side="left")
    for i, a, b in zip(idx, lo, up, strict=True):
        hi = h[i]
        row = idx[a:b][(h[idx[a:b]] > 0.5 * hi) & (h[idx[a:b]] < 2 * hi)]
        if len(row) >= 3 and np.sum(np.diff(np.sort(x[row])) < 2.0 * hi) >= 2:
            heights.append(float(np.median(h[row])))
    return min(heights) if heights else None
