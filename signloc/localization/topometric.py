"""Topometric particle positions: a walkable edge and the fraction travelled along it.

A topometric particle stands on directed walkable edge ``e`` (a CSR index of
`NavGraph.arrays()`) at fraction ``frac`` ∈ [0, 1] from its source to its destination. Its
3-D position is interpolated between the two end nodes; the node the sign model sees is
the nearer end. `EdgeGeometry` holds the per-edge arrays the odometry model and the filter
need (planar length, height change, direction, the reverse edge, vertical flag).
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np

from signloc.localization.actions import MIN_PLANAR, vertical_edges

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

_CACHE: dict[int, tuple[weakref.ref, EdgeGeometry]] = {}


class EdgeGeometry:
    """Per-edge arrays of the walkable graph (built once per graph; see `for_graph`)."""

    def __init__(self, graph: NavGraph) -> None:
        a = graph.arrays()
        self.arrays = a
        self.src = a.walk_src.astype(np.int64)
        self.dst = a.walk_dst.astype(np.int64)
        d = a.pos[self.dst] - a.pos[self.src]
        self.delta = d
        self.src_pos = a.pos[self.src]
        self.planar = np.hypot(d[:, 0], d[:, 1])
        self.dz = d[:, 2].copy()
        #: metres for "how far is the particle from the end node": a floor's height counts
        #: five times, so that a lift's end on another floor is never "near"
        self.reach_len = np.hypot(self.planar, 5.0 * self.dz)
        self.angle = a.walk_angle.astype(float)
        self.vertical = vertical_edges(graph)
        #: edges whose direction means something for the heading (not a lift shaft)
        self.sets_heading = (self.planar >= MIN_PLANAR) & ~self.vertical
        self.rev = self._reverse()
        self.first_out = np.where(np.diff(a.walk_ptr) > 0, a.walk_ptr[:-1], -1).astype(np.int64)
        deg = np.diff(a.walk_ptr).astype(np.int64)
        dmax = max(int(deg.max()) if deg.size else 0, 1)
        nbr = np.full((a.n, dmax), -1, dtype=np.int64)
        if self.dst.size:
            cols = np.arange(self.dst.size) - a.walk_ptr[self.src]
            nbr[self.src, cols] = np.arange(self.dst.size)
        self.nbr = nbr

    @classmethod
    def for_graph(cls, graph: NavGraph) -> EdgeGeometry:
        """The cached geometry of `graph` (rebuilt when its arrays change)."""
        a = graph.arrays()
        hit = _CACHE.get(id(a))
        if hit is not None and hit[0]() is a:
            return hit[1]
        geo = cls(graph)
        _CACHE[id(a)] = (weakref.ref(a), geo)
        return geo

    def _reverse(self) -> np.ndarray:
        """The edge v→u of each edge u→v (-1 for a one-way edge)."""
        n = np.int64(self.arrays.n)
        key = self.src * n + self.dst  # sorted: CSR order is (src, dst)
        rkey = self.dst * n + self.src
        j = np.searchsorted(key, rkey)
        j = np.minimum(j, max(key.size - 1, 0))
        ok = key.size > 0
        return np.where(ok & (key[j] == rkey), j, -1).astype(np.int64) if ok else j

    def at_node(self, node: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(edge, frac) of particles standing on `node`: its first out-edge at fraction 0,
        or (for a node without out-edges) an edge into it at fraction 1."""
        node = np.asarray(node, dtype=np.int64)
        edge = self.first_out[node]
        frac = np.zeros(node.shape[0])
        miss = edge < 0
        if miss.any():
            into = np.full(self.arrays.n, -1, dtype=np.int64)
            into[self.dst] = np.arange(self.dst.size)
            edge[miss] = into[node[miss]]
            frac[miss] = 1.0
        return edge, frac

    def position(self, edge: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """(N, 3) positions along the edges."""
        out = np.take(self.delta, edge, axis=0)
        out *= frac[:, None]
        out += np.take(self.src_pos, edge, axis=0)
        return out

    def nearer_node(self, edge: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """The end node of each edge nearer to the particle."""
        return np.where(frac < 0.5, self.src.take(edge), self.dst.take(edge))

    def along(self, edge: np.ndarray, frac: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Fractions moved by `dist` metres along the edges (clipped to [0, 1])."""
        with np.errstate(divide="ignore", invalid="ignore"):
            f = frac + np.where(self.planar[edge] > 1e-9, dist / self.planar[edge], 0.0)
        return np.clip(f, 0.0, 1.0)

