"""Synthetic floor plans with ground truth: a random corridor network with rooms, drawn
in several styles, written with the graph it was drawn from.

Layouts: ``line``, ``L``, ``T``, ``plus``, ``grid`` corridor networks (axis-aligned, on a
metric grid), rooms along both sides of every corridor, one door per room, some rooms
turned into stairs (hatched treads) and lifts (crossed box), labelled with realistic names.
Styles: ``lines`` (architectural: black walls on white, door arcs, black labels),
``venue`` (colourful venue map: filled corridors in one colour, pastel rooms, thin dark
walls). The ground-truth graph follows the conventions of the extraction
(`signloc.mapping.floorplan`): centre-line nodes at corridor ends (half a width from the
end wall), junctions and turns; a centre-line node where each door's path meets the
corridor; a portal in each door; a place at each room centre; a floor node with the
building's exterior.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import LineString, Point, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from signloc.graph.model import NavGraph

STYLES: tuple[str, ...] = ("lines", "venue")
LAYOUTS: tuple[str, ...] = ("line", "L", "T", "plus", "grid")

_NAMES = [
    "Library", "Cafeteria", "Reception", "Seminar Room", "Lecture Hall", "Pharmacy",
    "Radiology", "Bookshop", "Post Office", "Admissions", "Archive", "Printing",
    "Kitchen", "Lounge", "Meeting Room", "Server Room", "First Aid", "Bakery",
    "Florist", "Bank", "Gym", "Studio", "Chapel", "Registry", "Cashier", "Laboratory",
    "Workshop", "Tickets", "Info Desk", "Optician",
]

_PASTELS = [(252, 226, 196), (214, 234, 248), (230, 220, 250), (250, 214, 226),
            (214, 245, 228), (245, 240, 205), (225, 236, 200), (250, 232, 240)]
_CORRIDOR = [(250, 236, 150), (190, 232, 190), (168, 214, 250)]


@dataclass
class Room:
    rect: Any  # shapely box (metres, y up)
    door: tuple[float, float]  # door centre on the wall shared with the corridor
    side: tuple[float, float]  # unit normal from the corridor into the room
    label: str
    category: str = "room"


@dataclass
class Plan:
    """A generated plan in metres (y north): corridors, rooms, the graph, drawing params."""

    segments: list[tuple[tuple[float, float], tuple[float, float]]]
    width: float
    corridor: Any  # shapely polygon (union of corridor rectangles)
    rooms: list[Room] = field(default_factory=list)
    seed: int = 0
    layout: str = "grid"


def _layout_segments(rng: np.random.Generator, layout: str) -> list:
    """Corridor centre-line segments of a layout (metres)."""
    L = lambda a, b: float(rng.uniform(a, b))  # noqa: E731
    if layout == "line":
        return [((0.0, 0.0), (L(30, 50), 0.0))]
    if layout == "L":
        a, b = L(25, 40), L(20, 32)
        return [((0.0, 0.0), (a, 0.0)), ((a, 0.0), (a, b))]
    if layout == "T":
        a, b = L(36, 50), L(18, 28)
        m = round(a * float(rng.uniform(0.35, 0.65)))
        return [((0.0, 0.0), (m, 0.0)), ((m, 0.0), (a, 0.0)), ((m, 0.0), (m, b))]
    if layout == "plus":
        a, b = L(18, 26), L(16, 24)
        return [((-a, 0.0), (0.0, 0.0)), ((0.0, 0.0), (a, 0.0)),
                ((0.0, -b), (0.0, 0.0)), ((0.0, 0.0), (0.0, b))]
    # grid: two horizontal corridors joined by 2..3 vertical ones
    w = L(36, 52)
    h = L(16, 22)
    k = int(rng.integers(2, 4))
    xs = sorted({round(v) for v in np.linspace(0, w, k)})
    segs = []
    for y in (0.0, h):
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            segs.append(((float(x0), y), (float(x1), y)))
    for x in xs:
        segs.append(((float(x), 0.0), (float(x), h)))
    return segs


def generate_plan(seed: int, layout: str | None = None) -> Plan:
    """A random plan: corridors of a layout, rooms along them, labels, stairs and a lift."""
    rng = np.random.default_rng(seed)
    layout = layout or LAYOUTS[int(rng.integers(len(LAYOUTS)))]
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r} (layouts: {', '.join(LAYOUTS)})")
    segs = _layout_segments(rng, layout)
    w = float(rng.uniform(2.0, 3.0))
    rects = [LineString([a, b]).buffer(w / 2, cap_style="square", join_style="mitre") for a, b in segs]
    corridor = unary_union(rects)
    plan = Plan(segs, w, corridor, seed=seed, layout=layout)
    occupied: BaseGeometry = corridor.buffer(-0.01)
    names = list(_NAMES)
    rng.shuffle(names)
    counter = 1
    depth = float(rng.uniform(4.0, 6.0))
    for a, b in segs:
        a, b = np.asarray(a), np.asarray(b)
        d = b - a
        length = float(np.hypot(*d))
        u = d / length
        nrm = np.array([-u[1], u[0]])
        for side in (1.0, -1.0):
            t = 0.0
            while t < length - 3.0:
                rw = float(rng.uniform(3.5, 6.0))
                if t + rw > length + w / 2:
                    break
                p0 = a + u * t + nrm * side * (w / 2)
                p1 = a + u * (t + rw) + nrm * side * (w / 2 + depth)
                rect = box(min(p0[0], p1[0]), min(p0[1], p1[1]), max(p0[0], p1[0]),
                           max(p0[1], p1[1]))
                if rect.intersection(occupied).area > 0.01:
                    t += 1.0
                    continue
                # the door: on the corridor side, away from the corners
                s = float(rng.uniform(0.9, rw - 0.9))
                door = a + u * (t + s) + nrm * side * (w / 2)
                if not corridor.buffer(0.05).contains(Point(door).buffer(0.02)):
                    t += 1.0
                    continue
                rooms_here = len(plan.rooms)
                if rng.random() < 0.7 or rooms_here < 2:
                    label = names.pop() if names and rng.random() < 0.5 else \
                        f"Room {100 + counter}"
                else:
                    label = f"Office {counter}"
                counter += 1
                plan.rooms.append(Room(rect, (float(door[0]), float(door[1])),
                                       (float(nrm[0] * side), float(nrm[1] * side)), label))
                occupied = occupied.union(rect.buffer(-0.01))
                t += rw
    # stairs and a lift among the rooms
    if plan.rooms:
        order = rng.permutation(len(plan.rooms))
        n_st = 1 if len(plan.rooms) < 12 else 2
        for i in order[:n_st]:
            plan.rooms[i].label, plan.rooms[i].category = "Stairs", "stairs"
        if len(order) > n_st:
            r = plan.rooms[order[n_st]]
            r.label, r.category = "Lift", "lift"
    return plan


# ----- ground truth --------------------------------------------------------------------
def plan_graph(plan: Plan, floor: str = "F0", z: float = 0.0, snap_m: float = 1.0) -> NavGraph:
    """The ground-truth NavGraph of a plan (metres, x east, y north)."""
    g = NavGraph(meta={"source": "render-plan", "seed": plan.seed, "layout": plan.layout,
                       "floor": floor})
    nid = [0]

    def node(xy, kind, **attrs):
        i = nid[0]
        nid[0] += 1
        g.add_node(i, kind, (xy[0], xy[1], z), floor=floor, **attrs)
        return i

    ends = dict.fromkeys((round(p[0], 3), round(p[1], 3)) for seg in plan.segments for p in seg)
    # split segments where doors meet them
    seg_cuts: list[list[tuple[float, Any]]] = [[] for _ in plan.segments]
    lines = [LineString([a, b]) for a, b in plan.segments]
    door_hub: list[tuple[int, float]] = []
    for r in plan.rooms:
        door = Point(r.door)
        j = int(np.argmin([ln.distance(door) for ln in lines]))
        t = float(lines[j].project(door))
        door_hub.append((j, t))
    # nodes at segment ends
    pts = {key: node(key, "intersection") for key in ends}
    for j, (a, b) in enumerate(plan.segments):
        ka = (round(a[0], 3), round(a[1], 3))
        kb = (round(b[0], 3), round(b[1], 3))
        seg_cuts[j] = [(0.0, pts[ka]), (lines[j].length, pts[kb])]
    hubs = _door_hubs(door_hub, seg_cuts, lines, node, snap_m)
    for cuts in seg_cuts:
        cuts.sort()
        for (ta, na), (tb, nb) in zip(cuts[:-1], cuts[1:], strict=True):
            if na != nb:
                g.add_path(na, nb, length=tb - ta)
    # terminal: degree-1 centre-line nodes
    for n in list(g.nodes("intersection")):
        if g.g.out_degree(n) == 1:
            g.update_node(n, kind="terminal")
    _add_rooms(g, plan.rooms, hubs, node)
    ext = exterior(plan)
    fl = node((ext.centroid.x, ext.centroid.y), "floor", label=floor, polygon=ext.wkt)
    for n in list(g.nodes("place")):
        g.add_edge(fl, n, "contains")
    return g


def _door_hubs(door_hub: list[tuple[int, float]], seg_cuts: list[list[tuple[float, Any]]],
               lines: list[LineString], node: Callable[..., int], snap_m: float) -> list[Any]:
    """The centre-line node each door joins: a segment's cut within `snap_m` of the door's
    projection, else a new node there (added to the segment's cuts)."""
    hubs = []
    for j, t in door_hub:
        cuts = seg_cuts[j]
        near = min(cuts, key=lambda c: abs(c[0] - t))
        if abs(near[0] - t) <= snap_m:
            hubs.append(near[1])
            continue
        q = lines[j].interpolate(t)
        n = node((q.x, q.y), "intersection")
        cuts.append((t, n))
        hubs.append(n)
    return hubs


def _add_rooms(g: NavGraph, rooms: list[Room], hubs: list[Any], node: Callable[..., int]) -> None:
    """Each room as a place with its door (a portal, or the stairs'/lift's own) joined to
    its hub on the centre line."""
    for r, hub in zip(rooms, hubs, strict=True):
        c = r.rect.centroid
        place = node((c.x, c.y), "place", label=r.label, category=r.category,
                     polygon=r.rect.wkt)
        pcat = r.category if r.category in ("stairs", "lift") else "door"
        portal = node(r.door, "portal", category=pcat)
        g.add_edge(place, portal, "access")
        g.add_edge(portal, place, "access")
        g.add_path(portal, hub)


def exterior(plan: Plan):
    """The building outline: corridors and rooms, outer walls included."""
    shapes = [plan.corridor] + [r.rect for r in plan.rooms]
    u = unary_union(shapes).buffer(0.1, join_style="mitre")
    if u.geom_type == "MultiPolygon":
        u = max(u.geoms, key=lambda p: p.area)
    from shapely.geometry import Polygon

    return Polygon(u.exterior)


# ----- drawing -------------------------------------------------------------------------
#: largest plan image drawn (pixels): 100 Mpx is 300 MB of RGB
MAX_PLAN_PIXELS = 100_000_000


def render(plan: Plan, style: str = "lines", px_per_m: float = 20.0, margin_m: float = 4.0,  # noqa: C901 - next to split (walls, doors, labels, style): simulator code, left for lack of time
           rng_seed: int | None = None, scale_bar: bool = False) -> tuple[np.ndarray, dict[str, Any]]:
    """Draw a plan; returns (RGB uint8 image, the parameters that map it to the graph).

    `scale_bar` adds a 10 m bar with end ticks and the label "10 m" under the building
    (the margin grows to make room); ``params["scale_bar"]`` then gives its pixel box.
    """
    if scale_bar:
        margin_m = max(margin_m, 6.0)
    import cv2

    if style not in STYLES:
        raise ValueError(f"unknown style {style!r} (styles: {', '.join(STYLES)})")
    rng = np.random.default_rng(plan.seed if rng_seed is None else rng_seed)
    ext = exterior(plan)
    x0, y0, x1, y1 = ext.bounds
    ox, oy = x0 - margin_m, y1 + margin_m  # world coords of the image's top-left corner
    W = int(math.ceil((x1 - x0 + 2 * margin_m) * px_per_m))
    H = int(math.ceil((y1 - y0 + 2 * margin_m) * px_per_m))
    if W * H > MAX_PLAN_PIXELS:
        raise ValueError(f"a {W}x{H} px plan at {px_per_m:g} px/m is too large (at most "
                         f"{MAX_PLAN_PIXELS // 1_000_000} Mpx): use a smaller --px-per-m")
    img = np.full((H, W, 3), 255, np.uint8)

    def P(xy):
        return [int(round((xy[0] - ox) * px_per_m)), int(round((oy - xy[1]) * px_per_m))]

    def poly_px(poly):
        return np.array([P(c) for c in poly.exterior.coords], np.int32)

    venue = style == "venue"
    wall_t = 0.18 if venue else 0.22
    wall_col = (80, 80, 80) if venue else (0, 0, 0)
    text_col = (40, 40, 40) if venue else (0, 0, 0)
    cor_col = _CORRIDOR[int(rng.integers(len(_CORRIDOR)))] if venue else (255, 255, 255)
    room_cols = []
    if venue:
        pal = [c for c in _PASTELS if np.linalg.norm(np.subtract(c, cor_col)) > 60]
        room_cols = [pal[int(rng.integers(len(pal)))] for _ in plan.rooms]
        cv2.fillPoly(img, [poly_px(plan.corridor if plan.corridor.geom_type == "Polygon"
                                   else max(plan.corridor.geoms, key=lambda p: p.area))],
                     cor_col)
        for r, col in zip(plan.rooms, room_cols, strict=True):
            cv2.fillPoly(img, [poly_px(r.rect)], col)
    t_px = max(1, int(round(wall_t * px_per_m)))
    # walls: every room outline and the corridor outline
    outlines = [plan.corridor] + [r.rect for r in plan.rooms]
    for shp in outlines:
        geoms = shp.geoms if hasattr(shp, "geoms") else [shp]
        for gpoly in geoms:
            cv2.polylines(img, [poly_px(gpoly)], True, wall_col, t_px, lineType=cv2.LINE_8)
    # doors: openings (filled with the room colour) and arcs
    door_w = 1.0
    for i, r in enumerate(plan.rooms):
        dx, dy = r.door
        nx_, ny_ = r.side
        ux, uy = -ny_, nx_
        half = door_w / 2
        a = (dx - ux * half, dy - uy * half)
        b = (dx + ux * half, dy + uy * half)
        pad = wall_t
        quad = [(a[0] - nx_ * pad, a[1] - ny_ * pad), (b[0] - nx_ * pad, b[1] - ny_ * pad),
                (b[0] + nx_ * pad, b[1] + ny_ * pad), (a[0] + nx_ * pad, a[1] + ny_ * pad)]
        fill = room_cols[i] if venue else (255, 255, 255)
        cv2.fillPoly(img, [np.array([P(q) for q in quad], np.int32)], fill)
        if venue:  # the corridor side of the opening in the corridor colour
            quad2 = [(a[0] - nx_ * pad, a[1] - ny_ * pad), (b[0] - nx_ * pad, b[1] - ny_ * pad),
                     (b[0], b[1]), (a[0], a[1])]
            cv2.fillPoly(img, [np.array([P(q) for q in quad2], np.int32)], cor_col)
        # door leaf arc inside the room (thin)
        hinge = P(a)
        ang0 = math.degrees(math.atan2(-(uy), ux))
        cv2.ellipse(img, tuple(hinge), (int(door_w * px_per_m), int(door_w * px_per_m)), 0,
                    ang0, ang0 + (-90 if (ux * ny_ - uy * nx_) > 0 else 90),
                    (120, 120, 120), 1, lineType=cv2.LINE_AA)
    # symbols
    for r in plan.rooms:
        bx0, by0, bx1, by1 = r.rect.bounds
        inset = wall_t + 0.3
        if r.category == "stairs":
            horizontal = (bx1 - bx0) >= (by1 - by0)
            step = 0.3
            if horizontal:
                x = bx0 + inset
                while x < bx1 - inset:
                    cv2.line(img, tuple(P((x, by0 + inset))), tuple(P((x, by1 - inset))),
                             text_col, 1)
                    x += step
            else:
                y = by0 + inset
                while y < by1 - inset:
                    cv2.line(img, tuple(P((bx0 + inset, y))), tuple(P((bx1 - inset, y))),
                             text_col, 1)
                    y += step
        elif r.category == "lift":
            a, b = P((bx0 + inset, by0 + inset)), P((bx1 - inset, by1 - inset))
            c, d = P((bx0 + inset, by1 - inset)), P((bx1 - inset, by0 + inset))
            cv2.rectangle(img, tuple(a), tuple(b), text_col, 1)
            cv2.line(img, tuple(a), tuple(b), text_col, 1, lineType=cv2.LINE_AA)
            cv2.line(img, tuple(c), tuple(d), text_col, 1, lineType=cv2.LINE_AA)
    # labels (white boxes behind the text on symbols)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i, r in enumerate(plan.rooms):
        c = r.rect.centroid
        bx0, by0, bx1, by1 = r.rect.bounds
        maxw = (bx1 - bx0 - 2 * wall_t - 0.4) * px_per_m
        scale = 0.5 * px_per_m / 20.0
        (tw, th), base = cv2.getTextSize(r.label, font, scale, 1)
        if tw > maxw:
            scale *= maxw / tw
            (tw, th), base = cv2.getTextSize(r.label, font, scale, 1)
        cx, cy = P((c.x, c.y))
        org = (int(cx - tw / 2), int(cy + th / 2))
        if r.category in ("stairs", "lift"):
            bg = room_cols[i] if venue else (255, 255, 255)
            cv2.rectangle(img, (org[0] - 2, org[1] - th - 3), (org[0] + tw + 2, org[1] + base),
                          bg, -1)
        cv2.putText(img, r.label, org, font, scale, text_col, 1, lineType=cv2.LINE_AA)
    bar = None
    if scale_bar:
        x0b, yb = P((x0, y0 - 3.0))
        x1b = x0b + int(round(10.0 * px_per_m))
        cv2.line(img, (x0b, yb), (x1b, yb), text_col, 3)
        for xb in (x0b, x1b):
            cv2.line(img, (xb, yb - 8), (xb, yb + 8), text_col, 2)
        fs = 0.5 * px_per_m / 20.0
        cv2.putText(img, "10 m", (x1b + 12, yb + 6), cv2.FONT_HERSHEY_SIMPLEX, fs, text_col, 1,
                    lineType=cv2.LINE_AA)
        bar = [x0b, yb - 8, x1b, yb + 8]
    params = {"px_per_m": px_per_m, "origin": [ox, oy], "north_deg": 0.0,
              "walkable_color": "#{:02x}{:02x}{:02x}".format(*cor_col) if venue else "none"}
    if bar is not None:
        params["scale_bar"] = bar
    return img, params


def write_plan(out_dir: str | Path, seed: int, style: str = "lines", layout: str | None = None,
               px_per_m: float = 20.0, floor: str = "F0", scale_bar: bool = False) -> dict[str, Any]:
    """Generate, draw and write one plan: ``plan_<seed>_<style>.png`` + ``.graph.json`` +
    ``.params.json`` (the extraction parameters). Returns the paths and counts."""
    import json

    from PIL import Image

    from signloc.atomic import atomic_path, ensure_dir, write_text
    from signloc.graph.load import save_graph

    out = ensure_dir(out_dir, what="plan folder")
    plan = generate_plan(seed, layout)
    img, params = render(plan, style, px_per_m, scale_bar=scale_bar)
    graph = plan_graph(plan, floor=floor)
    stem = f"plan_{seed}_{style}"
    png = out / f"{stem}.png"
    with atomic_path(png, what="plan image") as tmp:
        Image.fromarray(img).save(tmp, format="PNG")
    gpath = out / f"{stem}.graph.json"
    save_graph(graph, gpath)
    params = {**params, "floor": floor}
    ppath = out / f"{stem}.params.json"
    write_text(ppath, json.dumps(params, indent=1) + "\n", what="plan parameters")
    c = graph.counts()["nodes"]
    return {"image": str(png), "graph": str(gpath), "params": str(ppath), "layout": plan.layout,
            "style": style, "nodes": dict(c)}
