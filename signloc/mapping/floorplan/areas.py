"""Enclosed areas of a plan (connected components → shapely polygons) and their classes.

Rooms are told apart from traversable spaces (corridors, lobbies) by colour (venue maps:
the walkable fill), by connectivity (how many other areas open onto them through door
gaps) and by shape (thinness = area / width²; a corridor is long for its width).
Coordinates here are working pixels: x = column, y = row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from scipy import ndimage as ndi
from shapely.geometry import MultiPolygon, Polygon

from signloc.mapping.floorplan.preprocess import _wide, disk, remove_small_components

#: wall-thick pieces shorter than this (diagonal, metres) standing alone are furniture
_FREE_WALL_M = 1.0


@dataclass
class Area:
    """One enclosed area (label `id` in the label image)."""

    id: int
    polygon: Polygon
    area_px: float
    width_px: float  # twice the largest inscribed radius
    traversable: bool = False
    neighbours: set[int] = field(default_factory=set)
    category: str = "room"
    label: str | None = None

    @property
    def thinness(self) -> float:
        return self.area_px / max(self.width_px, 1.0) ** 2


@dataclass
class Segmentation:
    """Label image of areas, gap pixels between them, and the areas by id."""

    labels: np.ndarray  # int32, 0 = none
    gaps: np.ndarray  # bool: free pixels closed off from every area (door openings, corners)
    areas: dict[int, Area]
    footprint: np.ndarray  # bool: the building's outline, filled
    contacts: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] | None = None  # gap_contacts
    # doors between two rooms found from their swings (`add_swing_contacts`):
    # gap_contacts items that `room_gap_contacts` gives, in place of gaps at the same door
    swing_contacts: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = field(
        default_factory=list)
    swing_merge_px: float = 0.0  # a gap contact this close to a swing contact is that door


def _cv_morph(mask: np.ndarray, op: str, radius_px: float) -> np.ndarray:
    import cv2

    if radius_px < 0.5:
        return mask.copy()
    k = disk(radius_px).astype(np.uint8)
    code = {"close": cv2.MORPH_CLOSE, "open": cv2.MORPH_OPEN, "dilate": cv2.MORPH_DILATE,
            "erode": cv2.MORPH_ERODE}[op]
    return cv2.morphologyEx(mask.astype(np.uint8), code, k).astype(bool)


def fill_small_holes(mask: np.ndarray, max_area_px: float) -> np.ndarray:
    """Fill holes (background not reachable from the border) smaller than `max_area_px`."""
    holes = ndi.binary_fill_holes(mask) & ~mask
    lab, n = ndi.label(holes)
    if n == 0:
        return mask
    sizes = np.bincount(lab.ravel())
    small = sizes <= max_area_px
    small[0] = False
    return mask | small[lab]


def footprint_mask(walls: np.ndarray, walkable: np.ndarray | None, px_per_m: float,
                   gap_m: float = 2.0, outside_gap_m: float = 8.0, crop_span_m: float = 15.0,
                   polygon_px: np.ndarray | None = None) -> np.ndarray:
    """The building outline, filled, from the drawing's outer contour.

    Walls (and walkable fills) are closed over openings up to `gap_m` and their holes
    filled; small separate pieces (legends, scale bars) are dropped. Openings up to
    `outside_gap_m` in the outer contour (double doors, arcades, open walkways) do not let
    the outside in: a pocket the wider closing adds counts as inside when the building
    encloses most of its boundary. Where the drawing is cropped (walls run into the image
    edge), the crop edge closes the outline (a corridor cut by the crop stays inside).
    A frame line drawn around the whole image (`frame_band`) is no wall: the outline is
    found inside it. `polygon_px` (x/y working pixels: a user polygon, a registered OSM footprint) replaces
    all of this.
    """
    if polygon_px is not None:
        return polygon_mask(walls.shape, polygon_px)
    top, bottom, left, right = frame_band(walls)
    if top:  # a frame around the image (all four sides): the image is inside it
        h, w = walls.shape
        inner = (slice(top, h - bottom), slice(left, w - right))
        return np.pad(footprint_mask(walls[inner], None if walkable is None else walkable[inner],
                                     px_per_m, gap_m, outside_gap_m, crop_span_m),
                      ((top, bottom), (left, right)))
    drawn = walls.copy()
    if walkable is not None:
        drawn |= walkable
    drawn |= crop_edges(walls, crop_span_m * px_per_m)
    strict = _keep_large(ndi.binary_fill_holes(_close_padded(drawn, 0.5 * gap_m * px_per_m)))
    if outside_gap_m <= gap_m:
        return strict
    return strict | enclosed_pockets(strict, drawn, 0.5 * outside_gap_m * px_per_m)


def frame_band(ink: np.ndarray, max_px: int = 6, full: float = 0.9) -> tuple[int, int, int, int]:
    """How many rows (top, bottom) and columns (left, right) of a frame line drawn along
    the image's edges: outer lines each at least `full` ink, up to `max_px` deep, on all
    four sides; none where a side has none (an outer wall along one edge of a cropped
    plan is a wall, not a frame)."""

    def depth(lines: np.ndarray) -> int:
        k = 0
        while k < min(max_px, len(lines) // 4) and lines[k].mean() >= full:
            k += 1
        return k

    band = (depth(ink), depth(ink[::-1]), depth(ink.T), depth(ink.T[::-1]))
    return band if all(band) else (0, 0, 0, 0)


def _close_padded(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """A closing that treats the image's surroundings as empty (cv2 erodes nothing at the
    image edge, so a plain closing fills everything within its radius of the edge)."""
    r = int(np.ceil(radius_px)) + 1
    return _cv_morph(np.pad(mask, r), "close", radius_px)[r:-r, r:-r]


def _keep_large(filled: np.ndarray, frac: float = 0.02) -> np.ndarray:
    lab, n = ndi.label(filled)
    if n == 0:
        return filled
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    keep = sizes >= frac * sizes.max()
    keep[0] = False
    return keep[lab]


def edge_share(mask: np.ndarray, margin_px: float) -> float:
    """The share of `mask`'s pixels in pieces (8-connected) that come within `margin_px`
    of the image edge."""
    import cv2

    n, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return 0.0
    k = max(1, int(round(margin_px)))
    edge = np.unique(np.r_[lab[:k].ravel(), lab[-k:].ravel(), lab[:, :k].ravel(),
                           lab[:, -k:].ravel()])
    sizes = np.bincount(lab.ravel(), minlength=n)
    return float(sizes[edge[edge > 0]].sum() / max(1, sizes[1:].sum()))


def ground_colours(rgb: np.ndarray, walkable: np.ndarray, colours: list[np.ndarray],
                   tol: float, margin_px: float, min_share: float = 0.4) -> list[bool]:
    """Which fill `colours` are the ground the building stands on (the paper, lawns,
    squares), not room fills: at least `min_share` of the colour's pixels lie in pieces
    that reach the image's margin (`edge_share`). A room fill reaches it only where the
    crop cuts a room; courtyards in a ground colour go with it."""
    from signloc.mapping.floorplan.preprocess import color_mask

    return [edge_share(color_mask(rgb, tuple(c), tol) & ~walkable, margin_px) >= min_share
            for c in colours]


def polygon_mask(shape: tuple[int, ...], polygon_px: np.ndarray) -> np.ndarray:
    """Bool mask of a polygon given as x/y pixel vertices."""
    import cv2

    m = np.zeros(shape[:2], np.uint8)
    cv2.fillPoly(m, [np.round(np.asarray(polygon_px, np.float64)).astype(np.int32)], 1)
    return m.astype(bool)


def crop_edges(walls: np.ndarray, max_span_px: float) -> np.ndarray:
    """Image-edge pixels between two walls that run into the edge no more than
    `max_span_px` apart: where a plan is cropped through the building, the crop edge
    is part of its outline."""
    out = np.zeros(walls.shape, bool)
    sides: list[tuple[Any, tuple[int | slice, int | slice]]] = [(walls[:2].any(axis=0), (0, slice(None))), (walls[-2:].any(axis=0), (-1, slice(None))),
             (walls[:, :2].any(axis=1), (slice(None), 0)),
             (walls[:, -2:].any(axis=1), (slice(None), -1))]
    for hit, (r, c) in sides:
        idx = np.flatnonzero(hit)
        if len(idx) < 2:
            continue
        line = np.zeros(hit.shape[0], dtype=np.bool_)
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if b - a <= max_span_px:
                line[a:b + 1] = True
        out[r, c] = line
    return out


def enclosed_pockets(strict: np.ndarray, drawn: np.ndarray, radius_px: float,
                     min_enclosed: float = 0.8, coarse_radius_px: float = 12.0) -> np.ndarray:
    """Pockets that a closing of the drawing by `radius_px` adds to the outline `strict`
    and whose boundary lies mostly (≥ `min_enclosed`) on the building: corridors that open
    onto the outside through a wide entrance, not the space between a building and its
    legend. Worked out on a raster coarsened so that the radius is `coarse_radius_px`
    (a large closing at full resolution costs seconds)."""
    import cv2

    f = max(1.0, radius_px / coarse_radius_px)
    h, w = strict.shape
    size = (max(8, round(w / f)), max(8, round(h / f)))
    ink = cv2.resize((strict | drawn).astype(np.uint8) * 255, size,
                     interpolation=cv2.INTER_AREA) > 0
    inside = cv2.resize(strict.astype(np.uint8) * 255, size, interpolation=cv2.INTER_AREA) > 127
    wide = ndi.binary_fill_holes(_close_padded(ink, radius_px / f))
    pockets = wide & ~inside
    lab, n = ndi.label(pockets)
    if n == 0:
        return np.zeros_like(strict)
    ring = _cv_morph(pockets, "dilate", 1.5) & ~pockets
    owner = ndi.grey_dilation(lab, size=(3, 3))
    on_ring = ring & (owner > 0)
    tot = np.bincount(owner[on_ring], minlength=n + 1)
    enclosed = np.bincount(owner[on_ring & inside], minlength=n + 1)
    ok = enclosed >= min_enclosed * np.maximum(tot, 1)
    ok[0] = False
    if not ok[1:].any():
        return np.zeros_like(strict)
    keep = cv2.resize(ok[lab].astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    return keep.astype(bool) & ~strict


def mask_polygon(mask: np.ndarray, offset: tuple[int, int] = (0, 0),
                 simplify_px: float = 1.0) -> Polygon | MultiPolygon | None:
    """Outer contours (with holes) of a bool mask as a shapely (Multi)Polygon in x/y pixels."""
    import cv2

    m = mask.astype(np.uint8)
    contours, hier = cv2.findContours(m, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    hier = hier[0]
    polys = []
    oy, ox = offset
    for i, c in enumerate(contours):
        if hier[i][3] != -1 or len(c) < 3:
            continue
        shell = c[:, 0, :].astype(np.float64) + (ox, oy)
        holes = []
        j = hier[i][2]
        while j != -1:
            h = contours[j]
            if len(h) >= 3:
                holes.append(h[:, 0, :].astype(np.float64) + (ox, oy))
            j = hier[j][0]
        p = Polygon(shell, holes).buffer(0)
        if not p.is_empty:
            polys.append(p)
    if not polys:
        return None
    geom = polys[0] if len(polys) == 1 else MultiPolygon(
        [g for p in polys for g in (p.geoms if hasattr(p, "geoms") else [p])])
    # simplify keeps the topology, so a (multi)polygon stays one (shapely's stub says BaseGeometry)
    return cast(Polygon | MultiPolygon, geom.simplify(simplify_px)) if simplify_px > 0 else geom


def _largest(geom) -> Polygon:
    if isinstance(geom, MultiPolygon):
        return max(geom.geoms, key=lambda g: g.area)
    return geom


def segment(walls: np.ndarray, footprint: np.ndarray, walkable: np.ndarray | None,
            px_per_m: float, door_width_m: float, min_area_m2: float,
            hole_fill_m2: float, room_fill: np.ndarray | None = None,
            strokes: np.ndarray | None = None, faint: np.ndarray | None = None,
            min_fill_share: float = 0.5, seals: np.ndarray | None = None) -> Segmentation:
    """Label the enclosed areas.

    Line plans: free space of the walls inside the footprint (which alone decides what is
    outside: free space that reaches the image edge is not outside by itself), split at
    door openings (`door_width_m`, `sealed_areas`). Venue maps: the walkable-colour regions
    are areas of their own (traversable); rooms are the rest of the outline's free space,
    split the same way at the openings of walls and partitions (`strokes` joined to the
    walls: thin partitions between rooms, with their doors; `faint` strokes lighter than the
    ink threshold, but not the rims of strokes drawn on a room), kept where they are at least
    `min_area_m2` and mostly (`min_fill_share`) a room fill (`room_fill`: a white void or a
    shadow is no room; a blurred or JPEG fill still is). `seals` (door openings found from
    their swings) part areas as walls do, and are gaps between them, as open doors are.
    """
    free_walls = walls
    if seals is not None:
        walls = walls | seals
    min_px = min_area_m2 * px_per_m ** 2
    labels = np.zeros(walls.shape, np.int32)
    next_id = 1
    walk_ids: set[int] = set()
    seal_r = 0.5 * door_width_m * px_per_m
    if walkable is None:
        room_lab, next_id = sealed_areas(walls, ~walls & footprint, seal_r, 0.25 * min_px, next_id)
    else:
        walk = _cv_morph(walkable, "open", 1.0)
        walk = fill_small_holes(walk, hole_fill_m2 * px_per_m ** 2)
        lab, n = ndi.label(walk, structure=np.ones((3, 3)))
        sizes = np.bincount(lab.ravel())
        remap_w = np.zeros(n + 1, np.int32)
        for i in range(1, n + 1):
            if sizes[i] >= min_px:
                remap_w[i] = next_id
                walk_ids.add(next_id)
                next_id += 1
        labels = remap_w[lab]
        room_lab, next_id = _venue_rooms(walls, footprint, walk, room_fill, strokes, faint, px_per_m,
                                         seal_r, min_px, min_fill_share, next_id)
    labels = np.where(labels > 0, labels, room_lab)
    areas = _areas_from_labels(labels, px_per_m)
    if walkable is not None and _join_enclosed(labels, areas, walk_ids):
        areas = _areas_from_labels(labels, px_per_m)
    gaps = ~free_walls & (labels == 0) & footprint
    for i in walk_ids:
        if i in areas:
            areas[i].traversable = True
            areas[i].category = "corridor"
    seg = Segmentation(labels, gaps, areas, footprint)
    _neighbours(seg)
    return seg


def _join_enclosed(labels: np.ndarray, areas: dict[int, Area], corridors: set[int]) -> bool:
    """Rooms inside another room's outline (a drawn label frame, a pocket between
    seating or furniture strokes) are part of it: relabelled in place. Whether any was."""
    rooms = sorted((a for i, a in areas.items() if i not in corridors), key=lambda a: -a.area_px)
    into: dict[int, int] = {}
    for k, outer in enumerate(rooms):
        if outer.id in into:
            continue
        shell = Polygon(outer.polygon.exterior)
        x0, y0, x1, y1 = shell.bounds
        for inner in rooms[k + 1:]:
            if inner.id in into:
                continue
            b = inner.polygon.bounds
            if (b[0] >= x0 and b[1] >= y0 and b[2] <= x1 and b[3] <= y1
                    and shell.contains(inner.polygon.representative_point())):
                into[inner.id] = outer.id
    if not into:
        return False
    remap = np.arange(int(labels.max()) + 1, dtype=np.int32)
    for i, o in into.items():
        remap[i] = o
    labels[...] = remap[labels]
    return True


def partitions(thin: np.ndarray, door_px: float, compact: float = 0.3,
               straight: float = 0.04) -> np.ndarray:
    """The thin strokes that part rooms: all but small, compact pieces (extent up to two
    door widths `door_px`, bounding box at least `compact` as wide as long) — a door's
    swing and leaf, a symbol — which a partition (long, or straight: its pixels spread
    across their main axis less than `straight` of its extent) is not."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(thin.astype(np.uint8), connectivity=8)
    if n <= 1:
        return thin
    w = stats[:, cv2.CC_STAT_WIDTH].astype(np.float64)
    h = stats[:, cv2.CC_STAT_HEIGHT].astype(np.float64)
    symbol = (np.hypot(w, h) <= 2.0 * door_px) & (np.minimum(w, h) >= compact * np.maximum(w, h))
    symbol[0] = False
    for i in np.flatnonzero(symbol):  # a short straight partition drawn at an angle is none
        x, y = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
        rr, cc = np.nonzero(lab[y:y + int(h[i]), x:x + int(w[i])] == i)
        pts = np.c_[cc, rr].astype(np.float64)
        if len(pts) >= 3:  # spread across its main axis: a line has little, an arc much
            across = np.linalg.eigvalsh(np.cov(pts.T))[0] ** 0.5
            symbol[i] = across >= straight * np.hypot(w[i], h[i])
    return thin & ~symbol[lab]


def anchored(strokes: np.ndarray, walls: np.ndarray, min_contacts: int = 1,
             reach_px: float = 1.5) -> np.ndarray:
    """The pieces of `strokes` (8-connected) that meet `walls` (walls, the corridor's
    edge; within `reach_px`) at `min_contacts` separate places or more: partitions run
    from wall to wall; furniture, seating, shelves and drawn frames stand free of the
    walls or meet them at one end."""
    import cv2

    n, lab = cv2.connectedComponents(strokes.astype(np.uint8), connectivity=8)
    if n <= 1:
        return strokes
    touch = strokes & _cv_morph(walls, "dilate", reach_px)
    m, blob = cv2.connectedComponents(touch.astype(np.uint8), connectivity=8)
    if m <= 1:
        return np.zeros_like(strokes)
    sel = blob > 0
    pairs = np.unique(np.stack([blob[sel], lab[sel]], axis=1), axis=0)
    contacts = np.bincount(pairs[:, 1], minlength=n)
    keep = contacts >= min_contacts
    keep[0] = False
    return keep[lab]


def _venue_rooms(walls: np.ndarray, footprint: np.ndarray, walk: np.ndarray,
                 room_fill: np.ndarray | None, strokes: np.ndarray | None,
                 faint: np.ndarray | None, px_per_m: float,
                 seal_r: float, min_px: float, min_fill_share: float,
                 next_id: int, max_void_share: float = 0.5) -> tuple[np.ndarray, int]:
    """The rooms of a venue map (see `segment`), labelled from `next_id`."""
    free = footprint & ~_cv_morph(walk, "dilate", 1.5)
    if room_fill is None:
        return _label_cores(free & ~_cv_morph(walls, "close", seal_r), min_px, next_id)
    # small holes filled first: JPEG ringing around strokes must not split a room
    rf = fill_small_holes(room_fill, 2.0 * px_per_m ** 2)
    thin = strokes & ~rf if strokes is not None else np.zeros_like(walls)
    if faint is not None:
        # faint strokes part a room unless they are the rims of a stroke drawn on it
        # (seating, furniture: `room_fill` holds those)
        on_room = room_fill & strokes if strokes is not None else np.zeros_like(walls)
        thin |= faint & ~rf & ~_cv_morph(on_room, "dilate", 2.0)
    # wall-thick bits standing alone (seat rows, shelves, columns) part rooms only as
    # the strokes do: where they meet the walls or the corridor
    big = remove_small_components(walls, _FREE_WALL_M * px_per_m)
    barrier = big | anchored(partitions((thin & ~walls) | (walls & ~big), 2.0 * seal_r),
                             big | walk, reach_px=max(1.5, 0.3 * px_per_m))
    space = free & ~barrier
    # what is not a fill joins a room only as a thin strip (blur, JPEG noise, a light
    # line); a wide white void or a courtyard seen through a window stays out
    space &= ~_wide(space & ~rf, max(2.0, 0.15 * px_per_m))
    # sealed against all that is not room space (a sliver between a wall and a void is none)
    room_lab, _ = sealed_areas(~space, space, seal_r, 0.25 * min_px, next_id)
    room_lab = _join_wide_openings(room_lab, space, 2.0 * seal_r)
    n = int(room_lab.max()) + 1
    sizes = np.bincount(room_lab.ravel(), minlength=n)
    filled = np.bincount(room_lab[rf], minlength=n)
    # a room is enclosed: at most `max_void_share` of its outline opens onto a void (the
    # paper or the outside: a window niche, a sill, the lines of a courtyard drawing)
    owner = ndi.grey_dilation(room_lab, size=(3, 3))
    ring = (room_lab == 0) & (owner > 0) & ~_cv_morph(walk, "dilate", 3.0)
    void = ring & ~barrier
    open_share = np.bincount(owner[void], minlength=n) / np.maximum(
        np.bincount(owner[ring], minlength=n), 1)
    keep = ((sizes >= min_px) & (filled >= min_fill_share * np.maximum(sizes, 1))
            & (open_share <= max_void_share))
    keep[0] = False
    remap = np.zeros(n, np.int32)
    remap[keep] = np.arange(next_id, next_id + int(keep.sum()))
    return remap[room_lab], next_id + int(keep.sum())


def _join_wide_openings(labels: np.ndarray, space: np.ndarray, max_opening_px: float,
                        open_share: float = 0.3) -> np.ndarray:
    """Join areas that the seal split along an opening wider than a door (`max_opening_px`:
    a window niche off its room, a room narrowing), or along `open_share` of the smaller
    one's outline: a door is narrower, a wider opening is one space."""
    lmin, lmax = _neighbour_labels(labels)
    meet = space & (labels == 0) & (lmax > 0) & (lmin != _NONE) & (lmax != lmin)
    if not meet.any():
        return labels
    pairs, counts = np.unique(np.stack([lmin[meet], lmax[meet]], axis=1), axis=0,
                              return_counts=True)
    # the meeting line is about 2 px thick; an opening is wide for its own sake, or for
    # the smaller area: `open_share` of its outline (pockets between furniture strokes)
    edge = (labels > 0) & (ndi.grey_erosion(labels, size=(3, 3)) != labels)
    perim = np.bincount(labels[edge], minlength=int(labels.max()) + 1)
    small = np.minimum(perim[pairs[:, 0]], perim[pairs[:, 1]])
    wide = pairs[(counts >= 2.0 * max_opening_px) | (counts >= 2.0 * open_share * small)]
    if len(wide) == 0:
        return labels
    import networkx as nx

    remap = np.arange(int(labels.max()) + 1, dtype=np.int32)
    for comp in nx.connected_components(nx.Graph(wide.tolist())):
        keep = min(comp)
        for i in comp:
            remap[i] = keep
    out = remap[labels]
    joined = meet & (remap[lmin] == remap[lmax])
    out[joined] = remap[lmax[joined]]
    return out


def sealed_areas(barrier: np.ndarray, space: np.ndarray, seal_r: float, core_min: float,
                 next_id: int) -> tuple[np.ndarray, int]:
    """Areas of `space` split at the openings of `barrier` up to 2·`seal_r` wide.

    Openings are sealed by *dilating* the barrier (a closing does not seal a gap in a thin
    wall); the cores left (≥ `core_min` pixels) are labelled from `next_id`, cores of
    spaces narrower than a door found again with smaller radii (`_narrow_cores`), then
    grown back to the barrier (geodesically); pixels where two areas meet (across a sealed
    opening) are left unlabelled: the gaps between them."""
    room_lab, next_id = _label_cores(space & ~_cv_morph(barrier, "dilate", seal_r), core_min,
                                     next_id)
    room_lab, next_id = _narrow_cores(room_lab, barrier, space, seal_r, core_min, next_id)
    room_lab = _grow(room_lab, space, 1.5 * seal_r + 2.0)
    lmin, lmax = _neighbour_labels(room_lab)
    meet = (room_lab > 0) & (lmin != _NONE) & (lmax != lmin)
    room_lab[meet] = 0
    return room_lab, next_id


#: `_neighbour_labels`' smallest label where a pixel has no labelled neighbour
_NONE = np.int32(2**30)


def _neighbour_labels(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest label (background 0 left out of the smallest: `_NONE`
    where none) in each pixel's 3×3 neighbourhood: where they differ, two areas meet."""
    lmax = ndi.grey_dilation(labels, size=(3, 3))
    lmin = ndi.grey_erosion(np.where(labels == 0, _NONE, labels), size=(3, 3))
    return lmin, lmax


def _label_cores(mask: np.ndarray, core_min: float, next_id: int) -> tuple[np.ndarray, int]:
    """The components of `mask` of at least `core_min` pixels, labelled from `next_id`."""
    lab, n = ndi.label(mask)
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    keep = sizes >= core_min
    keep[0] = False
    remap = np.zeros(n + 1, np.int32)
    remap[keep] = np.arange(next_id, next_id + int(keep.sum()), dtype=np.int32)
    return remap[lab], next_id + int(keep.sum())


def _narrow_cores(cores: np.ndarray, barrier: np.ndarray, space: np.ndarray, seal_r: float,
                  core_min: float, next_id: int,
                  factors: tuple[float, ...] = (0.6, 0.35)) -> tuple[np.ndarray, int]:
    """Cores of spaces narrower than a door (corridors of 1.2 m, which the door seal closes
    whole): found again with smaller seal radii, where the cores found so far do not reach
    (each core, dilated by its seal radius, is its space seen through a door)."""
    reach = _cv_morph(cores > 0, "dilate", seal_r)
    for f in factors:
        r = max(2.0, f * seal_r)
        cand = space & ~_cv_morph(barrier, "dilate", r) & ~_cv_morph(reach, "dilate", r)
        new, next_id = _label_cores(cand, core_min, next_id)
        cores = np.where(cores > 0, cores, new)
        reach |= _cv_morph(new > 0, "dilate", r)
    return cores, next_id


def _grow(labels: np.ndarray, allowed: np.ndarray, max_dist: float) -> np.ndarray:
    """Grow labels into allowed unlabelled pixels, step by step (geodesically, so a label
    never jumps across a wall), for up to `max_dist` pixels."""
    import cv2

    lab = labels.astype(np.float32)  # exact for ids < 2**24
    free = allowed & (labels == 0)
    k = np.ones((3, 3), np.uint8)
    for _ in range(int(np.ceil(max_dist))):
        grown = cv2.dilate(lab, k)
        take = free & (grown > 0)
        if not take.any():
            break
        lab[take] = grown[take]
        free &= ~take
    return lab.astype(np.int32)


def _areas_from_labels(labels: np.ndarray, px_per_m: float) -> dict[int, Area]:
    """Polygon, size and width of every label."""
    n = int(labels.max())
    if n == 0:
        return {}
    import cv2

    # distance to any non-area pixel (L2, 5×5 mask: fast and accurate enough for widths)
    dt = cv2.distanceTransform((labels > 0).astype(np.uint8), cv2.DIST_L2, 5)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    out: dict[int, Area] = {}
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        poly = mask_polygon(labels[sl] == i, offset=(sl[0].start, sl[1].start), simplify_px=1.0)
        if poly is None:
            continue
        width = 2.0 * float(dt[sl][labels[sl] == i].max())
        out[i] = Area(i, _largest(poly), float(sizes[i]), width)
    return out


def box_polygon(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    """The axis-aligned rectangle [x0, x1] × [y0, y1] (pixels) as a polygon."""
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def refresh_areas(seg: Segmentation, ids: set[int]) -> None:
    """Recompute the outline, size and width of the areas `ids` after their labels were
    edited in place (classes kept; an area left without pixels is removed), then the
    contacts and neighbours of all."""
    import cv2

    objs = ndi.find_objects(seg.labels, max_label=max(ids))
    for i in ids:
        sl = objs[i - 1] if i <= len(objs) else None
        if sl is None:
            seg.areas.pop(i, None)
            continue
        m = seg.labels[sl] == i
        poly = mask_polygon(m, offset=(sl[0].start, sl[1].start), simplify_px=1.0)
        if poly is None:
            seg.areas.pop(i, None)
            continue
        dt = cv2.distanceTransform(np.pad(m, 1).astype(np.uint8), cv2.DIST_L2, 5)
        a = seg.areas.get(i) or Area(i, _largest(poly), 0.0, 0.0)
        a.polygon, a.area_px, a.width_px = _largest(poly), float(m.sum()), 2.0 * float(dt.max())
        seg.areas[i] = a
    seg.contacts = None
    for a in seg.areas.values():
        a.neighbours.clear()
    _neighbours(seg)


def gap_contacts(seg: Segmentation, reach_px: float = 2.5
                 ) -> list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]:
    """Gap components with the labels they touch: [(labels, (rows, cols))].

    Returned as a list of (labels array, (rows, cols)) pairs, one per gap component that
    touches at least two areas — candidate door openings and passages.
    """
    if seg.contacts is not None and reach_px == 2.5:
        return seg.contacts
    lab, n = ndi.label(seg.gaps, structure=np.ones((3, 3)))
    if n == 0:
        seg.contacts = []
        return []
    r = max(1, int(np.ceil(reach_px)))
    grown = ndi.grey_dilation(lab, size=(2 * r + 1, 2 * r + 1))
    # pairs (gap component, area label) where a gap component's dilation covers an area pixel
    sel = (grown > 0) & (seg.labels > 0)
    pairs = np.unique(np.stack([grown[sel], seg.labels[sel]], axis=1), axis=0)
    out: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = []
    if len(pairs) == 0:
        return out
    comps = ndi.find_objects(lab)
    order = np.argsort(pairs[:, 0], kind="stable")
    pairs = pairs[order]
    starts = np.flatnonzero(np.r_[True, pairs[1:, 0] != pairs[:-1, 0]])
    ends = np.r_[starts[1:], len(pairs)]
    for s, e in zip(starts, ends, strict=True):
        g = int(pairs[s, 0])
        touched = pairs[s:e, 1]
        if len(touched) < 2:
            continue
        sl = comps[g - 1]
        rr, cc = np.nonzero(lab[sl] == g)
        out.append((touched, (rr + sl[0].start, cc + sl[1].start)))
    if reach_px == 2.5:
        seg.contacts = out
    return out


def room_gap_contacts(seg: Segmentation, px_per_m: float, reach_px: float = 2.5,
                      neck_m: float = 0.1) -> list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]:
    """`gap_contacts`, with each gap that touches three or more rooms and no traversable
    area split at its necks (thinner than 2·`neck_m`): two doors of a room that sit by
    one wall corner — a venue map paints both openings in the corridor colour, and the
    margins around the paint join them — are two doors between two rooms each, not one
    gap between three."""
    lut = traversable_lut(seg)
    r = max(1.5, neck_m * px_per_m)
    out: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = []
    for touched, (rr, cc) in gap_contacts(seg, reach_px):
        if len(touched) < 3 or lut[touched].any():
            out.append((touched, (rr, cc)))
            continue
        parts = _split_at_necks(seg, rr, cc, r, reach_px)
        out.extend(parts if len(parts) >= 2 else [(touched, (rr, cc))])
    if not seg.swing_contacts:
        return out
    return [c for c in out if not any(_same_opening(c, s, seg.swing_merge_px)
                                      for s in seg.swing_contacts)] + seg.swing_contacts


def add_swing_contacts(seg: Segmentation,
                       contacts: list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]],
                       px_per_m: float, merge_m: float = 1.0) -> int:
    """Keep the room–room openings found from door swings (`contacts`: two labels and
    the opening's pixels), one per place (`merge_m`); `room_gap_contacts` gives them in
    place of a gap between the same two rooms that close (the symbol marks the opening
    better than the gap's pixels do). Returns how many."""
    merge_px = merge_m * px_per_m
    n = 0
    for touched, (rr, cc) in contacts:
        if any(_same_opening((touched, (rr, cc)), k, merge_px) for k in seg.swing_contacts):
            continue
        seg.swing_contacts.append((touched, (rr, cc)))
        n += 1
    seg.swing_merge_px = merge_px
    return n


def _same_opening(a: tuple[np.ndarray, tuple[np.ndarray, np.ndarray]],
                  b: tuple[np.ndarray, tuple[np.ndarray, np.ndarray]], near_px: float) -> bool:
    """Two contacts between the same areas whose centres are within `near_px`."""
    if set(int(t) for t in a[0]) != set(int(t) for t in b[0]):
        return False
    (ra, ca), (rb, cb) = a[1], b[1]
    return bool(np.hypot(ca.mean() - cb.mean(), ra.mean() - rb.mean()) < near_px)


def _split_at_necks(seg: Segmentation, rr: np.ndarray, cc: np.ndarray, r: float,
                    reach_px: float) -> list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]:
    """The pieces of one gap (pixels rr, cc) left by an opening of radius `r`, each grown
    back within the gap, that touch at least two areas within `reach_px`: [(labels, px)]."""
    pad = int(np.ceil(r + reach_px)) + 2
    h, w = seg.labels.shape
    y0, x0 = max(0, int(rr.min()) - pad), max(0, int(cc.min()) - pad)
    y1, x1 = min(h, int(rr.max()) + pad + 1), min(w, int(cc.max()) + pad + 1)
    comp = np.zeros((y1 - y0, x1 - x0), bool)
    comp[rr - y0, cc - x0] = True
    cores, n = ndi.label(_cv_morph(comp, "open", r))
    labels = seg.labels[y0:y1, x0:x1]
    out = []
    for k in range(1, n + 1):
        part = _cv_morph(cores == k, "dilate", r + 1.0) & comp
        near = _cv_morph(part, "dilate", reach_px) & (labels > 0)
        touched = np.unique(labels[near])
        if len(touched) >= 2:
            pr, pc = np.nonzero(part)
            out.append((touched, (pr + y0, pc + x0)))
    return out


def _neighbours(seg: Segmentation) -> None:
    for touched, _ in gap_contacts(seg):
        ids = [int(t) for t in touched if int(t) in seg.areas]
        for a in ids:
            seg.areas[a].neighbours.update(b for b in ids if b != a)


def classify(seg: Segmentation, px_per_m: float, min_thinness: float = 3.0,
             min_degree: int = 3, min_corridor_width_m: float = 0.9) -> None:
    """Mark traversable areas of a line plan (venue maps have them by colour already).

    Traversable: many openings (degree ≥ `min_degree`) and thin (long for its width), or the
    hub with the most openings (a lobby). Rooms keep category ``room``.
    """
    if any(a.traversable for a in seg.areas.values()):
        return
    if not seg.areas:
        return
    max_deg = max(len(a.neighbours) for a in seg.areas.values())
    for a in seg.areas.values():
        deg = len(a.neighbours)
        wide_enough = a.width_px >= min_corridor_width_m * px_per_m
        if wide_enough and ((deg >= min_degree and a.thinness >= min_thinness)
                            or (deg >= max(4, min_degree) and deg >= 0.6 * max_deg)):
            a.traversable = True
            a.category = "corridor"
    if not any(a.traversable for a in seg.areas.values()):
        # an open-plan floor: the largest, best connected area is the walkable hall
        best = max(seg.areas.values(), key=lambda a: (len(a.neighbours), a.area_px))
        if best.width_px >= min_corridor_width_m * px_per_m:
            best.traversable = True
            best.category = "hall"


def traversable_lut(seg: Segmentation) -> np.ndarray:
    """Label → whether its area is traversable (index it with `seg.labels` or a part of it)."""
    lut = np.zeros(int(seg.labels.max()) + 1, bool)
    lut[[i for i, a in seg.areas.items() if a.traversable]] = True
    return lut


def traversable_mask(seg: Segmentation, max_gap_px: float = float("inf")) -> np.ndarray:
    """Union of the traversable areas and the (small) gaps that join two of them."""
    lut = traversable_lut(seg)
    if not lut.any():
        return np.zeros(seg.labels.shape, bool)
    mask = lut[seg.labels]
    for touched, (rr, cc) in gap_contacts(seg):
        if int(lut[touched].sum()) >= 2 and len(rr) <= max_gap_px:
            mask[rr, cc] = True
    return mask
