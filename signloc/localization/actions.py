"""The semantics of topological actions (docs/architecture.md §5), shared by the motion model and the
simulator so that both mean the same thing by a move.

At node v with heading θ, a planar move d takes the non-vertical walkable edge whose world
direction is nearest to θ + angle(d); UP (DOWN) takes the vertical edge going up (down)
nearest to θ. After a move the heading is the edge's direction (unchanged for an edge
with less than ``MIN_PLANAR`` metres of horizontal extent, e.g. a lift shaft).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from signloc.directions import ANGLE, DOWN, PLANAR, UP
from signloc.graph.model import VERTICAL_DZ

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

#: Horizontal extent (m) under which an edge does not set the heading.
MIN_PLANAR = 0.3


def vertical_edges(graph: NavGraph) -> np.ndarray:
    """bool per walkable CSR edge: does it change floor (`NavGraph.is_vertical_edge`)."""
    a = graph.arrays()
    v = np.abs(a.walk_dz) > VERTICAL_DZ
    vplaces = [a.index[n] for n in graph.vertical_connectors()]
    if vplaces:
        cand = np.nonzero(np.isin(a.walk_src, vplaces) | np.isin(a.walk_dst, vplaces))[0]
        for e in cand:
            if not v[e]:
                v[e] = graph.is_vertical_edge(a.ids[a.walk_src[e]], a.ids[a.walk_dst[e]])
    return v


class ActionGraph:
    """Padded adjacency (n × max degree) of walkable edges for vectorized move choices."""

    def __init__(self, graph: NavGraph) -> None:
        a = graph.arrays()
        self.arrays = a
        deg = np.diff(a.walk_ptr).astype(np.int64)
        dmax = max(int(deg.max()) if deg.size else 0, 1)
        nbr = np.full((a.n, dmax), -1, dtype=np.int64)
        if a.walk_dst.size:
            rows = a.walk_src.astype(np.int64)
            cols = np.arange(a.walk_dst.size) - a.walk_ptr[rows]
            nbr[rows, cols] = np.arange(a.walk_dst.size)
        self.nbr = nbr
        self.vertical = vertical_edges(graph)
        delta = a.pos[a.walk_dst] - a.pos[a.walk_src]
        planar_len = np.hypot(delta[:, 0], delta[:, 1])
        self.sets_heading = planar_len >= MIN_PLANAR
        # sentinel edge at index m: angle 0, never valid
        self.angle = np.append(a.walk_angle, 0.0)
        self.dz = np.append(a.walk_dz, 0.0)
        self.vert = np.append(self.vertical, False)
        self._lut: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    #: resolution of the planar move lookup table (bins over 2π)
    LUT_BINS = 256
    #: build the lookup table only up to this many entries (nodes × bins)
    LUT_MAX = 8_000_000

    def planar_lut(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Per (node, wanted-direction bin): best and second-best non-vertical edge and their
        angular costs, so that a planar move is a few gathers per particle (None: too big)."""
        a = self.arrays
        bins = self.LUT_BINS
        if a.n * bins > self.LUT_MAX:
            return None
        if self._lut is None:
            # in blocks of nodes, so that the (nodes, bins, D) cost array stays small
            step = max(1, self.LUT_BLOCK // (bins * self.nbr.shape[1]))
            parts = [self._lut_rows(s, min(s + step, a.n)) for s in range(0, a.n, step)]
            a0, a1, a2, a3 = (np.concatenate([p[i] for p in parts]) if parts
                              else np.zeros(0, dtype=dt)
                              for i, dt in enumerate((np.int64, np.float32, np.int64, np.float32)))
            self._lut = (a0, a1, a2, a3)
        return self._lut

    #: (nodes × bins × max degree) entries of the cost array built at once for the table
    LUT_BLOCK = 4_000_000

    def _lut_rows(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The planar lookup table's rows for nodes lo..hi-1 (see `planar_lut`)."""
        bins = self.LUT_BINS
        m = self.angle.size - 1
        want = (np.arange(bins) + 0.5) * (2 * math.pi / bins)
        e = self.nbr[lo:hi]  # (k, D)
        ec = np.where(e >= 0, e, m)
        cost = np.abs((self.angle[ec][:, None, :] - want[None, :, None] + math.pi)
                      % (2 * math.pi) - math.pi)  # (k, bins, D)
        bad = (e < 0) | self.vert[ec]
        cost[np.broadcast_to(bad[:, None, :], cost.shape)] = np.inf
        d = cost.shape[2]
        if d > 1:
            order = np.argsort(cost, axis=2)[:, :, :2]
        else:
            order = np.zeros(cost.shape[:2] + (2,), dtype=np.int64)
        c1 = np.take_along_axis(cost, order[:, :, :1], axis=2)[:, :, 0]
        c2 = (np.take_along_axis(cost, order[:, :, 1:2], axis=2)[:, :, 0] if d > 1
              else np.full(c1.shape, np.inf))
        e1 = np.take_along_axis(np.broadcast_to(e[:, None, :], cost.shape), order[:, :, :1], axis=2)[:, :, 0]
        e2 = (np.take_along_axis(np.broadcast_to(e[:, None, :], cost.shape), order[:, :, 1:2], axis=2)[:, :, 0]
              if d > 1 else np.full(c1.shape, -1))
        return (e1.reshape(-1).astype(np.int64), c1.reshape(-1).astype(np.float32),
                e2.reshape(-1).astype(np.int64), c2.reshape(-1).astype(np.float32))

    def costs(self, node: np.ndarray, heading: np.ndarray, move: str) -> tuple[np.ndarray, np.ndarray]:
        """(edges (N × D), angular cost (N × D), inf where the edge cannot serve `move`)."""
        e = self.nbr[node]
        m = self.angle.size - 1
        ec = np.where(e >= 0, e, m)
        if move in PLANAR:
            want = heading + ANGLE[move]
            cost = np.abs((self.angle[ec] - want[:, None] + math.pi) % (2 * math.pi) - math.pi)
            bad = (e < 0) | self.vert[ec]
        elif move in (UP, DOWN):
            cost = np.abs((self.angle[ec] - heading[:, None] + math.pi) % (2 * math.pi) - math.pi)
            sgn = self.dz[ec] > 0 if move == UP else self.dz[ec] < 0
            bad = (e < 0) | ~self.vert[ec] | ~sgn
        else:
            raise ValueError(f"unknown move {move!r}")
        cost[bad] = np.inf
        return e, cost

    def best_edge(self, node: np.ndarray, heading: np.ndarray, move: str,
                  max_turn: float = math.inf) -> np.ndarray:
        """The CSR edge each state takes for `move` (-1 where no edge serves it)."""
        e, cost = self.costs(node, heading, move)
        j = np.argmin(cost, axis=1)
        rows = np.arange(node.shape[0])
        c = cost[rows, j]
        limit = max_turn if move in PLANAR else math.inf
        return np.where(np.isfinite(c) & (c <= limit), e[rows, j], -1)

    def heading_after(self, edge: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Heading after taking `edge` (-1: unchanged)."""
        ok = edge >= 0
        ec = np.where(ok, edge, 0)
        sets = ok & self.sets_heading[ec]
        return np.where(sets, self.arrays.walk_angle[ec], heading)
