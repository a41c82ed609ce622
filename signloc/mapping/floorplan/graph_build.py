"""Assemble the metric NavGraph of one floor from the extracted pieces.

The frame: image pixels (x right, y down) → metres with x east, y north: x = col/ppm,
y = −row/ppm (the image's y axis points down, hence the flip), then rotated so that the
image's up direction points at compass bearing `north_deg` (0: up is north, 90: up is east).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, TypeVar, cast

import networkx as nx
import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import substring
from shapely.strtree import STRtree

from signloc.graph.model import NavGraph

G = TypeVar("G", bound=BaseGeometry)


def _piece(line: LineString, start: float, end: float) -> LineString:
    """``substring`` of `line` from `start` to `end` (> `start`): a line (shapely's stub
    also allows the point that ``start == end`` gives)."""
    return cast(LineString, substring(line, start, end))


@dataclass(frozen=True)
class Frame:
    """Working pixels → world metres (x east, y north, z up)."""

    px_per_m: float
    north_deg: float = 0.0
    origin: tuple[float, float] = (0.0, 0.0)
    z: float = 0.0

    def xy(self, pts: np.ndarray) -> np.ndarray:
        """(n, 2) pixel x/y → (n, 2) world x/y."""
        p = np.asarray(pts, np.float64).reshape(-1, 2)
        X = p[:, 0] / self.px_per_m
        Y = -p[:, 1] / self.px_per_m
        t = math.radians(self.north_deg)
        c, s = math.cos(t), math.sin(t)
        return np.c_[X * c + Y * s + self.origin[0], -X * s + Y * c + self.origin[1]]

    def px(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) world x/y → (n, 2) working-pixel x/y (the inverse of `xy`)."""
        p = np.asarray(xy, np.float64).reshape(-1, 2) - np.asarray(self.origin)
        t = math.radians(self.north_deg)
        c, s = math.cos(t), math.sin(t)
        X = p[:, 0] * c - p[:, 1] * s
        Y = p[:, 0] * s + p[:, 1] * c
        return np.c_[X * self.px_per_m, -Y * self.px_per_m]

    def scaled(self, px_per_m: float) -> Frame:
        """The same frame on another pixel grid of the same image (`px_per_m` of that
        grid: the original image's, for the working raster's frame); the origin is the
        image's top-left corner on every grid."""
        return replace(self, px_per_m=float(px_per_m))

    def geom(self, g: G) -> G:
        """A shapely geometry in pixels → world."""
        t = math.radians(self.north_deg)
        c, s = math.cos(t), math.sin(t)
        k = 1.0 / self.px_per_m
        # [x', y'] = R · [k x, −k y] + o
        return affinity.affine_transform(g, [k * c, -k * s, -k * s, -k * c,
                                             self.origin[0], self.origin[1]])


def _line_samples(mask: np.ndarray, a: np.ndarray, b: np.ndarray, t0: float = 0.0,
                  t1: float = 1.0) -> np.ndarray:
    """`mask` at points 0.5 px apart (along the longest line) on the lines from each of
    `a` (n, 2 pixels x/y) to `b` (one point or n), from fraction t0 to t1: n × m."""
    a = np.asarray(a, np.float64).reshape(-1, 2)
    d = np.asarray(b, np.float64) - a
    length = float(np.hypot(d[:, 0], d[:, 1]).max(initial=0.0))
    t = np.linspace(t0, t1, max(2, int(np.ceil(length * (t1 - t0) * 2)) + 1))
    pts = a[:, None, :] + t[None, :, None] * d[:, None, :]
    h, w = mask.shape
    c = np.clip(np.round(pts[..., 0]).astype(int), 0, w - 1)
    r = np.clip(np.round(pts[..., 1]).astype(int), 0, h - 1)
    return mask[r, c]


def segment_samples(mask: np.ndarray, a: np.ndarray, b: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """`mask` at points 0.5 px apart along a → b (pixels, x/y), from fraction t0 to t1."""
    return _line_samples(mask, a, b, t0, t1)[0]


def _ink_between(mask: np.ndarray, starts: np.ndarray, end: np.ndarray) -> np.ndarray:
    """For each start (n, 2 pixels x/y): how many of the points 0.5 px apart on the
    straight line to `end` lie on `mask`."""
    return _line_samples(mask, starts, end).sum(axis=1).astype(np.float64)


def longest_run(on: np.ndarray) -> int:
    """The longest run of True in a bool vector."""
    if not on.any():
        return 0
    edges = np.diff(np.r_[0, on.astype(np.int8), 0])
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max())


def segment_clear(walls: np.ndarray | None, a: np.ndarray, b: np.ndarray, end_px: float = 1.5,
                  strokes: np.ndarray | None = None, run_px: float = float("inf"),
                  end_a_px: float | None = None) -> bool:
    """Whether the straight segment a → b (working pixels, x/y) crosses no wall pixel and
    runs over no more than `run_px` of `strokes` in one go (a thin stroke crossed is no
    wall; one followed, or a wall-thick one, is), apart from the last `end_px` and the
    first `end_a_px` (default `end_px`: an end may sit in a door opening's jamb)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    length = float(np.hypot(*(b - a)))
    ea = end_px if end_a_px is None else end_a_px
    if length <= ea + end_px:
        return True
    t0, t1 = ea / length, 1.0 - end_px / length
    if walls is not None and segment_samples(walls, a, b, t0, t1).any():
        return False
    return strokes is None or longest_run(segment_samples(strokes, a, b, t0, t1)) * 0.5 < run_px


class FloorGraph:
    """Builds a floor's NavGraph: centre-line graph, places, portals, hierarchy.

    With `walls` (bool mask of barriers — walls and drawn strokes — in working pixels) no
    edge is drawn through a wall: centre-line
    edges whose chord cuts a wall are split at their polyline's vertices, and a portal or an
    open stairs place is linked only to a centre line it can reach in a straight, wall-free
    line no longer than `link_max_m` (the `door_end_m` next to a door — its jambs and
    swing — is not looked at). `strokes` (every drawn line, also those on walkable space:
    stair treads, furniture, thin partitions) block a segment that runs over one for more
    than `stroke_run_m`; `room_walls` (default `strokes`) does so for access edges inside a
    room. `drop_wall_crossings` checks every walkable edge at the end.
    """

    def __init__(self, frame: Frame, floor: str, building: str | None = None,
                 walls: np.ndarray | None = None, link_max_m: float = 15.0,
                 door_end_m: float = 0.5, strokes: np.ndarray | None = None,
                 stroke_run_m: float = 0.2, room_walls: np.ndarray | None = None) -> None:
        self.frame = frame
        self.floor = floor
        self.building = building
        self.walls = walls
        self.link_max_m = link_max_m
        self.door_end_m = door_end_m
        self.strokes = strokes
        self.room_walls = room_walls if room_walls is not None else strokes
        self.stroke_run_px = max(2.0, stroke_run_m * frame.px_per_m)
        self.graph = NavGraph(meta={"source": "floorplan", "floor": floor})
        self._lines: dict[tuple[Any, Any], LineString] = {}
        self._tree: STRtree | None = None
        self._tree_keys: list[tuple[Any, Any]] = []
        self._rerouter: Any = None
        self._count = 0

    @property
    def prefix(self) -> str:
        """Node ids start with ``building/floor`` (or the floor), unique across a venue."""
        return f"{self.building}/{self.floor}" if self.building else self.floor

    def new_id(self, tag: str) -> str:
        self._count += 1
        return f"{self.prefix}:{tag}{self._count}"

    def _attrs(self, **kw: Any) -> dict[str, Any]:
        kw.setdefault("floor", self.floor)
        if self.building:
            kw.setdefault("building", self.building)
        return kw

    def add_node(self, node_id: Any, kind: str, xy: tuple[float, float], **attrs: Any) -> Any:
        self.graph.add_node(node_id, kind, (xy[0], xy[1], self.frame.z), **self._attrs(**attrs))
        return node_id

    # ----- centre lines ---------------------------------------------------------------
    def add_centrelines(self, sk: nx.Graph) -> dict[Any, Any]:
        """Nodes (terminal at degree 1, intersection otherwise) and path edges of a
        centre-line graph in pixels; returns pixel-graph node → graph node id."""
        ids: dict[Any, Any] = {}
        for n, d in sk.nodes(data=True):
            kind = "terminal" if sk.degree(n) == 1 else "intersection"
            xy = self.frame.xy(np.asarray([d["xy"]]))[0]
            ids[n] = self.add_node(self.new_id("n"), kind, (float(xy[0]), float(xy[1])))
        for u, v, d in sk.edges(data=True):
            line = d["line"]
            pu = np.asarray(sk.nodes[u]["xy"])
            if np.hypot(*(line[0] - pu)) > np.hypot(*(line[-1] - pu)):
                line = line[::-1]
            self._add_chain(ids[u], ids[v], np.asarray(line, np.float64))
        return ids

    def clear(self, a_xy: tuple[float, float], b_xy: tuple[float, float],
              door_end_m: float = 0.0) -> bool:
        """Whether the straight world segment a → b crosses no wall (always, without walls);
        the last `door_end_m` before b (a door: its jambs and swing) is not looked at."""
        if self.walls is None:
            return True
        pa, pb = self.frame.px(np.array([a_xy, b_xy]))
        skip = door_end_m * self.frame.px_per_m
        length = float(np.hypot(*(pb - pa)))
        if skip > 0:
            if length <= skip + 1.5:
                return True
            pb = pa + (pb - pa) * (1.0 - skip / length)
        return self._clear_px(pa, pb)

    def _clear_px(self, a: np.ndarray, b: np.ndarray, end_px: float = 1.5,
                  end_a_px: float | None = None, hard: bool = True, soft: bool = True) -> bool:
        return segment_clear(self.walls if hard else None, a, b, end_px,
                             self.strokes if soft else None, self.stroke_run_px, end_a_px)

    def _add_chain(self, a: Any, b: Any, line: np.ndarray, depth: int = 0) -> None:
        """A centre-line edge a → b along `line` (pixels); split at the vertex farthest from
        the chord while the chord crosses a wall (the polyline itself never does)."""
        if (self.walls is not None and len(line) > 2 and depth < 12
                and not self._clear_px(line[0], line[-1], 0.5)):
            d = line[-1] - line[0]
            nrm = np.hypot(*d)
            rel = line[1:-1] - line[0]
            off = (np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / nrm if nrm > 1e-9
                   else np.hypot(rel[:, 0], rel[:, 1]))
            k = int(np.argmax(off)) + 1
            xy = self.frame.xy(line[k:k + 1])[0]
            mid = self.add_node(self.new_id("n"), "intersection", (float(xy[0]), float(xy[1])))
            self._add_chain(a, mid, line[:k + 1], depth + 1)
            self._add_chain(mid, b, line[k:], depth + 1)
            return
        self._add_path(a, b, LineString(self.frame.xy(line)))

    def _add_path(self, a: Any, b: Any, line: LineString) -> None:
        if a == b:
            return
        self.graph.add_path(a, b, length=float(line.length))
        self._lines[(a, b)] = line
        self._tree = None

    def _remove_path(self, a: Any, b: Any) -> None:
        self.graph.remove_path(a, b)
        self._lines.pop((a, b), None)
        self._lines.pop((b, a), None)
        self._tree = None

    def _index(self) -> STRtree:
        if self._tree is None:
            self._tree_keys = list(self._lines)
            self._tree = STRtree([self._lines[k] for k in self._tree_keys])
        return self._tree

    def _sees(self, node: Any, xy: tuple[float, float]) -> bool:
        """Whether `xy` reaches centre-line node `node` in a short, wall-free line."""
        hp = self.graph.node(node)["pos"]
        return (math.dist(xy, hp[:2]) <= self.link_max_m
                and self.clear((hp[0], hp[1]), xy, self.door_end_m))

    def _split(self, a: Any, b: Any, t: float) -> Any:
        """Split the centre line a → b at distance `t` with a new node."""
        line = self._lines[(a, b)]
        q = line.interpolate(t)
        new = self.add_node(self.new_id("n"), "intersection", (q.x, q.y))
        first, second = _piece(line, 0, t), _piece(line, t, line.length)
        self._remove_path(a, b)
        self._add_path(a, new, first)
        self._add_path(new, b, second)
        return new

    def attach(self, xy: tuple[float, float], snap_m: float) -> Any | None:
        """The centre-line node nearest to world point `xy` that it reaches in a straight
        wall-free line of at most `link_max_m` (None if there is none), splitting an edge
        at the projection unless an existing node lies within `snap_m` of it; when the
        projection is hidden, an end of that line that `xy` sees."""
        if not self._lines:
            return None
        tree = self._index()
        p = Point(xy)
        order = sorted((float(self._lines[self._tree_keys[int(i)]].distance(p)), int(i))
                       for i in np.atleast_1d(tree.query(p.buffer(self.link_max_m))))
        for dist, i in order:
            if dist > self.link_max_m:
                break
            a, b = self._tree_keys[i]
            line = self._lines[(a, b)]
            t = line.project(p)
            q = line.interpolate(t)
            da = math.dist((q.x, q.y), self.graph.node(a)["pos"][:2])
            db = math.dist((q.x, q.y), self.graph.node(b)["pos"][:2])
            near_end = min(da, db) <= snap_m or t <= snap_m or line.length - t <= snap_m
            if near_end and self._sees(a if da <= db else b, xy):
                return a if da <= db else b
            if self.clear((q.x, q.y), xy, self.door_end_m):
                return self._split(a, b, t)
            for n in sorted((a, b), key=lambda n: math.dist(xy, self.graph.node(n)["pos"][:2])):
                if self._sees(n, xy):
                    return n
        return None

    def nearest_point(self, xy: tuple[float, float]) -> tuple[float, float] | None:
        """The nearest point of any centre line to world point `xy` (walls not looked at)."""
        if not self._lines:
            return None
        p = Point(xy)
        k = int(self._index().nearest(p))  # builds the keys too: before indexing them
        line = self._lines[self._tree_keys[k]]
        q = line.interpolate(line.project(p))
        return (q.x, q.y)

    # ----- places and portals ---------------------------------------------------------
    def add_place(self, xy: tuple[float, float], polygon: BaseGeometry | None, label: str | None,
                  category: str | None, **attrs: Any) -> Any:
        nid = self.new_id("p")
        wkt = polygon.wkt if polygon is not None and not polygon.is_empty else None
        return self.add_node(nid, "place", xy, label=label, category=category, polygon=wkt, **attrs)

    def add_portal(self, place: Any, xy: tuple[float, float], category: str, snap_m: float,
                   hub: Any = None, **attrs: Any) -> Any:
        """A portal at `xy`: access edges with `place` (both ways), a path to the corridor
        (to `hub` when the caller has attached it already)."""
        pid = self.add_node(self.new_id("d"), "portal", xy, category=category, **attrs)
        self.graph.add_edge(place, pid, "access")
        self.graph.add_edge(pid, place, "access")
        if hub is None:
            hub = self.attach(xy, snap_m)
        if hub is not None:
            self.graph.add_path(pid, hub)
        return pid

    def remove_node(self, n: Any) -> None:
        """Drop a node and its edges."""
        self.graph.remove_nodes([n])

    def add_floor(self, exterior: BaseGeometry | None) -> Any:
        """The floor node (label = floor name, polygon = exterior) containing every place."""
        g = self.graph
        if exterior is not None and not exterior.is_empty:
            c = exterior.centroid
            xy = (c.x, c.y)
        else:
            pos = np.array([d["pos"] for _, d in g.g.nodes(data=True)] or [[0, 0, 0]])
            xy = (float(pos[:, 0].mean()), float(pos[:, 1].mean()))
        fid = self.prefix
        attrs = {"label": self.floor}
        if exterior is not None and not exterior.is_empty:
            attrs["polygon"] = exterior.wkt
        self.add_node(fid, "floor", xy, **attrs)
        for n in list(g.nodes("place")):
            g.add_edge(fid, n, "contains")
        return fid

    # ----- the final check ------------------------------------------------------------
    def _edge_ok(self, u: Any, v: Any) -> bool:
        """Whether the straight walkable edge u — v crosses no wall (`_clear_px`); the
        `door_end_m` next to a portal end is not looked at. An access edge (a place and its
        door) lies in its room, on no walkable space: it is held to `room_walls` only (it
        may cross a thin one, not run through it; furniture, handrails and symbols drawn
        in the room are no walls), a stairs place's not at all (its own treads)."""
        nu, nv = self.graph.node(u), self.graph.node(v)
        access = {nu["kind"], nv["kind"]} == {"place", "portal"}
        if access and "stairs" in (nu.get("category"), nv.get("category")):
            return True
        pa, pb = self.frame.px(np.array([nu["pos"][:2], nv["pos"][:2]]))
        ends = (self._end_px(v), self._end_px(u))
        if access:
            return segment_clear(None, pa, pb, ends[0], self.room_walls, self.stroke_run_px,
                                 ends[1])
        return self._clear_px(pa, pb, *ends)

    def drop_wall_crossings(self) -> dict[str, int]:
        """No walkable edge through a wall: every path and access edge is tested against
        the barriers (`_edge_ok`). A centre-line edge that fails is first split along its
        drawn line; a piece that still fails is dropped where the paths join its ends
        another way. Every path edge still failing (a centre line that is the only way, a
        door's or a stairs' link) is rerouted around the wall through free space
        (`reroute.Rerouter`: new intersection nodes, straight pieces that each pass the
        check), or dropped when its ends are not joined in free space. An access edge
        (a place and its door) that fails is dropped. First, centre-line nodes that sit on
        drawn ink are moved off it (`_nodes_off_ink`). Returns the counts: split,
        rerouted, dropped (all), and of the dropped ones the path edges no free way was
        found for (``unroutable``) and the access edges (``access_dropped``); ``moved``."""
        counts = {"split": 0, "rerouted": 0, "dropped": 0, "unroutable": 0,
                  "access_dropped": 0, "moved": 0}
        if self.walls is None:
            return counts
        counts["moved"] = self._nodes_off_ink() + self._places_off_ink()
        seen: set[frozenset] = set()
        before = set(self._lines)
        failed: list[tuple[Any, Any]] = []
        links: list[tuple[Any, Any]] = []
        for u, v, d in list(self.graph.g.edges(data=True)):
            key = frozenset((u, v))
            if d["kind"] not in ("path", "access") or key in seen:
                continue
            seen.add(key)
            if self._edge_ok(u, v):
                continue
            line = self._lines.get((u, v)) or self._lines.get((v, u))
            if line is not None:
                counts["split"] += self._split_along(u, v, line) if len(line.coords) > 2 else 0
                failed.append((u, v))
            elif d["kind"] == "path":
                links.append((u, v))
            else:
                self._drop(u, v)
                counts["dropped"] += 1
                counts["access_dropped"] += 1
        # what still fails: an unsplit edge, or a piece of a split one
        # (either way round: the edge was met in the direction the graph lists it)
        cands = ([e for e in failed if e in self._lines or e[::-1] in self._lines]
                 + [e for e in self._lines if e not in before])
        counts["dropped"] += self._drop_redundant_crossings(cands)
        bad = {frozenset(e): e for e in cands + links
               if self.graph.g.has_edge(*e) and not self._edge_ok(*e)}
        for u, v in bad.values():
            if self._route_around(u, v):
                counts["rerouted"] += 1
            else:
                self._drop(u, v)
                counts["dropped"] += 1
                counts["unroutable"] += 1
        return counts

    def _nodes_off_ink(self, reach_m: float = 0.5) -> int:
        """Move each centre-line node that lies on a barrier or a stroke to the nearest
        pixel within `reach_m` that is on neither (its path lines' ends follow): an edge
        leaving a node inside a wall starts in that wall. How many were moved."""
        assert self.walls is not None
        ink = self.walls if self.strokes is None else self.walls | self.strokes
        h, w = ink.shape
        k = int(np.ceil(reach_m * self.frame.px_per_m))
        moved = 0
        for n in list(self.graph.nodes(("intersection", "terminal"))):
            x, y = self.frame.px(np.asarray([self.graph.node(n)["pos"][:2]]))[0]
            c, r = int(round(x)), int(round(y))
            if not (0 <= r < h and 0 <= c < w) or not ink[r, c]:
                continue
            r0, c0 = max(0, r - k), max(0, c - k)
            rr, cc = np.nonzero(~ink[r0:r + k + 1, c0:c + k + 1])
            if rr.size == 0:
                continue
            d = np.hypot(cc + c0 - x, rr + r0 - y)
            i = int(np.argmin(d))
            if d[i] > k:
                continue
            self._move(n, self.frame.xy(np.array([[cc[i] + c0, rr[i] + r0]], np.float64))[0])
            moved += 1
        return moved

    def _places_off_ink(self, reach_m: float = 0.5) -> int:
        """Move each place (not a stairs place: it stands on its treads) whose point lies
        on a barrier or a stroke (a lecture hall's desk row, a table) to the pixel within
        `reach_m` on neither from which the straight lines to its doors run over the
        fewest stroke pixels (the nearest of those): an access edge that starts on a desk
        row crosses it. The pixel lies in the place's own polygon. How many were moved."""
        assert self.walls is not None
        ink = self.walls if self.strokes is None else self.walls | self.strokes
        h, w = ink.shape
        k = int(np.ceil(reach_m * self.frame.px_per_m))
        g = self.graph
        moved = 0
        for n in list(g.nodes("place")):
            if g.node(n).get("category") == "stairs":
                continue
            x, y = self.frame.px(np.asarray([g.node(n)["pos"][:2]]))[0]
            c, r = int(round(x)), int(round(y))
            if not (0 <= r < h and 0 <= c < w) or not ink[r, c]:
                continue
            r0, c0 = max(0, r - k), max(0, c - k)
            rr, cc = np.nonzero(~ink[r0:r + k + 1, c0:c + k + 1])
            cand = np.c_[cc + c0, rr + r0].astype(np.float64)
            dist = np.hypot(cand[:, 0] - x, cand[:, 1] - y)
            inside = dist <= k
            if g.node(n).get("polygon"):  # never out of its own room (over a thin wall)
                inside &= shapely.contains_xy(shapely.from_wkt(g.node(n)["polygon"]),
                                              *self.frame.xy(cand).T)
            cand, dist = cand[inside], dist[inside]
            if len(cand) == 0:
                continue
            cost = np.zeros(len(cand))
            for d in {v for v in g.g.successors(n) if g.node(v)["kind"] == "portal"}:
                cost += _ink_between(ink, cand, self.frame.px(np.asarray([g.node(d)["pos"][:2]]))[0])
            i = int(np.lexsort((dist, cost))[0])
            self._move(n, self.frame.xy(cand[i:i + 1])[0])
            moved += 1
        return moved

    def _move(self, n: Any, xy: np.ndarray) -> None:
        """Put node `n` at world `xy`; its path lines end there, and its edges' lengths
        and directions follow."""
        pos = self.graph.node(n)["pos"]
        self.graph.update_node(n, pos=[float(xy[0]), float(xy[1]), pos[2]])
        for key, line in list(self._lines.items()):
            if n in key:
                pts = list(line.coords)
                pts[0 if key[0] == n else -1] = (float(xy[0]), float(xy[1]))
                self._lines[key] = LineString(pts)
        g = self.graph.g
        for u, v, d in [*g.out_edges(n, data=True), *g.in_edges(n, data=True)]:
            if d["kind"] == "contains":
                continue
            drawn = self._lines.get((u, v)) or self._lines.get((v, u))
            attrs = {k: val for k, val in d.items() if k not in ("kind", "length", "dir8")}
            self.graph.add_edge(u, v, d["kind"], None if drawn is None else float(drawn.length),
                                **attrs)
        self._tree = None

    def _drop_redundant_crossings(self, cands: list[tuple[Any, Any]]) -> int:
        """Drop the centre-line edges of `cands` that still cross a wall after splitting (a
        skeleton that slipped through a thin wall) wherever the graph's paths join their
        ends another way; one that is the only way between them stays (a corridor is not
        cut).
        How many."""
        once = {frozenset(e): e for e in cands}  # an edge may be listed both ways
        bad = [(a, b) for a, b in once.values() if not self._edge_ok(a, b)]
        if not bad:
            return 0
        walk: nx.Graph = nx.Graph()
        # along paths only: a detour through a room's two doors is no corridor
        walk.add_edges_from((u, v) for u, v, d in self.graph.g.edges(data=True)
                            if d["kind"] == "path")
        n = 0
        for a, b in bad:
            walk.remove_edge(a, b)
            if nx.has_path(walk, a, b):
                self._drop(a, b)
                n += 1
            else:
                walk.add_edge(a, b)
        return n

    def _split_along(self, u: Any, v: Any, line: LineString) -> bool:
        """Replace the centre-line edge u — v by its drawn line's pieces (`_add_chain`).
        Whether it was split."""
        px = self.frame.px(np.asarray(line.coords))
        if (u, v) not in self._lines:
            px = px[::-1]
        before = len(self._lines)
        self._remove_path(u, v)
        self._add_chain(u, v, px)
        return len(self._lines) > before

    def _end_px(self, n: Any) -> float:
        """What `_edge_ok` leaves unchecked next to node `n` (pixels): a portal's jambs."""
        return self.door_end_m * self.frame.px_per_m if self.graph.node(n)["kind"] == "portal" else 0.0

    def _route_around(self, u: Any, v: Any) -> bool:
        """Replace the path edge u — v (both ways) by a free-space route of straight
        pieces through new intersection nodes (`reroute.Rerouter`); False (the graph
        unchanged) when there is none."""
        from signloc.mapping.floorplan.reroute import Rerouter

        assert self.walls is not None
        if self._rerouter is None:
            self._rerouter = Rerouter(self.walls, self.strokes, self.frame.px_per_m)
        ea, eb = self._end_px(u), self._end_px(v)

        def check(a: np.ndarray, b: np.ndarray, first: bool, last: bool) -> bool:
            return self._clear_px(a, b, eb if last else 0.0, ea if first else 0.0)

        pa, pb = self.frame.px(np.array([self.graph.node(n)["pos"][:2] for n in (u, v)]))
        pts = self._rerouter.route(pa, pb, check, max(ea, 1.5), max(eb, 1.5))
        if pts is None:
            return False
        self._drop(u, v)
        prev = u
        for k in range(1, len(pts)):
            if k == len(pts) - 1:
                nxt = v
            else:
                xy = self.frame.xy(pts[k:k + 1])[0]
                nxt = self.add_node(self.new_id("n"), "intersection",
                                    (float(xy[0]), float(xy[1])), rerouted=True)
            self._add_path(prev, nxt, LineString(self.frame.xy(pts[k - 1:k + 1])))
            prev = nxt
        return True

    def _drop(self, u: Any, v: Any) -> None:
        self.graph.remove_path(u, v)  # absent directions are ignored
        for a, b in ((u, v), (v, u)):
            self._lines.pop((a, b), None)
        self._tree = None
