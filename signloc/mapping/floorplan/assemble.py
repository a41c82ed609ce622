"""The graph stage of `extract_floor`: the pieces found in a plan → the floor's NavGraph.

Centre lines, one place per area (rooms, stairs, lifts, named corridors), portals at the
doors (to a corridor, between two rooms, of open stairs), the floor node; then every
walkable edge is checked against the plan's barriers (`FloorGraph.drop_wall_crossings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np
from shapely import contains_xy
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points, unary_union

from signloc.graph.model import NavGraph
from signloc.mapping.floorplan import areas as A
from signloc.mapping.floorplan import portals as P
from signloc.mapping.floorplan.graph_build import FloorGraph, Frame, segment_clear

if TYPE_CHECKING:
    from signloc.mapping.floorplan.pipeline import FloorplanParams


@dataclass
class FloorPieces:
    """What the earlier stages found, in working pixels."""

    seg: A.Segmentation
    centrelines: nx.Graph
    lines: np.ndarray
    walls: np.ndarray
    traversable: np.ndarray  # small holes filled: the space the centre lines run in
    texts: list
    stairs: list[Polygon]  # by their hatching
    doors: list[P.Door]
    # stairs drawn in the walkable colour (a venue map's textured flights): in walkable
    # space by how they are drawn, never a room's hatching
    textured_stairs: list[Polygon] = field(default_factory=list)
    # everything drawn, symbols included (`walls | lines` before the lift symbols were
    # cleared from them): what the final edge check holds edges to; None: walls | lines
    drawn: np.ndarray | None = None


@dataclass
class _Places:
    place_of: dict[int, Any]  # area id → place node
    rooms_px: dict[int, tuple[float, float]]  # area id → place position (pixels)
    labels: dict[int, str]
    stair_areas: dict[int, Polygon]  # rooms that are stair flights


def build_graph(pieces: FloorPieces, frame: Frame, p: FloorplanParams) -> tuple[NavGraph, int]:
    """The floor's NavGraph and the number of drawn doors left out (their room's centre
    does not see them)."""
    # barriers: whatever is drawn outside walkable space (walls, thin walls, glazing,
    # partitions, the lift boxes); strokes drawn on walkable space (door swings, fire
    # doors — wall-thick at room-finder scales —, stair treads, furniture) only where an
    # edge runs over one for more than stroke_run_m
    drawn = pieces.walls | pieces.lines
    barrier = drawn if pieces.drawn is None else pieces.drawn
    fg = FloorGraph(frame, str(p.floor), p.building, walls=barrier & ~pieces.traversable,
                    link_max_m=p.link_max_m, door_end_m=0.5,
                    strokes=barrier, stroke_run_m=p.stroke_run_m, room_walls=pieces.walls)
    fg.add_centrelines(pieces.centrelines)
    places = _add_places(fg, pieces, p)
    dropped = _add_doors(fg, pieces, places, p)
    _add_room_doors(fg, pieces.seg, places.place_of, places.rooms_px, frame, frame.px_per_m,
                    drawn=drawn, run_m=p.stroke_run_m)
    # stairs drawn inside traversable space (venue maps): places of their own
    for poly in pieces.stairs + pieces.textured_stairs:
        if any(poly.intersection(pieces.seg.areas[i].polygon).area > 0.3 * poly.area
               for i in places.stair_areas):
            continue
        _add_open_stairs(fg, frame, poly, p, pieces.seg, places.place_of)
    fg.add_floor(_exterior(pieces.seg, frame, p.exterior_simplify_m))
    _record_wall_check(fg.graph, fg.drop_wall_crossings())
    return fg.graph, dropped


def _record_wall_check(g: NavGraph, checked: dict[str, int]) -> None:
    """The final wall check's counts in the graph's meta, and a warning for every edge
    it had to drop (a way lost, not one moved)."""
    g.meta.update({"edges_split_at_walls": checked["split"],
                   "edges_rerouted_at_walls": checked["rerouted"],
                   "edges_dropped_at_walls": checked["dropped"],
                   "edges_unroutable_at_walls": checked["unroutable"],
                   "access_edges_dropped_at_walls": checked["access_dropped"],
                   "nodes_moved_off_ink": checked["moved"]})
    if checked["unroutable"]:
        g.meta.setdefault("warnings", []).append(
            f"{checked['unroutable']} walkable edge(s) crossed a wall with no way around it "
            "in free space and were dropped (edges_unroutable_at_walls)")
    if checked["access_dropped"]:
        g.meta.setdefault("warnings", []).append(
            f"{checked['access_dropped']} room-to-door edge(s) crossed a wall and were dropped "
            "(access_edges_dropped_at_walls)")


def _stair_areas(seg: A.Segmentation, stairs: list[Polygon], q: float) -> dict[int, Polygon]:
    """Rooms that are mostly stair hatching and sized like a flight."""
    return {i: s for i, s in _stairs_in_areas(seg, stairs).items()
            if P._flight_sized(seg.areas[i].polygon, q, 0.8, 1.5)}


def _area_category(pieces: FloorPieces, i: int, label: str | None, stair_areas: dict,
                   p: FloorplanParams, q: float) -> str | None:
    """An area's place category (None: a corridor without a name, no place)."""
    a = pieces.seg.areas[i]
    cat = P.category_from_label(label)
    if a.traversable:
        return (cat or "corridor") if label else None
    if cat is not None:
        return cat
    if i in stair_areas:
        return "stairs"
    if a.category == "lift" or (p.lifts and P.has_lift_symbol(pieces.lines, a.polygon, q)):
        return "lift"
    return "room"


def _add_places(fg: FloorGraph, pieces: FloorPieces, p: FloorplanParams) -> _Places:
    """One place per room (and per named corridor) at its `_room_point`."""
    seg, frame, q = pieces.seg, fg.frame, fg.frame.px_per_m
    labels = _labels_in_areas(seg, pieces.texts)
    stair_areas = _stair_areas(seg, pieces.stairs, q)
    out = _Places({}, {}, labels, stair_areas)
    for i, a in sorted(seg.areas.items()):
        label = labels.get(i)
        cat = _area_category(pieces, i, label, stair_areas, p, q)
        if cat is None:
            continue
        rp = _room_point(a.polygon)
        xy = frame.xy(np.array([[rp.x, rp.y]]))[0]
        out.rooms_px[i] = (rp.x, rp.y)
        out.place_of[i] = fg.add_place((float(xy[0]), float(xy[1])),
                                       frame.geom(a.polygon).simplify(0.1), label, cat,
                                       area_m2=round(a.area_px / q / q, 2))
    return out


def _rooms_labelled(seg: A.Segmentation, labels: dict[int, str]) -> bool:
    """A plan that names its rooms: most rooms hold a label (street and building names
    around an unlabelled room-finder map do not make it one)."""
    rooms = [i for i, a in seg.areas.items() if not a.traversable]
    return bool(rooms) and sum(1 for i in rooms if labels.get(i)) >= 0.3 * len(rooms)


def _add_doors(fg: FloorGraph, pieces: FloorPieces, places: _Places,
               p: FloorplanParams) -> int:
    """A portal per door of a room onto a corridor (`P.find_doors`); assumed doors as
    `p.assume_doors` says. Returns the drawn doors left out (not seen from the room)."""
    seg, frame, q = pieces.seg, fg.frame, fg.frame.px_per_m
    labelled = _rooms_labelled(seg, places.labels)
    dropped = 0
    for d in pieces.doors:
        if d.room not in places.place_of:
            continue
        place = places.place_of[d.room]
        cat = fg.graph.node(place).get("category")
        if d.assumed and (p.assume_doors == "none" or (
                p.assume_doors == "labelled" and labelled and not places.labels.get(d.room)
                and cat not in ("stairs", "lift", "escalator"))):
            continue
        if not d.assumed and not _inside_room(seg.areas[d.room].polygon,
                                              places.rooms_px[d.room], d.xy, q):
            dropped += 1  # the room's centre does not see this door: no edge through a wall
            continue
        xy = frame.xy(np.array([d.xy]))[0]
        pcat = cat if cat in ("stairs", "lift", "escalator") else "door"
        fg.add_portal(place, (float(xy[0]), float(xy[1])), pcat, p.snap_m,
                      assumed=True if d.assumed else None)
    return dropped


def _add_room_doors(fg: FloorGraph, seg: A.Segmentation, place_of: dict[int, Any],
                    rooms_px: dict[int, tuple[float, float]], frame: Frame, q: float,
                    min_opening_m: float = 0.4, drawn: np.ndarray | None = None,
                    run_m: float = 0.2) -> int:
    """Doors between two rooms (an office reached through another, a stair core off a
    lobby): the gap joining exactly two rooms and no traversable area becomes a portal
    with access edges to both (each straight and inside its room). Returns how many."""
    n = 0
    for touched, (rr, cc) in A.room_gap_contacts(seg, q):
        ids = sorted({int(t) for t in touched if int(t) in seg.areas})
        if (len(ids) != 2 or any(seg.areas[i].traversable for i in ids)
                or any(i not in place_of for i in ids) or len(rr) < min_opening_m * q):
            continue
        door = (float(cc.mean()), float(rr.mean()))
        if not all(_inside_room(seg.areas[i].polygon, rooms_px[i], door, q) for i in ids):
            continue
        if drawn is not None and not all(  # nor over a partition drawn between them
                segment_clear(None, np.asarray(rooms_px[i]), np.asarray(door), 0.5 * q, drawn, run_m * q,
                              0.5) for i in ids):
            continue
        xy = frame.xy(np.array([door]))[0]
        pid = fg.add_node(fg.new_id("d"), "portal", (float(xy[0]), float(xy[1])), category="door",
                          between="rooms")
        for i in ids:
            fg.graph.add_edge(place_of[i], pid, "access")
            fg.graph.add_edge(pid, place_of[i], "access")
        n += 1
    return n


def _inside_room(poly: Polygon, centre: tuple[float, float], door: tuple[float, float],
                 px_per_m: float, door_m: float = 0.5) -> bool:
    """Whether the straight access edge from a room's centre to its door stays in the room
    (its outline, symbols and labels ignored; the door's own wall, `door_m`, allowed)."""
    shell = Polygon(poly.exterior).buffer(door_m * px_per_m)
    return shell.contains(LineString([centre, door]))


def _labels_in_areas(seg: A.Segmentation, texts: list) -> dict[int, str]:
    """Join the OCR strings whose box centre falls in each area (reading order)."""
    out: dict[int, list[tuple[float, float, str]]] = {}
    h, w = seg.labels.shape
    for tb in texts:
        q = np.asarray(tb.quad, np.float64)
        cx, cy = q.mean(axis=0)
        r, c = int(round(cy)), int(round(cx))
        if not (0 <= r < h and 0 <= c < w):
            continue
        i = int(seg.labels[r, c])
        if i == 0:  # on a letter, or in the hole the erased text left: the area around it
            pt = Point(cx, cy)
            shells = [(a.area_px, k) for k, a in seg.areas.items()
                      if Polygon(a.polygon.exterior).contains(pt)]
            if shells:
                i = min(shells)[1]
            else:
                near = [(a.polygon.distance(pt), k) for k, a in seg.areas.items()]
                if not near:
                    continue
                d, i = min(near)
                if d > 3:
                    continue
        text = str(tb.text).strip()
        if text:
            out.setdefault(i, []).append((cy, cx, text))
    return {i: " ".join(s for _, _, s in sorted(v)) for i, v in out.items()}


def _room_point(poly: Polygon) -> Point:
    """Where a room's place node goes: the centre of its outline (labels and symbols punch
    holes, and a hole reaching the wall makes a notch: both are ignored), else the nearest
    point of the room to that centre."""
    shell = Polygon(poly.exterior)
    c = shell.centroid
    if shell.contains(c):
        return c
    hull = poly.convex_hull
    if hull.area <= 1.25 * shell.area:  # nearly convex, notched by a label: its box centre
        c = poly.minimum_rotated_rectangle.centroid
        if hull.contains(c):
            return c
    return nearest_points(poly, c)[0]


def _stairs_in_areas(seg: A.Segmentation, stairs: list[Polygon]) -> dict[int, Polygon]:
    """Rooms (non-traversable areas) that are mostly stair hatching."""
    out: dict[int, Polygon] = {}
    for poly in stairs:
        for i, a in seg.areas.items():
            if a.traversable or not a.polygon.intersects(poly):
                continue
            inter = a.polygon.intersection(poly).area
            if inter > 0.3 * min(a.polygon.area, poly.area):
                out[i] = poly
    return out


def _add_open_stairs(fg: FloorGraph, frame: Frame, poly: Polygon, p: FloorplanParams,
                     seg: A.Segmentation | None = None,
                     place_of: dict[int, Any] | None = None) -> None:
    """A stair flight drawn in open space: a stairs place and its portal, linked to a
    centre line it sees from its outline or through the room it opens onto (a lift lobby),
    whichever joins the larger part of the corridor network (a stair core's own lobby can
    be an island of centre lines); on a tie, the centre line when the flight stands in
    traversable space."""
    wpoly = frame.geom(poly)
    c = wpoly.centroid
    place = fg.add_place((c.x, c.y), wpoly.simplify(0.1), "Stairs", "stairs", detected="hatching")
    reach = _reach_sizes(fg)
    line = _stairs_hub(fg, frame, poly, p, seg, reach)
    room = _stairs_room(fg, poly, seg, place_of, reach) if seg is not None and place_of else None
    in_open = seg is None or _in_traversable(seg, poly)
    if room is not None and (line is None or room[1] > line[2]
                             or (room[1] == line[2] and not in_open)):
        assert seg is not None and place_of is not None
        a, b = nearest_points(poly, seg.areas[room[0]].polygon)
        xy = frame.xy(np.array([[(a.x + b.x) / 2, (a.y + b.y) / 2]]))[0]
        pid = fg.add_node(fg.new_id("d"), "portal", (float(xy[0]), float(xy[1])),
                          category="stairs")
        for n in (place, place_of[room[0]]):
            fg.graph.add_edge(n, pid, "access")
            fg.graph.add_edge(pid, n, "access")
    elif line is not None:
        hub, xy, _ = line
        fg.add_portal(place, xy, "stairs", p.snap_m, hub=hub)


def _reach_sizes(fg: FloorGraph) -> dict[Any, int]:
    """Centre-line node → the size of its part of the path network."""
    g = nx.Graph((u, v) for u, v, d in fg.graph.g.edges(data=True) if d["kind"] == "path")
    return {n: len(c) for c in nx.connected_components(g) for n in c}


def _hub_size(fg: FloorGraph, hub: Any, reach: dict[Any, int]) -> int:
    """`_reach_sizes` of `hub`, or of the ends of the edge it was split from."""
    if hub in reach:
        return reach[hub]
    return max((reach.get(v, 0) for _, v, d in fg.graph.g.out_edges(hub, data=True)
                if d["kind"] == "path"), default=0)


def _in_traversable(seg: A.Segmentation, poly: Polygon) -> bool:
    """Whether most of the areas' pixels under `poly` (pixels) are traversable ones."""
    x0, y0 = (max(0, int(v)) for v in poly.bounds[:2])
    x1, y1 = (int(np.ceil(v)) + 1 for v in poly.bounds[2:])
    sub = seg.labels[y0:y1, x0:x1]
    rr, cc = np.nonzero(sub)
    labs = sub[rr, cc][contains_xy(poly, cc + x0, rr + y0)]
    if labs.size == 0:
        return False
    return bool(A.traversable_lut(seg)[labs].mean() > 0.5)


def _stairs_hub(fg: FloorGraph, frame: Frame, poly: Polygon, p: FloorplanParams,
                seg: A.Segmentation | None, reach: dict[Any, int], step_m: float = 0.5,
                tries: int = 8) -> tuple[Any, tuple[float, float], int] | None:
    """A centre-line node with a straight, wall-free link from a point of the flight's
    outline (where it meets traversable space, nearest a centre line first): (node, the
    point, `_hub_size`), the largest part of `tries` points; None if none."""
    ring = poly.exterior
    n = max(4, int(ring.length / (step_m * frame.px_per_m)))
    pts = np.array([ring.interpolate(k / n, normalized=True).coords[0] for k in range(n)])
    wpts = frame.xy(pts)
    near = [fg.nearest_point((float(x), float(y))) for x, y in wpts]
    if any(q is None for q in near):  # no centre line at all
        return None
    dist = np.array([math.dist(a, b or a) for a, b in zip(wpts, near, strict=True)])
    open_ = np.ones(len(pts), bool)
    if seg is not None:
        h, w = seg.labels.shape
        lab = seg.labels[np.clip(pts[:, 1].round().astype(int), 0, h - 1),
                         np.clip(pts[:, 0].round().astype(int), 0, w - 1)]
        open_ = A.traversable_lut(seg)[lab]
    best = None
    biggest = max(reach.values(), default=0)
    for k in np.lexsort((dist, ~open_))[:tries]:
        xy = (float(wpts[k, 0]), float(wpts[k, 1]))
        hub = fg.attach(xy, p.snap_m)
        if hub is None:
            continue
        size = _hub_size(fg, hub, reach)
        if best is None or size > best[2]:
            best = (hub, xy, size)
        if size >= biggest:
            break
    return best


def _stairs_room(fg: FloorGraph, poly: Polygon, seg: A.Segmentation,
                 place_of: dict[int, Any], reach: dict[Any, int], reach_m: float = 0.5
                 ) -> tuple[int, int] | None:
    """The room (not a corridor) adjoining the flight that is linked to the largest part
    of the centre lines itself (`_linked_size`; ties: the one it adjoins most): (area id,
    that size); None if none is linked."""
    grown = poly.buffer(reach_m * fg.frame.px_per_m)
    cands = [(_linked_size(fg, place_of[i], reach), grown.intersection(seg.areas[i].polygon).area, i)
             for i in place_of
             if not seg.areas[i].traversable and seg.areas[i].polygon.intersects(grown)]
    size, area, i = max(cands, default=(0, 0.0, -1))
    return (i, size) if size > 0 and area > 0 else None


def _linked_size(fg: FloorGraph, place: Any, reach: dict[Any, int], depth: int = 3) -> int:
    """The largest `_hub_size` among the centre-line links of the portals of a place, or
    of the rooms its room-room doors lead to (up to `depth` rooms on); 0: none."""
    g = fg.graph.g
    best, seen, front = 0, {place}, [place]
    for _ in range(depth):
        nxt = []
        for n in front:
            for _, v, d in g.out_edges(n, data=True):
                if d["kind"] != "access" or v in seen:
                    continue
                seen.add(v)
                for _, w, e in g.out_edges(v, data=True):
                    if e["kind"] == "path":
                        best = max(best, _hub_size(fg, w, reach))
                    elif e["kind"] == "access" and w not in seen:
                        seen.add(w)
                        nxt.append(w)
        front = nxt
    return best


def _exterior(seg: A.Segmentation, frame: Frame, tol_m: float):
    """The floor's outline (largest footprint component), simplified, in world metres."""
    poly = A.mask_polygon(seg.footprint, simplify_px=0)
    if poly is None:
        return None
    poly = A._largest(poly)
    poly = Polygon(poly.exterior)
    world = frame.geom(poly).simplify(tol_m)
    return unary_union([world]) if not world.is_valid else world
