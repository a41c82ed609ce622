"""Arrow glyphs, direction distributions, line cleaning and association (no OCR)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from signloc_plugins.parsers.offline.arrows import angle_distribution, find_arrows

from signloc.directions import PLANAR
from signloc.sim.render_signs import arrow_polygon, direction_image_angle, draw_chevron, draw_icon
from signloc.types import TextBox


def _panel(draw, size=(200, 160), bg=(110, 50, 10), fg=(255, 255, 255)):
    img = np.empty((size[1], size[0], 3), np.uint8)
    img[:] = bg
    draw(img, fg, bg)
    return img


@pytest.mark.parametrize("direction", PLANAR)
@pytest.mark.parametrize("style", ["standard", "bold", "slim"])
def test_arrow_direction_each_of_eight(direction, style):
    import cv2

    def draw(img, fg, bg):
        pts = arrow_polygon((100, 80), 70, direction_image_angle(direction), style)
        cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], fg, cv2.LINE_AA, shift=4)

    arrows = find_arrows(_panel(draw), min_size=20, max_size=150)
    assert len(arrows) == 1
    assert arrows[0].direction == direction
    dist = arrows[0].distribution()
    assert max(dist, key=dist.get) == direction
    assert math.isclose(sum(dist.values()), 1.0, abs_tol=1e-3)


@pytest.mark.parametrize("icon", ["stairs", "lift", "info"])
def test_icons_and_shapes_are_not_arrows(icon):
    import cv2

    def draw(img, fg, bg):
        draw_icon(img, icon, (60, 40, 130, 110), fg, bg)
        cv2.rectangle(img, (150, 20), (185, 60), fg, -1)  # a filled square
        cv2.fillPoly(img, [np.array([(150, 140), (190, 140), (170, 100)], np.int32)], fg)  # a triangle

    assert find_arrows(_panel(draw), min_size=20, max_size=150) == []


def test_distribution_spreads_between_directions():
    on_bin = angle_distribution(0.0, 1.0)
    assert max(on_bin.values()) > 0.9
    between = angle_distribution(math.radians(22.5), 1.0)
    assert set(between) >= {"STRAIGHT", "STRAIGHT-LEFT"}
    assert abs(between["STRAIGHT"] - between["STRAIGHT-LEFT"]) < 0.05
    unsure = angle_distribution(0.0, 0.2)
    assert unsure["STRAIGHT"] < on_bin["STRAIGHT"] and len(unsure) >= 3


def test_clean_line_vertical_words():
    from signloc_plugins.parsers.offline import clean_line

    assert clean_line("Central Library  Up") == ("Central Library", "UP")
    assert clean_line("Downstairs Stair 5") == ("Stair 5", "DOWN")
    assert clean_line("← COM 3 →") == ("COM 3", None)
    # accented and non-Latin letters at either end are letters, not symbols (real_001: "église")
    assert clean_line("église 5' Elo") == ("église 5' Elo", None)
    assert clean_line("→ École ←") == ("École", None)
    assert clean_line("Ärztehaus  Up") == ("Ärztehaus", "UP")
    assert clean_line("• 서울 —") == ("서울", None)
    assert clean_line("Pick-up Point") == ("Pick-up Point", None)
    assert clean_line("Downstairs") == ("", "DOWN")
    assert clean_line("Room B1-02D0WN") == ("Room B1-02", "DOWN")


def _box(x0, y0, x1, y1, text):
    return TextBox(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32), text, 0.99)


def test_parser_associates_rows_groups_and_plaques():
    """Synthetic text boxes over a drawn panel: one arrow per row, then a shared arrow."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.empty((300, 400, 3), np.uint8)
    img[:] = (110, 50, 10)
    fg = (255, 255, 255)
    for angle, cy in ((math.pi, 40), (0.0, 100)):  # LEFT on row 1, RIGHT on row 2
        pts = arrow_polygon((40, cy), 44, angle, "standard")  # image angles
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fg)
    pts = arrow_polygon((40, 220), 60, math.pi / 2, "bold")  # shared by rows 3 and 4: STRAIGHT
    cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fg)
    cv2.line(img, (10, 160), (390, 160), fg, 3)  # divider
    texts = [_box(90, 28, 300, 52, "Central Library"), _box(90, 88, 260, 112, "COM 3"),
             _box(90, 185, 300, 209, "Seminar Room 13"), _box(90, 232, 300, 256, "Stair 5 Up")]
    for t in texts:  # some ink inside each text box, like letters
        x0, y0, x1, y1 = (int(v) for v in t.bbox)
        cv2.putText(img, t.text, (x0, y1 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6, fg, 2)
    parser = OfflineParser(label_threshold=0)
    cues = {c.label: c for c in parser.parse(img, texts, {})}
    top = {k: max(c.directions, key=c.directions.get) for k, c in cues.items()}
    assert top == {"Central Library": "LEFT", "COM 3": "RIGHT", "Seminar Room 13": "STRAIGHT", "Stair 5": "UP"}
    plaque = np.empty((80, 300, 3), np.uint8)
    plaque[:] = (245, 245, 245)
    cv2.putText(plaque, "Central Library", (20, 50), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2)
    (c,) = parser.parse(plaque, [_box(15, 25, 240, 58, "Central Library")], {})
    assert max(c.directions, key=c.directions.get) == "LOCATIONAL"


def test_parser_filters_lines_by_labels():
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((80, 300, 3), 240, np.uint8)
    texts = [_box(15, 10, 200, 35, "Central Library"), _box(15, 45, 200, 70, "NO SMOKING")]
    cues = OfflineParser().parse(img, texts, {"labels": ["Central Library", "COM 3"]})
    assert [c.label for c in cues] == ["Central Library"]


def test_rows_of_one_label_are_joined_and_stacked_rows_are_not():
    """A label on two rows becomes one cue; two labels stacked stay two; boxes the OCR
    split along one slanted row are one line."""
    from signloc_plugins.parsers.offline import OfflineParser, build_lines

    labels = {"labels": ["Theatre du Palais-Royal", "Palais", "COM 3", "Stair 5", "Seminar Room 13"]}
    img = np.full((200, 400, 3), (110, 50, 10), np.uint8)
    texts = [_box(90, 20, 220, 50, "Theatre"), _box(90, 55, 330, 85, "du PALAIS-ROYAL"),
             _box(90, 120, 200, 150, "COM 3"), _box(90, 155, 220, 185, "Stair 5")]
    cues = OfflineParser().parse(img, texts, labels)
    assert sorted(c.label for c in cues) == ["COM 3", "Stair 5", "Theatre du PALAIS-ROYAL"]
    assert all(c.directions == cues[0].directions for c in cues)  # a plaque: LOCATIONAL
    slanted = [TextBox(np.array([[10, 40], [200, 30], [200, 60], [10, 70]], np.float32), "Seminar Room", 0.9),
               TextBox(np.array([[195, 30], [260, 27], [260, 57], [195, 60]], np.float32), "13 Up", 0.9),
               TextBox(np.array([[10, 80], [200, 70], [200, 100], [10, 110]], np.float32), "COM 3", 0.9)]
    assert [raw for raw, _, _ in build_lines(slanted)] == ["Seminar Room 13 Up", "COM 3"]


def _top(cues):
    return {c.label: max(c.directions, key=c.directions.get) for c in cues}


def test_arrow_read_by_the_ocr_as_a_character():
    """No arrow glyph to see (the OCR box covers it): "‹ Hall A" and a lone "→" box still
    give directions; a chevron header serves the lines below it."""
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((200, 400, 3), (110, 50, 10), np.uint8)
    texts = [_box(20, 20, 200, 50, "‹ Hall A"), _box(20, 120, 200, 150, "Gourmet Street"),
             _box(210, 120, 250, 150, "→")]
    top = _top(OfflineParser(label_threshold=0).parse(img, texts, {}))
    assert top == {"Hall A": "LEFT", "Gourmet Street": "RIGHT"}


def test_you_are_in_zone_is_locational_on_a_sign_with_arrows():
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((200, 400, 3), (110, 50, 10), np.uint8)
    pts = arrow_polygon((40, 40), 44, math.pi, "standard")
    cv2.fillPoly(img, [np.round(pts).astype(np.int32)], (255, 255, 255))
    texts = [_box(90, 28, 300, 52, "Central Library"), _box(90, 130, 330, 154, "You are in ZONE F"),
             _box(90, 165, 330, 189, "You are here")]
    for t in texts:
        x0, y0, x1, y1 = (int(v) for v in t.bbox)
        cv2.putText(img, t.text, (x0, y1 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    cues = OfflineParser(label_threshold=0).parse(img, texts, {})
    assert _top(cues) == {"Central Library": "LEFT", "ZONE F": "LOCATIONAL"}


def test_without_a_map_notices_numbers_and_translations_are_not_cues():
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((300, 400, 3), 240, np.uint8)
    texts = [_box(15, 10, 250, 35, "Grand Ballroom"), _box(15, 60, 250, 85, "展览馆A/展示ホールA"),
             _box(15, 110, 250, 135, "30% 0FF"), _box(15, 160, 250, 185, "SEASON OFF"),
             _box(15, 210, 100, 235, "1F"), _box(15, 260, 250, 285, "Twinned with")]
    assert _top(OfflineParser(label_threshold=0).parse(img, texts, {})) == {"Grand Ballroom": "LOCATIONAL"}


def test_plaque_rows_are_one_name_and_a_distance_row_lends_its_arrow():
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    plaque = np.full((120, 300, 3), 240, np.uint8)
    texts = [_box(15, 20, 150, 50, "Grand"), _box(15, 50, 200, 80, "Ballroom")]
    assert _top(OfflineParser().parse(plaque, texts, {})) == {"Grand Ballroom": "LOCATIONAL"}
    road = np.full((200, 300, 3), (40, 120, 20), np.uint8)  # "Seoul" over "← 56Km"
    pts = arrow_polygon((60, 140), 60, math.pi, "standard")
    cv2.fillPoly(road, [np.round(pts).astype(np.int32)], (255, 255, 255))
    texts = [_box(110, 60, 220, 95, "Seoul"), _box(110, 122, 220, 157, "56Km")]
    for t in texts:
        x0, y0, x1, y1 = (int(v) for v in t.bbox)
        cv2.putText(road, t.text, (x0, y1 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
    assert _top(OfflineParser().parse(road, texts, {})) == {"Seoul": "LEFT"}


def test_finger_post_blade_points_by_its_shape():
    """A white blade with a pointed end and no arrow glyph: the point gives the direction;
    a rectangular plaque has none."""
    import cv2
    from signloc_plugins.parsers.offline.arrows import blade_direction, segment

    for pointing, want in (("left", math.pi), ("right", 0.0)):
        img = np.full((160, 420, 3), (200, 160, 90), np.uint8)  # sky
        body = [(60, 50), (360, 50), (360, 110), (60, 110)]
        tip = [(30, 80)] if pointing == "left" else [(390, 80)]
        poly = ([tip[0]] + body) if pointing == "left" else body[:2] + tip + body[2:]
        cv2.fillPoly(img, [np.array(poly, np.int32)], (245, 245, 245))
        cv2.putText(img, "BORDEAUX", (110, 93), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (40, 40, 40), 2)
        box = (105, 65, 300, 97)
        seg = segment(img, [_box(*box, "BORDEAUX")])
        found = blade_direction(img, seg, box, 32.0)
        assert found is not None and abs(found[0] - want) < 1e-6, (pointing, found)
    img = np.full((160, 420, 3), (200, 160, 90), np.uint8)
    cv2.rectangle(img, (60, 50), (360, 110), (245, 245, 245), -1)
    cv2.putText(img, "BORDEAUX", (110, 93), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (40, 40, 40), 2)
    seg = segment(img, [_box(105, 65, 300, 97, "BORDEAUX")])
    assert blade_direction(img, seg, (105, 65, 300, 97), 32.0) is None


@pytest.mark.parametrize("angle, want", [(math.pi, "LEFT"), (0.0, "RIGHT"), (math.pi / 2, "STRAIGHT")])
def test_chevrons_are_arrows(angle, want):
    """A chevron ("‹", "›", "^") drawn as two strokes: it points towards its apex."""
    import cv2

    img = np.full((200, 400, 3), (40, 40, 40), np.uint8)
    c = np.array([60.0, 100.0])
    u = np.array([math.cos(angle), -math.sin(angle)])  # image coordinates, y down
    v = np.array([-u[1], u[0]])
    apex = c + 18 * u
    for side in (1, -1):
        end = c - 18 * u + side * 24 * v
        cv2.line(img, tuple(int(p) for p in apex), tuple(int(p) for p in end), (255, 255, 255), 7)
    texts = [_box(110, 85, 330, 115, "Starfield Library")]
    cv2.putText(img, "Starfield Library", (112, 110), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2)
    arrows = find_arrows(img, texts)
    assert [a.direction for a in arrows] == [want]
    assert find_arrows(img, texts, chevrons=False) == []


@pytest.mark.parametrize("angle, want", [(math.pi, "LEFT"), (math.pi / 2, "STRAIGHT"), (-math.pi / 4, "BACK-RIGHT")])
def test_circled_arrow_cut_out_of_a_disk(angle, want):
    """White arrow inside a dark disk on a light panel (the arrow is panel-coloured: a hole
    in the disk) gives the arrow's direction; an empty ring gives none."""
    import cv2

    img = np.full((200, 400, 3), (235, 235, 235), np.uint8)
    cv2.circle(img, (60, 100), 34, (30, 30, 30), -1)
    pts = arrow_polygon((60, 100), 44, angle, "standard")
    cv2.fillPoly(img, [np.round(pts).astype(np.int32)], (235, 235, 235))
    texts = [_box(110, 85, 330, 115, "Central Library")]
    cv2.putText(img, "Central Library", (112, 110), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (30, 30, 30), 2)
    assert [a.direction for a in find_arrows(img, texts)] == [want]
    ring = np.full((200, 400, 3), (235, 235, 235), np.uint8)
    cv2.circle(ring, (60, 100), 34, (30, 30, 30), 6)
    cv2.putText(ring, "Central Library", (112, 110), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (30, 30, 30), 2)
    assert find_arrows(ring, texts) == []


def _text_panel(size, bg, fg, texts):
    import cv2

    img = np.empty((size[1], size[0], 3), np.uint8)
    img[:] = bg
    for t in texts:
        x0, y0, x1, y1 = (int(v) for v in t.bbox)
        cv2.putText(img, t.text, (x0, y1 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.8, fg, 2)
    return img


def test_an_arrow_on_another_surface_is_not_the_lines():
    """A white-on-green pylon header beside a grey building whose frame holds an
    arrow-like glyph (real_014: PARKRING took a LEFT from the canopy): the arrow is not on
    the line's panel, so the header is a plaque (LOCATIONAL). The same arrow drawn on the
    green panel is the line's."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    texts = [_box(20, 40, 200, 75, "PARKRING")]
    for on_panel, want in ((False, "LOCATIONAL"), (True, "LEFT")):
        img = _text_panel((400, 120), (40, 170, 30), (255, 255, 255), texts)
        if not on_panel:
            img[:, 250:] = (120, 120, 120)  # the building beside the pylon
        pts = arrow_polygon((310, 58), 50, math.pi, "standard")
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], (255, 255, 255))
        assert _top(OfflineParser(label_threshold=0).parse(img, texts, {})) == {"PARKRING": want}


def test_glare_is_not_an_arrow():
    """A soft bright blob of arrow shape (glare on a glossy panel, real_004) is no arrow;
    the same shape printed crisply is."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    texts = [_box(120, 40, 330, 75, "Information")]
    for blurred, want in ((True, "LOCATIONAL"), (False, "LEFT")):
        img = _text_panel((400, 120), (60, 20, 20), (255, 255, 255), texts)
        blob = np.zeros_like(img)
        pts = arrow_polygon((60, 58), 60, math.pi, "standard")
        cv2.fillPoly(blob, [np.round(pts).astype(np.int32)], (255, 255, 255))
        if blurred:
            blob = cv2.GaussianBlur(blob, (0, 0), 4)  # still arrow-shaped once thresholded
            blob = np.clip(blob.astype(np.float32) * 1.5, 0, 255).astype(np.uint8)
        img = np.maximum(img, blob)
        assert _top(OfflineParser(label_threshold=0).parse(img, texts, {})) == {"Information": want}


def test_a_run_of_unlike_glyphs_is_unread_text():
    """Glyphs set side by side like letters that point different ways (text the OCR did
    not read, real_004) are not arrows; a row of like chevrons stays."""
    from signloc_plugins.parsers.offline.arrows import Arrow, drop_glyph_runs

    def arrow(x, angle):
        return Arrow((x, 10.0, x + 20.0, 32.0), (x + 10.0, 21.0), angle, angle - math.pi / 2, 0.6)

    unlike = [arrow(0, 0.0), arrow(24, math.pi / 2), arrow(48, math.pi / 4), arrow(150, math.pi)]
    assert [a.box[0] for a in drop_glyph_runs(unlike)] == [150]
    like = [arrow(0, math.pi), arrow(24, math.pi), arrow(48, math.pi)]
    assert len(drop_glyph_runs(like)) == 3


def test_a_code_beside_a_name_in_another_size_joins_it():
    """A small "Hall" set beside a big "C2" (real_006) is one name; a code on a row of
    its own is not joined to the name above it."""
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((200, 330, 3), 235, np.uint8)
    texts = [_box(172, 145, 212, 171, "Hall"), _box(197, 114, 280, 185, "C2")]
    assert _top(OfflineParser().parse(img, texts, {})) == {"Hall C2": "LOCATIONAL"}
    texts = [_box(20, 20, 200, 55, "Grand Ballroom"), _box(20, 120, 80, 155, "401")]
    assert "Grand Ballroom 401" not in _top(OfflineParser().parse(img, texts, {}))
    texts = [_box(172, 145, 232, 171, "Toilets"), _box(237, 114, 290, 185, "1F")]  # a floor mark
    assert _top(OfflineParser().parse(img, texts, {})) == {"Toilets": "LOCATIONAL"}


def test_the_bands_of_a_crest_are_not_an_arrow():
    """real_011: the bands of a town's crest stacked tightly above the name, one of them
    arrow-shaped, are a picture (the sign is a plaque); the same arrow alone is one."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    texts = [_box(120, 130, 330, 165, "EPPING")]
    for crest, want in ((True, "LOCATIONAL"), (False, "LEFT")):
        img = _text_panel((400, 180), (235, 235, 235), (20, 20, 20), texts)
        pts = arrow_polygon((200, 102), 50, math.pi, "standard")
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], (20, 20, 20))
        top, height = int(pts[:, 1].min()), int(np.ptp(pts[:, 1]))
        if crest:  # two bands of the arrow's height right above it
            for k in (1, 2):
                y = top - k * (height + 3)
                cv2.rectangle(img, (172, y), (228, y + height), (20, 20, 20), -1)
        assert _top(OfflineParser(label_threshold=0).parse(img, texts, {})) == {"EPPING": want}


def test_a_notice_goes_on_in_the_row_below():
    """"Twinned with" / "Eppingen, Germany" under a town's name: the second row is part of
    the notice, not a destination."""
    from signloc_plugins.parsers.offline import OfflineParser

    img = np.full((200, 330, 3), 235, np.uint8)
    texts = [_box(20, 10, 300, 60, "EPPING"), _box(50, 120, 260, 145, "Twinned with"),
             _box(20, 146, 300, 172, "Eppingen, Germany")]
    assert _top(OfflineParser().parse(img, texts, {})) == {"EPPING": "LOCATIONAL"}


def test_blade_tip_touching_clutter_still_points():
    """real_002: the last pixels of a small blade's tip run into something of the blade's
    colour off its middle line (a wire, a sign behind); the tip still counts as a point."""
    import cv2
    from signloc_plugins.parsers.offline.arrows import blade_direction, segment

    img = np.full((160, 420, 3), (200, 160, 90), np.uint8)  # sky
    cv2.fillPoly(img, [np.array([(60, 50), (360, 50), (390, 80), (360, 110), (60, 110)], np.int32)],
                 (245, 245, 245))
    cv2.line(img, (384, 80), (398, 50), (245, 245, 245), 2)  # a pale wire leaving the tip
    cv2.putText(img, "gare SNCF", (110, 93), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (40, 40, 40), 2)
    box = (105, 65, 300, 97)
    found = blade_direction(img, segment(img, [_box(*box, "gare SNCF")]), box, 32.0)
    assert found is not None and abs(found[0]) < 1e-6, found


def test_small_blade_with_an_ocr_box_taller_than_it():
    """A finger-post far away (blade 10 px high, a 6 px point): the OCR box reaches above
    and below the blade, and a square end drops to nothing between two columns; the blade
    still points, and a plaque of the same size still does not."""
    import cv2
    from signloc_plugins.parsers.offline.arrows import blade_direction, segment

    def small(poly):
        img = np.full((160, 480, 3), (200, 160, 90), np.uint8)  # sky, drawn at 4x then shrunk
        cv2.fillPoly(img, [np.array(poly, np.int32)], (245, 245, 245), cv2.LINE_AA)
        cv2.putText(img, "BORDEAUX", (110, 92), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (40, 40, 40), 2)
        return cv2.resize(img, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)

    box = (27.0, 14.5, 76.0, 26.0)  # taller than the 10 px blade (rows 15-25)
    for poly, want in (([(60, 60), (380, 60), (404, 80), (380, 100), (60, 100)], 0.0),
                       ([(36, 80), (60, 60), (380, 60), (380, 100), (60, 100)], math.pi),
                       ([(60, 60), (380, 60), (380, 100), (60, 100)], None)):
        img = small(poly)
        found = blade_direction(img, segment(img, [_box(*box, "BORDEAUX")]), box, 11.5)
        got = None if found is None else found[0]
        assert got == want, (poly, found)


def test_a_header_arrow_above_a_rule_serves_the_names_below():
    """A directory set as "header arrow, rule, names": each name takes the header over its
    section (also when the next section's rule is not seen: the arrow below a name is the
    next header, not its own); a name with an arrow in its row keeps its own."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    fg = (255, 255, 255)
    img = np.full((520, 420, 3), (110, 50, 10), np.uint8)
    for angle, cy in ((math.pi, 35), (0.0, 285)):  # LEFT header, RIGHT header
        fill = np.round(arrow_polygon((60, cy), 60, angle, "standard")).astype(np.int32)
        cv2.fillPoly(img, [fill], fg)
    cv2.line(img, (10, 75), (410, 75), fg, 3)  # the rule under the first header only
    pts = arrow_polygon((60, 470), 44, math.pi / 2, "standard")  # a row's own STRAIGHT arrow
    cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fg)
    rows = [("Radiology", 100), ("Outpatients", 150), ("Pharmacy", 200), ("Cafeteria", 340), ("Chapel", 390),
            ("Main Entrance", 455)]
    texts = [_box(120, y, 360, y + 30, t) for t, y in rows]
    for t in texts:
        x0, y0, x1, y1 = (int(v) for v in t.bbox)
        cv2.putText(img, t.text, (x0, y1 - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.8, fg, 2)
    top = _top(OfflineParser(label_threshold=0).parse(img, texts, {}))
    assert top == {"Radiology": "LEFT", "Outpatients": "LEFT", "Pharmacy": "LEFT", "Cafeteria": "RIGHT",
                   "Chapel": "RIGHT", "Main Entrance": "STRAIGHT"}


def test_blade_whose_ocr_box_reaches_into_its_point():
    """Rendered finger-posts at 1280x720 (6 of 70 blades read LOCATIONAL or wrong): the
    OCR box is taller than the blade and starts inside its point; the point still counts
    from where the blade's paint narrows, and a rectangular plaque under the same box has none."""
    import cv2
    from signloc_plugins.parsers.offline.arrows import blade_direction, segment

    for poly, want in (([(458, 209), (482, 188), (695, 188), (695, 230), (482, 230)], math.pi),
                       ([(300, 188), (513, 188), (537, 209), (513, 230), (300, 230)], 0.0),
                       ([(300, 188), (537, 188), (537, 230), (300, 230)], None)):
        img = np.full((420, 900, 3), (80, 85, 140), np.uint8)
        cv2.fillPoly(img, [np.array(poly, np.int32)], (215, 215, 215), cv2.LINE_AA)
        cv2.rectangle(img, (666, 72), (678, 419), (70, 70, 70), -1)  # the pole behind
        cv2.fillPoly(img, [np.array(poly, np.int32)], (215, 215, 215), cv2.LINE_AA)
        x0 = poly[0][0] + 15 if want == math.pi else poly[0][0] + 8
        cv2.putText(img, "Gare SNCF", (x0 + 8, 220), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (40, 40, 40), 2)
        box = (float(x0), 184.0, float(x0 + 227), 236.0)  # 52 px, the blade 42 px
        found = blade_direction(img, segment(img, [_box(*box, "Gare SNCF")]), box, 52.0)
        if want is None:
            assert found is None, found
        else:
            assert found is not None and abs(math.remainder(found[0] - want, 2 * math.pi)) < 1e-6, found


def test_a_vertical_rule_keeps_two_columns_apart():
    """A two-column sign ("← Gates A1-A10 | Baggage claim →", rendered): the OCR boxes of
    the two columns follow one another on the row, but the rule between them (slanted a
    little, as seen at an angle) makes them two destinations; a "|" set between words is
    no rule, and without one the boxes stay one line."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser, build_lines, ruled_apart

    fg = (255, 255, 255)
    texts = [_box(90, 40, 330, 80, "Gates A1-A10"), _box(380, 40, 600, 80, "Baggage claim")]

    def sign(rule):
        img = np.full((160, 720, 3), (110, 50, 10), np.uint8)
        for t in texts:
            x0, _, _, y1 = (int(v) for v in t.bbox)
            cv2.putText(img, t.text, (x0 + 4, y1 - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.9, fg, 2)
        if rule == "rule":
            cv2.line(img, (353, 10), (357, 150), fg, 3, cv2.LINE_AA)
        elif rule == "bar":
            cv2.line(img, (355, 47), (355, 73), fg, 3)
        for angle, cx in ((math.pi, 45), (0.0, 660)):
            cv2.fillPoly(img, [np.round(arrow_polygon((cx, 60), 60, angle, "standard")).astype(np.int32)], fg)
        return img

    def rows(img):
        return [raw for raw, _, _ in build_lines(texts, apart=lambda a, b: ruled_apart(img, a, b))]

    assert rows(sign("rule")) == ["Gates A1-A10", "Baggage claim"]
    assert rows(sign("bar")) == rows(sign(None)) == ["Gates A1-A10 Baggage claim"]
    top = _top(OfflineParser(label_threshold=0).parse(sign("rule"), texts, {}))
    assert top == {"Gates A1-A10": "LEFT", "Baggage claim": "RIGHT"}


def test_two_names_on_one_line_with_arrows_pointing_away_are_two_cues():
    """No rule between the columns: the line the boxes make has an arrow pointing away at
    each end, so it is two destinations; a name in two boxes with one arrow stays one."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    fg = (255, 255, 255)

    def sign(texts, arrows):
        img = np.full((160, 720, 3), (110, 50, 10), np.uint8)
        for t in texts:
            x0, _, _, y1 = (int(v) for v in t.bbox)
            cv2.putText(img, t.text, (x0 + 4, y1 - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.9, fg, 2)
        for angle, cx in arrows:
            cv2.fillPoly(img, [np.round(arrow_polygon((cx, 60), 60, angle, "standard")).astype(np.int32)], fg)
        return img

    two = [_box(90, 40, 330, 80, "Gates A1-A10"), _box(380, 40, 600, 80, "Baggage claim")]
    parser = OfflineParser(label_threshold=0)
    assert _top(parser.parse(sign(two, ((math.pi, 45), (0.0, 660))), two, {})) == {
        "Gates A1-A10": "LEFT", "Baggage claim": "RIGHT"}
    one = [_box(90, 40, 300, 80, "Accident and"), _box(330, 40, 520, 80, "Emergency")]
    assert _top(parser.parse(sign(one, ((0.0, 580),)), one, {})) == {"Accident and Emergency": "RIGHT"}


def test_hiking_blade_with_several_destinations_and_times():
    """A hiking finger-post blade (rendered, Swiss style) holds three destinations, each
    with its walking time ("1 h 30" too): the blade's point serves every row, the times
    are cut from the labels; the same rows on a rectangular panel stay a plaque's."""
    import cv2
    from signloc_plugins.parsers.offline import OfflineParser

    rows = [("Lac Blanc 1 h 30", 30), ("Refuge 45 min", 68), ("Chamonix 3 h", 106)]
    texts = [_box(40, y, 330, y + 32, t) for t, y in rows]

    def blade(poly):
        img = np.full((200, 520, 3), (200, 160, 90), np.uint8)  # sky
        cv2.fillPoly(img, [np.array(poly, np.int32)], (20, 200, 250), cv2.LINE_AA)
        for t in texts:
            x0, _, _, y1 = (int(v) for v in t.bbox)
            cv2.putText(img, t.text, (x0 + 4, y1 - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2)
        return img

    parser = OfflineParser(label_threshold=0)
    pointed = blade([(20, 20), (412, 20), (460, 84), (412, 148), (20, 148)])  # a right-angled tip
    assert _top(parser.parse(pointed, texts, {})) == {"Lac Blanc": "RIGHT", "Refuge": "RIGHT", "Chamonix": "RIGHT"}
    square = blade([(20, 20), (460, 20), (460, 148), (20, 148)])
    assert set(_top(parser.parse(square, texts, {})).values()) == {"LOCATIONAL"}


@pytest.mark.parametrize("direction", ["LEFT", "RIGHT", "STRAIGHT"])
@pytest.mark.parametrize("height", [40, 64])
def test_thin_chevrons_are_arrows(direction, height):
    """Angle brackets ("‹", "›") as thin as a mall sign's (2.5-3 times as high as deep,
    which the chevron test refused): found, the right way, with the arrow classifier on."""
    for depth in (0.33, 0.45):
        img = _panel(lambda im, fg, bg, d=depth: draw_chevron(im, (100, 80), height, direction, fg, depth=d,
                                                               stroke=0.12), bg=(25, 25, 25), fg=(20, 200, 250))
        arrows = find_arrows(img, [_box(10, 140, 190, 158, "Cinema")], min_size=10, max_size=150)
        assert [a.direction for a in arrows] == [direction], (depth, [(a.direction, a.confidence) for a in arrows])


def _column_sign(own_arrow=False, rule=False):
    """A ROUTE 7 style panel (drawn, OCR boxes given): "‹" alone at the top left over
    "Food Court"; "›" at the right end of Food Court's row, over "Cinema", "Car Park",
    "Toilets" set flush right; Toilets 4.8 line heights below "›"."""
    import cv2

    fg = (20, 200, 250)
    img = np.full((360, 620, 3), (25, 25, 25), np.uint8)
    draw_chevron(img, (45, 60), 46, "LEFT", fg, depth=0.35, stroke=0.12)
    draw_chevron(img, (580, 118), 46, "RIGHT", fg, depth=0.35, stroke=0.12)
    rows = [("Food Court", 30, 100), ("Cinema", None, 165), ("Car Park", None, 225), ("Toilets", None, 285)]
    texts = []
    for text, x0, y0 in rows:
        (w, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.9, 2)
        x0 = 596 - w if x0 is None else x0
        cv2.putText(img, text, (x0, y0 + 25), cv2.FONT_HERSHEY_SIMPLEX, 0.9, fg, 2)
        texts.append(_box(x0 - 2, y0 - 2, x0 + w + 2, y0 + 30, text))
    if own_arrow:  # Car Park's own arrow, in its row
        x0 = int(texts[2].bbox[0])
        pts = arrow_polygon((x0 - 30, 237), 40, math.pi, "standard")
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fg)
    if rule:  # a rule between "›" and the names below it
        cv2.line(img, (10, 150), (610, 150), fg, 3)
    return img, texts


def test_column_arrows_serve_the_names_listed_below_them():
    """An arrow alone on its row serves the names below it on its side, down the list
    (beyond max_arrow_gap from the arrow, each name close to the one above); a "›" at the
    far end of a name's row is the other column's arrow, not that name's."""
    from signloc_plugins.parsers.offline import OfflineParser

    img, texts = _column_sign()
    assert _top(OfflineParser(label_threshold=0).parse(img, texts, {})) == {
        "Food Court": "LEFT", "Cinema": "RIGHT", "Car Park": "RIGHT", "Toilets": "RIGHT"}


def test_column_arrows_stop_at_an_arrow_of_its_own_and_at_a_rule():
    """A name with an arrow in its row keeps it and ends the column above it; no column
    arrow reaches across a rule."""
    from signloc_plugins.parsers.offline import OfflineParser

    img, texts = _column_sign(own_arrow=True)
    top = _top(OfflineParser(label_threshold=0).parse(img, texts, {}))
    assert top["Food Court"] == "LEFT" and top["Cinema"] == "RIGHT" and top["Car Park"] == "LEFT", top
    # Toilets, below Car Park, is out of the "›" column too: it takes the nearest arrow,
    # Car Park's own "←" one row up (`_associate`)
    assert top["Toilets"] == "LEFT", top
    img, texts = _column_sign(rule=True)
    top = _top(OfflineParser(label_threshold=0).parse(img, texts, {}))
    assert top["Food Court"] == "LEFT" and not {"Cinema", "Car Park", "Toilets"} & set(top), top


def test_chevron_confidence_follows_its_gates():
    """Each term of a chevron's confidence runs from 1 (a perfect fit) to 0 at the gate its
    shape test lets through, never below: a chevron just inside the symmetry gate (0.15 of
    its spread) is not scored as if it broke it."""
    from signloc_plugins.parsers.offline.arrows import _fit, analyze_chevron

    from signloc.sim.render_signs import draw_chevron

    assert _fit(0.0, 0.15) == 1.0 and _fit(0.15, 0.15) == 0.0 and _fit(0.2, 0.15) == 0.0
    assert _fit(0.075, 0.15) == pytest.approx(0.5) and _fit(1.0, 0.0) == 0.0
    img = np.zeros((120, 120, 3), np.uint8)
    draw_chevron(img, (60, 60), 70, "RIGHT", (255, 255, 255), depth=0.4, stroke=0.12)
    ys, xs = np.nonzero(img[:, :, 0] > 128)
    angle, conf = analyze_chevron(xs, ys)
    assert abs(angle) < 0.05 and conf == pytest.approx(0.85)
