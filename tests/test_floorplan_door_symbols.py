"""Door leaves and swing arcs in the wall-crossing metric (`real_plans.door_symbols`), on a
crop of the real TUM MI ground-floor plan (issue 9).

Nearly every access edge that the strict metric counts on the MI plans crosses the swing
arc of the room's own door 0.5–0.9 m from the door point: whoever walks through the door
crosses that arc, whatever way is taken into the room. The metric reports the count with
door symbols not counted as walls beside the strict one; these tests pin what it takes
out (the arc) and what it leaves (the walls).
"""

from __future__ import annotations

import numpy as np
import pytest

from signloc.graph.model import NavGraph

PPM = 14.7664  # the plan's ground-truth scale
#: crop of mi_overlay_EG.png (rows, cols): an office off a finger corridor, its door
#: opening in the corridor wall at about col 2223, row 349, the swing into the room
CROP = (slice(250, 450), slice(2150, 2350))
DOOR = (2223.5, 348.8)  # in the opening, on the corridor face of the wall
ROOM = (2264.8, 361.2)  # the room's place


@pytest.fixture(scope="module")
def crop(shared_data):
    from signloc.eval.real_plans import door_symbols, wall_ink
    from signloc.mapping.floorplan.preprocess import load_rgb

    rgb = load_rgb(shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png")
    rgb = np.ascontiguousarray(rgb[CROP])
    ink = wall_ink(rgb, PPM)
    return ink, door_symbols(ink, PPM)


def _graph(*edges: tuple[tuple[float, float], tuple[float, float], str]) -> NavGraph:
    """Crop pixels → the metric's frame (x = col/ppm, y = −row/ppm)."""
    g = NavGraph()
    off = np.array([CROP[1].start, CROP[0].start], np.float64)
    for k, (a, b, kind) in enumerate(edges):
        ka, kb = ("place", "portal") if kind == "access" else ("intersection", "intersection")
        for n, xy, nk in ((f"a{k}", a, ka), (f"b{k}", b, kb)):
            x, y = (np.asarray(xy) - off) / PPM
            g.add_node(n, nk, (float(x), float(-y), 0.0))
        g.add_edge(f"a{k}", f"b{k}", kind)
        g.add_edge(f"b{k}", f"a{k}", kind)
    return g


def test_the_swing_arc_is_a_door_symbol_and_the_walls_are_not(crop):
    ink, sym = crop
    assert sym.any() and (sym <= ink).all()
    # most of the ink stays: the walls of the crop are no symbols
    assert sym.sum() < 0.15 * ink.sum()
    # the corridor wall above and below the opening is wall-thick ink, no symbol
    for r in (300, 420):
        col = ink[r - 250, 2205 - 2150:2240 - 2150]
        assert col.any() and not sym[r - 250, 2205 - 2150:2240 - 2150][col].any()
    # the arc lies between the door and the room, within a metre of the door
    a, b = np.array(DOOR), np.array(ROOM)
    t = np.linspace(0, 1, 200)
    pts = (a + t[:, None] * (b - a)).round().astype(int) - (2150, 250)
    hit = sym[pts[:, 1], pts[:, 0]]
    assert hit.any()
    d = np.hypot(*(pts[hit] + (2150, 250) - a).T) / PPM
    assert 0.5 < d.min() < 1.0


def test_an_access_edge_over_its_own_swing_counts_only_in_the_strict_figure(crop):
    from signloc.eval.real_plans import edges_through_walls

    ink, sym = crop
    door = _graph((ROOM, DOOR, "access"))
    assert len(edges_through_walls(door, ink, PPM)) == 1
    assert edges_through_walls(door, ink & ~sym, PPM) == []
    # through the corridor wall beside the door: a wall crossing either way
    wall = _graph(((2190.0, 300.0), (2260.0, 300.0), "path"))
    assert len(edges_through_walls(wall, ink, PPM)) == 1
    assert len(edges_through_walls(wall, ink & ~sym, PPM)) == 1
