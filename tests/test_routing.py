"""Routing: next hops and distances against networkx shortest paths."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from signloc.graph import NavGraph


def _walk_nx(graph: NavGraph) -> nx.DiGraph:
    w = nx.DiGraph()
    w.add_nodes_from(graph.g.nodes)
    for u, v, d in graph.g.edges(data=True):
        if graph.is_walkable_edge(u, v, d):
            w.add_edge(u, v, weight=max(d["length"], 1e-6))
    return w


def _check_route(graph: NavGraph, w_rev: nx.DiGraph, targets: list) -> int:
    """Compare one multi-source route with networkx; returns the number of reachable nodes."""
    a = graph.arrays()
    route = graph.router().route_to_indices([a.index[t] for t in targets])
    dist = nx.multi_source_dijkstra_path_length(w_rev, set(targets))
    reach = np.isfinite(route.dist)
    assert reach.sum() == len(dist)
    for n, d in dist.items():
        i = a.index[n]
        assert route.dist[i] == pytest.approx(d, abs=1e-6)
        if n in targets:
            assert route.next_hop[i] == -1
            continue
        j = route.next_hop[i]
        assert j >= 0
        nxt = a.ids[j]
        # the first edge lies on a shortest path
        assert w_rev[nxt][n]["weight"] + dist[nxt] == pytest.approx(d, abs=1e-6)
        e = route.edge[i]
        assert a.walk_src[e] == i and a.walk_dst[e] == j
    unreachable = np.nonzero(~reach)[0]
    assert np.all(route.next_hop[unreachable] == -1) and np.all(route.edge[unreachable] == -1)
    return int(reach.sum())


@pytest.mark.slow
def test_campus_routes_match_networkx_for_every_traversable_target(campus):
    w_rev = _walk_nx(campus).reverse(copy=True)
    targets = [n for n in campus.nodes(("intersection", "terminal"))]
    assert len(targets) == 278
    reached = [_check_route(campus, w_rev, [t]) for t in targets]
    assert max(reached) > 300  # indoor and outdoor parts are joined


def test_places_route_to_their_access_nodes(campus):
    r = campus.router()
    a = campus.arrays()
    # COM 1 building (265) is on the walkable graph itself
    assert campus.access_nodes(265) == [265]
    # a seminar room is reached through its doors (portals)
    doors = campus.access_nodes(35)
    assert doors and all(campus.node(d)["kind"] == "portal" for d in doors)
    route = r.route_to(35)
    for d in doors:
        assert route.dist[a.index[d]] == 0.0
    # a label shared by several places routes to the nearest of them
    greenhouses = [n for n in campus.labelled_nodes() if campus.node(n)["label"] == "Greenhouse"]
    assert len(greenhouses) == 3
    multi = r.route_to_places(greenhouses)
    singles = [r.route_to(g).dist for g in greenhouses]
    assert np.allclose(multi.dist, np.min(singles, axis=0))


def test_routes_are_cached_per_target(campus):
    r = campus.router()
    assert r.route_to(35) is r.route_to(35)
    assert r.route_to_indices([3, 1, 2]) is r.route_to_indices([1, 2, 3])


def test_unreachable_place_gives_empty_route(campus):
    isolated = 47  # room '01-29' has no edges at all
    assert campus.access_nodes(isolated) == []
    route = campus.router().route_to(isolated)
    assert not np.isfinite(route.dist).any() and (route.next_hop == -1).all()


@pytest.mark.parametrize("seed", range(6))
def test_random_graphs_with_one_way_edges(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(30, 120))
    g = NavGraph()
    pts = rng.uniform(0, 100, size=(n, 2))
    for i in range(n):
        g.add_node(i, "intersection", (*pts[i], float(rng.integers(0, 2)) * 3))
    base = nx.random_geometric_graph(n, 0.25, pos=dict(enumerate(pts / 100)), seed=seed)
    for u, v in base.edges:
        if rng.random() < 0.2:
            g.add_edge(u, v, "path")  # one way
        else:
            g.add_path(u, v, length=float(rng.uniform(1, 30)))
    w_rev = _walk_nx(g).reverse(copy=True)
    for _ in range(5):
        k = int(rng.integers(1, 4))
        targets = [int(t) for t in rng.choice(n, size=k, replace=False)]
        _check_route(g, w_rev, targets)
