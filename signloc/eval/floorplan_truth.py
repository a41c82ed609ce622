"""Ground-truth graphs of real floor plans, built from their ``*.gt.json`` files.

A ``signloc-floorplan-gt/1`` file (``../shared/data/floorplans/GT_FORMAT.md``) gives one
point per space (room, corridor, stairs, lift), optional space polygons, doors and door
edges, in image pixels. No source gives corridor centre lines, so this module makes them,
reproducibly:

* where corridor *polygons* exist (IndoorOSM Heidelberg), the corridors are rasterized at
  the plan's scale, unioned and reduced to their medial axis (the same skeleton tracing,
  pruning and simplification as the extraction, but of a clean polygon, so there are no
  drawing artefacts); each door is joined to the centre line by a path edge;
* where only corridor *points* exist (NavigaTUM), every point is a centre-line node with
  no edges (the sources give no connectivity).

Rooms, stairs and lifts become ``place`` nodes (category room / stairs / lift; ``label``
= the GT name only when the plan draws the names, else the name is kept as ``gt_name``),
doors ``portal`` nodes with ``access`` edges to the spaces they join. The frame is the
extraction's with its defaults: x = column / px_per_m, y = −row / px_per_m (metres).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph

_PLACE_KINDS = {"room": "room", "stairs": "stairs", "lift": "lift"}


def read_gt(path: str | Path) -> dict[str, Any]:
    """Load and check a ``*.gt.json`` file (a SignlocError names the file and the problem)."""
    p = Path(path)
    try:
        gt = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SignlocError(f"cannot read ground truth ({exc})", path=p) from None
    if gt.get("format") != "signloc-floorplan-gt/1":
        raise SignlocError(f"not a signloc-floorplan-gt/1 file (format {gt.get('format')!r})",
                           path=p)
    if not gt.get("scale_px_per_m") or not isinstance(gt.get("nodes"), list):
        raise SignlocError("ground truth needs scale_px_per_m and nodes", path=p)
    return gt


def _corridor_centrelines(polys: list[Polygon], size: tuple[int, int], ppm: float):
    """Medial axis of the union of the corridor polygons (image pixels) as nx.Graph."""
    import cv2

    from signloc.mapping.floorplan.skeleton import centreline_graph

    w, h = size
    mask = np.zeros((h, w), np.uint8)
    for poly in polys:
        # grown by 0.3 m: outlines of adjoining corridors are not quite on top of each other
        g = poly.buffer(0.3 * ppm, join_style="mitre")
        for part in getattr(g, "geoms", [g]):
            cv2.fillPoly(mask, [np.round(np.asarray(part.exterior.coords)).astype(np.int32)], 1)
    return centreline_graph(mask.astype(bool), ppm, spur_m=1.0, simplify_m=0.3, turn_deg=35.0,
                            skeleton_px_per_m=min(ppm, 10.0))


def _add_plan_node(g: NavGraph, n: dict[str, Any], xy: Callable[[float, float], tuple[float, float]],
                   labels_drawn: bool, corridor_space: bool) -> None:
    """One node of the plan's ground truth (a place, door or corridor) into `g`."""
    kind = n["kind"]
    name = n.get("name") or None
    if kind in _PLACE_KINDS:
        poly = None
        if n.get("polygon"):
            poly = Polygon([xy(*p) for p in n["polygon"]]).wkt
        g.add_node(n["id"], "place", xy(n["x"], n["y"]), category=_PLACE_KINDS[kind],
                   label=name if labels_drawn else None, gt_name=name, polygon=poly)
    elif kind == "door":
        g.add_node(n["id"], "portal", xy(n["x"], n["y"]), category="door")
    elif kind == "corridor" and not corridor_space:
        g.add_node(n["id"], "intersection", xy(n["x"], n["y"]), gt_name=name, point_only=True)
    elif kind == "corridor":  # a corridor space: its polygon gives the centre line
        g.add_node(n["id"], "place", xy(n["x"], n["y"]), category="corridor",
                   label=name if labels_drawn else None, gt_name=name,
                   polygon=Polygon([xy(*p) for p in n["polygon"]]).wkt)


def _centreline_paths(g: NavGraph, corridor_polys: list[Polygon], image_size: Any, ppm: float,
                      xy: Callable[[float, float], tuple[float, float]]
                      ) -> dict[tuple[str, str], LineString]:
    """The corridors' centre lines: their nodes into `g`, their lines (world, oriented
    from the first node) by node pair."""
    lines: dict[tuple[str, str], LineString] = {}
    w, h = image_size
    sk = _corridor_centrelines(corridor_polys, (int(w), int(h)), ppm)
    ids = {}
    for k, d in sk.nodes(data=True):
        ids[k] = f"cl{k}"
        kind = "terminal" if sk.degree(k) == 1 else "intersection"
        g.add_node(ids[k], kind, xy(*d["xy"]))
    for u, v, d in sk.edges(data=True):
        line = LineString([xy(*p) for p in np.asarray(d["line"], np.float64)])
        if Point(g.node(ids[u])["pos"][:2]).distance(Point(line.coords[0])) > 1e-6:
            line = LineString(line.coords[::-1])
        lines[(ids[u], ids[v])] = line
    return lines


def truth_graph(gt: dict[str, Any], labels_drawn: bool = False) -> NavGraph:
    """The ground-truth NavGraph of one plan (see the module docstring)."""
    ppm = float(gt["scale_px_per_m"])

    def xy(x: float, y: float) -> tuple[float, float]:
        return (float(x) / ppm, -float(y) / ppm)

    g = NavGraph(meta={"source": "floorplan-gt", "px_per_m": ppm, "plan": gt.get("plan"),
                       "image": gt.get("image")})
    by_id = {n["id"]: n for n in gt["nodes"]}
    corridor_polys = [Polygon(n["polygon"]) for n in gt["nodes"]
                      if n["kind"] == "corridor" and n.get("polygon")]
    for n in gt["nodes"]:
        _add_plan_node(g, n, xy, labels_drawn, corridor_space=bool(corridor_polys))
    lines = (_centreline_paths(g, corridor_polys, gt["image_size"], ppm, xy)
             if corridor_polys else {})
    # doors: access to the spaces they join; a path to the centre line when one joins a corridor
    space_kind = {i: by_id[i]["kind"] for i in by_id}
    for e in gt.get("edges", []):
        u, v = e["u"], e["v"]
        if u not in g or v not in g:
            continue
        door, space = (u, v) if space_kind.get(u) == "door" else (v, u)
        if space_kind.get(space) == "corridor" and lines:
            _door_to_centreline(g, door, lines)
        elif g.node(space)["kind"] == "place":
            g.add_edge(space, door, "access")
            g.add_edge(door, space, "access")
    for (u, v), line in lines.items():
        g.add_path(u, v, length=float(line.length), line=[list(c) for c in line.coords])
    g.meta["centreline_samples"] = [list(p) for p in centreline_samples(g, 1.0)]
    return g


def _door_to_centreline(g: NavGraph, door: str, lines: dict[tuple[str, str], LineString],
                        snap_m: float = 0.5) -> None:
    """Join a door to its projection on the nearest centre line (a new node splits that
    line unless an end lies within `snap_m`) with a path edge."""
    from shapely.ops import substring

    p = Point(g.node(door)["pos"][:2])
    (a, b), line = min(lines.items(), key=lambda kv: kv[1].distance(p))
    t = line.project(p)
    if t <= snap_m or line.length - t <= snap_m:
        hub = a if t <= line.length / 2 else b
    else:
        q = line.interpolate(t)
        hub = f"cl_{door}"
        g.add_node(hub, "intersection", (q.x, q.y))
        del lines[(a, b)]
        # 0 < t < length: both pieces are lines (the stub also allows a point)
        lines[(a, hub)] = cast(LineString, substring(line, 0, t))
        lines[(hub, b)] = cast(LineString, substring(line, t, line.length))
    if not g.g.has_edge(door, hub):
        g.add_path(door, hub)


def centreline_samples(g: NavGraph, step_m: float = 1.0) -> np.ndarray:
    """Points every `step_m` along the truth's centre lines (or its corridor points)."""
    pts: list[tuple[float, float]] = []
    seen: set[frozenset] = set()
    for u, v, d in g.g.edges(data=True):
        if d["kind"] != "path" or "line" not in d or frozenset((u, v)) in seen:
            continue
        seen.add(frozenset((u, v)))
        line = LineString(d["line"])
        n = max(1, int(np.ceil(line.length / step_m)))
        pts += [(q.x, q.y) for q in (line.interpolate(i / n, normalized=True) for i in range(n + 1))]
    if not pts:
        pts = [tuple(g.node(n)["pos"][:2]) for n in g.nodes(("intersection", "terminal"))]
    return np.asarray(pts, np.float64).reshape(-1, 2)

