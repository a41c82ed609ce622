"""The real PP-OCR ONNX models and the offline parser on the committed rendered signs."""

from __future__ import annotations

import json
import math
import socket
from pathlib import Path

import numpy as np
import pytest

from signloc.config import load_config
from signloc.eval.signs import evaluate, read_annotations
from signloc.labels import similarity
from signloc.types import TextBox

DATA = Path(__file__).resolve().parent / "data" / "signs"


@pytest.fixture(scope="module")
def pipeline(campus):
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    return SignPipeline(cfg, campus)


@pytest.fixture(scope="module")
def truth():
    return read_annotations(DATA / "annotations.jsonl")


def test_committed_set_is_small_and_annotated(truth):
    assert len(truth) >= 25
    total = sum(p.stat().st_size for p in DATA.iterdir())
    assert total < 3_000_000
    for name, cues in truth.items():
        assert (DATA / name).is_file()
        assert cues, name


@pytest.mark.slow
def test_ppocr_reads_rendered_signs_without_network(truth, monkeypatch):
    """Real det+rec models from the rapidocr wheel; any network connection would fail."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    def no_network(*args, **kwargs):
        raise OSError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    spotter = PPOCRSpotter(threads=1)
    names = sorted(truth)[:2]
    for name in names:
        boxes = spotter.spot(cv2.imread(str(DATA / name)))
        assert boxes and all(b.quad.shape == (4, 2) and 0 < b.score <= 1 for b in boxes)
        read = [b.text for b in boxes]
        for label, _ in truth[name]:
            best = max(similarity(label, t) for t in read)
            assert best >= 0.7, (name, label, read)
    assert spotter.spot(np.zeros((4, 4, 3), np.uint8)) == []


@pytest.mark.slow
def test_offline_parser_on_committed_signs(pipeline, truth):
    names = sorted(truth)[::3]  # 10 of the 30 (the benchmark runs them all)
    results = {}
    for name in names:
        r = pipeline.process(DATA / name)
        assert r.error is None, r.error
        results[name] = (r.cues, r.skipped, r.error)
        for c in r.cues:
            assert math.isclose(sum(c.directions.values()), 1.0, abs_tol=1e-3)
            assert c.place is not None and c.raw
    ev = evaluate(results, {n: truth[n] for n in names})
    assert ev.cue_precision >= 0.85, ev.table()
    assert ev.cue_recall >= 0.85, ev.table()
    assert ev.sign_accuracy >= 0.7, ev.table()


def test_parse_sign_json_matches_design(pipeline, truth):
    name = sorted(truth)[1]
    out = pipeline.process(DATA / name).to_json()
    json.dumps(out)
    assert out["image"] == name and out["skipped"] is None
    assert out["signs"] and len(out["signs"][0]["box"]) == 4
    cue = out["signs"][0]["cues"][0]
    assert set(cue) >= {"label", "raw", "place", "directions"}


@pytest.mark.parametrize("turn", [1, 3])
@pytest.mark.slow
def test_ppocr_reads_text_running_up_or_down(turn):
    """Lettering up or down a pillar (real_013: "Mensa" running upwards): the spotter reads
    it either way; with ``vertical`` off, text running one of the two ways is misread."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    img = np.full((90, 420, 3), (60, 170, 40), np.uint8)
    cv2.putText(img, "Mensa", (40, 68), cv2.FONT_HERSHEY_DUPLEX, 2.0, (255, 255, 255), 4)
    img = np.ascontiguousarray(np.rot90(img, turn))  # turn 1: runs upwards, 3: downwards
    scene = np.full((520, 300, 3), (90, 90, 90), np.uint8)
    scene[50:50 + img.shape[0], 100:100 + img.shape[1]] = img

    def best(spotter):
        return max((similarity(b.text, "Mensa") for b in spotter.spot(scene)), default=0.0)

    assert best(PPOCRSpotter()) >= 0.8
    if turn == 1:  # rapidocr's own quarter turn suits text running downwards only
        assert best(PPOCRSpotter(vertical=False)) < 0.8


def _line(x0, y0, x1, y1, text, score):
    return TextBox(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32), text, score)


def test_two_reads_merge_into_one_read_per_line():
    """The enlarged second read (ppocr ``refine``) against the first: the same line keeps
    the better-scored read, a word of a line read alone gives way to the whole line, the
    words of a line read apart give way to the line read whole and better, and a line only
    the second read found is added."""
    from signloc_plugins.spotters.ppocr import merge_reads

    first = [_line(0, 0, 100, 20, "Gourmet Steet", 0.76), _line(0, 40, 150, 60, "Devil's Door", 0.95),
             _line(0, 80, 60, 100, "Grand", 0.9), _line(65, 80, 150, 100, "Ballroom", 0.85)]
    again = [_line(1, 1, 101, 21, "Gourmet Street", 0.84), _line(0, 40, 70, 60, "Devil's", 0.99),
             _line(0, 80, 150, 100, "Grand Ballroom", 0.97), _line(0, 120, 80, 140, "Cinema", 0.86),
             _line(0, 160, 80, 180, "Exit", 0.8)]
    worse = [_line(0, 160, 80, 180, "Exlt", 0.6)]
    texts = sorted(b.text for b in merge_reads(merge_reads(first, again), worse))
    assert texts == ["Cinema", "Devil's Door", "Exit", "Gourmet Street", "Grand Ballroom"]


@pytest.mark.slow
def test_ppocr_reads_small_text_again_enlarged(shared_data):
    """real_014: the names on the plaques of a parking pylon are 6-8 px high in a 1600 px
    photo, under what the detector finds at its scale; the second read, enlarged around the
    pylon's header read surely ("PARKRING"), finds "Garmin Deutschland GmbH". A frame with
    no small text is not read again."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    spotter = PPOCRSpotter(threads=1)
    img = cv2.imread(str(shared_data / "signs" / "real_dev" / "real_014.jpg"))
    first = spotter.spot(img)
    assert not any(similarity(b.text, "Deutschland GmbH") >= 0.8 for b in first), [b.text for b in first]
    again = spotter.refine(img, first)
    assert any(similarity(b.text, "Deutschland GmbH") >= 0.8 for b in again), [b.text for b in again]
    assert sum(b.text == "PARKRING" for b in again) == 1  # one read per line
    big = np.full((300, 600, 3), 235, np.uint8)
    cv2.putText(big, "Library", (40, 190), cv2.FONT_HERSHEY_DUPLEX, 3.0, (20, 20, 20), 6)
    texts = spotter.spot(big)
    assert spotter._zoom_windows(big, texts) == [] and spotter.refine(big, texts) == texts


@pytest.mark.slow
@pytest.mark.parametrize("image, word, why", [
    ("real_015.jpg", "Gourmet Street", "6 px names on a dark mall panel under its 16 px header 'ROUTE 7': "
     "read in the panel enlarged (the window of scene around the header does not read them)"),
    ("real_009.jpg", "Gallery", "a 12 px word over the 42 px 'BIEN' on a shop's plaque: the header "
     "is no small text, but its panel carries a word nobody read"),
])
def test_ppocr_reads_a_signs_panel_again_enlarged(shared_data, image, word, why):
    """The second read of a sign's panel (ppocr ``refine``): small text the first pass
    missed is read in the panel enlarged, and kept (it lies on the panel read)."""
    import cv2
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    spotter = PPOCRSpotter(threads=1)
    img = cv2.imread(str(shared_data / "signs" / "real_dev" / image))
    first = spotter.spot(img)
    assert not any(similarity(b.text, word) >= 0.8 for b in first), (why, [b.text for b in first])
    windows = spotter._zoom_windows(img, first)
    assert any(w.panel for w in windows), why
    again = spotter.refine(img, first)
    assert any(similarity(b.text, word) >= 0.8 for b in again), (why, [b.text for b in again])


def test_panel_around_a_line_and_its_unread_words():
    """`panel_around`: the box of the panel behind a line, and the height of a small word
    on it that no read line covers; none for a line on a photo's texture."""
    import cv2

    from signloc.signs.panels import panel_around

    img = np.full((300, 400, 3), (200, 210, 205), np.uint8)
    cv2.rectangle(img, (50, 40), (330, 220), (40, 30, 30), -1)
    cv2.putText(img, "BIEN", (100, 170), cv2.FONT_HERSHEY_DUPLEX, 2.0, (240, 240, 240), 3)
    line = (95, 120, 260, 175)
    cv2.putText(img, "Gallery", (100, 95), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (240, 240, 240), 1)
    whole = (0, 0, 400, 300)
    p = panel_around(img, line, 50.0, whole, [line])
    assert p is not None and abs(p.box[0] - 50) <= 2 and abs(p.box[3] - 221) <= 2, p
    assert p.unread_height is not None and 5 <= p.unread_height <= 14, p
    read = [line, (98, 82, 160, 98)]  # "Gallery" read too: nothing unread
    assert panel_around(img, line, 50.0, whole, read).unread_height is None
    noise = np.random.default_rng(0).integers(0, 255, (300, 400, 3), dtype=np.uint8)
    assert panel_around(noise, line, 50.0, whole, [line]) is None


def test_a_line_cut_by_the_window_is_no_better_read():
    """A line the second read's window cuts is read in part (a rendered sign's "Seminar
    Room 11(ALC) Downstai", scored above the whole line's first read, lost its direction
    word): reads reaching an edge of the window inside the image are not taken; at an
    edge of the image they are."""
    from signloc_plugins.spotters.ppocr import _cut

    crop, shape = (200, 400, 3), (720, 1280, 3)
    inside, at_right = _line(20, 50, 300, 80, "Lift", 0.9), _line(100, 50, 399, 80, "Downstai", 0.99)
    assert not _cut(inside, crop, (100, 100, 300, 200), shape)
    assert _cut(at_right, crop, (100, 100, 300, 200), shape)
    assert not _cut(at_right, crop, (1080, 100, 1280, 200), shape)  # the window ends where the image does


def test_panel_around_odd_windows_give_no_panel():
    """A grey image, or a window much narrower than the line is high: no panel, no error."""
    from signloc.signs.panels import panel_around

    grey = np.full((200, 300), 200, np.uint8)
    assert panel_around(grey, (50, 50, 150, 80), 30.0, (0, 0, 300, 200)) is None
    thin = np.full((4000, 8, 3), 200, np.uint8)
    assert panel_around(thin, (0, 100, 8, 3100), 3000.0, (0, 0, 8, 4000)) is None
