"""Synthetic graphs for tests and benchmarks (street grids of any size)."""

from __future__ import annotations

import networkx as nx
import numpy as np

from signloc.directions import quantize8
from signloc.graph.model import NavGraph


def street_grid(rows: int, cols: int, spacing: float = 20.0, drop: float = 0.1,
                places: int = 100, seed: int = 0) -> NavGraph:
    """A jittered street grid of rows×cols intersections with a share `drop` of streets
    removed, and `places` labelled places ("Place 0"...) each with one door on a street.

    Built with array operations so that 100k-node graphs take a few seconds.
    """
    rng = np.random.default_rng(seed)
    n = rows * cols
    r, c = np.divmod(np.arange(n), cols)
    pos = np.column_stack([c * spacing, r * spacing, np.zeros(n)])
    pos[:, :2] += rng.normal(0, spacing * 0.1, size=(n, 2))
    right = np.nonzero(c < cols - 1)[0]
    up = np.nonzero(r < rows - 1)[0]
    src = np.concatenate([right, up])
    dst = np.concatenate([right + 1, up + cols])
    keep = rng.random(src.size) >= drop
    src, dst = src[keep], dst[keep]
    g: nx.DiGraph = nx.DiGraph()
    kinds = np.full(n, "intersection", dtype=object)
    deg = np.bincount(np.concatenate([src, dst]), minlength=n)
    kinds[deg <= 1] = "terminal"
    g.add_nodes_from((i, {"kind": kinds[i], "pos": pos[i].tolist()}) for i in range(n))
    for a, b in ((src, dst), (dst, src)):
        d = pos[b] - pos[a]
        length = np.hypot(d[:, 0], d[:, 1])
        dir8 = quantize8(np.arctan2(d[:, 1], d[:, 0]))
        g.add_edges_from(
            (int(u), int(v), {"kind": "path", "length": float(L), "dir8": int(k)})
            for u, v, L, k in zip(a, b, length, dir8, strict=True)
        )
    graph = NavGraph(g, meta={"name": f"street grid {rows}x{cols}", "generator": "street_grid"})
    doors = rng.choice(n, size=min(places, n), replace=False)
    for k, door in enumerate(doors):
        pid = n + k
        p = pos[door] + [spacing * 0.3, spacing * 0.3, 0.0]
        g.add_node(pid, kind="place", pos=p.tolist(), label=f"Place {k}")
        g.add_node(pid + len(doors), kind="portal", pos=(pos[door] + [1.0, 1.0, 0.0]).tolist())
        graph.add_path(pid + len(doors), int(door))
        graph.add_edge(pid, pid + len(doors), "access")
        graph.add_edge(pid + len(doors), pid, "access")
    graph.invalidate()
    return graph
