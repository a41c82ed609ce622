"""Portals and vertical connectors: doors between rooms and corridors, stairs, lifts.

Doors are the gap components (free pixels that the door-closing sealed off) that touch a
room and a traversable area; a room with no such gap that shares a wall with a corridor
gets an *assumed* door at the nearest point. Stairs are found by their hatching (many long
parallel strokes in a small area: a high density of parallel edges); lifts by the crossed
box symbol (two long diagonals) or by their labels.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi
from shapely.geometry import MultiPoint, Polygon
from shapely.ops import nearest_points

from signloc.mapping.floorplan.areas import Segmentation, refresh_areas, traversable_lut
from signloc.mapping.floorplan.door_swings import (
    DoorSwing,
    chord_pixels,
    seal_mask,
    spaces_of,
    swept_mask,
)


@dataclass
class Door:
    room: int
    corridor: int
    xy: tuple[float, float]  # working pixels
    assumed: bool = False


def find_doors(seg: Segmentation, px_per_m: float, wall_max_thickness_m: float,
               min_opening_m: float = 0.4, merge_m: float = 2.0,
               swings: list[DoorSwing] | None = None) -> list[Door]:
    """Doors: gap pixels within reach of both a room and a traversable area, one per
    opening (pieces closer than `merge_m` merged); then the door `swings` between a room
    and a traversable area that no gap door of the room has within `merge_m` (a door in a
    wall that shows no gap); assumed doors for rooms without one."""
    import cv2

    trav = {i for i, a in seg.areas.items() if a.traversable}
    doors: list[Door] = []
    have: set[int] = set()
    reach = 2.5  # a door gap touches both sides; farther would reach through walls
    is_cor = traversable_lut(seg)[seg.labels]
    is_room = (seg.labels > 0) & ~is_cor
    if trav and is_room.any():
        d_cor = cv2.distanceTransform((~is_cor).astype(np.uint8), cv2.DIST_L2, 5)
        d_room, (iy, ix) = ndi.distance_transform_edt(~is_room, return_indices=True)
        door = seg.gaps & (d_cor <= reach) & (d_room <= reach)
        room_of = np.where(door, seg.labels[iy, ix], 0)
        del iy, ix
        # split openings by the room they belong to: label each room's door pixels apart
        lab, n = ndi.label(door, structure=np.ones((3, 3)))
        if n:
            key = lab.astype(np.int64) * (int(seg.labels.max()) + 1) + room_of
            sel = door
            keys, inv, counts = np.unique(key[sel], return_inverse=True, return_counts=True)
            rr, cc = np.nonzero(sel)
            sy = np.bincount(inv, weights=rr)
            sx = np.bincount(inv, weights=cc)
            chosen: dict[int, list[tuple[float, float]]] = {}
            min_px = max(2.0, min_opening_m * px_per_m)
            for j in np.argsort(-counts):
                if counts[j] < min_px:
                    break
                room = int(keys[j] % (int(seg.labels.max()) + 1))
                if room not in seg.areas:
                    continue
                xy = (float(sx[j] / counts[j]), float(sy[j] / counts[j]))
                prev = chosen.setdefault(room, [])
                if any(np.hypot(xy[0] - a, xy[1] - b) < merge_m * px_per_m for a, b in prev):
                    continue
                prev.append(xy)
                doors.append(Door(room, -1, xy))
                have.add(room)
    for d in swing_doors(seg, swings or [], px_per_m, wall_max_thickness_m, doors, merge_m):
        doors.append(d)
        have.add(d.room)
    return doors + _assumed_doors(seg, trav, have, wall_max_thickness_m * px_per_m + 3.0)


def _assumed_doors(seg: Segmentation, trav: set[int], have: set[int], reach: float
                   ) -> list[Door]:
    """Rooms that share a wall with a corridor (within `reach` pixels) but have no
    opening: an assumed door at the nearest point."""
    doors: list[Door] = []
    trav_polys = [(i, seg.areas[i].polygon) for i in trav]
    for i, a in seg.areas.items():
        if i in trav or i in have or not trav_polys:
            continue
        best = None
        for j, poly in trav_polys:
            d = a.polygon.distance(poly)
            if d <= reach and (best is None or d < best[0]):
                best = (d, j, poly)
        if best is None:
            continue
        _, j, poly = best
        p_room, p_cor = nearest_points(a.polygon.centroid, poly)
        p_room, p_cor = nearest_points(a.polygon.exterior, p_cor)
        xy = ((p_room.x + p_cor.x) / 2, (p_room.y + p_cor.y) / 2)
        doors.append(Door(i, j, xy, assumed=True))
    return doors


def swing_doors(seg: Segmentation, swings: list[DoorSwing], px_per_m: float,
                wall_max_thickness_m: float, known: list[Door], merge_m: float = 2.0
                ) -> list[Door]:
    """The door swings that join a room and a traversable area (the spaces on the two
    sides of the opening), as doors of the room, but not where the room already has a
    door (`known`, or a swing found before) within `merge_m`."""
    out: list[Door] = []
    near = merge_m * px_per_m
    for sw, a, b in _swing_spaces(seg, swings, px_per_m, wall_max_thickness_m):
        ta, tb = seg.areas[a].traversable, seg.areas[b].traversable
        if ta == tb:
            continue  # two rooms (`room_swing_contacts` has those) or two corridors
        room, cor = (b, a) if ta else (a, b)
        xy = sw.centre
        # a gap door of the room this close is this door: it keeps its place (the gap's
        # centre is where a way through the wall is, which the access edge needs)
        if not any(d.room == room and math.hypot(d.xy[0] - xy[0], d.xy[1] - xy[1]) < near
                   for d in known + out):
            out.append(Door(room, cor, xy))
    return out


def join_swept(seg: Segmentation, swings: list[DoorSwing], px_per_m: float,
               wall_max_thickness_m: float, sealed: bool = False) -> int:
    """The quarter disc that a door swings through into a room is part of that room:
    the leaf, the arc and the wall close it off, so it was left out of the room (too
    small for an area of its own), and the room's outline, notched, hid its own door.
    Its unlabelled free pixels (`seg.gaps`) join the room, but for the opening where
    `sealed` (the segmentation was parted there: it stays the gap between the two sides).
    Returns how many rooms grew."""
    rooms: set[int] = set()
    for sw, a, _ in _swing_spaces(seg, swings, px_per_m, wall_max_thickness_m):
        if seg.areas[a].traversable:
            continue
        take = swept_mask(seg.labels.shape, sw) & seg.gaps
        if sealed:
            take &= ~seal_mask(seg.labels.shape, [sw])
        if take.any():
            seg.labels[take] = a
            seg.gaps &= ~take
            rooms.add(a)
    if rooms:
        refresh_areas(seg, rooms)
    return len(rooms)


def _swing_spaces(seg: Segmentation, swings: list[DoorSwing], px_per_m: float,
                  wall_max_thickness_m: float) -> list[tuple[DoorSwing, int, int]]:
    """Each swing with the two different areas on the sides of its opening."""
    out = []
    for sw in swings:
        a, b = spaces_of(seg.labels, sw, wall_max_thickness_m * px_per_m + 0.5 * sw.radius_px)
        if a and b and a != b and a in seg.areas and b in seg.areas:
            out.append((sw, a, b))
    return out


def room_swing_contacts(seg: Segmentation, swings: list[DoorSwing], px_per_m: float,
                        wall_max_thickness_m: float
                        ) -> list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]:
    """The door swings between two rooms as `areas.gap_contacts` items: (the two labels,
    the opening's pixels), for `areas.add_swing_contacts`."""
    return [(np.array(sorted((a, b))), chord_pixels(sw))
            for sw, a, b in _swing_spaces(seg, swings, px_per_m, wall_max_thickness_m)
            if not seg.areas[a].traversable and not seg.areas[b].traversable]


def find_stairs(lines: np.ndarray, px_per_m: float, min_lines: int = 4, window_m: float = 1.5,
                stroke_m: float = 0.6, min_area_m2: float = 1.0,
                allowed: np.ndarray | None = None, max_area_m2: float = 60.0,
                min_width_m: float = 0.8, min_run_m: float = 1.5) -> list[Polygon]:
    """Regions of stair hatching, as polygons in working pixels.

    Strokes at least `stroke_m` long in one axis are kept (opening with a line kernel), and
    their rising edges counted across that axis in a `window_m` window: `min_lines` or more
    parallel strokes per window (treads are ~0.3 m apart) mark stairs, where the region is
    flight-sized (`min_width_m` × `min_run_m`). Rotations up to ~10°
    survive because the strokes are thickened by a pixel before the opening.
    """
    import cv2

    p = px_per_m
    L = max(3, int(round(stroke_m * p)))
    m: np.ndarray = lines.astype(np.uint8)
    if p >= 8:
        m = cv2.dilate(m, np.ones((3, 3), np.uint8))
    vert = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((L, 1), np.uint8)).astype(bool)
    horz = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((1, L), np.uint8)).astype(bool)
    W = max(5, int(round(window_m * p)))
    rise_x = np.zeros(lines.shape, np.float32)
    rise_x[:, 1:] = vert[:, 1:] & ~vert[:, :-1]
    rise_y = np.zeros(lines.shape, np.float32)
    rise_y[1:, :] = horz[1:, :] & ~horz[:-1, :]
    # mean number of strokes crossed along a W-long line through each pixel
    dx = cv2.blur(rise_x, (W, W)) * W
    dy = cv2.blur(rise_y, (W, W)) * W
    hatch = (dx >= min_lines) | (dy >= min_lines)
    if allowed is not None:
        hatch &= allowed
    lab, n = ndi.label(hatch)
    out: list[Polygon] = []
    if n == 0:
        return out
    sizes = np.bincount(lab.ravel())
    for i, sl in enumerate(ndi.find_objects(lab), start=1):
        if sizes[i] < min_area_m2 * p * p or sizes[i] > max_area_m2 * p * p:
            continue
        rr, cc = np.nonzero(lab[sl] == i)
        pts = np.c_[cc + sl[1].start, rr + sl[0].start]
        hull = MultiPoint(pts[:: max(1, len(pts) // 400)].tolist()).convex_hull
        if (isinstance(hull, Polygon) and hull.area >= 0.5 * min_area_m2 * p * p
                and _flight_sized(hull, p, min_width_m, min_run_m)):
            out.append(hull)
    return out


def _flight_sized(hull: Polygon, px_per_m: float, min_width_m: float, min_run_m: float) -> bool:
    """A stair flight is at least `min_width_m` wide (a person) and `min_run_m` long (five
    treads or more); benches, mullions and short repeated strokes are smaller."""
    rect = hull.minimum_rotated_rectangle
    if not isinstance(rect, Polygon):  # a degenerate hull (a line or a point): no flight
        return False
    xy = np.asarray(rect.exterior.coords)[:4]
    sides = sorted(np.hypot(*(np.roll(xy, -1, axis=0) - xy).T))
    return sides[0] >= min_width_m * px_per_m and sides[-1] >= min_run_m * px_per_m


def mixed_walkable_mask(rgb: np.ndarray, color: tuple[int, int, int], tol: float = 25.0,
                        t_range: tuple[float, float] = (0.3, 0.88)) -> np.ndarray:
    """Pixels that are the walkable colour darkened by fine dark strokes (t·colour, t < 1).

    Venue maps draw stair flights in the walkable colour with hatching too fine for the
    raster: the flights read as walkable colour blended with the line colour.
    """
    w = np.asarray(color, np.float32)
    px = rgb.astype(np.float32)
    t = (px @ w) / float(w @ w)
    res = np.linalg.norm(px - t[..., None] * w, axis=2)
    return (t > t_range[0]) & (t < t_range[1]) & (res < tol)


def find_texture_stairs(mixed: np.ndarray, px_per_m: float, share: float = 0.25,
                        min_area_m2: float = 6.0, max_area_m2: float = 80.0,
                        min_void_m2: float = 0.8, min_side_m: float = 2.0) -> list[Polygon]:
    """Stair cores in venue maps: dense blobs of hatched walkable colour around a void.

    A stair core (flights turning around a central well) is a ring of hatching; furniture
    and seating blocks are solid or elongated and are not kept.
    """
    import cv2

    p = px_per_m
    Wd = max(5, int(round(1.2 * p)))
    dens = cv2.blur(mixed.astype(np.float32), (Wd, Wd)) > share
    lab, n = ndi.label(dens)
    out: list[Polygon] = []
    for i, sl in enumerate(ndi.find_objects(lab), start=1):
        if sl is None:
            continue
        comp = lab[sl] == i
        area = comp.sum() / p / p
        h, w = comp.shape
        if area < 0.5 * min_area_m2 or min(h, w) < min_side_m * p:
            continue
        filled = ndi.binary_fill_holes(comp)
        farea = filled.sum() / p / p
        if not (min_area_m2 <= farea <= max_area_m2) or (farea - area) < min_void_m2:
            continue
        if max(h, w) > 3.0 * min(h, w):
            continue
        rr, cc = np.nonzero(filled)
        pts = np.c_[cc + sl[1].start, rr + sl[0].start]
        hull = MultiPoint(pts[:: max(1, len(pts) // 400)].tolist()).convex_hull
        if isinstance(hull, Polygon):
            out.append(hull)
    return out


def has_lift_symbol(lines: np.ndarray, polygon: Polygon, px_per_m: float) -> bool:
    """A crossed box: two long diagonal strokes across a small room (the lift-shaft symbol)."""
    import cv2

    x0, y0, x1, y1 = (int(v) for v in polygon.bounds)
    w, h = x1 - x0, y1 - y0
    if w < 0.8 * px_per_m or h < 0.8 * px_per_m or w * h > 40.0 * px_per_m ** 2:
        return False
    x0, y0 = max(0, x0), max(0, y0)
    crop = lines[y0:y1 + 1, x0:x1 + 1].astype(np.uint8) * 255
    inner = np.zeros_like(crop)
    shrunk = Polygon(polygon.exterior).buffer(-max(2.0, 0.1 * px_per_m))  # the symbol's
    # strokes punch holes into the room: use its outline
    if shrunk.is_empty or not hasattr(shrunk, "exterior"):
        return False
    pts = np.asarray(shrunk.exterior.coords) - (x0, y0)
    cv2.fillPoly(inner, [np.round(pts).astype(np.int32)], 255)
    crop &= inner
    diag = math.hypot(w, h)
    segs = cv2.HoughLinesP(crop, 1, np.pi / 180, threshold=max(10, int(0.3 * diag)),
                           minLineLength=0.55 * diag,
                           maxLineGap=int(1.5 * px_per_m))  # a label may sit on the cross
    if segs is None:
        return False
    segs = np.asarray(segs).reshape(-1, 4).astype(np.float64)
    ang = np.degrees(np.arctan2(segs[:, 3] - segs[:, 1], segs[:, 2] - segs[:, 0])) % 180
    return bool(((ang > 20) & (ang < 70)).any() and ((ang > 110) & (ang < 160)).any())


_CATEGORY_WORDS: list[tuple[str, re.Pattern]] = [
    ("escalator", re.compile(r"escalator|rolltreppe|escalera mec|roltrap", re.I)),
    # German compounds that end in the word are lifts ("Personenaufzug", "Lastenaufzug",
    # "Aufzüge"); ones that go on are rooms beside one ("Aufzugsvorraum": a lift lobby)
    ("lift", re.compile(r"\b(lift|elevator|ascensor|elev\.?)\b"
                        r"|(aufz(ug|üge|uege)|fahrst(uhl|ühle|uehle))\b", re.I)),
    ("stairs", re.compile(r"stair|treppe|escalera|\bstg\b|trh", re.I)),
    ("toilet", re.compile(r"\b(wc|toilet|restroom|lavatory|ba[nñ]o)s?\b", re.I)),
    ("entrance", re.compile(r"entrance|eingang|entrada|\bexit\b|ausgang", re.I)),
]


def category_from_label(label: str | None) -> str | None:
    """A place category named by a label (stairs, lift, escalator, toilet, entrance), or None."""
    if not label:
        return None
    for cat, pat in _CATEGORY_WORDS:
        if pat.search(label):
            return cat
    return None
