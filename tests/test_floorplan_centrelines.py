"""Centre lines that keep out of the walls drawn inside walkable space (issue 9):
`wall_obstacles`, the junction-merge cap, traced edge lines and the final check that
drops a redundant centre-line edge through a wall."""

from __future__ import annotations

import networkx as nx
import numpy as np
from shapely.geometry import LineString

from signloc.mapping.floorplan.graph_build import FloorGraph, Frame, segment_clear
from signloc.mapping.floorplan.skeleton import centreline_graph, merge_junctions, wall_obstacles

Q = 10.0  # px per metre


def _corridor() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 2.5 m wide, 30 m long corridor (trav) with empty wall and stroke masks."""
    trav = np.zeros((60, 320), bool)
    trav[15:40, 10:310] = True
    return trav, np.zeros_like(trav), np.zeros_like(trav)


def test_wall_stub_and_long_stroke_are_walls_fire_door_and_symbols_are_not():
    trav, walls, lines = _corridor()
    walls[15:35, 60:63] = True  # a wall stub (2 m) in a filled hole: wall-thick
    lines[15:40, 150] = True  # a fire door: a thin stroke across the whole corridor
    lines[25, 200:260] = True  # a long handrail along the corridor, not across it
    lines[30:33, 280:283] = True  # a small symbol (0.3 m)
    obst = wall_obstacles(trav, walls, lines, Q)
    assert obst[20, 61] and obst[25, 230]
    assert not obst[30, 150] and not obst[31, 281]


def test_a_long_thin_wall_that_cuts_the_space_is_a_wall():
    """A stroke across the space that is longer than a corridor is wide (a thin wall
    between two spaces joined elsewhere) is not crossed like a fire door."""
    trav = np.zeros((120, 120), bool)
    trav[10:110, 10:110] = True
    lines = np.zeros_like(trav)
    lines[10:110, 60] = True  # 10 m long
    assert wall_obstacles(trav, np.zeros_like(trav), lines, Q)[50, 60]


def test_centre_line_goes_around_a_wall_stub_not_through_it():
    trav, walls, lines = _corridor()
    walls[15:31, 150:153] = True  # a stub from the upper wall, 1.6 m of the 2.5 m
    obst = wall_obstacles(trav, walls, lines, Q)
    g = centreline_graph(trav, Q, 1.0, 0.4, 35.0, obstacles=obst, traced_lines=True)
    assert nx.is_connected(g)
    for _, _, d in g.edges(data=True):  # the traced line keeps out of the stub
        line = d["line"]
        c, r = np.round(line[:, 0]).astype(int), np.round(line[:, 1]).astype(int)
        assert not walls[np.clip(r, 0, 59), np.clip(c, 0, 319)].any()
    ys = [d["xy"][1] for _, d in g.nodes(data=True) if 140 <= d["xy"][0] <= 160]
    assert ys and min(ys) >= 31  # passes below it


def test_junction_merge_is_capped():
    """In a hall the half-width is metres: two junctions 5 m apart are kept apart."""
    def hall():
        g = nx.MultiGraph()
        g.add_node(0, xy=(0.0, 0.0), r=60.0)
        g.add_node(1, xy=(50.0, 0.0), r=60.0)
        for i, (x, y) in enumerate([(-30, 30), (-30, -30), (80, 30), (80, -30)], start=2):
            g.add_node(i, xy=(float(x), float(y)), r=0.0)
        for a, b in ((0, 1), (0, 2), (0, 3), (1, 4), (1, 5)):
            line = np.array([g.nodes[a]["xy"], g.nodes[b]["xy"]])
            g.add_edge(a, b, line=line, length=float(np.hypot(*(line[1] - line[0]))))
        return g

    g = hall()
    merge_junctions(g, 1.0)
    assert g.number_of_nodes() == 5  # merged without the cap
    g = hall()
    merge_junctions(g, 1.0, max_px=20.0)
    assert g.number_of_nodes() == 6


def test_edges_carry_the_traced_line_not_its_simplification():
    trav, walls, lines = _corridor()
    (_, _, d), = centreline_graph(trav, Q, 1.0, 0.4, 35.0, traced_lines=True).edges(data=True)
    assert len(d["line"]) > 10  # every traced pixel, the edge itself straight
    (_, _, d), = centreline_graph(trav, Q, 1.0, 0.4, 35.0).edges(data=True)
    assert len(d["line"]) == 2


def _two_crossings(walls: np.ndarray) -> FloorGraph:
    """a—b and c—d both cross the wall at x = 10 m; e—f lies beside it."""
    fg = FloorGraph(Frame(Q), "F0", walls=walls, strokes=walls)
    pts = {"a": (9.0, -2.0), "b": (11.0, -2.0), "c": (9.0, -8.0), "d": (11.0, -8.0),
           "e": (15.0, -2.0), "f": (19.0, -2.0)}
    for n, xy in pts.items():
        fg.add_node(n, "intersection", xy)
    for a, b in (("a", "b"), ("a", "c"), ("c", "d"), ("b", "d"), ("b", "e"), ("e", "f")):
        fg._add_path(a, b, LineString([pts[a], pts[b]]))
    return fg


def _walk(fg: FloorGraph) -> nx.Graph:
    return nx.Graph((u, v) for u, v, k in fg.graph.g.edges(data="kind") if k == "path")


def test_final_check_routes_a_centre_line_edge_through_a_wall_around_it():
    """A wall with an opening at its far end: one crossing edge is dropped (the graph
    joins its ends another way), the other, the only way, is rerouted through the opening
    in straight pieces that each clear the wall."""
    walls = np.zeros((150, 200), bool)
    walls[:120, 100:102] = True  # a thin wall at x = 10 m, open below y = -12 m
    fg = _two_crossings(walls)
    counts = fg.drop_wall_crossings()
    assert counts["rerouted"] == 1 and counts["unroutable"] == 0
    assert not any(fg.graph.g.has_edge(*e) for e in (("a", "b"), ("c", "d")))
    walk = _walk(fg)
    assert nx.is_connected(walk)
    for u, v in walk.edges:  # no straight piece through the wall
        pa, pb = fg.frame.px(np.array([fg.graph.node(n)["pos"][:2] for n in (u, v)]))
        assert segment_clear(walls, pa, pb, 0.5)
    new = [n for n in walk if fg.graph.node(n).get("rerouted")]
    assert new and all(fg.graph.node(n)["pos"][1] < -11.5 for n in new)  # by the opening


def test_final_check_drops_an_edge_with_no_way_around_and_says_so():
    walls = np.zeros((100, 200), bool)
    walls[:, 100:102] = True  # a thin wall at x = 10 m, right across the plan
    fg = _two_crossings(walls)
    counts = fg.drop_wall_crossings()
    assert counts["unroutable"] == 1 and counts["dropped"] == 2
    assert not any(fg.graph.g.has_edge(*e) for e in (("a", "b"), ("c", "d")))
    assert fg.graph.g.has_edge("e", "f")
