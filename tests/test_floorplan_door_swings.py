"""Doors from their swing symbol (issue 9): a leaf and a quarter-circle arc give a door's
opening even where the wall shows no gap.

Rendered cases pin the geometry (hinge, jamb, the side it swings into; double doors as one;
no swing read in a round table, a curved wall, a stair turn or a lift cross). The real
cases use the MLSTRUCT f23c CAD plan (188 px/m, thin walls, 1 px arcs), whose door truth
for one region was made by hand (tests/data/floorplans/mlstruct_f23c_doors.json says how).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from signloc.mapping.floorplan.door_swings import find_door_swings, seal_mask

Q = 20.0  # px per metre of the rendered cases (the working resolution)
TRUTH = Path(__file__).parent / "data" / "floorplans" / "mlstruct_f23c_doors.json"


def _canvas(h: int = 200, w: int = 240) -> np.ndarray:
    return np.zeros((h, w), np.uint8)


def _door(img: np.ndarray, hinge: tuple[int, int], leaf: tuple[int, int],
          jamb: tuple[int, int], r: int, thick: int = 1) -> None:
    """A leaf from `hinge` in direction `leaf` and the arc from its tip to the jamb side."""
    import cv2

    hx, hy = hinge
    cv2.line(img, hinge, (hx + leaf[0] * r, hy + leaf[1] * r), 1, thick)
    a0 = np.degrees(np.arctan2(leaf[1], leaf[0]))
    a1 = np.degrees(np.arctan2(jamb[1], jamb[0]))
    lo, hi = sorted((a0, a1))
    if hi - lo > 180:
        lo, hi = hi, lo + 360
    cv2.ellipse(img, hinge, (r, r), 0, lo, hi, 1, thick)


def _wall_with_opening(img: np.ndarray, row: int, x0: int, x1: int, t: int = 4) -> None:
    """A horizontal wall `t` px thick at `row` (its top face) with an opening x0..x1."""
    img[row:row + t, 10:x0] = 1
    img[row:row + t, x1:img.shape[1] - 10] = 1


@pytest.mark.parametrize("thick", [1, 2])
@pytest.mark.parametrize("flip", [(1, 1), (-1, 1), (1, -1), (-1, -1)])
def test_a_single_door_gives_its_opening(flip, thick):
    fx, fy = flip
    img = _canvas()
    r = 18  # 0.9 m
    _wall_with_opening(img, 100, 100, 100 + r)
    # hinge at the opening's left end on the wall's face; leaf up or down into a room
    face = 100 if fy < 0 else 103
    _door(img, (100, face), (0, fy), (1, 0), r, thick)  # cv2: thickness 2 draws 3 px
    if fx < 0:
        img = img[:, ::-1].copy()
    sw = find_door_swings(img.astype(bool), Q)
    assert len(sw) == 1, sw
    s = sw[0]
    cx = 100 + r / 2 if fx > 0 else img.shape[1] - 1 - (100 + r / 2)
    assert s.centre == pytest.approx((cx, face), abs=2.0)
    assert s.width_px == pytest.approx(r, abs=2.0)
    assert s.side == pytest.approx((0.0, float(fy)))
    assert not s.double


def test_a_door_in_a_vertical_wall_in_a_wall_without_a_gap():
    """Thin CAD walls drawn through the opening: the swing alone gives the door."""
    img = _canvas()
    img[10:190, 120:122] = 1  # a 0.1 m wall, no gap
    _door(img, (122, 60), (1, 0), (0, 1), 16)
    sw = find_door_swings(img.astype(bool), Q)
    assert len(sw) == 1
    assert sw[0].centre == pytest.approx((122, 68), abs=2.0)
    assert sw[0].side == pytest.approx((1.0, 0.0))


def test_a_double_door_is_one_opening_hinge_to_hinge():
    img = _canvas()
    r = 16
    _wall_with_opening(img, 100, 80, 80 + 2 * r)
    _door(img, (80, 103), (0, 1), (1, 0), r)
    _door(img, (80 + 2 * r, 103), (0, 1), (-1, 0), r)
    sw = find_door_swings(img.astype(bool), Q)
    assert len(sw) == 1, sw
    assert sw[0].double
    assert sw[0].centre == pytest.approx((80 + r, 103), abs=2.0)
    assert sw[0].width_px == pytest.approx(2 * r, abs=2.0)


def test_no_swing_in_tables_curved_walls_stairs_or_lift_crosses():
    import cv2

    img = _canvas(240, 320)
    _wall_with_opening(img, 4, 150, 170)
    cv2.circle(img, (50, 60), 16, 1, 1)  # a round table by a wall...
    img[40:80, 30:32] = 1  # ... with a straight edge through it
    cv2.ellipse(img, (150, 80), (22, 22), 0, 180, 360, 1, 4)  # a curved wall
    img[80:84, 120:180] = 1
    for k in range(3):  # a stair turn: concentric half circles and treads
        cv2.ellipse(img, (260, 80), (12 + 6 * k, 12 + 6 * k), 0, 90, 270, 1, 1)
    img[50:110, 260] = 1
    cv2.rectangle(img, (40, 150), (80, 190), 1, 2)  # a lift: a crossed box
    cv2.line(img, (40, 150), (80, 190), 1, 1)
    cv2.line(img, (80, 150), (40, 190), 1, 1)
    for y in range(150, 230, 6):  # hatching
        img[y, 150:250] = 1
    assert find_door_swings(img.astype(bool), Q) == []


def test_the_seal_closes_the_opening():
    img = _canvas()
    _wall_with_opening(img, 100, 100, 118)
    _door(img, (100, 103), (0, 1), (1, 0), 18)
    sw = find_door_swings(img.astype(bool), Q)
    seal = seal_mask(img.shape, sw)
    assert seal[100:104, 100:118].any(axis=0).all()
    assert not seal[:95].any() and not seal[110:].any()


# --- real plan ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def truth():
    return json.loads(TRUTH.read_text())


@pytest.fixture(scope="module")
def region(shared_data, truth):
    """The truth region of f23c, cut out of the full image (x0, y0 at its corner)."""
    from signloc.mapping.floorplan.preprocess import load_rgb

    x0, y0, x1, y1 = truth["region_px"]
    rgb = load_rgb(shared_data / "floorplans" / truth["image"])
    doors = np.array([d["xy"] for d in truth["doors"]], np.float64) - (x0, y0)
    return np.ascontiguousarray(rgb[y0:y1, x0:x1]), doors, truth["px_per_m"]


def _match(found: np.ndarray, doors: np.ndarray, tol: float) -> int:
    from scipy.optimize import linear_sum_assignment

    if len(found) == 0:
        return 0
    d = np.hypot(doors[:, None, 0] - found[None, :, 0], doors[:, None, 1] - found[None, :, 1])
    cost = np.where(d <= tol, d, 1e9)
    r, c = linear_sum_assignment(cost)
    return int((cost[r, c] < 1e9).sum())


def test_swings_of_the_real_cad_plan_match_the_hand_made_doors(region):
    from signloc.mapping.floorplan import walls as W
    from signloc.mapping.floorplan.params import FloorplanParams

    rgb, doors, ppm = region
    p = FloorplanParams.from_dict({"px_per_m": ppm})
    r = W.working_raster(rgb, ppm, p)
    lines, _ = W.ink_walls(r, None, p, [])
    sw = find_door_swings(lines, r.px_per_m)
    found = np.array([s.centre for s in sw]).reshape(-1, 2) / r.scale
    m = _match(found, doors, 0.5 * ppm)
    assert m >= 0.85 * len(doors), (m, len(doors))  # 14 of 14 when made
    assert m >= 0.85 * len(found), (m, len(found))  # no round table, sofa or tile grid


def test_an_arc_only_door_becomes_a_portal(region):
    """The bedroom door of flat 701 (in a vertical wall; its gap is lost at the working
    resolution): no portal within a metre without the swing, one at the opening with it."""
    from signloc.mapping.floorplan import extract_floor

    rgb, doors, ppm = region
    door = doors[13]

    def nearest(swings: bool) -> float:
        g = extract_floor(rgb, {"px_per_m": ppm, "door_swings": swings}).graph
        xy = np.array([g.node(n)["pos"][:2] for n in g.nodes("portal")]) * (ppm, -ppm)
        return float(np.hypot(*(xy - door).T).min() / ppm)

    assert nearest(False) > 1.0
    assert nearest(True) < 0.5


def test_no_swing_in_the_stair_and_lift_core(shared_data, truth):
    """The f23c stair core west of its fire door: three lift shafts, two flights with
    their arrows and landings (x 3560–4400, y 3560–4660 of the full image)."""
    from signloc.mapping.floorplan import walls as W
    from signloc.mapping.floorplan.params import FloorplanParams
    from signloc.mapping.floorplan.preprocess import load_rgb

    ppm = truth["px_per_m"]
    rgb = load_rgb(shared_data / "floorplans" / truth["image"])[3560:4660, 3560:4400]
    p = FloorplanParams.from_dict({"px_per_m": ppm})
    r = W.working_raster(np.ascontiguousarray(rgb), ppm, p)
    lines, _ = W.ink_walls(r, None, p, [])
    assert lines.sum() > 0.05 * lines.size  # the core is drawn
    assert find_door_swings(lines, r.px_per_m) == []
