"""NavGraph edit methods keep the compiled arrays and routes in step with the graph."""

from __future__ import annotations

import numpy as np
import pytest

from signloc.graph import NavGraph


def _line() -> NavGraph:
    g = NavGraph()
    for i in range(4):
        g.add_node(i, "intersection", (10.0 * i, 0.0))
    for i in range(3):
        g.add_path(i, i + 1)
    g.add_node("p", "place", (15.0, 5.0), label="Lab")
    g.add_edge("p", 1, "access")
    g.add_edge(1, "p", "access")
    return g


def test_edits_recompile_arrays_and_routes():
    g = _line()
    arr = g.arrays()
    assert arr.n == 5 and arr.traversable.sum() == 4
    assert g.router().route_to_places(["p"]).dist[arr.index[3]] == pytest.approx(20.0)

    g.update_node(3, kind="terminal")
    assert g.arrays() is not arr and g.node(3)["kind"] == "terminal"
    arr = g.arrays()
    g.update_node(3, note="label-only change")  # no structural change: views are kept
    assert g.arrays() is arr
    with pytest.raises(ValueError, match="unknown node kind"):
        g.update_node(3, kind="tower")

    g.remove_path(2, 3)
    route = g.router().route_to_places(["p"])
    assert not np.isfinite(route.dist[g.arrays().index[3]])
    g.remove_nodes([3, "not there"])
    assert 3 not in g and g.arrays().n == 4

    # stairs make the access edges walkable: a category change recompiles too
    walk = g.arrays().walk_dst.size
    g.update_node("p", category="stairs")
    assert g.arrays().walk_dst.size == walk + 2


def test_merge_relabel_copy_and_bulk_edit():
    a, b = _line(), NavGraph()
    b.add_node("x", "terminal", (0.0, 10.0))
    a.arrays()
    a.merge(b)
    a.add_path(0, "x")
    assert a.arrays().n == 6 and "x" in a.arrays().index
    c = a.copy()
    c.relabel({0: "zero"})
    assert "zero" in c and 0 not in c and c.g.has_edge("zero", "x") and 0 in a
    assert "zero" in c.arrays().index and "zero" not in a.arrays().index
    a.add_contains("p", "x")
    assert a.g.edges["p", "x"] == {"kind": "contains", "length": 0.0}
    before = a.arrays()
    with a.edit() as raw:
        raw.remove_node("x")
    assert a.arrays() is not before and "x" not in a.arrays().index
