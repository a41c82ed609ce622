"""The sign panel behind a text line (`signloc.signs.panels`), the one colour
rule it shares with the text-cluster detector, and the detector's joins at scale."""

from __future__ import annotations

import numpy as np
import pytest

from signloc.config import load_config
from signloc.types import SignRegion, TextBox


def _line(x0, y0, x1, y1, text, score=0.95):
    return TextBox(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32), text, score)


def test_the_detectors_colour_rule_is_the_panel_reads():
    """One rule: the detector's `color_tol` / `max_color_dist` decide what its own panels
    and the panel behind a line are; with no tolerance at all there is no panel."""
    import cv2
    from signloc_plugins.detectors.text_cluster import TextClusterDetector

    from signloc.signs.panels import ColourRule

    img = np.full((300, 400, 3), (200, 210, 205), np.uint8)
    cv2.rectangle(img, (50, 40), (330, 220), (40, 30, 30), -1)
    cv2.putText(img, "BIEN", (100, 170), cv2.FONT_HERSHEY_DUPLEX, 2.0, (240, 240, 240), 3)
    line, whole = (95, 120, 260, 175), (0, 0, 400, 300)
    default = TextClusterDetector()
    assert default.colours == ColourRule()
    p = default.panel_around(img, line, 50.0, whole)
    assert p is not None and abs(p.box[0] - 50) <= 2 and abs(p.box[2] - 331) <= 2, p
    assert TextClusterDetector(color_tol=0.0).panel_around(img, line, 50.0, whole) is None
    assert TextClusterDetector(max_color_dist=0.0).panel_around(img, line, 50.0, whole) is None


def test_the_pipeline_hands_the_detectors_panel_rule_to_the_second_read():
    """A user's ``[sign_detector] color_tol`` reaches the spotter's second read: the
    pipeline passes the configured detector's `panel_around` to ``refine``; a spotter whose
    ``refine`` takes no ``panels`` is called as before."""
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("sign_detector.color_tol", 0.25)
    pipe = SignPipeline(cfg, None)
    spotter = pipe.plugin("text_spotter")
    seen: list = []

    def refine(image, texts, panels=None):
        seen.append(panels)
        return texts

    spotter.spot = lambda image: [_line(10, 10, 90, 30, "Library")]
    spotter.refine = refine
    pipe.process_array(np.full((120, 160, 3), 200, np.uint8))
    assert len(seen) == 1 and seen[0].__self__ is pipe.plugin("sign_detector")
    assert seen[0].__self__.colours.tol == 0.25

    def old_refine(image, texts):
        seen.append("old")
        return texts

    spotter.refine = old_refine
    pipe.process_array(np.full((120, 160, 3), 200, np.uint8))
    assert seen[-1] == "old"


def _directory_ink(rows: int, per_row: int, glyph_h: int, pitch: int) -> np.ndarray:
    """Ink of a wall directory: `rows` rows of `per_row` glyph blobs each."""
    ink = np.zeros((20 + rows * pitch, 20 + per_row * (glyph_h + 4)), np.uint8)
    for r in range(rows):
        for c in range(per_row):
            y, x = 10 + r * pitch, 10 + c * (glyph_h + 4)
            ink[y:y + glyph_h, x:x + glyph_h - 2] = 1
    return ink


def test_unread_rows_of_a_wall_directory():
    """`_row_height` finds the glyph height of the smallest unread row among thousands of
    glyphs (a wall directory), rows of three or more glyphs only (two glyphs are no word),
    and none under 3 px or near the read line's own height."""
    from signloc.signs.panels import _row_height

    ink = _directory_ink(rows=60, per_row=120, glyph_h=8, pitch=20)
    ink[-8:-2, 5:9] = 1  # a lone 6 px blob: no row
    assert _row_height(ink, 40.0) == 8.0
    assert _row_height(_directory_ink(rows=5, per_row=2, glyph_h=8, pitch=20), 40.0) is None
    assert _row_height(_directory_ink(rows=5, per_row=10, glyph_h=8, pitch=20), 12.0) is None  # ~ the line's size
    small = _directory_ink(rows=3, per_row=10, glyph_h=8, pitch=20)
    small[-14:-11, 10:60:5] = 1  # a row of 3 px blobs, 4 wide: glyph-like, smaller
    assert _row_height(small, 40.0) == 3.0


def test_region_joins_scale_and_test_each_pair_once():
    """`_merge_pairs` joins every joinable pair (either way round), chains included, and
    tests a pair found apart once while both stand: a directory of hundreds of regions is
    no rescan of every pair after every join."""
    from signloc_plugins.detectors.text_cluster import _merge_pairs

    n = 200
    regions = [SignRegion((0.0, 30.0 * i, 100.0, 30.0 * i + 20), 0.5, [_line(0, 30 * i, 100, 30 * i + 20, f"r{i}")])
               for i in range(n)]
    calls = 0

    def stacked(upper: SignRegion, lower: SignRegion) -> bool:
        # rows 10..14 are one panel, as are rows 100 and 101 (given in either order)
        nonlocal calls
        calls += 1
        bottom, top = round((upper.box[3] - 20) / 30), round(lower.box[1] / 30)
        return top == bottom + 1 and (10 <= bottom < 14 or bottom == 100)

    out = _merge_pairs(list(reversed(regions)), stacked)
    assert len(out) == n - 5
    joined = sorted((sorted(t.text for t in r.texts) for r in out if len(r.texts) > 1), key=len)
    assert joined == [["r100", "r101"], ["r10", "r11", "r12", "r13", "r14"]]
    big = next(r for r in out if len(r.texts) == 5)
    assert big.box == (0.0, 300.0, 100.0, 440.0)
    assert [t.text for t in big.texts] == ["r10", "r11", "r12", "r13", "r14"]  # upper rows first
    # every pair both ways once, and the new regions' pairs again: far below a rescan after
    # every join (5 joins × n² tests)
    assert calls <= n * (n - 1) + 5 * 2 * n


@pytest.mark.parametrize("n", [0, 1])
def test_region_joins_of_nothing(n):
    from signloc_plugins.detectors.text_cluster import _merge_pairs

    regions = [SignRegion((0.0, 0.0, 10.0, 10.0), 0.5, [])][:n]
    assert _merge_pairs(regions, lambda a, b: True) == regions


@pytest.mark.slow
def test_doubtful_lines_read_again_from_taller_crops(shared_data):
    """ppocr ``refine`` recognises a doubtful line again from taller crops: real_014's
    facade lettering (a 180 px display face whose detector box is its x-height, cutting
    the q's tail and the t's stem) read 'cganfum' becomes 'quantum' (one letter off), with
    its box and first score (a taller crop scores any read higher); with
    ``reread_below = 0`` the first read stays."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    from signloc.labels import similarity

    img = cv2.imread(str(shared_data / "signs" / "real_dev" / "real_014.jpg"))
    spotter = PPOCRSpotter(threads=1)
    first = spotter.spot(img)
    line = max(first, key=lambda b: similarity(b.text, "cganfum"))
    assert line.text == "cganfum" and similarity(line.text, "quantum") < 0.8, line
    again = [b for b in spotter.refine(img, first) if similarity(b.text, "quantum") >= 0.8]
    assert len(again) == 1 and np.allclose(again[0].quad, line.quad) and again[0].score == line.score, again
    off = PPOCRSpotter(threads=1, reread_below=0.0)
    assert not any(similarity(b.text, "quantum") >= 0.8 for b in off.refine(img, off.spot(img)))


def test_sure_lines_are_not_read_again():
    """Only doubtful lines with letters are recognised again; sure ones, digits and tall
    (vertical) boxes never reach the recogniser."""
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    class Engine:
        calls: list = []

        def recognize_txt(self, crops):
            self.calls.append(len(crops))
            raise AssertionError("nothing to re-read")

    spotter = PPOCRSpotter(threads=1)
    spotter._engine = Engine()
    img = np.full((200, 300, 3), 200, np.uint8)
    texts = [_line(10, 10, 120, 30, "Library", 0.97), _line(10, 50, 120, 70, "0217", 0.6),
             _line(200, 10, 215, 150, "Mensa", 0.6)]
    assert spotter._reread_taller(img, texts) == texts and Engine.calls == []
    with pytest.raises(ValueError):
        PPOCRSpotter(reread_heights=(0.5,))


def test_bad_reread_heights_in_a_config_name_file_and_line(tmp_path):
    """Each of `reread_heights` is checked by the config's model, so a bad value in a
    TOML file names the file, its line and the key (not a bare ValueError)."""
    from signloc.errors import SignlocError

    cfg = tmp_path / "c.toml"
    cfg.write_text('[text_spotter]\nplugin = "ppocr"\n\nreread_heights = [1.5, 0.5]\n')
    with pytest.raises(SignlocError) as err:
        load_config(cfg).create("text_spotter")
    assert (err.value.path, err.value.line) == (str(cfg), 4), str(err.value)
    assert "text_spotter.reread_heights.1: " in str(err.value) and "greater than or equal to 1" in str(err.value)
    cfg.write_text('[text_spotter]\nplugin = "ppocr"\nreread_heights = [1.2, 2]\n')
    assert load_config(cfg).create("text_spotter").reread_heights == (1.2, 2.0)


def test_negative_colour_distances_are_refused(tmp_path):
    """A negative `max_color_dist` would silently find no panel at all: the config names
    the line, and the colour rule itself refuses it."""
    from signloc.errors import SignlocError
    from signloc.signs.panels import ColourRule

    cfg = tmp_path / "c.toml"
    cfg.write_text('[sign_detector]\nplugin = "text-cluster"\nmax_color_dist = -5\n')
    with pytest.raises(SignlocError) as err:
        load_config(cfg).create("sign_detector")
    assert err.value.line == 3 and "sign_detector.max_color_dist" in str(err.value), str(err.value)
    for tol, cap in ((0.4, -5.0), (-0.1, 60.0), (float("nan"), 60.0)):
        with pytest.raises(ValueError, match="must be >= 0"):
            ColourRule(tol, cap)
    assert ColourRule(0.0, 0.0).limit(100.0) == 0.0


@pytest.mark.slow
def test_the_scene_is_not_read_where_the_panel_held_the_small_text(shared_data):
    """real_004: the convention-centre panel's small rows ("Hall A", "Devil's Door" and
    their CJK lines) are read on the panel enlarged; the window of scene around them,
    three times the pixels, is then not read (it found nothing of the sign's). The same
    lines come out."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    img = cv2.imread(str(shared_data / "signs" / "real_dev" / "real_004.jpg"))
    spotter = PPOCRSpotter(threads=1)
    first = spotter.spot(img)
    windows = spotter._zoom_windows(img, first)
    assert [w.panel for w in windows] == [True, False]
    shapes: list = []
    read = spotter._read
    spotter._read = lambda crop: shapes.append(crop.shape) or read(crop)
    texts = [b.text for b in spotter.refine(img, first)]
    assert len(shapes) == 1, shapes  # the panel alone
    assert "Hall A" in texts and any("Devil's Door" in t for t in texts), texts


def test_small_rows_of_a_panel_give_its_block_of_rows():
    """A small sure header's panel holding smaller rows read doubtfully: their height and
    the block of the header and those rows, one row pitch beyond them; sure rows, rows no
    smaller than the header and rows off the panel give none."""
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    from signloc.signs.panels import Panel

    spotter = PPOCRSpotter(threads=1)
    head = _line(40, 20, 80, 34, "ROUTE 7", 1.0)  # 14 px
    rows = [_line(30, 60, 70, 69, "Safecubiy", 0.55), _line(60, 86, 96, 95, "Gourmet Steet", 0.76)]
    panel = Panel((20, 10, 110, 160), None)
    height, block = spotter._small_rows(panel, head, 14.0, rows)
    # the pitch: the median gap between the lines' centres (37.5, 26 px)
    assert height == pytest.approx(9.0) and block == (-1, -11, 128, 127), block
    assert spotter._small_rows(panel, head, 14.0, [_line(30, 60, 90, 80, "Cinema", 0.6)]) is None
    assert spotter._small_rows(Panel((200, 200, 300, 300), None), head, 14.0, rows) is None
