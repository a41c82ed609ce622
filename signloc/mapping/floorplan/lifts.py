"""Lifts by their symbol: a crossed box (a rectangle with both diagonals drawn), or a
plain box that a label names a lift (`find_labelled_boxes`).

The symbol is found in the drawing itself, not in the areas: on a venue map a lift box
drawn in the corridor colour is part of the corridor (its thin outline is bridged like a
fire door), so the area test (`portals.has_lift_symbol`) never sees it. The two
diagonals cut the box into four triangles, each a free region filling half its bounding
box, with its apex at the box's centre: four (or three, where a label covers one)
triangles whose apexes meet make a lift. `add_lift_areas` then makes each box an area
of its own (category ``lift``), cut out of the area it was drawn in.
Coordinates are working pixels: x = column, y = row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from signloc.mapping.floorplan import areas as A
from signloc.mapping.floorplan import preprocess as pre


@dataclass(frozen=True)
class LiftBox:
    """A crossed box: its inside (x0, y0, x1, y1, working pixels; x1/y1 exclusive)."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))


def stroke_strength(rgb: np.ndarray, ink: np.ndarray, px_per_m: float,
                    contrast: float = 40.0) -> np.ndarray:
    """How much each pixel is a drawn stroke, in [0, 1]: ink, or darker than the lightest
    pixel within 0.15 m by up to `contrast` luma levels (a lift's cross and outline are
    often drawn faint and thin)."""
    import cv2

    luma = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    k = pre.disk(max(2.0, 0.15 * px_per_m)).astype(np.uint8)
    bh = cv2.morphologyEx(luma, cv2.MORPH_BLACKHAT, k).astype(np.float32)
    return np.maximum(np.minimum(bh * (1.0 / contrast), 1.0), (ink >= 0.5).astype(np.float32))


def _cross_centres(dark: np.ndarray, darkd: np.ndarray, px_per_m: float, arm_m: float = 0.3,
                   min_diag: float = 0.6, max_fill: float = 0.6,
                   max_clear: float = 0.2) -> np.ndarray:
    """Points where two diagonal strokes cross: both diagonals through the point, `arm_m`
    each way, on a stroke (`darkd`, a pixel's slack: at least `min_diag` on average), in
    a neighbourhood that is not a solid fill or a wall (`dark` at most `max_fill`);
    local maxima 0.4 m apart: (n, 2) x/y."""
    import cv2

    n = max(2, int(round(arm_m * px_per_m)))
    k = np.eye(2 * n + 1, dtype=np.float32) / (2 * n + 1)
    c = np.minimum(cv2.filter2D(darkd, -1, k), cv2.filter2D(darkd, -1, k[:, ::-1].copy()))
    c[(c < min_diag) | (cv2.blur(dark, (2 * n + 1, 2 * n + 1)) > max_fill)] = 0
    c = cv2.GaussianBlur(c, (0, 0), 1.0)  # no plateaus: one peak per crossing
    win = max(3, int(0.4 * px_per_m) | 1)
    peak = (c >= 0.5 * min_diag) & (c >= cv2.dilate(c, np.ones((win, win), np.uint8)))
    ys, xs = np.nonzero(peak)
    # the four quarters between the diagonals are empty: each axis ray from the centre
    # passes a clear pixel between 0.2 and 0.5 m out
    h, w = dark.shape
    ok = np.ones(len(xs), bool)
    dists = range(max(2, int(0.2 * px_per_m)), max(3, int(round(0.5 * px_per_m))) + 1)
    for ux, uy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ok &= np.min([dark[np.clip(ys + uy * d, 0, h - 1), np.clip(xs + ux * d, 0, w - 1)]
                      for d in dists], axis=0) <= max_clear
    return np.c_[xs[ok], ys[ok]]


def _box_scores(dark: np.ndarray, darkd: np.ndarray, along: tuple[np.ndarray, np.ndarray],
                cx: np.ndarray, cy: np.ndarray, a: np.ndarray, b: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For crossings (cx, cy) (N,) and half sides (a, b) (K,): the mean stroke strength
    along the weakest diagonal arm, along the best three sides, and the largest inside
    the four triangles, each (N, K)."""
    h, w = dark.shape
    X, Y = cx[:, None, None].astype(np.float32), cy[:, None, None].astype(np.float32)
    A_, B_ = a[None, :, None].astype(np.float32), b[None, :, None].astype(np.float32)

    def mean_at(img: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        xi = np.clip(np.rint(xs).astype(np.int32), 0, w - 1)
        yi = np.clip(np.rint(ys).astype(np.int32), 0, h - 1)
        return img[yi, xi].mean(axis=-1)

    t = np.linspace(0.15, 0.9, 12, dtype=np.float32)
    diag = np.minimum.reduce([mean_at(darkd, X + sx * A_ * t, Y + sy * B_ * t)
                              for sx, sy in ((1, 1), (-1, -1), (1, -1), (-1, 1))])
    u = np.linspace(-0.85, 0.85, 14, dtype=np.float32)
    horiz, vert = along
    four = np.sort(np.stack([mean_at(horiz, X + A_ * u, Y - B_ + 0 * u),
                             mean_at(horiz, X + A_ * u, Y + B_ + 0 * u),
                             mean_at(vert, X - A_ + 0 * u, Y + B_ * u),
                             mean_at(vert, X + A_ + 0 * u, Y + B_ * u)]), axis=0)
    sides = four[1:].mean(axis=0)  # the best three: a door side may be open
    v = np.linspace(-0.35, 0.35, 5, dtype=np.float32)
    inside = np.maximum.reduce(
        [mean_at(dark, X + A_ * v, Y + sy * 0.55 * B_ + 0 * v) for sy in (-1, 1)]
        + [mean_at(dark, X + sx * 0.55 * A_ + 0 * v, Y + B_ * v) for sx in (-1, 1)])
    # the axes through the centre cross no stroke between the cross and the sides (stair
    # treads and grids, which a diagonal also runs along, do)
    r = np.linspace(0.4, 0.8, 6, dtype=np.float32)
    axes = np.maximum.reduce([mean_at(darkd, X + sx * A_ * r, Y + 0 * r) for sx in (-1, 1)]
                             + [mean_at(darkd, X + 0 * r, Y + sy * B_ * r) for sy in (-1, 1)])
    return diag, sides, np.maximum(inside, axes)


def _best_boxes(dark: np.ndarray, darkd: np.ndarray, along: tuple[np.ndarray, np.ndarray],
                centres: np.ndarray, px_per_m: float, min_side_m: float, max_side_m: float,
                min_diag: float = 0.75, min_sides: float = 0.8, max_inside: float = 0.6,
                batch: int = 256) -> list[tuple[float, LiftBox]]:
    """For each crossing, the rectangle centred on it whose diagonals and sides are drawn
    and whose triangles are empty (`_box_scores`: diagonals at least `min_diag`, sides
    `min_sides` — `darkd` and `along` give a pixel's slack, `along` only across a side so
    that the crossings of a diagonal grid do not make one — inside at most `max_inside`),
    sides `min_side_m` to `max_side_m`, no more than 2:1: [(score, box)]."""
    step = max(1.0, 0.15 * px_per_m)
    half = np.arange(0.5 * min_side_m * px_per_m, 0.5 * max_side_m * px_per_m + 1e-6, step)
    A_, B_ = np.meshgrid(half, half, indexing="ij")
    ok = np.maximum(A_, B_) <= 2.0 * np.minimum(A_, B_)
    a, b = A_[ok], B_[ok]
    out = []
    for s in range(0, len(centres), batch):
        cx, cy = centres[s:s + batch, 0], centres[s:s + batch, 1]
        diag, sides, inside = _box_scores(dark, darkd, along, cx, cy, a, b)
        good = (diag >= min_diag) & (sides >= min_sides) & (inside <= max_inside)
        score = np.where(good, diag + sides - inside, -np.inf)
        k = np.argmax(score, axis=1)
        for i in np.flatnonzero(good.any(axis=1)):
            ak, bk = float(a[k[i]]), float(b[k[i]])
            x, y = float(cx[i]), float(cy[i])
            out.append((float(score[i, k[i]]), LiftBox(int(round(x - ak)), int(round(y - bk)),
                                                      int(round(x + ak)) + 1, int(round(y + bk)) + 1)))
    return out


def find_lift_boxes(rgb: np.ndarray, ink: np.ndarray, px_per_m: float,
                    min_side_m: float = 0.7, max_side_m: float = 3.0) -> list[LiftBox]:
    """Crossed boxes: at each crossing of two diagonal strokes (`_cross_centres`), the
    best drawn rectangle with those diagonals (`_best_boxes`); overlapping ones: the best."""
    import cv2

    dark = stroke_strength(rgb, ink, px_per_m)
    darkd = cv2.dilate(dark, np.ones((3, 3), np.uint8))
    along = (cv2.dilate(dark, np.ones((3, 1), np.uint8)), cv2.dilate(dark, np.ones((1, 3), np.uint8)))
    found = _best_boxes(dark, darkd, along, _cross_centres(dark, darkd, px_per_m), px_per_m,
                        min_side_m, max_side_m)
    return add_new_boxes([], [b for _, b in sorted(found, key=lambda r: -r[0])])


def overlaps(b: LiftBox, boxes: list[LiftBox]) -> bool:
    """Whether box `b` overlaps any of `boxes`."""
    return any(o.x0 < b.x1 and b.x0 < o.x1 and o.y0 < b.y1 and b.y0 < o.y1 for o in boxes)


def add_new_boxes(boxes: list[LiftBox], more: list[LiftBox]) -> list[LiftBox]:
    """`boxes` and, one by one, each of `more` that overlaps none found so far (two OCR
    lines in one box give one lift)."""
    out = list(boxes)
    for b in more:
        if not overlaps(b, out):
            out.append(b)
    return out


def find_labelled_boxes(texts: list, rgb: np.ndarray, ink: np.ndarray, px_per_m: float,
                        min_side_m: float = 0.7, max_side_m: float = 3.0,
                        seal_m: tuple[float, ...] = (0.3, 0.45, 0.6),
                        max_aspect: float = 2.5) -> list[LiftBox]:
    """Lifts drawn as a plain box (no cross) where the plan says so: an OCR line that
    names a lift (`portals.category_from_label`: "Aufzug", "Personenaufzug", "Lift",
    "Elevator") inside a box of drawn strokes (`stroke_strength`, faint ones too; the
    label's own glyphs left out) `min_side_m` to `max_side_m` a side, at most
    `max_aspect` long for its width. The box is the free region around the label, sealed
    over its door by the smallest of `seal_m` that closes it; a label in open space, or
    in a room larger than a lift, gives none. A small box with no such label is no lift."""
    from signloc.mapping.floorplan.portals import category_from_label

    named = [tb for tb in texts if category_from_label(str(tb.text)) == "lift"]
    if not named:
        return []
    q = px_per_m
    drawn = stroke_strength(rgb, ink, q) >= 0.5
    h, w = drawn.shape
    half = int(np.ceil(max_side_m * q)) + 2
    out: list[LiftBox] = []
    for tb in named:
        quad = np.asarray(tb.quad, np.float64)
        cx, cy = (float(v) for v in quad.mean(axis=0))
        x0, y0 = max(0, int(cx) - half), max(0, int(cy) - half)
        sub = drawn[y0:min(h, int(cy) + half + 1), x0:min(w, int(cx) + half + 1)].copy()
        (qx0, qy0), (qx1, qy1) = quad.min(axis=0) - 1, quad.max(axis=0) + 1
        sub[max(0, int(qy0) - y0):max(0, int(np.ceil(qy1)) - y0 + 1),
            max(0, int(qx0) - x0):max(0, int(np.ceil(qx1)) - x0 + 1)] = False  # the glyphs
        box = _box_around(sub, (int(round(cy)) - y0, int(round(cx)) - x0), q, seal_m)
        if box is None:
            continue
        bx0, by0, bx1, by1 = box
        sides = sorted((bx1 - bx0, by1 - by0))
        if (sides[0] >= min_side_m * q and sides[1] <= max_side_m * q
                and sides[1] <= max_aspect * sides[0]):
            out.append(LiftBox(bx0 + x0, by0 + y0, bx1 + x0, by1 + y0))
    return out


def _box_around(barrier: np.ndarray, at: tuple[int, int], px_per_m: float,
                seal_m: tuple[float, ...]) -> tuple[int, int, int, int] | None:
    """The bounding box (x0, y0, x1, y1; exclusive ends) of the free region of `barrier`
    around pixel `at` (row, col), sealed over openings by the smallest radius of `seal_m`
    for which it does not reach the window's edge; None if none closes it."""
    r0, c0 = at
    for m in seal_m:
        r = max(1.0, m * px_per_m)
        free = ~A._cv_morph(barrier, "dilate", r)
        lab, _ = ndi.label(free)
        if not (0 <= r0 < lab.shape[0] and 0 <= c0 < lab.shape[1]):
            return None
        k = lab[r0, c0]
        if k == 0:  # the label's centre sealed over: the nearest free pixel's region
            d, (ii, jj) = ndi.distance_transform_edt(lab == 0, return_indices=True)
            if d[r0, c0] > r + 2:
                continue
            k = lab[ii[r0, c0], jj[r0, c0]]
        core = lab == k
        if core[0].any() or core[-1].any() or core[:, 0].any() or core[:, -1].any():
            continue  # open to the window's edge: not enclosed at this seal
        grown = A._cv_morph(core, "dilate", r) & ~barrier
        rr, cc = np.nonzero(grown)
        return int(cc.min()), int(rr.min()), int(cc.max()) + 1, int(rr.max()) + 1
    return None


def add_lift_areas(seg: A.Segmentation, boxes: list[LiftBox], px_per_m: float,
                   grow_m: float = 0.6, own_share: float = 0.6) -> list[int]:
    """Make each lift box an area of category ``lift`` (returns their ids).

    An area that the box covers mostly (`own_share` of its pixels: the lift's own room,
    or a lift box of the corridor colour walled off on its own) becomes the lift.
    Otherwise the lift is the box (its cross and outline strokes included), the free
    space of no area around it within `grow_m` (the rest of the shaft, up to its walls and
    door) and the pixels within `grow_m` of the area it was drawn in (its outline strokes,
    which the walkable mask bridged), cut out of that area; that area's pixels along the
    cut become gaps: the lift's door where it opens onto it.
    """
    out: list[int] = []
    changed: set[int] = set()
    h, w = seg.labels.shape
    g = int(round(grow_m * px_per_m))
    for b in boxes:
        x0, y0, x1, y1 = max(0, b.x0 - g), max(0, b.y0 - g), min(w, b.x1 + g), min(h, b.y1 + g)
        sub, gaps = seg.labels[y0:y1, x0:x1], seg.gaps[y0:y1, x0:x1]
        inside = np.zeros(sub.shape, bool)
        inside[b.y0 - y0:b.y1 - y0, b.x0 - x0:b.x1 - x0] = True
        labs, counts = np.unique(sub[inside & (sub > 0)], return_counts=True)
        known = np.isin(labs, list(seg.areas))
        labs, counts = labs[known], counts[known]
        host = int(labs[np.argmax(counts)]) if len(labs) else 0
        if host and counts.max() >= own_share * seg.areas[host].area_px:
            a = seg.areas[host]
            a.traversable, a.category = False, "lift"
            out.append(host)
            continue
        # the whole box (its cross and outline strokes included: the shaft), and the
        # host's pixels around it (outline strokes the walkable mask bridged)
        cut = inside & ((sub == 0) | (sub == host))
        if cut.sum() < 0.5 * inside.sum():  # mostly another area's: not this lift's
            continue
        if host:
            cut |= sub == host
        # and the free space of the shaft around the box, up to its walls and its door
        # (the door's gap, next to another area, stays a gap)
        others = A._cv_morph((sub > 0) & ~cut, "dilate", 2.0)
        free, n = ndi.label((sub == 0) & gaps & ~others)
        if n:
            touch = np.unique(free[A._cv_morph(inside, "dilate", 1.5) & (free > 0)])
            cut |= np.isin(free, touch[touch > 0])
        new = int(seg.labels.max()) + 1
        sub[cut] = new
        gaps[cut] = False
        if host:  # the host's pixels along the cut: unlabelled, the gap between the two
            rim = A._cv_morph(cut, "dilate", 1.0) & ~cut & (sub == host)
            sub[rim] = 0
            gaps |= rim
            changed.add(host)
        changed.add(new)
        seg.areas[new] = A.Area(new, A.box_polygon(b.x0, b.y0, b.x1, b.y1), float(cut.sum()),
                                float(min(b.x1 - b.x0, b.y1 - b.y0)), category="lift")
        out.append(new)
    if changed:
        A.refresh_areas(seg, changed)
    return out


def clear_symbols(boxes: list[LiftBox], *masks: np.ndarray) -> None:
    """Clear the lift symbols (cross and outline inside each box) from stroke masks in
    place: a symbol is no barrier (the lift's access edge starts on its cross)."""
    for b in boxes:
        for m in masks:
            m[b.y0:b.y1, b.x0:b.x1] = False
