"""Small floor graphs built in code (stand-ins for the floor-plan map source in tests).

`make_floor` builds the graph of one floor the way the floor-plan source reports it:
local metric coordinates, a ``floor`` node whose ``polygon`` is the exterior, a corridor
of intersection/terminal nodes along the long axis, rooms (places with labels and a door
portal), a stairs place and a lift place with door portals, and an entrance portal where
the corridor meets the exterior.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from signloc.graph import NavGraph

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
NU_OSM = SHARED / "osm" / "northwestern_campus" / "nu.osm"
MONACO = SHARED / "osm" / "monaco" / "monaco.osm.bz2"
OAKLAND = SHARED / "osm" / "osmnx_tests" / "West-Oakland.osm.bz2"
PLANET = SHARED / "osm" / "osmnx_tests" / "planet_10.068,48.135_10.071,48.137.osm"

_cache: dict[str, NavGraph] = {}


def nu_graph() -> NavGraph:
    """The Northwestern campus OSM graph, loaded once per test process (do not mutate)."""
    if "nu" not in _cache:
        from signloc.graph.load import load_graph

        _cache["nu"] = load_graph(NU_OSM)
    return _cache["nu"]


def make_floor(poly, *, entrance: bool = True, stairs: bool = True, lift: bool = True,
               rooms: tuple[str, ...] = ("Room 101", "Room 102"), name: str = "L0") -> NavGraph:
    """A floor graph inside polygon `poly` (shapely, local metres); see the module doc."""
    from shapely import LineString, Point

    g = NavGraph(meta={"source_format": "test-floor"})
    c = poly.centroid
    mrr = np.asarray(poly.minimum_rotated_rectangle.exterior.coords)[:3]
    e1, e2 = mrr[1] - mrr[0], mrr[2] - mrr[1]
    axis = e1 if np.hypot(*e1) >= np.hypot(*e2) else e2
    u = axis / np.hypot(*axis)
    v = np.array([-u[1], u[0]])
    big = 10 * math.sqrt(poly.area)
    line = LineString([(c.x - u[0] * big, c.y - u[1] * big), (c.x + u[0] * big, c.y + u[1] * big)])
    inter = line.intersection(poly)
    seg = max(getattr(inter, "geoms", [inter]), key=lambda s: s.length)
    a, b = np.asarray(seg.coords[0]), np.asarray(seg.coords[-1])
    L = float(np.hypot(*(b - a)))
    g.add_node(0, "floor", (c.x, c.y, 0.0), label=name, polygon=poly.wkt)
    ts = [0.0, 0.25, 0.5, 0.75, 1.0]
    ids = []
    for i, t in enumerate(ts):
        p = a + (b - a) * t
        kind = "terminal" if i in (0, len(ts) - 1) else "intersection"
        g.add_node(10 + i, kind, (p[0], p[1], 0.0))
        ids.append(10 + i)
    for x, y in zip(ids, ids[1:], strict=False):
        g.add_path(x, y)
    nid = 100

    def side_place(at: int, offset: float, label: str | None, category: str | None):
        nonlocal nid
        p = np.asarray(g.node(at)["pos"][:2])
        door = p + v * min(1.5, offset / 2)
        room = p + v * offset
        pid, did = nid, nid + 1
        nid += 2
        g.add_node(did, "portal", (*door, 0.0), category="door")
        g.add_node(pid, "place", (*room, 0.0), label=label, category=category,
                   polygon=Point(room).buffer(1.5).wkt)
        g.add_path(at, did)
        g.add_edge(pid, did, "access")
        g.add_edge(did, pid, "access")
        g.add_edge(0, pid, "contains")
        return pid

    half_w = L / 8
    off = max(1.0, min(half_w, 4.0))
    for k, r in enumerate(rooms):
        side_place(ids[1 + (k % 3)], -off if k % 2 else off, r, None)
    if stairs:
        side_place(ids[3], off, "Stairs A", "stairs")
    if lift:
        side_place(ids[1], -off, "Lift", "lift")
    if entrance:
        g.add_node(5, "portal", (*a, 0.0), category="entrance", label="Main Entrance")
        g.add_path(5, ids[0])
    return g
