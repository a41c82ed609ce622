"""Sign detector ``text-cluster`` (the default; no model).

Signs are panels of a uniform colour carrying lines of text of similar height, stacked
and aligned, with arrows beside them. The detector
1. clusters the spotted text lines: similar heights, small vertical gaps, overlapping or
   aligned (left, right or centre) horizontal extents;
2. finds each cluster's panel: the panel colour is the median colour inside its text
   boxes; the region of that colour connected to the text (within a window of a few line
   heights) bounds the panel, so arrows and icons beside the text fall inside it;
3. merges clusters that end up on the same panel, and scores a region by how uniform its
   background is.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from signloc import hookimpl
from signloc.plugin_params import Field, PluginParams
from signloc.signs.panels import ColourRule, Panel, panel_around
from signloc.types import SignRegion, TextBox


def _h(b: TextBox) -> float:
    x0, y0, x1, y1 = b.bbox
    return max(y1 - y0, 1.0)


class TextClusterDetector:
    """Groups text lines into sign panels by proximity, alignment and background colour.

    Parameters (``[sign_detector]`` with ``plugin = "text-cluster"``): ``max_line_gap``
    (vertical gap between lines of one sign, in line heights), ``align_tol`` (edge
    alignment tolerance, in line heights), ``height_ratio`` (max ratio of line heights in
    one sign), ``expand_x``/``expand_y`` (how far the panel may extend beyond its text, in
    line heights), ``color_tol`` (colour distance still "panel background", as a fraction
    of the text contrast, at most ``max_color_dist`` in BGR units), ``min_score`` (drop regions whose background is less uniform),
    ``min_chars`` (ignore text boxes with fewer alphanumerics), ``min_text_px`` (the panel
    around lower text is found in its window enlarged to that text height, at most 4×:
    at 6–10 px a 3×3 opening breaks a blade apart and arrows beside the text fall outside).
    """

    def __init__(self, max_line_gap: float = 1.8, align_tol: float = 2.0, height_ratio: float = 1.9,
                 expand_x: float = 4.0, expand_y: float = 1.5, color_tol: float = ColourRule.tol,
                 min_score: float = 0.3, min_chars: int = 2, max_color_dist: float = ColourRule.cap,
                 min_text_px: float = 24.0) -> None:
        if min(max_line_gap, align_tol, expand_x, expand_y, color_tol) < 0 or height_ratio < 1:
            raise ValueError("gaps, tolerances and expansions must be >= 0 and height_ratio >= 1")
        self.max_line_gap = float(max_line_gap)
        self.align_tol = float(align_tol)
        self.height_ratio = float(height_ratio)
        self.expand_x = float(expand_x)
        self.expand_y = float(expand_y)
        self.min_score = float(min_score)
        self.min_chars = int(min_chars)
        self.colours = ColourRule(float(color_tol), float(max_color_dist))
        self.min_text_px = float(min_text_px)

    # ----- clustering -------------------------------------------------------------
    def _linked(self, a: TextBox, b: TextBox) -> bool:
        ax0, ay0, ax1, ay1 = a.bbox
        bx0, by0, bx1, by1 = b.bbox
        ha, hb = _h(a), _h(b)
        if max(ha, hb) / min(ha, hb) > self.height_ratio:
            return False
        h = max(ha, hb)
        vgap = max(0.0, by0 - ay1, ay0 - by1)
        if vgap > self.max_line_gap * h:
            return False
        if vgap == 0.0:  # same row: only when close (a label split into two boxes)
            return max(0.0, bx0 - ax1, ax0 - bx1) < 1.5 * h
        overlap = min(ax1, bx1) - max(ax0, bx0) > 0
        tol = self.align_tol * h
        aligned = (abs(ax0 - bx0) < tol or abs(ax1 - bx1) < tol
                   or abs((ax0 + ax1) / 2 - (bx0 + bx1) / 2) < tol)
        return overlap or aligned

    def clusters(self, texts: list[TextBox], image: np.ndarray | None = None) -> list[list[TextBox]]:
        """Groups of text boxes that look like the lines of one sign (with the image: on
        backgrounds of the same colour)."""
        boxes = [t for t in texts if sum(c.isalnum() for c in t.text) >= self.min_chars]
        n = len(boxes)
        colors = [_box_colors(image, b) for b in boxes] if image is not None else None
        parent = list(range(n))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for i in range(n):
            for j in range(i + 1, n):
                if self._linked(boxes[i], boxes[j]) and (colors is None or _same_panel(colors[i], colors[j])):
                    parent[find(i)] = find(j)
        groups: dict[int, list[TextBox]] = {}
        for i in range(n):
            groups.setdefault(find(i), []).append(boxes[i])
        return list(groups.values())

    # ----- panels -----------------------------------------------------------------
    def _panels(self, image: np.ndarray, group: list[TextBox]) -> list[tuple[tuple[float, float, float, float], float, list[TextBox]]]:
        """The panel(s) behind a cluster of lines: (box, score, lines) per connected region
        of the panel colour — lines on separate blades of one post are separate signs."""
        import cv2

        H, W = image.shape[:2]
        bb = np.array([t.bbox for t in group])
        x0, y0, x1, y1 = bb[:, 0].min(), bb[:, 1].min(), bb[:, 2].max(), bb[:, 3].max()
        h = float(np.median([_h(t) for t in group]))
        wx0 = int(max(0, x0 - self.expand_x * h))
        wy0 = int(max(0, y0 - self.expand_y * h))
        wx1 = int(min(W, x1 + self.expand_x * h))
        wy1 = int(min(H, y1 + self.expand_y * h))
        win = image[wy0:wy1, wx0:wx1]
        # small text (a far sign, a low-resolution frame): the panel's shape is analysed
        # enlarged, where the morphology below does not close it up or cut it apart
        f = min(self.min_text_px / h, 4.0) if 0 < h < self.min_text_px else 1.0
        if f > 1.0:
            win = cv2.resize(win, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
        win = win.astype(np.float32)
        h *= f
        ox, oy = int(wx0 * f), int(wy0 * f)  # the window's corner in enlarged pixels
        samples = []
        rects = []
        for t in group:
            bx0, by0, bx1, by1 = (int(round(v)) for v in np.asarray(t.bbox) * f)
            bx0, by0 = max(bx0 - ox, 0), max(by0 - oy, 0)
            bx1, by1 = min(bx1 - ox, win.shape[1]), min(by1 - oy, win.shape[0])
            rects.append((bx0, by0, bx1, by1))
            if bx1 - bx0 >= 2 and by1 - by0 >= 2:
                samples.append(win[by0:by1, bx0:bx1].reshape(-1, 3))
        whole = (float(x0), float(y0), float(x1), float(y1))
        if not samples:
            return [(whole, 0.0, group)]
        same = self.colours.same(win, *self.colours.background(np.concatenate(samples)))
        same = cv2.morphologyEx(same, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        num, labels, _, _ = cv2.connectedComponentsWithStats(same, connectivity=4)
        # each line belongs to the panel-coloured region that fills most of its box
        owner: dict[int, list[TextBox]] = {}
        for t, (bx0, by0, bx1, by1) in zip(group, rects, strict=True):
            lab = labels[by0:by1, bx0:bx1].ravel()
            lab = lab[lab > 0]
            key = int(np.bincount(lab).argmax()) if lab.size else 0
            owner.setdefault(key, []).append(t)
        k = max(3, int(h / 4) | 1)
        out = []
        for key, members in owner.items():
            mb = np.array([t.bbox for t in members])
            mx0, my0, mx1, my1 = mb[:, 0].min(), mb[:, 1].min(), mb[:, 2].max(), mb[:, 3].max()
            if key == 0:
                out.append(((float(mx0), float(my0), float(mx1), float(my1)), 0.0, members))
                continue
            region = cv2.morphologyEx((labels == key).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8))
            ys, xs = np.nonzero(region)
            px0, py0 = min(mx0, (xs.min() + ox) / f), min(my0, (ys.min() + oy) / f)
            px1, py1 = max(mx1, (xs.max() + 1 + ox) / f), max(my1, (ys.max() + 1 + oy) / f)
            inside = same[int(py0 * f - oy):int(py1 * f - oy), int(px0 * f - ox):int(px1 * f - ox)]
            score = float(inside.mean()) if inside.size else 0.0
            out.append(((float(px0), float(py0), float(px1), float(py1)), score, members))
        return out

    def detect(self, image: np.ndarray, texts: list[TextBox]) -> list[SignRegion]:
        """Sign regions, largest first, each with the text boxes whose centre lies inside."""
        regions: list[SignRegion] = []
        for group in self.clusters(list(texts), image):
            for box, score, _members in self._panels(image, group):
                if score >= self.min_score:
                    regions.append(SignRegion(box, score, []))
        regions = _merge(regions)
        # a line belongs to the smallest region around it: a plaque on a facade whose
        # colour region is the whole frame is a sign of its own
        for t in texts:
            cx, cy = float(np.mean(t.quad[:, 0])), float(np.mean(t.quad[:, 1]))
            around = [r for r in regions if r.box[0] <= cx <= r.box[2] and r.box[1] <= cy <= r.box[3]]
            if around:
                min(around, key=_area).texts.append(t)
        regions = self._join_rows(image, [r for r in regions if r.texts])
        regions.sort(key=lambda r: -_area(r))
        return regions

    def panel_around(self, image: np.ndarray, line: tuple[float, float, float, float], height: float,
                     window: tuple[int, int, int, int],
                     read: list[tuple[float, float, float, float]] | None = None) -> Panel | None:
        """The sign panel behind a text line (`panels.panel_around`) by this detector's
        colour rule (``color_tol``, ``max_color_dist``): the panel the spotter's second read
        (``refine``) enlarges."""
        return panel_around(image, line, height, window, read, rule=self.colours)

    def _join_rows(self, image: np.ndarray, regions: list[SignRegion]) -> list[SignRegion]:
        """Regions stacked on one panel joined into one sign: rows of a tall sign set far
        apart (each name under a row the OCR could not read: another script, a pictogram,
        an arrow) come out as regions of their own, each holding only a part of the sign —
        and the arrow of a group of rows in the region of another. Two regions are rows of
        one panel when they overlap sideways, their backgrounds are one colour and the band
        between their lines is of that colour too (two signs one above the other have the
        wall between them; the blades of a post, the sky)."""
        cache: dict[int, tuple[SignRegion, tuple[np.ndarray, float] | None]] = {}

        def colors(r: SignRegion) -> tuple[np.ndarray, float] | None:
            # once per region: the pairs are scanned again after every join
            hit = cache.get(id(r))
            if hit is None or hit[0] is not r:
                hit = cache[id(r)] = (r, _region_colors(image, r))
            return hit[1]

        return _merge_pairs(regions, lambda a, b: self._one_panel(image, a, b, colors))

    def _one_panel(self, image: np.ndarray, upper: SignRegion, lower: SignRegion,
                   colors: Callable[[SignRegion], tuple[np.ndarray, float] | None] | None = None) -> bool:
        """Whether `lower` continues the panel of `upper` below it (see `_join_rows`);
        `colors`: a region's (background, contrast), `_region_colors` by default."""
        ua, la = upper.box, lower.box
        if not ua[1] <= la[1] or la[3] <= ua[3]:
            return False
        overlap = min(ua[2], la[2]) - max(ua[0], la[0])
        if overlap < 0.5 * min(ua[2] - ua[0], la[2] - la[0]):
            return False
        h = min(float(np.median([_h(t) for t in r.texts])) for r in (upper, lower))
        top = max(t.bbox[3] for t in upper.texts)  # the band between the two regions' lines
        bottom = min(t.bbox[1] for t in lower.texts)
        if bottom - top > 2 * self.max_line_gap * h + (la[1] - ua[3] if la[1] > ua[3] else 0.0):
            return False
        colors = colors or (lambda r: _region_colors(image, r))
        cu, cl = colors(upper), colors(lower)
        if cu is None or cl is None or not _same_panel(cu, cl):
            return False
        x0, x1 = int(max(0, ua[0], la[0])), int(min(ua[2], la[2]))
        # the strip between the two panels as found (the wall between two signs), else,
        # when they touch, the band between their lines
        y0, y1 = (int(max(0, ua[3])), int(np.ceil(la[1]))) if la[1] - ua[3] >= 2 else (int(max(0, min(top, bottom))), int(max(top, bottom)))
        if x1 - x0 < 2:
            return False  # no shared column inside the image
        band = image[y0:y1, x0:x1].reshape(-1, 3).astype(np.float32)
        if band.shape[0] < 4:
            return True  # the lines touch: one panel's rows
        tol = self.colours.limit(min(cu[1], cl[1]))
        # mostly panel colour: the band may carry what the OCR did not read
        return float(np.mean(np.linalg.norm(band - cu[0], axis=1) < tol)) >= 0.6


def _box_colors(image: np.ndarray, b: TextBox) -> tuple[np.ndarray, float] | None:
    """(median colour, contrast) inside a text box: its background and how far text is."""
    H, W = image.shape[:2]
    x0, y0, x1, y1 = (int(round(v)) for v in b.bbox)
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(W, x1), min(H, y1)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return ColourRule.background(image[y0:y1, x0:x1])


def _region_colors(image: np.ndarray, r: SignRegion) -> tuple[np.ndarray, float] | None:
    """(background colour, contrast) of a region: the median colour of its box (the panel
    is most of it; the boxes of small blurred lines are mostly ink), its lines' contrast."""
    cols = [c for c in (_box_colors(image, t) for t in r.texts) if c is not None]
    x0, y0, x1, y1 = (int(round(v)) for v in r.box)
    box = image[max(0, y0):max(0, y1), max(0, x0):max(0, x1)].reshape(-1, 3)
    if not cols or box.shape[0] < 4:
        return None
    return np.median(box, axis=0).astype(np.float32), float(np.median([c[1] for c in cols]))


def _same_panel(a: tuple[np.ndarray, float] | None, b: tuple[np.ndarray, float] | None) -> bool:
    if a is None or b is None:
        return True
    return float(np.linalg.norm(a[0] - b[0])) < min(0.35 * min(a[1], b[1]), 50.0)


#: A region merges into another that holds it only when at least this share of its size.
MIN_MERGE_SHARE = 0.02


def _area(r: SignRegion) -> float:
    return (r.box[2] - r.box[0]) * (r.box[3] - r.box[1])


def _merge(regions: list[SignRegion]) -> list[SignRegion]:
    """Merge regions that overlap much (clusters on the same panel)."""

    def overlapping(ra: SignRegion, rb: SignRegion) -> bool:
        a, b = ra.box, rb.box
        inter = max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
        small, big = sorted((_area(ra), _area(rb)))
        # a small panel well inside a region many times its size (a facade, the scene
        # around a plaque) is a sign of its own, not a part of that region
        return small > 0 and inter / small > 0.5 and small >= MIN_MERGE_SHARE * big

    return _merge_pairs(regions, overlapping)


def _merge_pairs(regions: list[SignRegion], joinable: Callable[[SignRegion, SignRegion], bool]) -> list[SignRegion]:
    """`regions` with every pair that `joinable` accepts (either way round: `joinable(a, b)`
    joins a and b as a then b) made one region, until none is left: the boxes' union, the
    better score, both regions' lines. A pair found apart is not tested again while both
    stand (a join makes one new region, tested against the others): a wall directory of
    hundreds of lines is no rescan of every pair after every join."""
    alive = list(regions)
    kept = list(alive)  # every region made: their ids stay theirs while `apart` holds them
    apart: set[tuple[int, int]] = set()
    i = 0
    while i < len(alive):
        a = alive[i]
        for j, b in enumerate(alive):
            pair = (min(id(a), id(b)), max(id(a), id(b)))
            if j == i or pair in apart:
                continue
            first, second = (a, b) if joinable(a, b) else (b, a) if joinable(b, a) else (None, None)
            if first is None or second is None:
                apart.add(pair)
                continue
            box = (min(a.box[0], b.box[0]), min(a.box[1], b.box[1]), max(a.box[2], b.box[2]), max(a.box[3], b.box[3]))
            joined = SignRegion(box, max(a.score, b.score), first.texts + second.texts)
            kept.append(joined)
            alive[i] = joined
            del alive[j]
            i -= int(j < i)  # where the new region now stands: test it against every other first
            break
        else:
            i += 1
    return alive


class TextClusterParams(PluginParams):
    max_line_gap: float = Field(1.8, ge=0, description="vertical gap between lines of one sign, "
                                "in line heights")
    align_tol: float = Field(2.0, ge=0, description="edge alignment tolerance, in line heights")
    height_ratio: float = Field(1.9, ge=1, description="largest ratio of line heights in one sign")
    expand_x: float = Field(4.0, ge=0, description="how far the panel may extend beyond its text "
                            "sideways, in line heights")
    expand_y: float = Field(1.5, ge=0, description="the same, up and down")
    color_tol: float = Field(ColourRule.tol, ge=0, description="colour distance still 'panel background', "
                             "as a share of the text contrast (the spotter's panel read too)")
    min_score: float = Field(0.3, description="drop regions whose background is less uniform")
    min_chars: int = Field(2, description="ignore text boxes with fewer alphanumerics")
    max_color_dist: float = Field(ColourRule.cap, ge=0, description="cap of color_tol in BGR units")
    min_text_px: float = Field(24.0, ge=0, description="panels around lower text (pixels) are "
                               "analysed enlarged, at most 4 times (0: never)")


@hookimpl
def register_sign_detectors(register):
    register("text-cluster", TextClusterDetector, params=TextClusterParams,
             description="groups text lines and arrows into sign panels (no model)")
