"""Real CAD plans of MLSTRUCT-FP (64 Mpx, true walls in fp.json): walls and corridor graph."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from signloc.eval.extraction import wall_iou
from signloc.mapping.floorplan import extract_floor

pytestmark = pytest.mark.slow

PLANS = {  # floor id in fp.json -> (image, px per metre from SOURCE.txt)
    302: ("f23ccf42b9c42bfe7c37a1fb7a1ea100e3d34596.png", 188.445),
    1058: ("2cb0cff60c42d1df4f4607b2ccb7570b0464f29e.png", 150.877),
}
PARAMS = {"wall_min_thickness_m": 0.1, "wall_max_thickness_m": 0.4}


@pytest.fixture(scope="module")
def fp_json(shared_data):
    return json.loads((shared_data / "floorplans" / "mlstruct_fp" / "fp.json").read_text())


@pytest.fixture(scope="module")
def extracted(shared_data):
    out = {}
    for fid, (name, ppm) in PLANS.items():
        out[fid] = extract_floor(shared_data / "floorplans" / "mlstruct_fp" / name,
                                 {"px_per_m": ppm, "floor": f"fp{fid}", **PARAMS})
    return out


def _walls(fp_json, fid):
    return [np.c_[r["x"], r["y"]] for r in fp_json["rect"].values() if r["floorID"] == fid]


def test_working_resolution_and_scale(extracted):
    for ex in extracted.values():
        assert ex.raster.px_per_m == pytest.approx(20.0, rel=0.02)
        assert max(ex.raster.rgb.shape[:2]) < 1400  # 64 Mpx downscaled ~9x
        assert ex.graph.meta["scale_assumed"] is False


def test_walls_recovered_wall_only_plan(extracted, fp_json, shared_data):
    ex = extracted[1058]
    res = wall_iou(ex.walls, _walls(fp_json, 1058), ex.raster.px_per_m)
    print("wall IoU 2cb0 (outlines closed only):", res)
    assert res["flip_y"] is True  # fp.json's y points north, the image's down
    assert res["precision"] >= 0.85 and res["iou"] >= 0.3
    # the exterior walls' outlines leak after the 7.5x downscaling: outline_walls fills them
    name, ppm = PLANS[1058]
    ex2 = extract_floor(shared_data / "floorplans" / "mlstruct_fp" / name,
                        {"px_per_m": ppm, **PARAMS, "outline_walls": True})
    res2 = wall_iou(ex2.walls, _walls(fp_json, 1058), ex2.raster.px_per_m)
    print("wall IoU 2cb0 (outline_walls):", res2)
    assert res2["precision"] >= 0.85 and res2["iou"] >= 0.7


def test_walls_recovered_full_cad_plan(extracted, fp_json):
    ex = extracted[302]
    res = wall_iou(ex.walls, _walls(fp_json, 302), ex.raster.px_per_m)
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
    assert len(band) >= 0.6 * len(trav)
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
