"""The editor's validation panel: problems a user fixes by hand, each pointing at nodes.

* places no route reaches (no walkable access node, or only outside the main network);
* isolated nodes (no path or access edge at all);
* duplicate labels (same building, same label ignoring case);
* walkable edges crossing walls (where the plan's wall mask is known);
* vertical connectors (stairs, lifts, escalators) that reach fewer than two floors.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

import numpy as np

from signloc.graph.model import HIERARCHY_KINDS, NavGraph
from signloc.webapp.session import layer_of

#: Issues listed per type at most (the panel says how many more there are).
MAX_PER_TYPE = 300


def _issue(graph: NavGraph, kind: str, message: str, nodes: list[Any],
           edge: tuple[Any, Any] | None = None) -> dict[str, Any]:
    d = graph.g.nodes[nodes[0]]
    at = d["pos"][:2]
    if edge is not None:
        pu, pv = graph.g.nodes[edge[0]]["pos"], graph.g.nodes[edge[1]]["pos"]
        at = [(pu[0] + pv[0]) / 2, (pu[1] + pv[1]) / 2]
    out = {"type": kind, "message": message, "nodes": nodes, "at": [float(at[0]), float(at[1])],
           "layer": layer_of(d)}
    if edge is not None:
        out["edge"] = list(edge)
    return out


def _name(graph: NavGraph, n: Any) -> str:
    label = graph.g.nodes[n].get("label")
    return f"{n} ({label})" if label else str(n)


def unreachable_places(graph: NavGraph) -> list[dict[str, Any]]:
    from scipy.sparse.csgraph import connected_components

    arr = graph.arrays()
    out: list[dict[str, Any]] = []
    if arr.n == 0:
        return out
    k, comp = connected_components(arr.walk_csr(), directed=True, connection="strong")
    has_edge = np.diff(arr.walk_ptr) > 0
    sizes = np.bincount(comp[has_edge], minlength=k) if has_edge.any() else np.zeros(k)
    main = int(np.argmax(sizes)) if sizes.any() else -1
    for n in graph.nodes("place"):
        acc = graph.access_nodes(n)
        if not acc:
            out.append(_issue(graph, "unreachable", f"place {_name(graph, n)}: no walkable node "
                              "leads to it (add a portal or an access edge)", [n]))
        elif main >= 0 and not any(comp[arr.index[a]] == main for a in acc):
            out.append(_issue(graph, "unreachable", f"place {_name(graph, n)}: its access nodes "
                              "are cut off from the main walkable network", [n, *acc[:3]]))
    return out


def isolated_nodes(graph: NavGraph) -> list[dict[str, Any]]:
    g = graph.g
    out = []
    for n, d in g.nodes(data=True):
        if d["kind"] in HIERARCHY_KINDS:
            continue
        linked = any(e["kind"] != "contains" for *_, e in g.out_edges(n, data=True)) or any(
            e["kind"] != "contains" for *_, e in g.in_edges(n, data=True))
        if not linked:
            out.append(_issue(graph, "isolated", f"{d['kind']} {_name(graph, n)} has no edges",
                              [n]))
    return out


def duplicate_labels(graph: NavGraph) -> list[dict[str, Any]]:
    groups: dict[tuple[Any, str], list[Any]] = defaultdict(list)
    for n in graph.labelled_nodes():
        d = graph.g.nodes[n]
        if d["kind"] in HIERARCHY_KINDS:
            continue
        groups[(d.get("building"), d["label"].strip().casefold())].append(n)
    out = []
    for (_, _), nodes in groups.items():
        if len(nodes) > 1:
            label = graph.g.nodes[nodes[0]]["label"]
            out.append(_issue(graph, "duplicate_label", f"label {label!r} is used by "
                              f"{len(nodes)} nodes: {', '.join(map(str, nodes[:6]))}", nodes))
    return out


def one_ended_connectors(graph: NavGraph) -> list[dict[str, Any]]:
    g = graph.g
    out = []
    for c in graph.vertical_connectors():
        levels = set()
        for _, v, d in g.out_edges(c, data=True):
            if d["kind"] != "contains":
                levels.add(layer_of(g.nodes[v]) + f"@{round(g.nodes[v]['pos'][2], 1)}")
        for u, _, d in g.in_edges(c, data=True):
            if d["kind"] != "contains":
                levels.add(layer_of(g.nodes[u]) + f"@{round(g.nodes[u]['pos'][2], 1)}")
        if len(levels) < 2:
            cat = g.nodes[c].get("category")
            out.append(_issue(graph, "one_ended_connector", f"{cat} {_name(graph, c)} reaches "
                              f"{'one floor' if levels else 'no floor'}: connect it to the "
                              "floor above or below", [c]))
    return out


def wall_crossings(graph: NavGraph, wall_test: Callable[[str, np.ndarray], np.ndarray | None]
                   ) -> list[dict[str, Any]]:
    """Walkable edges whose inner part runs through a wall. `wall_test(layer, xy)` says for
    world points (k, 2) whether each lies on a wall (None: no wall mask for that layer)."""
    g = graph.g
    out = []
    seen = set()
    for u, v, d in g.edges(data=True):
        if (v, u) in seen or not graph.is_walkable_edge(u, v, d) or graph.is_vertical_edge(u, v):
            continue
        seen.add((u, v))
        pu, pv = np.asarray(g.nodes[u]["pos"][:2]), np.asarray(g.nodes[v]["pos"][:2])
        k = max(2, int(np.linalg.norm(pv - pu) * 10))  # a sample every 10 cm
        t = np.linspace(0.1, 0.9, k)[:, None]
        hits = wall_test(layer_of(g.nodes[u]), pu + t * (pv - pu))
        if hits is not None and hits.any():
            out.append(_issue(graph, "crosses_wall", f"edge {_name(graph, u)} – {_name(graph, v)} "
                              "crosses a wall", [u, v], edge=(u, v)))
    return out


def validate(graph: NavGraph, wall_test=None) -> dict[str, Any]:
    """All checks; ``{"issues": [...], "counts": {type: n}}`` (lists capped per type)."""
    checks = [unreachable_places, isolated_nodes, duplicate_labels, one_ended_connectors]
    found: list[list[dict[str, Any]]] = [c(graph) for c in checks]
    if wall_test is not None:
        found.append(wall_crossings(graph, wall_test))
    issues, counts = [], {}
    for items in found:
        if items:
            counts[items[0]["type"]] = len(items)
            issues.extend(items[:MAX_PER_TYPE])
    return {"issues": issues, "counts": counts, "walls_checked": wall_test is not None}
