"""The navigation graph model (docs/architecture.md §4).

`NavGraph` wraps a `networkx.DiGraph` whose nodes and edges carry the attributes of
docs/architecture.md §4, and compiles array views (`arrays()`) for the vectorized hot paths:
node positions, kinds and the walkable adjacency as CSR. Node ids are kept as given
(ints for the reference graph) so ground truth in datasets keeps referring to them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np

from signloc.directions import quantize8

if TYPE_CHECKING:
    from signloc.graph.routing import Router

NODE_KINDS: tuple[str, ...] = (
    "intersection",
    "terminal",
    "place",
    "portal",
    "floor",
    "building",
    "world",
)
EDGE_KINDS: tuple[str, ...] = ("path", "access", "contains")
#: Nodes a robot can stand on as a particle state (the paper's traversable nodes).
TRAVERSABLE_KINDS: frozenset[str] = frozenset({"intersection", "terminal"})
HIERARCHY_KINDS: frozenset[str] = frozenset({"floor", "building", "world"})
#: Place categories that connect floors; their access edges are walkable.
VERTICAL_CATEGORIES: frozenset[str] = frozenset({"stairs", "lift", "escalator", "ramp"})
#: Height difference (metres) above which a walkable edge counts as vertical.
VERTICAL_DZ = 0.5


def dir8_between(pu: Any, pv: Any) -> int:
    """The quantized world direction 0..7 (0 = east, 2 = north) of the step pu → pv."""
    return int(quantize8(math.atan2(pv[1] - pu[1], pv[0] - pu[0])))


@dataclass(frozen=True)
class GraphArrays:
    """Array views of a graph, indexed 0..n-1 in `ids` order (structure of arrays)."""

    ids: list[Any]
    index: dict[Any, int]
    pos: np.ndarray  # (n, 3) float64
    kind: np.ndarray  # (n,) int8 index into NODE_KINDS
    traversable: np.ndarray  # (n,) bool
    walk_ptr: np.ndarray  # CSR of walkable out-edges: indptr (n+1,)
    walk_dst: np.ndarray  # (m,) int32 destination index
    walk_len: np.ndarray  # (m,) float64 length in metres
    walk_angle: np.ndarray  # (m,) float64 world-frame planar direction of the edge (radians)
    walk_dir8: np.ndarray  # (m,) int8 quantized direction 0..7 (0 = east, 2 = north)
    walk_dz: np.ndarray  # (m,) float64 height change along the edge
    walk_src: np.ndarray  # (m,) int32 source index

    @property
    def n(self) -> int:
        return len(self.ids)

    def walk_csr(self):
        """The walkable graph as a scipy CSR matrix of edge lengths (row = source)."""
        from scipy.sparse import csr_matrix

        # Zero-length edges would vanish from a sparse matrix; keep them tiny instead.
        data = np.maximum(self.walk_len, 1e-6)
        return csr_matrix((data, self.walk_dst, self.walk_ptr), shape=(self.n, self.n))


class NavGraph:
    """A navigation graph with typed nodes and edges.

    Node attributes: ``kind`` (one of NODE_KINDS), ``pos`` ([x, y, z] list of floats),
    optional ``label``, ``aliases`` (other spellings), ``category``, ``floor``,
    ``building``, ``polygon`` (WKT). Edge attributes: ``kind`` (one of EDGE_KINDS),
    ``length`` (metres), ``dir8`` (quantized world direction, path/access edges).
    """

    def __init__(self, g: nx.DiGraph | None = None, meta: dict[str, Any] | None = None) -> None:
        self.g: nx.DiGraph = g if g is not None else nx.DiGraph()
        self.meta: dict[str, Any] = dict(meta or {})
        self._arrays: GraphArrays | None = None
        self._router: Router | None = None

    # ----- construction -------------------------------------------------------------
    def add_node(self, node_id: Any, kind: str, pos: Iterable[float], **attrs: Any) -> None:
        """Add a node; `kind` must be one of NODE_KINDS, `pos` three finite floats."""
        if kind not in NODE_KINDS:
            raise ValueError(f"unknown node kind {kind!r} (expected one of {', '.join(NODE_KINDS)})")
        p = [float(v) for v in pos]
        if len(p) == 2:
            p.append(0.0)
        if len(p) != 3 or not all(math.isfinite(v) for v in p):
            raise ValueError(f"node {node_id!r}: pos must be 2 or 3 finite numbers, got {pos!r}")
        clean = {k: v for k, v in attrs.items() if v is not None}
        self.g.add_node(node_id, kind=kind, pos=p, **clean)
        self.invalidate()

    def add_edge(self, u: Any, v: Any, kind: str, length: float | None = None, **attrs: Any) -> None:
        """Add a directed edge; path/access edges get a length and a quantized direction."""
        if kind not in EDGE_KINDS:
            raise ValueError(f"unknown edge kind {kind!r} (expected one of {', '.join(EDGE_KINDS)})")
        for n in (u, v):
            if n not in self.g:
                raise ValueError(f"edge ({u!r}, {v!r}) refers to unknown node {n!r}")
        pu, pv = self.g.nodes[u]["pos"], self.g.nodes[v]["pos"]
        if length is None:
            length = math.dist(pu, pv)
        data = {"kind": kind, "length": float(length), **attrs}
        if kind != "contains":
            data["dir8"] = dir8_between(pu, pv)
        self.g.add_edge(u, v, **data)
        self.invalidate()

    def add_path(self, u: Any, v: Any, length: float | None = None, **attrs: Any) -> None:
        """Add a walkable path both ways."""
        self.add_edge(u, v, "path", length, **attrs)
        self.add_edge(v, u, "path", length, **attrs)

    def add_contains(self, parent: Any, child: Any, **attrs: Any) -> None:
        """A hierarchy edge parent → child (``contains``, length 0)."""
        self.add_edge(parent, child, "contains", 0.0, **attrs)

    def update_node(self, node_id: Any, **attrs: Any) -> None:
        """Set attributes of an existing node (``kind``/``pos``/``category`` recompile views)."""
        if node_id not in self.g:
            raise ValueError(f"unknown node {node_id!r}")
        if "kind" in attrs and attrs["kind"] not in NODE_KINDS:
            raise ValueError(f"unknown node kind {attrs['kind']!r} (expected one of {', '.join(NODE_KINDS)})")
        self.g.nodes[node_id].update(attrs)
        if attrs.keys() & {"kind", "pos", "category"}:
            self.invalidate()

    def remove_nodes(self, nodes: Iterable[Any]) -> None:
        """Remove nodes (and their edges); unknown ids are ignored."""
        self.g.remove_nodes_from(list(nodes))
        self.invalidate()

    def remove_edges(self, edges: Iterable[tuple[Any, Any]]) -> None:
        """Remove directed edges (u, v); absent ones are ignored."""
        self.g.remove_edges_from(list(edges))
        self.invalidate()

    def remove_path(self, u: Any, v: Any) -> None:
        """Remove a path both ways (absent directions are ignored)."""
        self.remove_edges([(u, v), (v, u)])

    def merge(self, other: NavGraph) -> None:
        """Add the nodes and edges of `other` (attributes as they are; same ids are updated)."""
        self.g.update(other.g)
        self.invalidate()

    def relabel(self, mapping: Mapping[Any, Any]) -> None:
        """Rename nodes in place (ids not in `mapping` stay)."""
        nx.relabel_nodes(self.g, dict(mapping), copy=False)
        self.invalidate()

    def copy(self) -> NavGraph:
        """An independent copy (graph structure and attribute dicts; meta shallow-copied)."""
        return NavGraph(self.g.copy(), meta=dict(self.meta))

    @contextmanager
    def edit(self) -> Iterator[nx.DiGraph]:
        """Edit the underlying `networkx.DiGraph` in bulk; the views are recompiled after.

        For editors that snapshot and restore raw attribute dicts (the web editor's undo).
        """
        try:
            yield self.g
        finally:
            self.invalidate()

    def invalidate(self) -> None:
        """Drop cached array views and routes (NavGraph's edit methods call it)."""
        self._arrays = None
        self._router = None

    # ----- queries ------------------------------------------------------------------
    def __len__(self) -> int:
        return self.g.number_of_nodes()

    def __contains__(self, node_id: Any) -> bool:
        return node_id in self.g

    def nodes(self, kind: str | Iterable[str] | None = None) -> Iterator[Any]:
        """Node ids, optionally of one kind or a set of kinds."""
        kinds = {kind} if isinstance(kind, str) else (set(kind) if kind is not None else None)
        for n, d in self.g.nodes(data=True):
            if kinds is None or d["kind"] in kinds:
                yield n

    def node(self, node_id: Any) -> dict[str, Any]:
        return self.g.nodes[node_id]

    def is_vertical_place(self, node_id: Any) -> bool:
        d = self.g.nodes[node_id]
        return d["kind"] == "place" and d.get("category") in VERTICAL_CATEGORIES

    def is_walkable_edge(self, u: Any, v: Any, data: dict[str, Any] | None = None) -> bool:
        """Path edges are walkable; access edges only at vertical connectors (stairs, lifts)."""
        data = self.g.edges[u, v] if data is None else data
        if data["kind"] == "path":
            return True
        if data["kind"] == "access":
            return self.is_vertical_place(u) or self.is_vertical_place(v)
        return False

    def walkable_subgraph(self) -> nx.DiGraph:
        """A view of the walkable edges (and the nodes they touch)."""
        edges = [(u, v) for u, v, d in self.g.edges(data=True) if self.is_walkable_edge(u, v, d)]
        return self.g.edge_subgraph(edges)

    def is_vertical_edge(self, u: Any, v: Any) -> bool:
        """A walkable edge that changes floor (by height or by floor attribute)."""
        du, dv = self.g.nodes[u], self.g.nodes[v]
        if abs(du["pos"][2] - dv["pos"][2]) > VERTICAL_DZ:
            return True
        fu, fv = du.get("floor"), dv.get("floor")
        return fu is not None and fv is not None and fu != fv and (
            self.is_vertical_place(u) or self.is_vertical_place(v)
        )

    def vertical_connectors(self) -> list[Any]:
        """Places that connect floors (stairs, lifts, escalators, ramps)."""
        return [n for n in self.nodes("place") if self.is_vertical_place(n)]

    def labelled_nodes(self) -> list[Any]:
        """Nodes a sign can name: any node with a label except floors and the world."""
        return [
            n
            for n, d in self.g.nodes(data=True)
            if d.get("label") and d["kind"] not in ("floor", "world")
        ]

    def access_nodes(self, node_id: Any) -> list[Any]:
        """The walkable nodes through which a place is reached (docs/architecture.md §3).

        Its portals (access edges), the traversable nodes it contains, or the node itself
        when it lies on the walkable graph (a stair room joined by path edges). Empty for
        a place that no walkable node reaches.
        """
        arr = self.arrays()

        def walkable(v: Any) -> bool:
            j = arr.index[v]
            return bool(arr.walk_ptr[j + 1] > arr.walk_ptr[j])

        if walkable(node_id):
            return [node_id]
        out: list[Any] = []
        for _, v, d in self.g.out_edges(node_id, data=True):
            k = d["kind"]
            if k == "access" or (k == "contains" and self.g.nodes[v]["kind"] in TRAVERSABLE_KINDS):
                if walkable(v):
                    out.append(v)
        if out:
            return out
        # A building or floor without entrances of its own: every walkable node it
        # contains, so that the nearest one (reached through some entrance) is the target.
        seen, stack = {node_id}, [node_id]
        while stack:
            x = stack.pop()
            for _, v, d in self.g.out_edges(x, data=True):
                if v in seen or d["kind"] not in ("contains", "access"):
                    continue
                seen.add(v)
                if walkable(v):
                    out.append(v)
                elif d["kind"] == "contains":
                    stack.append(v)
        return out

    def counts(self) -> dict[str, Counter]:
        """Counts of nodes and edges by kind (and traversable nodes)."""
        nodes = Counter(d["kind"] for _, d in self.g.nodes(data=True))
        edges = Counter(d["kind"] for _, _, d in self.g.edges(data=True))
        walk = sum(1 for u, v, d in self.g.edges(data=True) if self.is_walkable_edge(u, v, d))
        return {
            "nodes": nodes,
            "edges": edges,
            "summary": Counter(
                nodes=self.g.number_of_nodes(),
                edges=self.g.number_of_edges(),
                traversable=sum(nodes[k] for k in TRAVERSABLE_KINDS),
                walkable_edges=walk,
                labelled=len(self.labelled_nodes()),
                floors=nodes["floor"],
                buildings=nodes["building"],
            ),
        }

    # ----- compiled views ---------------------------------------------------------------
    def arrays(self) -> GraphArrays:
        """Array views of the graph (cached until `invalidate`)."""
        if self._arrays is None:
            self._arrays = self._compile()
        return self._arrays

    def _compile(self) -> GraphArrays:
        ids = list(self.g.nodes)
        index = {n: i for i, n in enumerate(ids)}
        n = len(ids)
        pos = np.array([self.g.nodes[i]["pos"] for i in ids], dtype=np.float64).reshape(n, 3)
        kind_of = {k: i for i, k in enumerate(NODE_KINDS)}
        kind = np.array([kind_of[self.g.nodes[i]["kind"]] for i in ids], dtype=np.int8)
        trav_codes = [kind_of[k] for k in TRAVERSABLE_KINDS]
        traversable = np.isin(kind, trav_codes)
        src, dst, length = [], [], []
        for u, v, d in self.g.edges(data=True):
            if self.is_walkable_edge(u, v, d):
                src.append(index[u])
                dst.append(index[v])
                length.append(d.get("length", 0.0))
        src_a = np.asarray(src, dtype=np.int32)
        dst_a = np.asarray(dst, dtype=np.int32)
        len_a = np.asarray(length, dtype=np.float64)
        order = np.lexsort((dst_a, src_a))
        src_a, dst_a, len_a = src_a[order], dst_a[order], len_a[order]
        ptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(ptr, src_a + 1, 1)
        ptr = np.cumsum(ptr)
        delta = pos[dst_a] - pos[src_a]
        angle = np.arctan2(delta[:, 1], delta[:, 0])
        return GraphArrays(
            ids=ids,
            index=index,
            pos=pos,
            kind=kind,
            traversable=traversable,
            walk_ptr=ptr,
            walk_dst=dst_a,
            walk_len=len_a,
            walk_angle=angle,
            walk_dir8=np.asarray(quantize8(angle), dtype=np.int8).reshape(-1),
            walk_dz=delta[:, 2],
            walk_src=src_a,
        )

    def router(self) -> Router:
        """The shared `Router` of this graph (routes cached per target)."""
        if self._router is None:
            from signloc.graph.routing import Router

            self._router = Router(self)
        return self._router
