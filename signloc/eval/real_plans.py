"""Quality of a floor-plan extraction against the ground truth of a *real* plan.

The truth is a graph made by `signloc.eval.floorplan_truth.truth_graph` (rooms, doors,
corridor centre lines or corridor points, in the extraction's frame). Metrics:

* room recall / precision: truth rooms (stairs and lifts included) matched one-to-one
  (Hungarian) to extracted places that are not corridors: a truth point inside an
  extracted room's outline costs nothing, else the distance up to `room_tol` m;
* door recall: truth doors matched one-to-one to extracted portals within `door_tol` m;
* corridor coverage: the share of truth centre-line samples (every metre) or corridor
  points within `cover_m` m of an extracted centre line;
* edge recall (`signloc.eval.extraction.evaluate`), label accuracy of the matched, labelled rooms;
* connectivity: the share of truth rooms whose matched place lies in the largest walkable
  component of the extraction;
* edges crossing walls, two counts: walkable edges whose straight segment runs over at
  least `wall_run_m` of ink in the image, away from doors (the 0.5 m next to a portal).
  ``edges_through_walls_doors_open`` — the issue's "edges through walls" target (0) —
  counts every stroke that can be a wall (`wall_ink`: pieces ≥ 1 m, no fills, no solid
  blocks) but a door's own swing symbol (`door_symbols`, `swing_symbols`): the leaf and
  the quarter arc it sweeps close off the quarter disc in front of the door, so every way
  through that door crosses them, and they are no wall. ``edges_through_walls`` (strict)
  counts those too and is printed beside it. Both count furniture (a desk row, a
  counter) as wall: nothing crossed is hidden but door symbols.
* the longest access/path edge that touches a place or a portal.
"""

from __future__ import annotations

from typing import Any

import networkx as nx
import numpy as np
from scipy.optimize import linear_sum_assignment
from shapely import wkt as shapely_wkt
from shapely.geometry import LineString, MultiLineString, Point

from signloc.graph.model import NavGraph
from signloc.labels import normalize, similarity
from signloc.mapping.floorplan.graph_build import Frame

_CORRIDOR_CATS = {"corridor", "hall"}


def _match(cost: np.ndarray) -> list[tuple[int, int]]:
    if cost.size == 0:
        return []
    big = 1e6
    rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if np.isfinite(cost[r, c])]


def _pos(g: NavGraph, ids: list[Any]) -> np.ndarray:
    return np.array([g.node(n)["pos"][:2] for n in ids], np.float64).reshape(-1, 2)


def room_matches(extracted: NavGraph, truth: NavGraph, tol: float = 1.5) -> list[tuple[Any, Any]]:
    """[(truth room id, extracted place id)] one-to-one (see the module docstring)."""
    t_ids = [n for n in truth.nodes("place") if truth.node(n).get("category") not in _CORRIDOR_CATS]
    e_ids = [n for n in extracted.nodes("place")
             if extracted.node(n).get("category") not in _CORRIDOR_CATS]
    if not t_ids or not e_ids:
        return []
    tp, ep = _pos(truth, t_ids), _pos(extracted, e_ids)
    d = np.hypot(tp[:, None, 0] - ep[None, :, 0], tp[:, None, 1] - ep[None, :, 1])
    cost = np.where(d <= tol, d, np.inf)
    for j, e in enumerate(e_ids):
        w = extracted.node(e).get("polygon")
        if not w:
            continue
        poly = shapely_wkt.loads(w)
        x0, y0, x1, y1 = poly.bounds
        near = np.flatnonzero((tp[:, 0] >= x0) & (tp[:, 0] <= x1) & (tp[:, 1] >= y0) & (tp[:, 1] <= y1))
        for i in near:
            if poly.buffer(0.2).contains(Point(tp[i])):
                cost[i, j] = 0.01 * d[i, j]
    return [(t_ids[r], e_ids[c]) for r, c in _match(cost)]


def _centrelines(g: NavGraph) -> MultiLineString | None:
    cl = {"intersection", "terminal"}
    segs, seen = [], set()
    for u, v, d in g.g.edges(data=True):
        if d["kind"] != "path" or g.node(u)["kind"] not in cl or g.node(v)["kind"] not in cl:
            continue
        if frozenset((u, v)) in seen:
            continue
        seen.add(frozenset((u, v)))
        segs.append([g.node(u)["pos"][:2], g.node(v)["pos"][:2]])
    return MultiLineString(segs) if segs else None


def corridor_coverage(extracted: NavGraph, samples: np.ndarray, cover_m: float = 3.0) -> float | None:
    """Share of `samples` (truth centre-line points, metres) within `cover_m` of a centre line."""
    if len(samples) == 0:
        return None
    lines = _centrelines(extracted)
    if lines is None:
        return 0.0
    from shapely.prepared import prep

    zone = prep(lines.buffer(cover_m))
    return float(np.mean([zone.contains(Point(p)) for p in samples]))


def wall_ink(rgb: np.ndarray, px_per_m: float, min_extent_m: float = 1.0,
             max_wall_m: float = 0.8) -> np.ndarray:
    """Drawn strokes of a plan image that can be walls: ink (`working_raster`'s rule:
    the image's own threshold for grey, 128 for coloured pixels) in pieces at least
    `min_extent_m` across (not text or small symbols), without light coloured pixels
    (corridor and room fills) and dark areas wider than `max_wall_m` (solid blocks)."""
    from signloc.mapping.floorplan.preprocess import _wide, remove_small_components, working_raster

    ink = working_raster(rgb, px_per_m, px_per_m, rgb.shape[0] * rgb.shape[1], None).ink >= 0.5
    mx, mn = rgb.max(axis=2).astype(np.int16), rgb.min(axis=2).astype(np.int16)
    luma = rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    ink &= ~(((mx - mn) > 0.18 * np.maximum(mx, 1)) & (luma >= 170))  # light colour: a fill
    ink &= ~_wide(ink, 0.5 * max_wall_m * px_per_m)
    return remove_small_components(ink, min_extent_m * px_per_m)


def door_symbols(ink: np.ndarray, px_per_m: float, stroke_max_m: float = 0.2,
                 door_max_m: float = 1.2, fragment_m: float = 0.6) -> np.ndarray:
    """The door leaves and swing arcs of `wall_ink`: once the wall-thick ink (strokes
    wider than `stroke_max_m`) is taken away, the thin pieces that are door-sized (up to
    two `door_max_m` doors across), compact and curved (`areas.partitions`' rule for a
    door symbol; a straight partition or a long thin wall is none), and the small
    wall-thick bits (up to `fragment_m` across: a stroke's darker spots) touching one.
    A door swing is the sweep of the door's own leaf: whoever walks through the door
    crosses it, so it is no wall to an edge through that door."""
    import cv2

    from signloc.mapping.floorplan.areas import partitions
    from signloc.mapping.floorplan.preprocess import _wide

    thick = _wide(ink, 0.5 * stroke_max_m * px_per_m)
    thin = ink & ~thick
    sym = thin & ~partitions(thin, door_max_m * px_per_m)
    n, lab, st, _ = cv2.connectedComponentsWithStats(thick.astype(np.uint8), connectivity=8)
    small = np.hypot(st[:, cv2.CC_STAT_WIDTH], st[:, cv2.CC_STAT_HEIGHT]) <= fragment_m * px_per_m
    touch = np.zeros(n, bool)
    touch[np.unique(lab[cv2.dilate(sym.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0])] = True
    keep = small & touch
    keep[0] = False
    return sym | keep[lab]


def swing_symbols(ink: np.ndarray, px_per_m: float, wall_m: float = 0.3,
                  leaf_m: float = 0.1) -> np.ndarray:
    """The ink of the door swings that `door_swings.find_door_swings` finds in `ink` (a
    leaf and its quarter arc, checked as a symbol there: a clear swept quarter, a wall on
    behind the hinge): the arc's ring (0.8–1.15 of the leaf's length from the hinge, over
    the quarter but for its last 5° at the far jamb, where the arc meets the wall) and the
    leaf (within `leaf_m` of it, from `wall_m` out of the hinge's wall). A door's own
    symbol — however thick it is drawn — is no wall to an edge through that door."""
    from signloc.mapping.floorplan.door_swings import find_door_swings

    out = np.zeros(ink.shape, bool)
    ys, xs = np.nonzero(ink)
    pts = np.c_[xs, ys].astype(np.float64)
    for s in find_door_swings(ink, px_per_m):
        side = np.asarray(s.side)
        a, b = np.asarray(s.a), np.asarray(s.b)
        hinges = [(a, b - a)] if not s.double else [(a, b - a), (b, a - b)]
        r = s.radius_px if not s.double else 0.5 * s.width_px
        for h, along in hinges:
            along = along / max(1e-9, float(np.hypot(*along)))
            d = pts - h
            u, w = d @ side, d @ along  # along the leaf, along the wall
            rad = np.hypot(u, w)
            ang = np.degrees(np.arctan2(w, u))
            arc = (rad >= 0.8 * r) & (rad <= 1.15 * r) & (ang >= -5.0) & (ang <= 85.0)
            leaf = (u >= wall_m * px_per_m) & (u <= 1.05 * r) & (np.abs(w) <= leaf_m * px_per_m)
            hit = arc | leaf
            out[ys[hit], xs[hit]] = True
    return out


def walkable_segments(g: NavGraph) -> list[tuple[Any, Any, np.ndarray, np.ndarray]]:
    """Each undirected path/access edge once: (u, v, pos u, pos v) in metres."""
    out, seen = [], set()
    for u, v, d in g.g.edges(data=True):
        if d["kind"] not in ("path", "access") or frozenset((u, v)) in seen:
            continue
        seen.add(frozenset((u, v)))
        out.append((u, v, np.asarray(g.node(u)["pos"][:2]), np.asarray(g.node(v)["pos"][:2])))
    return out


def as_frame(frame: Frame | float) -> Frame:
    """`frame` itself, or for a number (pixels per metre) the plain frame of a plan drawn
    north up with its top-left corner at the origin: x = col/ppm, y = −row/ppm."""
    return frame if isinstance(frame, Frame) else Frame(float(frame))


def edges_through_walls(g: NavGraph, ink: np.ndarray, frame: Frame | float,
                        wall_run_m: float = 0.2, door_m: float = 0.5) -> list[tuple[Any, Any]]:
    """Walkable edges whose straight segment crosses ≥ `wall_run_m` of ink in one run
    (`ink`: bool image mask; `frame`: its pixels ↔ the graph's metres, `as_frame`), away
    from a door: the `door_m` next to a portal end (its jambs) is not looked at, nor a
    stairs place's access edge (it runs over the treads drawn in its own space)."""
    from signloc.mapping.floorplan.graph_build import longest_run, segment_samples

    frame = as_frame(frame)
    px_per_m = frame.px_per_m
    run_px = max(2.0, wall_run_m * px_per_m)
    bad = []
    for u, v, a, b in walkable_segments(g):
        if _stairs_access(g, u, v):
            continue  # a stairs place's own access edge runs over its treads
        pa, pb = frame.px(np.array([a, b]))
        length = float(np.hypot(*(pb - pa)))
        t0 = door_m * px_per_m / length if g.node(u)["kind"] == "portal" and length else 0.0
        t1 = 1.0 - (door_m * px_per_m / length if g.node(v)["kind"] == "portal" and length else 0.0)
        if t1 <= t0:
            continue
        # samples at most 0.5 px apart over the part looked at, a run measured by their
        # spacing (until 2026-12: as many samples as over the whole edge, each counted
        # 0.5 px, which made a run next to a door up to 1/(t1 − t0) times too long)
        on = segment_samples(ink, pa, pb, t0, t1)
        if longest_run(on) * length * (t1 - t0) / (on.size - 1) >= run_px:
            bad.append((u, v))
    return bad


def true_walls_px(walls_m: list[np.ndarray], fit: dict[str, Any], px_per_m: float) -> list[np.ndarray]:
    """True wall polygons ((k, 2) x/y in metres) placed on the plan's pixels (x, y) by a
    `signloc.eval.extraction.wall_iou` fit (its flip, origin and shift)."""
    o = np.asarray(fit["origin_px"], np.float64)
    s = np.asarray(fit["shift_px"], np.float64)
    sign = -1.0 if fit["flip_y"] else 1.0
    return [np.c_[w[:, 0], sign * w[:, 1]] * px_per_m - o + s for w in walls_m]


def edges_through_polygons(g: NavGraph, walls: list[Any], min_run_m: float = 0.2,
                           door_m: float = 0.5) -> list[tuple[Any, Any]]:
    """Walkable edges whose straight segment runs ≥ `min_run_m` through one piece of the
    wall polygons `walls` (shapely, graph frame, metres), the `door_m` next to a portal
    end not looked at (its jambs: a door is a gap in a true wall only where it was drawn
    as one), nor a stairs place's access edge (`edges_through_walls`)."""
    from shapely.ops import substring, unary_union

    if not walls:
        return []
    wall = unary_union(walls)
    bad = []
    for u, v, a, b in walkable_segments(g):
        if _stairs_access(g, u, v):
            continue
        seg = LineString([a, b])
        t0 = door_m if g.node(u)["kind"] == "portal" else 0.0
        t1 = seg.length - (door_m if g.node(v)["kind"] == "portal" else 0.0)
        if t1 - t0 < min_run_m:
            continue
        hit = wall.intersection(substring(seg, t0, t1))
        pieces = getattr(hit, "geoms", [hit])
        if max((p.length for p in pieces), default=0.0) >= min_run_m:
            bad.append((u, v))
    return bad


def edges_through_true_walls(g: NavGraph, walls_px: np.ndarray, walls_m: list[np.ndarray],
                             frame: Frame | float, min_run_m: float = 0.2,
                             door_m: float = 0.5) -> tuple[list[tuple[Any, Any]], dict[str, Any]]:
    """`edges_through_polygons` against a plan's *true* walls ((k, 2) polygons in metres,
    e.g. MLSTRUCT's rectangles), placed on the extraction by fitting them to its wall
    mask `walls_px` (`wall_iou`; `frame`: the mask's pixels ↔ the graph's metres, the
    extraction's own `frame`, `as_frame`). Returns the edges and the fit."""
    from shapely.geometry import Polygon

    from signloc.eval.extraction import wall_iou

    if not walls_m:
        return [], {"iou": 0.0}
    frame = as_frame(frame)
    fit = wall_iou(walls_px, walls_m, frame.px_per_m)
    polys = [frame.geom(Polygon(w)) for w in true_walls_px(walls_m, fit, frame.px_per_m)]
    return edges_through_polygons(g, [q for q in polys if q.is_valid and q.area > 0],
                                  min_run_m, door_m), fit


def _stairs_access(g: NavGraph, u: Any, v: Any) -> bool:
    """Whether u — v is a stairs place's access edge (it runs over its own treads)."""
    return "stairs" in (g.node(u).get("category"), g.node(v).get("category")) and {
        g.node(u)["kind"], g.node(v)["kind"]} == {"place", "portal"}


def evaluate_plan(extracted: NavGraph, truth: NavGraph, image_rgb: np.ndarray | None = None,
                  room_tol: float = 1.5, door_tol: float = 1.0, cover_m: float = 3.0,
                  node_tol: float = 1.5, frame: Frame | None = None) -> dict[str, Any]:
    """All metrics of the module docstring as a dict (None where the truth has no such items).
    `frame`: the extraction's pixels ↔ metres (`Extraction.frame`, any pixel grid of the
    image: it is rescaled to the image's); None: the truth's plain frame (`as_frame`)."""
    from signloc.eval.extraction import evaluate

    res: dict[str, Any] = {}
    rooms = room_matches(extracted, truth, room_tol)
    n_truth = sum(1 for n in truth.nodes("place")
                  if truth.node(n).get("category") not in _CORRIDOR_CATS)
    n_ext = sum(1 for n in extracted.nodes("place")
                if extracted.node(n).get("category") not in _CORRIDOR_CATS)
    res["rooms_truth"], res["rooms_extracted"], res["rooms_matched"] = n_truth, n_ext, len(rooms)
    res["room_recall"] = len(rooms) / n_truth if n_truth else None
    res["room_precision"] = len(rooms) / n_ext if n_ext else (None if not n_truth else 0.0)
    labelled = [(t, e) for t, e in rooms if truth.node(t).get("label")]
    n_lab = sum(1 for n in truth.nodes("place") if truth.node(n).get("label"))
    ok = sum(1 for t, e in labelled if _label_ok(extracted.node(e).get("label"),
                                                   truth.node(t)["label"]))
    res["label_accuracy"] = ok / len(labelled) if labelled else None
    res["labelled_rooms"] = n_lab
    # doors
    t_doors = list(truth.nodes("portal"))
    e_doors = list(extracted.nodes("portal"))
    if t_doors and e_doors:
        tp, ep = _pos(truth, t_doors), _pos(extracted, e_doors)
        d = np.hypot(tp[:, None, 0] - ep[None, :, 0], tp[:, None, 1] - ep[None, :, 1])
        res["door_recall"] = len(_match(np.where(d <= door_tol, d, np.inf))) / len(t_doors)
    else:
        res["door_recall"] = None if not t_doors else 0.0
    samples = np.asarray(truth.meta.get("centreline_samples") or [], np.float64).reshape(-1, 2)
    res["corridor_coverage"] = corridor_coverage(extracted, samples, cover_m)
    has_edges = any(d["kind"] in ("path", "access") for _, _, d in truth.g.edges(data=True))
    res["edge_recall"] = evaluate(extracted, truth, tol=node_tol)["edge_recall"] if has_edges else None
    res["connectivity"] = _connectivity(extracted, [e for _, e in rooms], n_truth)
    if image_rgb is not None:
        ppm = float(truth.meta["px_per_m"])
        ink = wall_ink(image_rgb, ppm)
        ex_frame = frame.scaled(ppm) if frame is not None else as_frame(ppm)
        res["edges_through_walls"] = len(edges_through_walls(extracted, ink, ex_frame))
        res["edges_through_walls_doors_open"] = len(edges_through_walls(
            extracted, ink & ~door_symbols(ink, ppm) & ~swing_symbols(ink, ppm), ex_frame))
        res["truth_edges_through_walls"] = len(edges_through_walls(truth, ink, ppm))
    res["longest_link_m"] = _longest_link(extracted)
    return res


def _label_ok(got: str | None, want: str) -> bool:
    got = got or ""
    return normalize(got) == normalize(want) or similarity(got, want) >= 0.8


def _connectivity(g: NavGraph, places: list[Any], n_truth: int) -> float | None:
    if not n_truth:
        return None
    walk: nx.Graph = nx.Graph()
    for u, v, d in g.g.edges(data=True):
        if d["kind"] in ("path", "access"):
            walk.add_edge(u, v)
    if walk.number_of_nodes() == 0:
        return 0.0
    main = max(nx.connected_components(walk), key=len)
    return sum(1 for p in places if p in main) / n_truth


def _longest_link(g: NavGraph) -> float:
    """The longest walkable edge that ends at a place or a portal (metres)."""
    best = 0.0
    for u, v, a, b in walkable_segments(g):
        if {g.node(u)["kind"], g.node(v)["kind"]} & {"place", "portal"}:
            best = max(best, float(LineString([a, b]).length))
    return best
