"""Floor-plan extraction on real plans against their ground-truth graphs (issue 9).

Regression floors: each plan must extract (no failure) and keep at least the scores it
reached when these tests were written (docs/floorplans.md lists the figures), with no
extracted edge through a drawn wall. The truth graphs come from the plans' ``*.gt.json``
by `signloc.eval.floorplan_truth.truth_graph` (Heidelberg's is also committed).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.bench_real_plans import plans, run_plan

DATA = Path(__file__).parent / "data" / "floorplans"

#: plan → floors (metric: minimum; edges_through_walls*: maximum; ``_doors_open``: with
#: door leaves and swing arcs not counted as walls, `real_plans.door_symbols`)
FLOORS = {
    "heidelberg_L1_lineart": {"room_recall": 0.95, "room_precision": 0.85, "door_recall": 0.85,
                              "corridor_coverage": 0.9, "edge_recall": 0.65, "connectivity": 0.9,
                              "label_accuracy": 0.9, "edges_through_walls": 0},
    # two room-room doors by one wall corner were one gap touching three rooms: 0.84 → 0.90
    "heidelberg_L1_filled": {"room_recall": 0.95, "room_precision": 0.9, "door_recall": 0.88,
                             "corridor_coverage": 0.9, "edge_recall": 0.7, "label_accuracy": 0.9,
                             "connectivity": 0.9,
                             "edges_through_walls": 0, "edges_through_walls_doors_open": 0},
    # venue rooms split at partition doors: recall 0.68 → 0.80 and 0.57 → 0.72; rf211's
    # precision 0.87 → 0.74 and 5 more door links over door swings (its 1.2 m stores)
    # edges through walls 8 → 0 and 2 → 0 (doors open): the metric's runs measured by
    # their samples' spacing (8 → 1), the final check rerouting around walls (1 → 0)
    # the paper around the building no room (ground colours): precision 0.83 → 0.85
    "rf211_zentralgebaeude2_UG": {"room_recall": 0.75, "room_precision": 0.8,
                                  "corridor_coverage": 0.85, "edges_through_walls": 0,
                                  "edges_through_walls_doors_open": 0},
    "rf228_zentralgebaeude7_EG": {"room_recall": 0.7, "room_precision": 0.83,
                                  "corridor_coverage": 0.85, "edges_through_walls": 0},
    # the image's frame no wall, free-standing strokes part nothing: 0.67 → 0.74
    "rf183_parkring35-39_3OG": {"room_recall": 0.85, "room_precision": 0.7,
                                "edges_through_walls": 0},
    # corridor colour scored closed over the fire doors drawn across it: coverage 0.00 →
    # 1.00 (the lawn was picked); edges through walls 15 → 6 (metric's run spacing) → 0
    # (centre-line nodes moved off the ink, edges rerouted around walls)
    # lawns and squares no rooms, lecture-hall seating no split: precision 0.86 → 0.95
    "rf175_physik1_garching_EG": {"room_recall": 0.9, "room_precision": 0.9,
                                  "corridor_coverage": 0.9, "connectivity": 0.75,
                                  "edges_through_walls": 0, "edges_through_walls_doors_open": 0},
}


@pytest.fixture(scope="module")
def results(shared_data):
    from signloc.registry import get_registry

    ocr = "ppocr" in get_registry().names("text_spotter")
    want = {p["name"]: p for p in plans(shared_data / "floorplans")}
    return {name: run_plan(want[name], ocr) for name in FLOORS}


@pytest.mark.parametrize("name", sorted(FLOORS))
@pytest.mark.slow
def test_real_plan_regression_floor(results, name):
    r = results[name]
    assert "failed" not in r, r.get("failed")
    for key, floor in FLOORS[name].items():
        if key.startswith("edges_through_walls"):
            assert r[key] <= floor, (key, r[key])
        else:
            assert r[key] is not None and r[key] >= floor, (key, r[key], r)


def test_committed_truth_graph_is_reproducible(shared_data):
    from signloc.eval.floorplan_truth import read_gt, truth_graph
    from signloc.graph.io_json import read_json

    gt = read_gt(shared_data / "floorplans" / "indoorgml_heidelberg_osm" / "heidelberg_L1.gt.json")
    fresh = truth_graph(gt, labels_drawn=True)
    committed = read_json(DATA / "heidelberg_L1.truth.json")
    assert fresh.counts() == committed.counts()
    for n in committed.g.nodes:
        assert np.allclose(fresh.node(n)["pos"], committed.node(n)["pos"], atol=1e-6)


def test_truth_graph_content(shared_data):
    """Rooms with names, 31 doors joined to their two spaces, one connected centre-line
    network that reaches every corridor door, and no truth edge through a wall (bar one
    door the metric cannot tell from a jamb)."""
    import networkx as nx

    from signloc.eval.real_plans import edges_through_walls, wall_ink
    from signloc.graph.io_json import read_json
    from signloc.mapping.floorplan.preprocess import load_rgb

    g = read_json(DATA / "heidelberg_L1.truth.json")
    places = list(g.nodes("place"))
    assert sum(1 for n in places if g.node(n).get("label")) == 26
    assert len(list(g.nodes("portal"))) == 31
    deg = [g.g.out_degree(d) for d in g.nodes("portal")]
    assert min(deg) >= 1 and sum(k == 2 for k in deg) >= 30  # the corridor–corridor door: 1
    cl = nx.Graph((u, v) for u, v, e in g.g.edges(data=True) if e["kind"] == "path")
    assert nx.number_connected_components(cl) == 1
    img = load_rgb(shared_data / "floorplans" / "indoorgml_heidelberg_osm" / "heidelberg_L1_lineart.png")
    assert len(edges_through_walls(g, wall_ink(img, 20.0), 20.0)) <= 1


def test_metrics_of_truth_against_itself(shared_data):
    from signloc.eval.real_plans import evaluate_plan
    from signloc.graph.io_json import read_json

    g = read_json(DATA / "heidelberg_L1.truth.json")
    r = evaluate_plan(g, g)
    for k in ("room_recall", "room_precision", "door_recall", "corridor_coverage", "edge_recall",
              "label_accuracy", "connectivity"):
        assert r[k] == pytest.approx(1.0), k


def test_walkable_colour_is_the_yellow_corridor_not_the_blue_neighbours(shared_data):
    """rf211 draws neighbouring buildings in saturated blue and corridors in pure yellow
    (which scores as ink): the corridor colour must be the yellow."""
    from signloc.mapping.floorplan import preprocess as pre

    rgb = pre.load_rgb(shared_data / "floorplans" / "navigatum_roomfinder" / "rf211_zentralgebaeude2_UG.png")
    r = pre.working_raster(rgb, 7.2, 20.0, 12_000_000, None)
    c = pre.detect_walkable_color(r.rgb, r.ink, r.px_per_m, 40.0)
    assert c is not None and np.linalg.norm(np.subtract(c, (254, 254, 77))) < 25


def test_walkable_colour_is_the_corridor_cut_by_fire_doors_not_the_lawn(shared_data):
    """rf175 cuts its yellow corridors into short pieces with fire doors and door swings,
    and has larger lawn courtyards: scored closed over those strokes (as the pipeline's
    walkable mask is), the corridor network wins over the courtyard."""
    from signloc.mapping.floorplan import preprocess as pre

    rgb = pre.load_rgb(shared_data / "floorplans" / "navigatum_roomfinder" / "rf175_physik1_garching_EG.png")
    r = pre.working_raster(rgb, 4.9129, 20.0, 12_000_000, None)
    c = pre.detect_walkable_color(r.rgb, r.ink, r.px_per_m, 40.0)
    assert c is not None and np.linalg.norm(np.subtract(c, (254, 254, 2))) < 25


def test_bench_writes_truth_graphs(tmp_path, shared_data):
    from benchmarks.bench_real_plans import write_truth

    out = write_truth(tmp_path)
    assert len(out) == len(list((shared_data / "floorplans").glob("*/*.gt.json")))
    doc = json.loads(out[0].read_text())
    assert doc["nodes"] and "centreline_samples" in doc["meta"]


@pytest.mark.slow
def test_no_door_link_or_access_edge_through_a_wall_on_a_real_plan(shared_data):
    """TUM Zentralgebäude 7 (room-finder map): the access edges of rooms whose centre does
    not see a door, and door links over drawn strokes, used to cross walls (9 of them);
    the final check of the graph (`FloorGraph.drop_wall_crossings`) drops them, measured
    against the image's own ink, not the pipeline's masks."""
    from signloc.eval.real_plans import edges_through_walls, wall_ink
    from signloc.mapping.floorplan import extract_floor
    from signloc.mapping.floorplan.preprocess import load_rgb

    path = shared_data / "floorplans" / "navigatum_roomfinder" / "rf228_zentralgebaeude7_EG.png"
    ppm = json.loads(path.with_name(path.stem + ".gt.json").read_text())["scale_px_per_m"]
    g = extract_floor(path, {"px_per_m": ppm}).graph
    centre = {"intersection", "terminal"}
    bad = [(u, v) for u, v in edges_through_walls(g, wall_ink(load_rgb(path), ppm), ppm)
           if not {g.node(u)["kind"], g.node(v)["kind"]} <= centre]
    assert bad == []
    assert g.meta["edges_dropped_at_walls"] > 0  # there were some to drop
    rooms = [n for n in g.nodes("place") if g.node(n).get("category") == "room"]
    reached = [n for n in rooms if any(d["kind"] == "access" for _, _, d in g.g.out_edges(n, data=True))]
    assert len(reached) >= 0.5 * len(rooms)  # dropping stays the exception


@pytest.mark.slow
def test_wall_mask_is_the_pipelines(shared_data):
    """`wall_mask` (what the web editor checks edges against) gives the walls and walkable
    colour that `extract_floor` works with (no OCR), on a real venue map."""
    from signloc.mapping.floorplan import extract_floor
    from signloc.mapping.floorplan.walls import wall_mask

    path = shared_data / "floorplans" / "navigatum_roomfinder" / "rf228_zentralgebaeude7_EG.png"
    ppm = json.loads(path.with_name(path.stem + ".gt.json").read_text())["scale_px_per_m"]
    ex = extract_floor(path, {"px_per_m": ppm})
    wm = wall_mask(path, ppm)
    assert wm.walkable.color == ex.walkable_color is not None
    assert wm.walls.any() and np.array_equal(wm.walls, ex.walls)
    assert np.array_equal(wm.lines, ex.lines)


@pytest.mark.slow
@pytest.mark.parametrize("rows, cols", [((800, 1250), (1450, 1950)), ((1350, 1700), (1350, 1700))])
def test_centre_lines_go_around_the_walls_of_a_real_plan(shared_data, rows, cols):
    """Two crops of TUM MI 01 (a lift core's wall inside the corridor fill; a stair core):
    centre-line edges used to run through their walls (1 and 2 of them, measured against
    the image's own ink with door swings open), from a node inside the wall or as the only
    way between their ends. The final check now moves such nodes off the ink and
    reroutes the edges around the walls through free space, with none dropped."""
    from signloc.eval.real_plans import door_symbols, edges_through_walls, wall_ink
    from signloc.mapping.floorplan import extract_floor
    from signloc.mapping.floorplan.preprocess import load_rgb

    ppm = 14.7704
    rgb = load_rgb(shared_data / "floorplans" / "navigatum_tum_mi" / "mi_overlay_01.png")
    crop = np.ascontiguousarray(rgb[slice(*rows), slice(*cols)])
    g = extract_floor(crop, {"px_per_m": ppm}).graph
    ink = wall_ink(crop, ppm)
    bad = [e for e in edges_through_walls(g, ink & ~door_symbols(ink, ppm), ppm)
           if "place" not in {g.node(n)["kind"] for n in e}]
    assert bad == [], [g.node(u)["pos"] for u, _ in bad]
    assert g.meta["edges_rerouted_at_walls"] >= 1  # there were some to reroute
    assert g.meta["edges_unroutable_at_walls"] == 0
    assert not any("no way around" in w for w in g.meta.get("warnings", []))
