"""Assemble the metric NavGraph of one floor from the extracted pieces.

The frame: image pixels (x right, y down) → metres with x east, y north: x = col/ppm,
y = −row/ppm (the image's y axis points down, hence the flip), then rotated so that the
image's up direction points at compass bearing `north_deg` (0: up is north, 90: up is east).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
from shapely import affinity
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import substring
from shapely.strtree import STRtree

from signloc.graph.model import NavGraph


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

    def geom(self, g: BaseGeometry) -> BaseGeometry:
        """A shapely geometry in pixels → world."""
        t = math.radians(self.north_deg)
        c, s = math.cos(t), math.sin(t)
        k = 1.0 / self.px_per_m
        # [x', y'] = R · [k x, −k y] + o
        return affinity.affine_transform(g, [k * c, -k * s, -k * s, -k * c,
                                             self.origin[0], self.origin[1]])


class FloorGraph:
    """Builds a floor's NavGraph: centre-line graph, places, portals, hierarchy."""

    def __init__(self, frame: Frame, floor: str, building: str | None = None) -> None:
        self.frame = frame
        self.floor = floor
        self.building = building
        self.graph = NavGraph(meta={"source": "floorplan", "floor": floor})
        self._lines: dict[tuple[Any, Any], LineString] = {}
        self._tree: STRtree | None = None
        self._tree_keys: list[tuple[Any, Any]] = []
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
            world = LineString(self.frame.xy(line))
            self._add_path(ids[u], ids[v], world)
        return ids

    def _add_path(self, a: Any, b: Any, line: LineString) -> None:
        if a == b:
            return
        self.graph.add_path(a, b, length=float(line.length))
        self._lines[(a, b)] = line
        self._tree = None

    def _remove_path(self, a: Any, b: Any) -> None:
        self.graph.g.remove_edge(a, b)
        self.graph.g.remove_edge(b, a)
        self._lines.pop((a, b), None)
        self._lines.pop((b, a), None)
        self.graph.invalidate()
        self._tree = None

    def attach(self, xy: tuple[float, float], snap_m: float) -> Any | None:
        """The centre-line node nearest to world point `xy`, splitting an edge at the
        projection unless an existing node lies within `snap_m` of it."""
        if not self._lines:
            return None
        if self._tree is None:
            self._tree_keys = list(self._lines)
            self._tree = STRtree([self._lines[k] for k in self._tree_keys])
        p = Point(xy)
        i = int(self._tree.nearest(p))
        a, b = self._tree_keys[i]
        line = self._lines[(a, b)]
        t = line.project(p)
        q = line.interpolate(t)
        pa = self.graph.node(a)["pos"]
        pb = self.graph.node(b)["pos"]
        da = math.dist((q.x, q.y), pa[:2])
        db = math.dist((q.x, q.y), pb[:2])
        if min(da, db) <= snap_m or t <= snap_m or line.length - t <= snap_m:
            return a if da <= db else b
        new = self.add_node(self.new_id("n"), "intersection", (q.x, q.y))
        first, second = substring(line, 0, t), substring(line, t, line.length)
        self._remove_path(a, b)
        self._add_path(a, new, first)
        self._add_path(new, b, second)
        return new

    # ----- places and portals ---------------------------------------------------------
    def add_place(self, xy: tuple[float, float], polygon: BaseGeometry | None, label: str | None,
                  category: str | None, **attrs: Any) -> Any:
        nid = self.new_id("p")
        wkt = polygon.wkt if polygon is not None and not polygon.is_empty else None
        return self.add_node(nid, "place", xy, label=label, category=category, polygon=wkt, **attrs)

    def add_portal(self, place: Any, xy: tuple[float, float], category: str, snap_m: float,
                   **attrs: Any) -> Any:
        """A portal at `xy`: access edges with `place` (both ways), a path to the corridor."""
        pid = self.add_node(self.new_id("d"), "portal", xy, category=category, **attrs)
        self.graph.add_edge(place, pid, "access")
        self.graph.add_edge(pid, place, "access")
        hub = self.attach(xy, snap_m)
        if hub is not None:
            self.graph.add_path(pid, hub)
        return pid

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
