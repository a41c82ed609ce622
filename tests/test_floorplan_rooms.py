"""Rooms of venue maps (issue 9): split at the doors of walls and thin or faint partitions,
not at the blur of their fill; voids and window niches are no rooms; a door between two
rooms is a portal. Real cases: TUM room-finder maps (../shared/data/floorplans)."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from signloc.mapping.floorplan import preprocess as pre
from signloc.mapping.floorplan import walls as W
from signloc.mapping.floorplan.params import FloorplanParams
from signloc.mapping.floorplan.pipeline import extract_floor, find_areas

YELLOW, GREY, WALL = (250, 240, 80), (200, 200, 200), (40, 40, 40)


def _venue_plan(partition: tuple[int, int, int] = WALL) -> np.ndarray:
    """A corridor (yellow) under two grey rooms split by a 1-px partition with a door
    (20 px/m: the plan is 20 m × 12 m); each room has a door onto the corridor."""
    img = np.full((240, 400, 3), 255, np.uint8)
    img[20:220, 20:380] = WALL
    img[26:150, 26:374] = GREY
    img[156:214, 26:374] = YELLOW
    img[150:156, 80:98] = YELLOW  # room doors onto the corridor (0.9 m)
    img[150:156, 300:318] = YELLOW
    img[26:150, 200] = partition
    img[80:98, 200] = GREY  # the door between the two rooms
    return img


def _areas(img: np.ndarray, ppm: float = 20.0):
    p = FloorplanParams.from_dict({"px_per_m": ppm})
    r = W.working_raster(img, ppm, p)
    walk = W.walkable_colour(r, p)
    lines, walls = W.ink_walls(r, walk.mask, p)
    return find_areas(r, walk.mask, lines, walls, p).seg


@pytest.mark.parametrize("partition", [WALL, (150, 150, 150)], ids=["dark", "faint"])
def test_rooms_split_at_a_door_in_a_thin_partition(partition):
    seg = _areas(_venue_plan(partition))
    rooms = [a for a in seg.areas.values() if not a.traversable]
    assert len(rooms) == 2, [(a.polygon.bounds, a.area_px / 400) for a in rooms]
    left, right = sorted(rooms, key=lambda a: a.polygon.centroid.x)
    assert left.polygon.bounds[2] <= 202 and right.polygon.bounds[0] >= 198
    assert min(a.area_px for a in rooms) / 400 > 15  # each about 8.7 m × 6.2 m


def test_door_between_two_rooms_is_a_portal():
    g = extract_floor(_venue_plan(), {"px_per_m": 20.0}).graph
    between = [n for n in g.nodes("portal") if g.node(n).get("between") == "rooms"]
    assert len(between) == 1
    x, y = g.node(between[0])["pos"][:2]
    assert abs(x - 10.0) < 0.5 and abs(-y - 4.45) < 0.7


def test_blurred_fill_stays_one_room_and_faint_strokes_follow_contrast():
    img = _venue_plan()
    img[26:150, 120:122] = (188, 188, 188)  # blur of the fill: a few levels darker
    seg = _areas(img)
    assert sum(1 for a in seg.areas.values() if not a.traversable) == 2
    faint = pre.faint_strokes(img, 20.0)
    assert not faint[26:150, 120:122].any() and not faint[60, 60]


def _gt_areas(shared_data, plan: str):
    path = shared_data / "floorplans" / "navigatum_roomfinder" / f"{plan}.png"
    gt = json.loads(path.with_name(f"{plan}.gt.json").read_text())
    ppm = float(gt["scale_px_per_m"])
    seg = _areas(pre.load_rgb(path), ppm)
    rooms = [n for n in gt["nodes"] if n["kind"] == "room"]
    at = [int(seg.labels[int(round(n["y"])), int(round(n["x"]))]) for n in rooms]
    return seg, rooms, at


@pytest.mark.parametrize("plan,alone_min", [("rf228_zentralgebaeude7_EG", 0.75),
                                            ("rf211_zentralgebaeude2_UG", 0.75),
                                            ("rf183_parkring35-39_3OG", 0.72)])
def test_real_rooms_have_areas_of_their_own(shared_data, plan, alone_min):
    """Zentralgebäude 7: rooms joined by doors in 1-px partitions were one area (16 rooms
    in 6); Zentralgebäude 2: 1.2 m stores whose blurred fill fell apart were lost (12);
    Parkring: rooms split only by grey partitions lighter than the ink threshold (short
    partitions at an angle still read as door symbols). Now
    most ground-truth rooms lie in a room area of their own."""
    seg, rooms, at = _gt_areas(shared_data, plan)
    per = Counter(at)
    alone = [a for a in at if a and not seg.areas[a].traversable and per[a] == 1]
    assert len(alone) >= alone_min * len(rooms), (len(alone), len(rooms))


def test_real_rooms_split_at_their_partition_doors(shared_data):
    """The offices of Zentralgebäude 7's east wing, joined in pairs through doors in
    thin partitions (0768/0774, 0769/0775), are separate areas."""
    _, rooms, at = _gt_areas(shared_data, "rf228_zentralgebaeude7_EG")
    area = {n["name"]: a for n, a in zip(rooms, at, strict=True)}
    for a, b in (("0768", "0774"), ("0769", "0775")):
        assert area[a] and area[b] and area[a] != area[b], (a, b, area[a], area[b])


def test_voids_and_window_niches_are_no_rooms(shared_data):
    """Zentralgebäude 7's façade has deep window niches and its courtyard is drawn in thin
    lines on the paper: split off by the door seal, some read as rooms that hold no
    ground-truth space. Areas open onto a void for most of their outline are dropped."""
    seg, _, _ = _gt_areas(shared_data, "rf228_zentralgebaeude7_EG")
    path = shared_data / "floorplans" / "navigatum_roomfinder" / "rf228_zentralgebaeude7_EG.gt.json"
    pts = [(n["x"], n["y"]) for n in json.loads(path.read_text())["nodes"]]
    held = {int(seg.labels[int(round(y)), int(round(x))]) for x, y in pts}
    rooms = [i for i, a in seg.areas.items() if not a.traversable]
    empty = [i for i in rooms if i not in held]
    assert len(empty) <= 12, (len(empty), len(rooms))  # 16 without the void rule


def test_label_frame_inside_a_room_does_not_split_it():
    """A drawn label frame (a box of wall-thick strokes amid a room) encloses part of the
    room: it is the same room, not one of its own. (A frame within a door's width of a
    wall still splits the passage beside it off: not handled.)"""
    img = _venue_plan()
    img[62:68, 70:150] = WALL  # 4 m × 2 m, 1.8 m off the walls
    img[102:108, 70:150] = WALL
    img[62:108, 70:76] = WALL
    img[62:108, 144:150] = WALL
    seg = _areas(img)
    rooms = [a for a in seg.areas.values() if not a.traversable]
    assert len(rooms) == 2, [(a.polygon.bounds, a.area_px / 400) for a in rooms]


def test_two_room_doors_by_one_wall_corner_are_two_portals(shared_data):
    """Heidelberg (filled) paints door openings in the corridor colour; room 103-s has a
    door to 102-s and one to 104-s either side of one wall corner, and the margins around
    the paint joined them into one gap touching three rooms, so neither door was made."""
    d = shared_data / "floorplans" / "indoorgml_heidelberg_osm"
    gt = json.loads((d / "heidelberg_L1.gt.json").read_text())
    want = [(n["x"], n["y"]) for n in gt["nodes"] if n["id"] in ("node-6925", "node-6816")]
    g = extract_floor(d / "heidelberg_L1_filled.png", {"px_per_m": 20.0}).graph
    doors = np.array([g.node(n)["pos"][:2] for n in g.nodes("portal")
                      if g.node(n).get("between") == "rooms"]) * (20.0, -20.0)
    for x, y in want:
        assert np.hypot(doors[:, 0] - x, doors[:, 1] - y).min() <= 20.0, (x, y)


def _room_at(seg, x: float, y: float) -> bool:
    i = int(seg.labels[int(round(y)), int(round(x))])
    return bool(i) and not seg.areas[i].traversable


@pytest.mark.parametrize("plan,outside", [
    # the paper (RGB 245) around Zentralgebäude 2 and the street strip by Arcisstraße
    ("rf211_zentralgebaeude2_UG", [(137, 276), (681, 289)]),
    # the lawn (179, 201, 141) of a courtyard and around Physik I, the square (255, 255, 205)
    ("rf175_physik1_garching_EG", [(616, 208), (370, 362), (255, 445), (580, 480)])])
def test_ground_around_the_building_is_no_room(shared_data, plan, outside):
    """Room-finder maps paint the ground the building stands on (paper, lawns, squares)
    in light fills of their own; counted among the room fills they made rooms of up to
    2600 m² (13 of rf175's 28 false rooms). A fill colour whose pixels lie mostly in
    pieces reaching the image's margin is ground, a courtyard in it too."""
    path = shared_data / "floorplans" / "navigatum_roomfinder" / f"{plan}.png"
    ppm = float(json.loads(path.with_name(f"{plan}.gt.json").read_text())["scale_px_per_m"])
    seg = _areas(pre.load_rgb(path), ppm)
    assert not [xy for xy in outside if _room_at(seg, *xy)]
    _, rooms, at = _gt_areas(shared_data, plan)  # the rooms stay
    assert sum(1 for a in at if a and not seg.areas[a].traversable) >= 0.8 * len(rooms)


def test_ground_colours_are_told_from_room_fills(shared_data):
    from signloc.mapping.floorplan.areas import ground_colours

    path = shared_data / "floorplans" / "navigatum_roomfinder" / "rf175_physik1_garching_EG.png"
    p = FloorplanParams.from_dict({"px_per_m": 7.2})
    r = W.working_raster(pre.load_rgb(path), 7.2, p)
    walk = W.walkable_colour(r, p)
    fills = pre.room_fill_colors(r.rgb, r.ink, walk.mask)
    ground = ground_colours(r.rgb, walk.mask, fills, 8.0, 5.4)
    named = {tuple(int(v) for v in c): g for c, g in zip(fills, ground, strict=True)}
    assert named[(179, 201, 141)] and named[(255, 255, 205)]  # lawn, square
    assert not named[(222, 222, 222)]  # the rooms' grey


def test_frame_around_the_image_is_no_wall(shared_data):
    """Room-finder maps draw a 1 px frame around the image: as a wall it closed the
    building's outline at the image's edge, so the footprint was the whole image and
    nothing was outside (Parkring: 7 of 104 places fewer, all false, one room more
    found). The outline is found inside the frame."""
    _, rooms, at = _gt_areas(shared_data, "rf183_parkring35-39_3OG")
    path = shared_data / "floorplans" / "navigatum_roomfinder" / "rf183_parkring35-39_3OG.png"
    ppm = float(json.loads(path.with_name("rf183_parkring35-39_3OG.gt.json").read_text())[
        "scale_px_per_m"])
    seg = _areas(pre.load_rgb(path), ppm)
    assert seg.footprint.mean() < 0.6  # the whole image before
    for x, y in ((100, 100), (533, 400), (60, 500)):  # outside the building
        assert not seg.footprint[y, x]
    assert all(seg.footprint[int(round(n["y"])), int(round(n["x"]))] for n in rooms)


def test_frame_band_measures_a_drawn_frame():
    from signloc.mapping.floorplan.areas import frame_band

    ink = np.zeros((100, 120), bool)
    assert frame_band(ink) == (0, 0, 0, 0)
    ink[:, 0] = True  # an outer wall along one edge of a cropped plan is no frame
    assert frame_band(ink) == (0, 0, 0, 0)
    ink[0], ink[-2:] = True, True  # nor are three sides
    assert frame_band(ink) == (0, 0, 0, 0)
    ink[:, -1] = True
    assert frame_band(ink) == (1, 2, 1, 1)


def test_lecture_hall_seating_does_not_split_the_hall(shared_data):
    """Physik I's Hörsaal 2 and 3 draw their rows of seats as free-standing arcs; they
    split each hall into three or four areas (Hörsaal 3's ground-truth point lay in
    none of them). Strokes that touch neither a wall nor the corridor part no rooms."""
    seg, rooms, at = _gt_areas(shared_data, "rf175_physik1_garching_EG")
    size = {n["name"]: seg.areas[a].area_px / 7.2 ** 2 if a else 0.0
            for n, a in zip(rooms, at, strict=True)}
    assert size["2502"] >= 60 and size["2503"] >= 25, size  # 38 and 0 before
