"""Lifts from the crossed-box symbol (issue 9): on the TUM MI venue map the lift shafts
are boxes of the corridor colour with a faint cross, which the corridor swallowed (its
thin walls are bridged like fire doors), so no lift was found on any real plan."""

from __future__ import annotations

import json

import numpy as np
import pytest

PPM = 14.7664  # the plan's own scale (mi_overlay_EG.gt.json)
CROP = (1000, 1000, 2250, 1500)  # x0, y0, x1, y1: the main hall with six lifts


@pytest.fixture(scope="module")
def hall(shared_data):
    from signloc.mapping.floorplan.preprocess import load_rgb

    d = shared_data / "floorplans" / "navigatum_tum_mi"
    gt = json.loads((d / "mi_overlay_EG.gt.json").read_text())
    x0, y0, x1, y1 = CROP
    lifts = np.array([(n["x"] - x0, n["y"] - y0) for n in gt["nodes"] if n["kind"] == "lift"
                      and x0 <= n["x"] < x1 and y0 <= n["y"] < y1])
    return load_rgb(d / "mi_overlay_EG.png")[y0:y1, x0:x1], lifts


def _near(boxes_xy: np.ndarray, lifts: np.ndarray, tol_px: float) -> tuple[int, int]:
    """(truth lifts with a box centre within tol, boxes with a truth lift within tol)."""
    if len(boxes_xy) == 0:
        return 0, 0
    d = np.hypot(boxes_xy[:, None, 0] - lifts[None, :, 0], boxes_xy[:, None, 1] - lifts[None, :, 1])
    return int((d.min(axis=0) <= tol_px).sum()), int((d.min(axis=1) <= tol_px).sum())


def test_crossed_boxes_found_in_the_corridor_colour(hall):
    from signloc.mapping.floorplan import lifts as L
    from signloc.mapping.floorplan.preprocess import working_raster

    rgb, lifts = hall
    assert len(lifts) == 6
    r = working_raster(rgb, PPM, 20.0, 12_000_000, None)
    boxes = L.find_lift_boxes(r.rgb, r.ink, r.px_per_m)
    found, true = _near(np.array([b.centre for b in boxes]), lifts, 2.0 * PPM)
    assert found >= 5, boxes
    assert true == len(boxes), boxes  # no stair flight, grid or letter taken for a lift


def test_lift_places_with_doors_onto_the_hall(hall):
    """Each lift box is a lift place of its own, cut out of the corridor, with a portal
    that joins the hall's centre lines."""
    from signloc.mapping.floorplan import extract_floor

    rgb, lifts = hall
    g = extract_floor(rgb, {"px_per_m": PPM}).graph
    places = [n for n in g.nodes("place") if g.node(n).get("category") == "lift"]
    xy = np.array([g.node(n)["pos"][:2] for n in places]).reshape(-1, 2) * (PPM, -PPM)
    found, true = _near(xy, lifts, 2.0 * PPM)
    assert found >= 5 and true == len(places)
    linked = 0
    for n in places:
        for _, portal, d in g.g.out_edges(n, data=True):
            if d["kind"] == "access" and g.node(portal).get("category") == "lift" and any(
                    e["kind"] == "path" for _, _, e in g.g.out_edges(portal, data=True)):
                linked += 1
                break
    assert linked >= 4


def test_no_lifts_without_the_symbol(shared_data):
    """Room-finder maps and the Heidelberg plans draw no crossed boxes: none is found."""
    from signloc.mapping.floorplan import lifts as L
    from signloc.mapping.floorplan.preprocess import load_rgb, working_raster

    for sub, name, ppm in (("navigatum_roomfinder", "rf183_parkring35-39_3OG.png", 4.9985),
                           ("navigatum_roomfinder", "rf228_zentralgebaeude7_EG.png", 7.193),
                           ("indoorgml_heidelberg_osm", "heidelberg_L1_filled.png", 20.0)):
        r = working_raster(load_rgb(shared_data / "floorplans" / sub / name), ppm, 20.0,
                           12_000_000, None)
        assert L.find_lift_boxes(r.rgb, r.ink, r.px_per_m) == [], name


def _plain_boxes(hall):
    """The MI hall crop with the crosses of its lift boxes painted over in the box's own
    fill (plain boxes, as rf211 and many plans draw lifts), and the crossed boxes."""
    from signloc.mapping.floorplan import lifts as L
    from signloc.mapping.floorplan.preprocess import working_raster

    rgb, _ = hall
    r = working_raster(rgb, PPM, 20.0, 12_000_000, None)
    assert r.scale == 1.0
    boxes = L.find_lift_boxes(r.rgb, r.ink, r.px_per_m)
    plain = rgb.copy()
    for b in boxes:
        inner = plain[b.y0 + 3:b.y1 - 3, b.x0 + 3:b.x1 - 3]
        inner[...] = np.median(inner.reshape(-1, 3), axis=0).astype(np.uint8)
    return working_raster(plain, PPM, 20.0, 12_000_000, None), boxes


def _label(text: str, x: float, y: float):
    from signloc.types import TextBox

    return TextBox(np.array([[x - 8, y - 4], [x + 8, y - 4], [x + 8, y + 4], [x - 8, y + 4]],
                            np.float64), text, 0.95)


def test_plain_box_is_a_lift_where_a_label_says_so(hall):
    """A lift drawn as a plain box is found from a label that names it inside it
    ("Personenaufzug", as rf211's truth calls its lift), not from the box alone, not from
    another label in it, and not from a lift label in the open hall."""
    from signloc.mapping.floorplan import lifts as L

    r, crossed = _plain_boxes(hall)
    assert len(crossed) >= 5
    assert L.find_lift_boxes(r.rgb, r.ink, r.px_per_m) == []  # the crosses are gone
    named = [_label("Personenaufzug", *b.centre) for b in crossed]
    found = L.find_labelled_boxes(named, r.rgb, r.ink, r.px_per_m)
    assert len(found) >= len(crossed) - 1
    for b in found:  # each is the shaft the cross marked
        assert any(L.overlaps(b, [c]) and abs(b.centre[0] - c.centre[0]) < 0.5 * PPM
                   and abs(b.centre[1] - c.centre[1]) < 0.5 * PPM for c in crossed), b
    others = [_label("Lager", *b.centre) for b in crossed]
    assert L.find_labelled_boxes(others, r.rgb, r.ink, r.px_per_m) == []
    open_hall = [_label("Aufzug", 620.0, 330.0)]  # the middle of the hall
    assert L.find_labelled_boxes(open_hall, r.rgb, r.ink, r.px_per_m) == []


def test_labelled_plain_box_becomes_a_lift_place(hall):
    """End to end with the labels as OCR lines: lift places, none without the labels."""
    from signloc.mapping.floorplan import extract_floor

    r, crossed = _plain_boxes(hall)

    class Spotter:
        def __init__(self, texts):
            self.texts = texts

        def spot(self, bgr):
            return list(self.texts)

    def lifts(texts):
        g = extract_floor(r.rgb, {"px_per_m": PPM}, spotter=Spotter(texts)).graph
        return [n for n in g.nodes("place") if g.node(n).get("category") == "lift"]

    assert lifts([]) == []
    assert len(lifts([_label("Aufzug", *b.centre) for b in crossed])) >= len(crossed) - 1
