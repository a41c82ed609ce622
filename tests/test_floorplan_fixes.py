"""One test per failure mode of issue 9 that is fixed in the floor-plan extraction."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from signloc.errors import SignlocError


def _rendered(tmp_path, seed=11, style="lines"):
    from signloc.sim.render_plan import write_plan

    r = write_plan(tmp_path, seed, style)
    return r, json.loads(open(r["params"]).read())


def _score(ex, r):
    from signloc.eval.extraction import evaluate
    from signloc.graph.load import load_graph

    return evaluate(ex.graph, load_graph(r["graph"]), tol=1.5)


def test_otsu_threshold_follows_grey_strokes_and_keeps_the_default_for_black():
    from signloc.mapping.floorplan.preprocess import otsu_ink_threshold

    score = np.zeros((200, 200), np.uint8)
    score[50:150, 50:150] = 40  # a light room fill
    score[::10, :] = 102  # walls drawn in RGB 153
    t = otsu_ink_threshold(score)
    assert 40 < t <= 102
    score[::10, :] = 255  # the same walls in black: the fixed default stays
    assert otsu_ink_threshold(score) == 128


def test_grey_walls_are_walls(tmp_path):
    """A plan drawn in grey (RGB 153, ink score 102 < the old fixed 128) extracts as the
    black one does; forcing the old threshold loses the walls."""
    from signloc.mapping.floorplan import extract_floor

    r, params = _rendered(tmp_path)
    img = np.asarray(Image.open(r["image"]).convert("RGB")).copy()
    dark = img.min(axis=2) < 128
    img[dark] = 153
    grey = tmp_path / "grey.png"
    Image.fromarray(img).save(grey)
    ex = extract_floor(grey, params)
    assert ex.graph.meta["ink_threshold"] < 102
    assert _score(ex, r)["node_recall"] >= 0.9
    try:
        old = _score(extract_floor(grey, {**params, "ink_threshold": 128}), r)["node_recall"]
    except SignlocError:
        old = 0.0
    assert old < 0.5


def test_links_never_cross_a_wall_and_stay_short():
    """A door behind a wall is not joined to the corridor's centre line through it, nor to
    one farther than link_max_m; a visible one is, at its projection."""
    from shapely.geometry import LineString

    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    walls = np.zeros((200, 400), bool)
    walls[95:100, :] = True  # a wall along row 97 (pixels; 10 px/m)
    fg = FloorGraph(Frame(10.0), "F0", walls=walls, link_max_m=5.0)
    a = fg.add_node("a", "terminal", (0.0, -5.0))
    b = fg.add_node("b", "terminal", (40.0, -5.0))
    fg._add_path(a, b, LineString([(0.0, -5.0), (40.0, -5.0)]))  # a corridor at row 50
    assert fg.attach((20.0, -12.0), 1.0) is None  # below the wall (row 120)
    assert fg.attach((20.0, -5.0 + 7.0), 1.0) is None  # open, but 7 m away > link_max_m
    hub = fg.attach((20.0, -7.0), 1.0)
    assert hub is not None and np.allclose(fg.graph.node(hub)["pos"][:2], (20.0, -5.0))


def test_centre_line_chord_through_a_wall_is_split():
    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    walls = np.zeros((100, 100), bool)
    walls[40:60, 40:60] = True  # a pillar inside the bend
    fg = FloorGraph(Frame(10.0), "F0", walls=walls)
    a = fg.add_node("a", "terminal", (3.0, -3.0))
    b = fg.add_node("b", "terminal", (7.0, -7.0))
    line = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0]])  # around the pillar
    fg._add_chain(a, b, line)
    assert fg.graph.g.number_of_nodes() == 3  # a turn node at (70, 30)
    assert not fg.graph.g.has_edge(a, b)


def test_final_check_drops_access_edges_through_walls_and_splits_chords():
    """Every walkable edge is checked at the end: an access edge through a wall is dropped
    (both ways), a centre-line edge whose chord cuts a wall is split along its line, and
    an edge that only crosses a thin stroke on walkable space stays."""
    from shapely.geometry import LineString

    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    walls = np.zeros((100, 200), bool)
    walls[40:60, 60:80] = True  # a wall block
    strokes = walls.copy()
    strokes[:, 150] = True  # a thin stroke (a fire door) across the open space
    fg = FloorGraph(Frame(10.0), "F0", walls=walls, strokes=strokes)
    room = fg.add_place((2.0, -5.0), None, "A", "room")
    door = fg.add_node("d", "portal", (10.0, -5.0), category="door")
    for a, b in ((room, door), (door, room)):
        fg.graph.add_edge(a, b, "access")
    a = fg.add_node("a", "terminal", (5.0, -2.0))
    b = fg.add_node("b", "terminal", (9.0, -8.0))
    fg._add_path(a, b, LineString([(5.0, -2.0), (9.0, -2.0), (9.0, -8.0)]))  # around it
    c = fg.add_node("c", "terminal", (19.0, -2.0))
    fg._add_path(a, c, LineString([(5.0, -2.0), (19.0, -2.0)]))  # over the thin stroke
    assert fg.drop_wall_crossings() == {"split": 1, "rerouted": 0, "dropped": 1,
                                        "unroutable": 0, "access_dropped": 1, "moved": 0}
    assert not fg.graph.g.has_edge(room, door) and not fg.graph.g.has_edge(door, room)
    assert not fg.graph.g.has_edge(a, b) and fg.graph.g.has_edge(a, c)
    assert fg.graph.g.number_of_nodes() == 6  # a turn node at (9, -2)


def test_corridor_narrower_than_a_door_is_found():
    """A 1.2 m corridor with rooms on one side: the 1.4 m door seal closes it whole; the
    narrower seals find it again (a traversable area along the corridor)."""
    from signloc.mapping.floorplan import areas as A

    ppm = 20.0
    walls = np.zeros((200, 600), bool)
    walls[40:45, 20:580] = True
    walls[69:74, 20:580] = True  # corridor rows 45..68 (1.2 m)
    walls[40:160, 20:25] = True
    walls[40:160, 575:580] = True
    walls[155:160, 20:580] = True
    for c in range(120, 575, 100):  # rooms below, each with a 0.9 m door
        walls[74:155, c:c + 5] = True
    for c in range(40, 560, 100):
        walls[69:74, c:c + 18] = False
    fp = A.footprint_mask(walls, None, ppm)
    seg = A.segment(walls, fp, None, ppm, 1.4, 1.5, 25.0)
    A.classify(seg, ppm)
    corridor = [a for a in seg.areas.values() if a.traversable]
    assert corridor and max(a.polygon.bounds[2] - a.polygon.bounds[0] for a in corridor) > 400


def test_stitched_ids_are_not_double_prefixed():
    from signloc.mapping.stitch import namespaced

    assert namespaced("CMUQ/WW", "CMUQ/WW:n1") == "CMUQ/WW:n1"
    assert namespaced("CMUQ/WW", "WW:n1") == "CMUQ/WW:n1"
    assert namespaced("CMUQ/WW", "CMUQ/WW") == "CMUQ/WW"
    assert namespaced("CMUQ/WW", "n1") == "CMUQ/WW:n1"


@pytest.mark.slow
def test_stitch_of_a_floorplan_graph_keeps_single_prefix(tmp_path):
    from signloc.mapping.floorplan import extract_floor
    from signloc.mapping.stitch import FloorPiece, place_floor

    r, params = _rendered(tmp_path)
    g = extract_floor(r["image"], {**params, "floor": "WW", "building": "CMUQ"}).graph
    out = place_floor(FloorPiece(g, building="CMUQ", name="WW"))
    assert all(str(n).count("CMUQ/WW") == 1 for n in out.g.nodes)


@pytest.mark.slow
def test_graph_convert_takes_the_scale_and_parameters(tmp_path):
    from signloc.cli import main
    from signloc.graph.io_json import read_json

    r, params = _rendered(tmp_path)
    out = tmp_path / "g.json"
    rc = main(["graph", "convert", str(r["image"]), str(out), "--px-per-m",
               str(params["px_per_m"]), "--set", "floor=\"EG\"", "--set",
               "map_source.walkable_color=\"none\""])
    assert rc == 0
    g = read_json(out)
    assert g.meta["px_per_m"] == pytest.approx(params["px_per_m"])
    assert not g.meta["scale_assumed"]
    assert all(d.get("floor") == "EG" for _, d in g.g.nodes(data=True) if d["kind"] != "floor")
    assert main(["graph", "convert", str(r["image"]), str(out), "--set", "nonsense=1"]) == 2


def test_failure_says_what_to_set(tmp_path):
    from signloc.mapping.floorplan import extract_floor

    img = np.full((300, 400, 3), 255, np.uint8)
    img[100:104, 50:350] = 0
    p = tmp_path / "wall.png"
    Image.fromarray(img).save(p)
    with pytest.raises(SignlocError) as e:
        extract_floor(p, {"walkable_color": "none"})
    msg = str(e.value)
    assert "px_per_m" in msg and "assumed" in msg and "walkable_color" in msg
    assert "door_width_m" in msg


def test_curved_corridor_gets_nodes_along_the_bend_straight_one_none():
    """A 286° bend (radius 20 m, 2.5 m wide): nodes every few metres so that no edge's
    chord leaves the corridor — not one chord across the inside (3 nodes before) nor one
    node per skeleton wiggle; a straight corridor keeps its two ends only."""
    from signloc.mapping.floorplan.skeleton import centreline_graph

    y, x = np.mgrid[0:1200, 0:1200]
    r, ang = np.hypot(x - 600, y - 600), np.arctan2(y - 600, x - 600)
    mask = (np.abs(r - 400) < 25) & (np.abs(ang) < 2.5)
    g = centreline_graph(mask, 20.0, 1.0, 0.4, 35.0)
    assert 8 <= g.number_of_nodes() <= 25
    for u, v in g.edges():
        a, b = np.array(g.nodes[u]["xy"]), np.array(g.nodes[v]["xy"])
        pts = a + np.linspace(0, 1, 50)[:, None] * (b - a)
        assert mask[np.round(pts[:, 1]).astype(int), np.round(pts[:, 0]).astype(int)].all()
    straight = np.zeros((400, 1200), bool)
    straight[180:230, 50:1150] = True
    assert centreline_graph(straight, 20.0, 1.0, 0.4, 35.0).number_of_nodes() == 2


def test_nearest_point_before_any_attach():
    from shapely.geometry import LineString

    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    fg = FloorGraph(Frame(10.0), "F0")
    a = fg.add_node("a", "terminal", (0.0, 0.0))
    b = fg.add_node("b", "terminal", (10.0, 0.0))
    fg._add_path(a, b, LineString([(0.0, 0.0), (10.0, 0.0)]))
    assert fg.nearest_point((4.0, 3.0)) == pytest.approx((4.0, 0.0))


def _line_plan(tmp_path, seed=11):
    """A rendered one-corridor plan, its parameters, truth graph and drawn geometry."""
    from signloc.graph.load import load_graph
    from signloc.sim.render_plan import generate_plan, write_plan

    r = write_plan(tmp_path, seed, "lines", layout="line")
    params = json.loads(open(r["params"]).read())
    img = np.asarray(Image.open(r["image"]).convert("RGB")).copy()
    return img, params, load_graph(r["graph"]), generate_plan(seed, "line")


def _covered(ex, truth, keep, tol=1.5) -> float:
    """Share of the truth's centre-line nodes where `keep(x, y)` that have an extracted
    centre-line node within `tol` metres."""
    got = np.array([ex.graph.node(n)["pos"][:2] for n in ex.graph.nodes(("intersection", "terminal"))])
    want = [truth.node(n)["pos"][:2] for n in truth.nodes(("intersection", "terminal"))]
    want = np.array([w for w in want if keep(*w)])
    assert len(want) >= 3
    if len(got) == 0:
        return 0.0
    d = np.linalg.norm(want[:, None, :] - got[None, :, :], axis=2).min(axis=1)
    return float((d <= tol).mean())


def _corridor_lost(path, params) -> bool:
    from signloc.mapping.floorplan import extract_floor

    try:
        ex = extract_floor(path, params)
    except SignlocError:
        return True
    return sum(1 for _ in ex.graph.nodes(("intersection", "terminal"))) < 3


def test_plan_cropped_through_its_corridor_keeps_the_corridor(tmp_path):
    """A crop through the corridor: the crop edge is open corridor, not outside (the old
    rule — free space that touches the image edge is outside — lost the whole corridor)."""
    from signloc.mapping.floorplan import extract_floor

    img, params, truth, plan = _line_plan(tmp_path)
    ppm, (ox, _) = params["px_per_m"], params["origin"]
    x_cut = 0.5 * (plan.segments[0][0][0] + plan.segments[0][1][0])
    crop = tmp_path / "crop.png"
    Image.fromarray(img[:, : int((x_cut - ox) * ppm)]).save(crop)
    ex = extract_floor(crop, params)
    assert _covered(ex, truth, lambda x, y: x < x_cut - 1.5) >= 0.9
    assert ex.graph.meta["doors_unreachable"] == 0
    assert _corridor_lost(crop, {**params, "crop_span_m": 0, "outside_gap_m": 0})


def test_wide_entrance_does_not_make_the_corridor_outside(tmp_path):
    """The corridor's end wall removed (an entrance as wide as the corridor, 2–3 m): the
    building still encloses the corridor, so it stays walkable; with openings of the
    outline no longer bridged it is lost, as before the fix."""
    from signloc.mapping.floorplan import extract_floor

    img, params, truth, plan = _line_plan(tmp_path)
    ppm, (ox, oy) = params["px_per_m"], params["origin"]
    x1, w = plan.segments[0][1][0], plan.width
    col = int(round((x1 + w / 2 - ox) * ppm))
    r0, r1 = int(round((oy - w / 2) * ppm)), int(round((oy + w / 2) * ppm))
    img[r0 + 3: r1 - 2, col - 8: col + 8] = 255
    opened = tmp_path / "open.png"
    Image.fromarray(img).save(opened)
    ex = extract_floor(opened, params)
    assert _covered(ex, truth, lambda x, y: True) >= 0.9
    assert _corridor_lost(opened, {**params, "outside_gap_m": 0})


def test_pockets_count_as_inside_only_when_the_building_encloses_them():
    from signloc.mapping.floorplan import areas as A

    walls = np.zeros((200, 300), bool)
    walls[40:44, 40:260] = walls[100:104, 40:260] = True  # a 3 m corridor, open at its end
    walls[40:104, 40:44] = True
    walls[170:174, 40:140] = True  # a legend bar 3 m below the building
    fp = A.footprint_mask(walls, None, 20.0, gap_m=2.0, outside_gap_m=8.0, crop_span_m=15.0)
    assert fp[72, 150] and fp[72, 235]  # the corridor, almost to its open end
    assert not fp[140, 90]  # the space between the building and the legend
    assert not A.footprint_mask(walls, None, 20.0, outside_gap_m=0.0)[72, 150]


def test_user_footprint_polygon_replaces_the_drawn_outline(tmp_path):
    from signloc.mapping.floorplan import extract_floor

    img, params, truth, plan = _line_plan(tmp_path)
    h = img.shape[0]
    ppm, ox = params["px_per_m"], params["origin"][0]
    x1, cw = plan.segments[0][1][0], plan.width
    col = int(round((x1 + cw / 2 - ox) * ppm))
    img[:, col - 8:] = 255  # the corridor's end and everything beyond: no wall at all
    opened = tmp_path / "open.png"
    Image.fromarray(img).save(opened)
    poly = [[0, 0], [col + 40, 0], [col + 40, h - 1], [0, h - 1]]
    ex = extract_floor(opened, {**params, "footprint_px": poly})
    assert _covered(ex, truth, lambda x, y: x < x1 - 1.5) >= 0.9
    with pytest.raises(SignlocError, match="footprint_px"):
        extract_floor(opened, {**params, "footprint_px": [[0, 0], [1, 1]]})


@pytest.mark.slow
def test_real_plan_cropped_through_corridors_keeps_them(shared_data, tmp_path):
    """The Heidelberg storey cut at 60 % of its width (the crop runs through corridors):
    the truth's centre line inside the crop stays covered (0.96; 0.77 when the crop edge
    counts as outside, as before the fix)."""
    from signloc.eval.floorplan_truth import read_gt, truth_graph
    from signloc.eval.real_plans import corridor_coverage
    from signloc.mapping.floorplan import extract_floor

    d = shared_data / "floorplans" / "indoorgml_heidelberg_osm"
    gt = read_gt(d / "heidelberg_L1.gt.json")
    ppm = float(gt["scale_px_per_m"])
    img = np.asarray(Image.open(d / "heidelberg_L1_lineart.png").convert("RGB"))
    cut = int(0.6 * img.shape[1])
    crop = tmp_path / "crop.png"
    Image.fromarray(img[:, :cut]).save(crop)
    samples = np.asarray(truth_graph(gt).meta["centreline_samples"], float).reshape(-1, 2)
    samples = samples[samples[:, 0] < cut / ppm - 1.0]
    new = corridor_coverage(extract_floor(crop, {"px_per_m": ppm}).graph, samples)
    old = corridor_coverage(extract_floor(crop, {"px_per_m": ppm, "crop_span_m": 0,
                                                 "outside_gap_m": 0}).graph, samples)
    assert new >= 0.9
    assert new >= old + 0.1


# --- walls drawn as two parallel outlines (MLSTRUCT f23c, a real CAD sheet) -------------

#: a 1600 × 1400 px cut of MLSTRUCT-FP's f23c… plan (MIT; tests/data/floorplans/
#: ATTRIBUTION.md) at x 6300, y 2900 of the full image: a stretch of the central corridor,
#: four flats' entrance doors with their swings, and the party walls between two pairs
#: of kitchens, drawn as two outlines with a dash-dot axis line (white: invisible) between
PARTY_WALLS = "mlstruct_f23c_party_walls.png"
PARTY_XY, F23C_PPM = (6300, 2900), 188.445


@pytest.fixture(scope="module")
def party_walls():
    from pathlib import Path

    from signloc.mapping.floorplan.preprocess import load_rgb

    return load_rgb(Path(__file__).parent / "data" / "floorplans" / PARTY_WALLS)


def _crop_true_walls(shared_data):
    """fp.json's true walls of f23c in the crop's frame (x = col/ppm, y = −row/ppm): its
    metres are the full image's pixels / ppm with y up (the full-plan wall fit agrees to
    0.04 m, one working pixel)."""
    from benchmarks.bench_real_plans import mlstruct_walls

    dx, dy = PARTY_XY[0] / F23C_PPM, -PARTY_XY[1] / F23C_PPM
    return [w - (dx, dy) for w in mlstruct_walls(302, shared_data / "floorplans")]


def test_double_outline_walls_are_filled_and_openings_stay_open(party_walls, shared_data):
    """The inside of a wall drawn as two outlines is wall; no door, corridor or room is
    closed off by the fill (the free space cut off from the corridor grows by < 0.3 m²)."""
    import cv2
    from scipy import ndimage as ndi

    from benchmarks.bench_real_plans import MLSTRUCT_PARAMS
    from signloc.mapping.floorplan.walls import wall_mask

    def measure(double: bool) -> tuple[float, int]:
        m = wall_mask(party_walls, F23C_PPM, {**MLSTRUCT_PARAMS, "double_walls": double})
        q = m.raster.px_per_m
        truth = np.zeros(m.walls.shape, np.uint8)
        for w in _crop_true_walls(shared_data):
            cv2.fillPoly(truth, [np.round(w * (q, -q)).astype(np.int32)], 1)
        truth = truth.astype(bool)
        lab, _ = ndi.label(~m.walls)
        corridor = lab[int(467 * m.raster.scale), int(800 * m.raster.scale)]
        assert corridor > 0  # the corridor's middle is free
        return (truth & m.walls).sum() / truth.sum(), int(((lab != corridor) & ~m.walls).sum())

    (before, cut_before), (after, cut_after) = measure(False), measure(True)
    assert before < 0.3 and after >= 0.75, (before, after)  # 0.15 → 0.83 when made
    assert cut_after - cut_before < 0.3 * 20.0 ** 2, (cut_before, cut_after)


def test_no_edge_through_a_double_outline_wall(party_walls, shared_data):
    """The extracted graph of the cut against the true walls: 3 edges ran along the
    party walls' insides before they were filled (`fill_double_outlines`), none now."""
    from shapely.geometry import Polygon

    from benchmarks.bench_real_plans import MLSTRUCT_PARAMS
    from signloc.eval.real_plans import edges_through_polygons, walkable_segments
    from signloc.mapping.floorplan import extract_floor

    walls = [Polygon(w) for w in _crop_true_walls(shared_data)]

    def crossing(double: bool) -> int:
        g = extract_floor(party_walls, {"px_per_m": F23C_PPM, **MLSTRUCT_PARAMS,
                                        "double_walls": double}).graph
        assert len(walkable_segments(g)) >= 10  # a graph to check
        return len(edges_through_polygons(g, walls))

    assert crossing(False) >= 2  # the failure is real on this cut
    assert crossing(True) == 0


def test_double_outline_fill_leaves_hatching_doors_and_corridors():
    """Rendered: a double-outline wall 0.25 m thick with a 0.9 m door is filled but for the
    door; stair treads 0.3 m apart, a 1.2 m corridor and a 0.9 m niche are not."""
    from signloc.mapping.floorplan.preprocess import fill_double_outlines

    ppm = 20.0
    ink = np.zeros((200, 200), bool)
    ink[20, 10:190] = ink[25, 10:190] = True  # a wall: two outlines 5 px (0.25 m) apart
    ink[20:26, 90] = ink[20:26, 108] = True  # a door opening, jambs drawn across
    ink[20:26, 91:108] = False
    ink[50, 10:190] = ink[74, 10:190] = True  # a 1.2 m corridor
    for r in range(100, 160, 6):  # stair treads, 0.3 m apart
        ink[r, 20:44] = True
    ink[100:160, 20] = ink[100:160, 44] = True
    out = fill_double_outlines(ink, ppm, 0.4)
    assert out[21:25, 15:85].all() and out[21:25, 115:185].all()  # the wall is filled
    assert not out[21:25, 92:107].any()  # but not its door
    assert not out[26:50, :].any() and not out[51:74, :].any()  # the corridor stays free
    # hatching: the gaps between inner treads stay open (only the first and the last gap,
    # each with open space beyond, read as the two faces of a wall)
    assert not (out[107:148, 21:44] & ~ink[107:148, 21:44]).any()


def test_a_place_on_a_desk_row_moves_off_it_towards_its_door():
    """A room's point on a drawn stroke (MI 01's lecture hall: the place sat on a desk
    row, so its access edge started on the row and crossed it) moves to the free pixel
    from which the line to its door crosses no stroke; a stairs place stays on its treads."""
    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    walls = np.zeros((100, 100), bool)
    strokes = walls.copy()
    strokes[50:52, 10:90] = True  # a desk row, 0.2 m thick at 10 px/m
    fg = FloorGraph(Frame(10.0), "F0", walls=walls, strokes=strokes)
    room = fg.add_place((5.0, -5.05), None, "Hall", "room")  # on the row
    door = fg.add_node("d", "portal", (3.0, -2.0), category="door")  # north of it
    stairs = fg.add_place((8.0, -5.05), None, None, "stairs")
    for a, b in ((room, door), (door, room)):
        fg.graph.add_edge(a, b, "access")
    assert fg.drop_wall_crossings()["moved"] == 1
    x, y = fg.graph.node(room)["pos"][:2]
    assert not strokes[int(round(-y * 10)), int(round(x * 10))]
    assert y > -5.0 and np.hypot(x - 5.0, y + 5.05) <= 0.5  # north of the row, near
    assert fg.graph.node(stairs)["pos"][:2] == [8.0, -5.05]


def test_crossing_metrics_use_the_extraction_frame():
    """The crossing count reads the graph in its own frame (`north_deg`, `origin`): the
    same wall and edge, the graph rotated and shifted, give the same crossing; read in
    the plain frame (x = col/ppm, y = −row/ppm) the rotated edge misses the wall."""
    from signloc.eval.real_plans import edges_through_true_walls, edges_through_walls
    from signloc.graph.model import NavGraph
    from signloc.mapping.floorplan.graph_build import Frame

    ink = np.zeros((100, 200), bool)
    ink[:, 98:102] = True  # a wall at x = 10 m (10 px/m)
    frame = Frame(10.0, north_deg=90.0, origin=(30.0, -7.0))
    g = NavGraph()
    for n, px in (("a", (50, 40)), ("b", (150, 40))):  # an edge across the wall
        g.add_node(n, "intersection", (*frame.xy(np.array([px]))[0], 0.0))
    g.add_path("a", "b")
    assert edges_through_walls(g, ink, frame) == [("a", "b")]
    assert edges_through_walls(g, ink, 10.0) == []
    assert frame.scaled(20.0).px(np.array(g.node("a")["pos"][:2]))[0] == pytest.approx((100, 80))
    # true walls: a wall rectangle in metres, fitted to its own mask, in the graph's frame
    wall_m = [np.array([[9.8, -10.0], [10.2, -10.0], [10.2, 0.0], [9.8, 0.0]])]
    bad, fit = edges_through_true_walls(g, ink, wall_m, frame)
    assert fit["iou"] > 0.5 and bad == [("a", "b")]


def test_swing_rules_are_validated():
    from pydantic import ValidationError

    from signloc.mapping.floorplan.door_swings import SwingRules

    assert SwingRules().arc_min == 0.8
    with pytest.raises(ValidationError):
        SwingRules(arc_min=1.5)  # a share
    with pytest.raises(ValidationError):
        SwingRules(arcmin=0.5)  # not a rule
    with pytest.raises(ValidationError):
        SwingRules(wall_m=0.0)
