"""The real venue map of TUM's MI building (corridors filled yellow-green), ground floor."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

pytestmark = pytest.mark.slow

PPM = 12.0  # pixels per metre assumed for the plan (finger corridors ~2.5 m wide)

#: Wing regions in image pixels (col0, row0, col1, row1): ten fingers, library, audimax, hall.
TOP = [163, 680, 1187, 1701, 2210]  # finger corridor columns, fingers 13, 11, 09, 07, 05
BOTTOM = [981, 1445, 1859, 2400, 2795]  # fingers 12, 10, 08, 06, 04
FINGERS = [(c - 110, 250, c + 110, 1000) for c in TOP] + [(c - 140, 1450, c + 140, 2260)
                                                          for c in BOTTOM]
LIBRARY = (130, 1265, 700, 1740)  # wing 03
AUDIMAX = (2560, 920, 3120, 1450)  # wing 02 (its entrance side)
HALL = (475, 1080, 2640, 1424)  # wing 01, the main hall


@pytest.fixture(scope="module")
def mi(shared_data):
    from signloc.mapping.floorplan import extract_floor

    path = shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png"
    return extract_floor(path, {"px_per_m": PPM, "floor": "EG", "building": "MI", "z": 0.0})


def _px(graph, n):
    x, y, _ = graph.node(n)["pos"]
    return x * PPM, -y * PPM


def _in(box, c, r):
    return box[0] <= c <= box[2] and box[1] <= r <= box[3]


def _main_component(graph):
    walk = nx.Graph()
    for u, v, d in graph.g.edges(data=True):
        if d["kind"] == "path":
            walk.add_edge(u, v)
    return max(nx.connected_components(walk), key=len)


def test_walkable_colour_detected(mi):
    assert mi.walkable_color is not None
    assert np.linalg.norm(np.subtract(mi.walkable_color, (241, 255, 155))) < 20


def test_one_connected_corridor_graph_reaches_all_wings(mi):
    g = mi.graph
    comp = _main_component(g)
    trav = [n for n in g.nodes(("intersection", "terminal"))]
    assert len(trav) > 100
    assert sum(n in comp for n in trav) >= 0.9 * len(trav)
    pts = [(n, *_px(g, n)) for n in comp if g.node(n)["kind"] in ("intersection", "terminal")]
    for box in FINGERS + [LIBRARY, AUDIMAX, HALL]:
        inside = [n for n, c, r in pts if _in(box, c, r)]
        assert len(inside) >= 3, f"wing {box}: {len(inside)} corridor nodes"
    # the graph runs the length of each finger: nodes near its far end
    for i, box in enumerate(FINGERS):
        rows = [r for n, c, r in pts if box[0] <= c <= box[2] and box[1] <= r <= box[3]]
        if i < 5:
            assert min(rows) < 380, f"top finger {i} ends at row {min(rows)}"
        else:  # wing 04's corridor stops at row ~1900 (a large room fills its far end)
            end = 1850 if i == 9 else 1950
            assert max(rows) > end, f"bottom finger {i} ends at row {max(rows)}"
    # and spans the building from west to east
    cols = [c for _, c, _ in pts]
    assert min(cols) < 250 and max(cols) > 2800


def test_intersections_at_wing_junctions(mi):
    g = mi.graph
    deg = {n: sum(1 for _, _, d in g.g.out_edges(n, data=True) if d["kind"] == "path")
           for n in g.nodes("intersection")}
    junctions = [_px(g, n) for n, k in deg.items() if k >= 3]
    for c in TOP:  # where a top finger's corridor meets the hall or the cross corridor
        assert any(abs(x - c) < 150 and 900 < y < 1250 for x, y in junctions), c
    for c in BOTTOM:
        assert any(abs(x - c) < 200 and 1300 < y < 1650 for x, y in junctions), c


def test_stairs_found_in_the_stair_cores(mi):
    g = mi.graph
    stairs = [_px(g, n) for n in g.nodes("place") if g.node(n).get("category") == "stairs"]
    assert len(stairs) >= 14
    for c in TOP:  # each top finger has a stair core at its far end
        assert any(abs(x - c) < 150 and y < 420 for x, y in stairs), c
    for c in BOTTOM[:3]:
        assert any(abs(x - c) < 200 and y > 1900 for x, y in stairs), c
    # the textured cores' hulls spill into the small grey rooms beside them: those stay
    # rooms (they used to become stairs places, each behind its own door)
    rooms = [_px(g, n) for n in g.nodes("place") if g.node(n).get("category") == "stairs"
             and g.node(n).get("detected") != "hatching"]
    assert rooms == [], rooms
    # stairs places are reachable: a portal with a path into the corridor graph. Links are
    # straight and wall-free (issue 9); a core whose lobby is an island of centre lines is
    # joined through the linked room beside it instead
    reach = nx.Graph([(u, v) for u, v, d in g.g.edges(data=True) if d["kind"] in ("path", "access")])
    main = next(c for c in nx.connected_components(reach) if _main_component(g) <= c)
    unreached = [_px(g, n) for n in g.nodes("place")
                 if g.node(n).get("category") == "stairs" and n not in main]
    assert unreached == [], unreached


def test_graph_is_metric_and_attributed(mi):
    g = mi.graph
    pos = np.array([g.node(n)["pos"] for n in g.g.nodes])
    # x east, y north: the image's y axis points down, so every y is <= 0 here
    assert (pos[:, 1] <= 1e-6).all() and (pos[:, 0] >= 0).all()
    assert pos[:, 0].max() == pytest.approx(3220 / PPM, rel=0.1)
    assert all(d.get("floor") == "EG" and d.get("building") == "MI"
               for _, d in g.g.nodes(data=True))
    (fl,) = list(g.nodes("floor"))
    from shapely import wkt

    ext = wkt.loads(g.node(fl)["polygon"])
    assert ext.area > 0.3 * (3220 * 2584) / PPM ** 2 * 0.5
    assert sum(1 for _, _, d in g.g.out_edges(fl, data=True) if d["kind"] == "contains") > 50
    # path edges carry lengths and 8-way directions
    for _, _, d in g.g.edges(data=True):
        if d["kind"] == "path":
            assert d["length"] >= 0 and 0 <= d["dir8"] < 8


def test_rooms_are_separate_places_with_doors(mi):
    """Rooms are told apart (thin partition lines keep them apart) and most have a door."""
    g = mi.graph
    places = [n for n in g.nodes("place") if g.node(n).get("category") == "room"]
    assert len(places) >= 250
    with_door = [n for n in places
                 if any(d["kind"] == "access" for _, _, d in g.g.out_edges(n, data=True))]
    assert len(with_door) >= 150


def test_centre_lines_keep_out_of_walls_drawn_in_walkable_space(mi, shared_data):
    """Stair cores, lift shafts and wall stubs inside the corridor fill (holes filled) used
    to put 99 centre-line and access edges through drawn walls on this plan; the centre
    lines now go around them (`wall_obstacles`) and the final check drops what still
    crosses where the graph has another way. Measured against the image's own ink."""
    from signloc.eval.real_plans import edges_through_walls, wall_ink
    from signloc.mapping.floorplan.preprocess import load_rgb

    rgb = load_rgb(shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png")
    g = mi.graph
    bad = edges_through_walls(g, wall_ink(rgb, PPM), PPM)
    centre = {"intersection", "terminal"}
    on_lines = [e for e in bad if {g.node(n)["kind"] for n in e} <= centre]
    assert len(on_lines) <= 20, len(on_lines)
    assert g.meta["edges_dropped_at_walls"] > 0


def test_access_edges_cross_walls_almost_only_at_their_doors_swing(mi, shared_data):
    """Of the ~100 access edges (room ↔ door) the strict ink metric counts on this plan,
    all but about a tenth cross only door leaves and swing arcs (`door_symbols`): the sweep
    of the room's own door, which no way into the room avoids. The rest cross walls."""
    from signloc.eval.real_plans import door_symbols, edges_through_walls, wall_ink
    from signloc.mapping.floorplan.preprocess import load_rgb

    rgb = load_rgb(shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png")
    g = mi.graph
    ink = wall_ink(rgb, PPM)

    def access(mask):
        return [e for e in edges_through_walls(g, mask, PPM)
                if "place" in {g.node(n)["kind"] for n in e}]

    strict, open_ = access(ink), access(ink & ~door_symbols(ink, PPM))
    # the swings are counted by the strict figure (36 since its runs are measured by
    # their samples' real spacing, `edges_through_walls`; 98 before)
    print("access edges through walls, strict / doors open:", len(strict), len(open_))
    assert len(strict) >= 25
    assert len(open_) <= 3, len(open_)  # measured 98 → 11 → 2 (edges rerouted around walls)


@pytest.fixture(scope="module")
def mi_own_scale(shared_data):
    """MI EG at its own scale (mi_overlay_EG.gt.json: 14.7664 px/m)."""
    from signloc.mapping.floorplan import extract_floor

    path = shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png"
    return extract_floor(path, {"px_per_m": 14.7664, "floor": "EG", "building": "MI"})


def test_library_shelves_and_tables_do_not_split_the_library(mi_own_scale):
    """The library of MI EG draws its shelves and tables as strokes and wall-thick bits
    standing free in the room; pockets between them and the wall were 25 room places in
    this part of the plan (16 now). Pieces that meet neither a wall nor the corridor part
    nothing."""
    ppm, (x0, y0, x1, y1) = 14.7664, (130, 1240, 600, 1740)  # the library's northern half
    g = mi_own_scale.graph
    inside = [n for n in g.nodes("place") if g.node(n).get("category") == "room"
              and x0 <= g.node(n)["pos"][0] * ppm < x1 and y0 <= -g.node(n)["pos"][1] * ppm < y1]
    assert len(inside) <= 19, len(inside)
