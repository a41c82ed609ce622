"""Shortest-travel routing toward targets, for every node at once.

One multi-source Dijkstra on the reversed walkable graph per target gives, for every
node, the walking distance to the target and the next node on a shortest path toward
it. Results are cached per target (LRU). Memory is linear in the graph: there is no
all-pairs table, so graphs of 100k+ nodes route in milliseconds per target.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph


@dataclass(frozen=True)
class Route:
    """Routes from every node toward one target (a node or a set of access nodes).

    ``next_hop[i]`` is the index of the next node on a shortest walkable path from node i
    toward the target, -1 at the target itself and where the target is unreachable.
    ``edge[i]`` is the CSR index of that first edge (-1 likewise), ``dist[i]`` the walking
    distance (inf where unreachable).
    """

    sources: tuple[int, ...]
    dist: np.ndarray
    next_hop: np.ndarray
    edge: np.ndarray

    @property
    def reachable(self) -> np.ndarray:
        return np.isfinite(self.dist)


class Router:
    """Computes and caches `Route`s on a `NavGraph`'s walkable subgraph."""

    #: Bytes of cached routes kept at most (a route costs 20 bytes per node).
    CACHE_BYTES = 512 * 2**20

    def __init__(self, graph: NavGraph, cache_size: int | None = None) -> None:
        self.graph = graph
        self.arrays = graph.arrays()
        self._rev = self.arrays.walk_csr().T.tocsr()
        # (src, dst) of every CSR edge as one sorted key (rows sorted, dst sorted in a row)
        self._edge_keys = self.arrays.walk_src.astype(np.int64) * self.arrays.n + self.arrays.walk_dst
        self._cache: OrderedDict[tuple[int, ...], Route] = OrderedDict()
        per_route = 20 * max(self.arrays.n, 1)
        self.cache_size = cache_size or max(16, min(4096, self.CACHE_BYTES // per_route))

    def route_to_indices(self, targets: Iterable[int]) -> Route:
        """Route toward the nearest of the given node indices (multi-source)."""
        key = tuple(sorted({int(t) for t in targets}))
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        route = self._compute(key)
        self._cache[key] = route
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return route

    def route_to(self, node_id: Any) -> Route:
        """Route toward a node: a walkable node itself, or a place through its access nodes."""
        return self.route_to_places([node_id])

    def route_to_places(self, node_ids: Iterable[Any]) -> Route:
        """Route toward the nearest of several places (e.g. a label shared by places)."""
        idx: set[int] = set()
        for n in node_ids:
            for a in self.graph.access_nodes(n):
                idx.add(self.arrays.index[a])
        return self.route_to_indices(idx)

    def _compute(self, sources: tuple[int, ...]) -> Route:
        from scipy.sparse.csgraph import dijkstra

        n = self.arrays.n
        if not sources:
            return Route(
                sources, np.full(n, np.inf), np.full(n, -1, np.int32), np.full(n, -1, np.int64)
            )
        dist, pred, _ = dijkstra(
            self._rev, directed=True, indices=list(sources), min_only=True,
            return_predecessors=True,
        )
        # A predecessor on the reversed graph is the next hop on the forward graph.
        next_hop = np.where(pred < 0, -1, pred).astype(np.int32)
        return Route(sources, dist, next_hop, self._edge_index(next_hop))

    def _edge_index(self, next_hop: np.ndarray) -> np.ndarray:
        """CSR index of the edge (i, next_hop[i]) for every node, -1 where there is none."""
        a = self.arrays
        edge = np.full(a.n, -1, dtype=np.int64)
        has = np.nonzero(next_hop >= 0)[0]
        if has.size:
            # Destinations are sorted within each CSR row: binary-search them all at once.
            want = has.astype(np.int64) * a.n + next_hop[has]
            edge[has] = np.searchsorted(self._edge_keys, want)
        return edge

    def clear(self) -> None:
        self._cache.clear()
