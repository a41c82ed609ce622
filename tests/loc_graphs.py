"""Small hand-made graphs for the localization tests."""

from __future__ import annotations

from signloc.graph.model import NavGraph


def plus_graph() -> NavGraph:
    """A plus-shaped junction: C at the origin, arms N, E, S, W 10 m away, and a labelled
    place at the end of each arm (Archive west, Bookshop north, Cafe east, Dock south)."""
    g = NavGraph()
    g.add_node("C", "intersection", (0, 0, 0))
    arms = {"N": (0, 10), "E": (10, 0), "S": (0, -10), "W": (-10, 0)}
    for name, (x, y) in arms.items():
        g.add_node(name, "terminal", (x, y, 0))
        g.add_path("C", name)
    places = {"Archive": ("W", (-14, 0)), "Bookshop": ("N", (0, 14)), "Cafe": ("E", (14, 0)), "Dock": ("S", (0, -14))}
    for label, (arm, (x, y)) in places.items():
        pid = f"place_{label}"
        g.add_node(pid, "place", (x, y, 0), label=label)
        g.add_node(f"door_{label}", "portal", ((x + arms[arm][0]) / 2, (y + arms[arm][1]) / 2, 0))
        g.add_path(arm, f"door_{label}")
        g.add_edge(pid, f"door_{label}", "access")
        g.add_edge(f"door_{label}", pid, "access")
    return g


def two_floor_graph() -> NavGraph:
    """Two corridors (z=0 and z=4) joined by a stair place; a Library on the upper floor."""
    g = NavGraph()
    for i in range(4):
        g.add_node(f"g{i}", "intersection", (10 * i, 0, 0), floor="L0")
        g.add_node(f"u{i}", "intersection", (10 * i, 0, 4), floor="L1")
        if i:
            g.add_path(f"g{i - 1}", f"g{i}")
            g.add_path(f"u{i - 1}", f"u{i}")
    g.add_node("stair0", "place", (32, 2, 0), label="Stair", category="stairs", floor="L0")
    g.add_node("stair1", "place", (32, 4, 4), label="Stair", category="stairs", floor="L1")
    g.add_path("g3", "stair0")
    g.add_path("stair0", "stair1")
    g.add_path("stair1", "u3")
    g.add_node("lib", "place", (0, 5, 4), label="Library", floor="L1")
    g.add_node("libdoor", "portal", (0, 2, 4), floor="L1")
    g.add_path("u0", "libdoor")
    g.add_edge("lib", "libdoor", "access")
    g.add_edge("libdoor", "lib", "access")
    g.add_node("gym", "place", (0, -5, 0), label="Gym", floor="L0")
    g.add_node("gymdoor", "portal", (0, -2, 0), floor="L0")
    g.add_path("g0", "gymdoor")
    g.add_edge("gym", "gymdoor", "access")
    g.add_edge("gymdoor", "gym", "access")
    return g
