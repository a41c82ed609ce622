"""The sign pipeline on bad input: the frame gets a clear reason, nothing crashes."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from signloc.config import load_config
from signloc.errors import SignlocError
from signloc.signs.pipeline import SignPipeline, read_image

DATA = Path(__file__).resolve().parent / "data" / "signs"


def _png_header_only(path: Path, w: int, h: int) -> None:
    """A PNG claiming w×h pixels (a decompression bomb's header) with a tiny IDAT."""
    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 64))
                     + chunk(b"IEND", b""))


@pytest.fixture(scope="module")
def pipeline(campus):
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    return SignPipeline(cfg, campus)


def test_read_image_rejects_bad_files(tmp_path):
    (tmp_path / "notes.jpg").write_text("not an image at all")
    (tmp_path / "empty.png").write_bytes(b"")
    _png_header_only(tmp_path / "bomb.png", 50_000, 50_000)
    cases = {"notes.jpg": "not an image", "empty.png": "empty", "bomb.png": "decompression bomb",
             "missing.jpg": "not found"}
    for name, words in cases.items():
        with pytest.raises(SignlocError) as e:
            read_image(tmp_path / name)
        assert words in str(e.value) and name in str(e.value)
    with pytest.raises(SignlocError, match="folder"):
        read_image(tmp_path)


def test_huge_image_is_downscaled(tmp_path):
    import cv2

    img = np.full((3000, 4000, 3), 200, np.uint8)
    cv2.imwrite(str(tmp_path / "big.jpg"), img)
    out, scale = read_image(tmp_path / "big.jpg", max_side=1000)
    assert max(out.shape[:2]) == 1000 and scale == pytest.approx(0.25)
    gray = tmp_path / "gray.png"
    cv2.imwrite(str(gray), np.full((40, 50), 90, np.uint8))
    assert read_image(gray)[0].shape == (40, 50, 3)


@pytest.mark.slow
def test_pipeline_counts_bad_frames_as_no_sign(pipeline, tmp_path):
    import cv2

    (tmp_path / "a.jpg").write_text("garbage")
    (tmp_path / "b.jpg").write_bytes(b"")
    _png_header_only(tmp_path / "c.png", 40_000, 40_000)
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((240, 320, 3), 128, np.uint8))
    img = np.full((240, 480, 3), 240, np.uint8)
    cv2.putText(img, "NO SMOKING", (40, 130), cv2.FONT_HERSHEY_DUPLEX, 1.6, (20, 20, 160), 3)
    cv2.imwrite(str(tmp_path / "other.png"), img)
    for name in ("a.jpg", "b.jpg", "c.png"):
        r = pipeline.process(tmp_path / name)
        assert r.error and r.skipped and r.cues == [] and name in r.error
    r = pipeline.process(tmp_path / "blank.png")
    assert r.error is None and r.cues == [] and r.skipped == "shortlisted out: no text found"
    r = pipeline.process(tmp_path / "other.png")
    assert r.error is None and r.cues == [] and "no text matches a place label" in r.skipped
    assert "NO SMOKING" in r.skipped


def test_pipeline_boxes_in_original_pixels(campus, tmp_path):
    """A frame larger than max_side is parsed downscaled; boxes come back in its pixels."""
    import cv2

    from signloc.eval.signs import read_annotations

    name = sorted(read_annotations(DATA / "annotations.jsonl"))[0]
    img = cv2.imread(str(DATA / name))
    big = cv2.resize(img, (img.shape[1] * 2, img.shape[0] * 2))
    cv2.imwrite(str(tmp_path / "big.png"), big)
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    cfg.set("signs.max_side", 640)
    r = SignPipeline(cfg, campus).process(tmp_path / "big.png")
    assert r.cues, r.skipped
    x0, y0, x1, y1 = r.signs[0]["box"]
    assert x1 > img.shape[1] * 0.9  # in the 2x image's pixels


def test_shortlist_reason():
    from signloc.labels import LabelIndex
    from signloc.signs.shortlist import shortlist
    from signloc.types import TextBox

    idx = LabelIndex([(1, "Central Library"), (2, "Stair 5")])
    q = np.zeros((4, 2), np.float32)
    assert shortlist([], idx).reason == "no text found"
    r = shortlist([TextBox(q, "Centrol Library", 0.9), TextBox(q, "EXIT", 0.9)], idx)
    assert r.keep and r.matches[0][1].node == 1
    assert shortlist([TextBox(q, "Stair 5 Up", 0.9)], idx).keep
    r = shortlist([TextBox(q, "EXIT", 0.9)], idx)
    assert not r.keep and "'EXIT'" in r.reason


def test_pipeline_survives_a_failing_parser_and_reports_bad_plugins(campus):
    """A parser that raises (a bug, a dead service) fails that frame only; a bad plugin
    name is reported up front by prepare() with the available names."""
    from signloc.registry import Registry

    class Broken:
        def parse(self, crop, texts, context):
            raise RuntimeError("model server went away")

    reg = Registry()
    reg.register("sign_parser", "broken", Broken)
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "broken")
    pipe = SignPipeline(cfg, campus, registry=reg).prepare()
    name = sorted(p.name for p in DATA.glob("*.jpg"))[0]
    r = pipe.process(DATA / name)
    assert r.cues == [] and "model server went away" in r.error
    cfg.set("sign_parser.plugin", "nope")
    with pytest.raises(SignlocError, match="available: .*offline"):
        SignPipeline(cfg, campus, registry=reg).prepare()


def test_refine_signature_is_read_once_and_odd_callables_are_tolerated():
    """Whether the spotter's `refine` takes `panels=` is worked out once per spotter, and
    a callable whose signature cannot be read is called without them (no crash)."""
    pipe = SignPipeline(load_config(None), None)

    class Spotter:
        def refine(self, image, texts, panels=None):
            return texts

    s = Spotter()
    assert pipe._takes_panels(s, s.refine) is True
    pipe._refine_takes = (s, Spotter.refine, False)  # cached: not read again for the same spotter
    assert pipe._takes_panels(s, s.refine) is False
    other = Spotter()
    assert pipe._takes_panels(other, other.refine) is True
    assert pipe._takes_panels(other, lambda image, texts: texts) is False  # a new refine is read

    class Odd:  # a callable whose signature inspect cannot read
        __signature__ = "not a signature"

        def __call__(self, image, texts):
            return texts

    assert pipe._takes_panels(object(), Odd()) is False


def test_shortlist_two_row_label():
    from signloc.labels import LabelIndex
    from signloc.signs.shortlist import shortlist
    from signloc.types import TextBox

    idx = LabelIndex([(1, "Shaw Foundation Alumni House"), (2, "COM 3")])

    def box(y, text):
        return TextBox(np.array([[10, y], [200, y], [200, y + 30], [10, y + 30]], np.float32), text, 0.9)

    r = shortlist([box(10, "Shaw Foundation"), box(50, "Alumni House")], idx)
    assert r.keep and r.matches[0][1].node == 1
    assert not shortlist([box(10, "Shaw Foundation"), box(150, "Alumni House")], idx).keep


def test_a_name_read_again_in_a_second_copy_is_one_cue():
    """real_012: "Fachschaft Bau Geo Umwelt" on the door sign and "Geo Umwelt" again on a
    small copy elsewhere (with a stray arrow) are one destination; a one-word name inside
    a longer one ("Hall" / "Hall A") with another arrow is another destination."""
    from signloc.types import Cue

    seen = [Cue(label="Fachschaft Bau Geo Umwelt", directions={"LOCATIONAL": 1.0}),
            Cue(label="Hall A", directions={"LEFT": 1.0})]
    new = [Cue(label="Geo Umwelt", directions={"STRAIGHT-LEFT": 1.0}), Cue(label="Hall", directions={"RIGHT": 1.0})]
    assert [c.label for c in SignPipeline._new_cues(new, seen)] == ["Hall"]


def test_a_name_read_a_letter_off_is_one_cue():
    """real_007: the plaque's two faces read "Grand Ballroom" and "Srand Ballroom": one
    destination. Names that differ in a code or a number are two places."""
    from signloc.types import Cue

    def cue(label):
        return Cue(label=label, directions={"LOCATIONAL": 1.0})

    seen = [cue("Grand Ballroom"), cue("Terminal A"), cue("Room 13"), cue("Hall C2")]
    new = [cue("Srand Ballroom"), cue("Terminal B"), cue("Room 14"), cue("Hall C3"), cue("Grand Ballroom East")]
    assert [c.label for c in SignPipeline._new_cues(new, seen)] == ["Terminal B", "Room 14", "Hall C3",
                                                                   "Grand Ballroom East"]


def test_alike_names_in_one_directory_are_two_cues():
    """A rendered hospital directory lost "Cardiology" as a misread of "Radiology" on the
    row above: rows of one sign, or alike names with other directions, are two places."""
    from signloc.types import Cue

    rows = [Cue(label="Radiology", directions={"LEFT": 1.0}), Cue(label="Cardiology", directions={"RIGHT": 1.0})]
    assert [c.label for c in SignPipeline._new_cues(rows, [])] == ["Radiology", "Cardiology"]
    later = [Cue(label="Neurology", directions={"STRAIGHT": 1.0}), Cue(label="Cardiolgy", directions={"RIGHT": 1.0})]
    assert [c.label for c in SignPipeline._new_cues(later, rows)] == ["Neurology"]


def test_rendered_column_arrow_panels():
    """Mall, airport and hospital panels with column arrows (`render_column_panel`: an
    arrow alone on a row, the names it serves listed below it on its side), read end to
    end with OCR and no map: thin chevrons and filled arrows, the ROUTE 7 layout where
    the right column's "›" sits at the end of the left column's last row. Before column
    arrows 22 of these 30 names were right and 7 wrong (the left name beside the "›",
    names far down a list taking the next group's arrow); now 30 of 30."""
    from benchmarks.bench_sign_layouts import column_cases
    from signloc.eval.signs import top_direction

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    right = total = 0
    for name, img, want in column_cases():
        got = {c.label: top_direction(c) for c in pipe.process_array(img, name).cues}
        wrong = {lab: d for lab, d in got.items() if lab in want and d != want[lab]}
        assert not wrong, (name, got, want)
        right += sum(got.get(lab) == d for lab, d in want.items())
        total += len(want)
    assert right >= total - 2, (right, total)


def test_column_panel_needs_groups_and_fits_its_arrows():
    """`render_column_panel` refuses an empty panel (clearly, not a crash in max()), and the
    arrow slot is as wide as the arrow drawn: a wide "^" chevron over short names stays
    inside the panel with the pad around it."""
    from signloc.sim import render_signs as R

    rng = np.random.default_rng(0)
    for groups in ([], [("LEFT", [])]):
        with pytest.raises(ValueError, match="at least one group"):
            R.render_column_panel(groups, rng)
    for chevrons in (True, False):
        panel, cues = R.render_column_panel([("STRAIGHT", ["Ab"]), ("LEFT", ["Cd"])], np.random.default_rng(1),
                                            scheme=0, chevrons=chevrons)
        bg = np.array(R.SCHEMES[0][0], np.uint8)
        ink = np.nonzero(np.any(panel != bg, axis=2))
        assert cues == [("Ab", "STRAIGHT"), ("Cd", "LEFT")]
        assert ink[1].min() >= 20 and ink[1].max() < panel.shape[1] - 20, (chevrons, ink[1].min(), ink[1].max())
