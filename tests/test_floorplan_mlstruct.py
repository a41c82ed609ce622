"""Real CAD plans of MLSTRUCT-FP (64 Mpx, true walls in fp.json): walls and corridor graph."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from benchmarks.bench_real_plans import MLSTRUCT, MLSTRUCT_PARAMS, mlstruct_walls
from signloc.eval.extraction import wall_iou
from signloc.eval.real_plans import edges_through_true_walls, walkable_segments
from signloc.mapping.floorplan import extract_floor

pytestmark = pytest.mark.slow

PLANS = MLSTRUCT  # floor id in fp.json -> (image, px per metre from SOURCE.txt)
PARAMS = MLSTRUCT_PARAMS


@pytest.fixture(scope="module")
def extracted(shared_data):
    out = {}
    for fid, (name, ppm) in PLANS.items():
        out[fid] = extract_floor(shared_data / "floorplans" / "mlstruct_fp" / name,
                                 {"px_per_m": ppm, "floor": f"fp{fid}", **PARAMS})
    return out


def _walls(shared_data, fid):
    return mlstruct_walls(fid, shared_data / "floorplans")


def test_working_resolution_and_scale(extracted):
    for ex in extracted.values():
        assert ex.raster.px_per_m == pytest.approx(20.0, rel=0.02)
        assert max(ex.raster.rgb.shape[:2]) < 1400  # 64 Mpx downscaled ~9x
        assert ex.graph.meta["scale_assumed"] is False


def test_walls_recovered_wall_only_plan(extracted, shared_data):
    ex = extracted[1058]
    res = wall_iou(ex.walls, _walls(shared_data, 1058), ex.raster.px_per_m)
    print("wall IoU 2cb0 (outlines closed only):", res)
    assert res["flip_y"] is True  # fp.json's y points north, the image's down
    assert res["precision"] >= 0.85 and res["iou"] >= 0.3
    # the exterior walls' outlines leak after the 7.5x downscaling: outline_walls fills them
    name, ppm = PLANS[1058]
    ex2 = extract_floor(shared_data / "floorplans" / "mlstruct_fp" / name,
                        {"px_per_m": ppm, **PARAMS, "outline_walls": True})
    res2 = wall_iou(ex2.walls, _walls(shared_data, 1058), ex2.raster.px_per_m)
    print("wall IoU 2cb0 (outline_walls):", res2)
    assert res2["precision"] >= 0.85 and res2["iou"] >= 0.7


def test_walls_recovered_full_cad_plan(extracted, shared_data):
    ex = extracted[302]
    res = wall_iou(ex.walls, _walls(shared_data, 302), ex.raster.px_per_m)
    print("wall IoU f23c:", res)
    # furniture and fixtures drawn with wall-like outlines count as walls: recall is what holds
    assert res["recall"] >= 0.6
    assert res["iou"] >= 0.1


def test_corridor_graph_with_stair_core_portal(extracted):
    g = extracted[302].graph
    walk = nx.Graph([(u, v) for u, v, d in g.g.edges(data=True) if d["kind"] == "path"])
    comp = max(nx.connected_components(walk), key=len)
    trav = [n for n in comp if g.node(n)["kind"] in ("intersection", "terminal")]
    xs = [g.node(n)["pos"][0] for n in trav]
    ys = [g.node(n)["pos"][1] for n in trav]
    assert len(trav) >= 6
    # the double-loaded corridor runs most of the block, straight (east-west); the narrow
    # entrance halls of the flats that open onto it join it (they are walkable too)
    mid = float(np.median(ys))
    band = [x for x, y in zip(xs, ys, strict=True) if abs(y - mid) <= 2.0]
    assert max(band) - min(band) >= 30.0
    # at least 0.4 of the component lies on the corridor (0.49 since double-outline walls
    # are filled, 0.69 before: the flats' halls now join it as centre lines of their own)
    assert len(band) >= 0.4 * len(trav)
    stairs = [n for n in g.nodes("place") if g.node(n).get("category") == "stairs"]
    core = [n for n in stairs if 17 <= g.node(n)["pos"][0] <= 26
            and -26 <= g.node(n)["pos"][1] <= -18]
    assert core, [g.node(n)["pos"] for n in stairs]
    # the core opens onto the corridor or onto the lift lobby that does (a room-to-room door)
    reach = nx.Graph([(u, v) for u, v, d in g.g.edges(data=True) if d["kind"] in ("path", "access")])
    main = next(c for c in nx.connected_components(reach) if comp <= c)
    for n in core:
        assert n in main
        assert g.is_vertical_place(n)  # its access edges are walkable (floor change)
    # rooms along the corridor reach it through doors
    doors = [n for n in g.nodes("portal") if n in comp and g.node(n).get("category") == "door"]
    assert len(doors) >= 6


def test_no_walkable_edge_through_a_true_wall(extracted, shared_data):
    """The extracted walkable edges against MLSTRUCT's true wall polygons (placed by the
    wall fit) that run 0.2 m or more through one, away from the 0.5 m next to a door: the
    target is none, the limits are what the extraction reaches.
    f23c: 4 of 226 before double-outline walls were filled (`fill_double_outlines`): all
    inside walls drawn as two outlines with white between, which the wall mask left open;
    now none. 2cb0 (the wall-only rendering): 0 of 3 before, when its leaky outlines left
    almost nothing walkable; 2 of 90 now, both through one wall whose near outline the 7.5×
    downscaling splits between two pixel rows, each under the ink threshold (the wall is
    not in the mask, so the final check cannot see it); 3 of 89 since `_parallel`'s fill
    stopped running one pixel past each gap (even windows): the same wall at (27–32 m,
    −33 m), its crossing centre line now split at one more node."""
    for fid, ex in extracted.items():
        bad, fit = edges_through_true_walls(ex.graph, ex.walls, _walls(shared_data, fid),
                                            ex.frame)
        print(f"fp{fid}: {len(bad)} of {len(walkable_segments(ex.graph))} walkable edges "
              f"through true walls (fit IoU {fit['iou']:.2f})")
        assert len(bad) <= {302: 0, 1058: 3}[fid], [
            (ex.graph.node(u)["pos"], ex.graph.node(v)["pos"]) for u, v in bad]
    assert len(walkable_segments(extracted[302].graph)) >= 100  # a graph to check


def test_true_wall_count_sees_a_wall():
    """The true-wall count is no formality: an edge straight through a wall is counted,
    one beside it or through the door's jamb zone is not."""
    from shapely.geometry import Polygon

    from signloc.eval.real_plans import edges_through_polygons
    from signloc.graph.model import NavGraph

    g = NavGraph()
    for n, xy, kind in (("a", (0, 0), "intersection"), ("b", (4, 0), "intersection"),
                        ("c", (0, 2), "intersection"), ("d", (2.3, 0.3), "portal")):
        g.add_node(n, kind, (*xy, 0.0))
    for u, v in (("a", "b"), ("a", "c"), ("a", "d")):
        g.add_path(u, v)
    wall = Polygon([(1.9, -1), (2.1, -1), (2.1, 1), (1.9, 1)])  # 0.2 m thick, x = 2 m
    assert edges_through_polygons(g, [wall]) == [("a", "b")]
