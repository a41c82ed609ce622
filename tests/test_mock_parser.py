"""The mock sign parser: ground-truth cues from an annotation file, keyed by image name."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from conftest import SHARED
from signloc_plugins.parsers.mock import MockParser

from signloc.config import load_config
from signloc.errors import SignlocError
from signloc.registry import get_registry

REAL = SHARED / "signs" / "easyocr_examples" / "annotations.json"
CROP = np.zeros((40, 60, 3), np.uint8)


@pytest.fixture
def ann_file(tmp_path):
    p = tmp_path / "signs.jsonl"
    p.write_text("\n".join(json.dumps(r) for r in [
        {"image": "0001.jpg", "cues": [{"label": "Central Library", "direction": "LEFT"},
                                       {"label": "Lift Lobby", "direction": "UP"}]},
        {"image": "0002.jpg", "cues": [{"label": "Canteen", "direction": "STRAIGHT"}]},
        {"image": "0003.jpg", "cues": []},
    ]) + "\n")
    return p


def test_cues_from_annotations(ann_file):
    parser = MockParser(annotations=str(ann_file))
    cues = parser.parse(CROP, [], {"image_name": "0001.jpg"})
    assert [(c.label, c.directions) for c in cues] == [("Central Library", {"LEFT": 1.0}), ("Lift Lobby", {"UP": 1.0})]
    assert cues[0].raw == "Central Library" and cues[0].place is None
    assert parser.parse(CROP, [], {"image_name": "0003.jpg"}) == []
    # a path is matched by its file name
    assert parser.parse(CROP, [], {"image_name": "/data/frames/0002.jpg"})[0].label == "Canteen"


def test_spread_moves_mass_to_neighbours(ann_file):
    cues = MockParser(annotations=ann_file, spread=0.2).parse(CROP, [], {"image_name": "0001.jpg"})
    left, lift = cues
    assert left.directions == pytest.approx({"LEFT": 0.8, "STRAIGHT-LEFT": 0.1, "BACK-LEFT": 0.1})
    assert lift.directions == {"UP": 1.0}  # UP has no planar neighbours
    straight = MockParser(annotations=ann_file, spread=0.5).parse(CROP, [], {"image_name": "0002.jpg"})[0]
    assert straight.directions == pytest.approx({"STRAIGHT": 0.5, "STRAIGHT-LEFT": 0.25, "STRAIGHT-RIGHT": 0.25})
    for c in cues:
        assert sum(c.directions.values()) == pytest.approx(1.0)


def test_unknown_or_missing_image_gives_no_cues_and_says_so(ann_file, caplog):
    caplog.set_level(logging.DEBUG, logger="signloc_plugins.parsers.mock")
    parser = MockParser(annotations=ann_file)
    assert parser.parse(CROP, [], {"image_name": "9999.jpg"}) == []
    assert "9999.jpg" in caplog.text and "no cues" in caplog.text
    caplog.clear()
    assert parser.parse(CROP, [], {}) == []
    assert "no image_name" in caplog.text


def test_created_from_config(ann_file, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[sign_parser]\nplugin = "mock"\nannotations = "{ann_file}"\nspread = 0.1\n')
    parser = load_config(cfg).create("sign_parser")
    assert isinstance(parser, MockParser) and parser.spread == 0.1
    assert len(parser.parse(CROP, [], {"image_name": "0001.jpg"})) == 2
    # the default configuration reads signs (offline); mock only when named, and without a file: no cues
    assert not isinstance(load_config(None).create("sign_parser"), MockParser)
    named = get_registry().create("sign_parser", "mock")
    assert named.parse(CROP, [], {"image_name": "0001.jpg"}) == []


def test_bad_annotation_file_is_reported_with_line(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"image": "a.jpg", "cues": []}\n{"image": "b.jpg", "cues": [{"label": "X", "direction": "NORTH"}]}\n')
    with pytest.raises(SignlocError, match="NORTH") as err:
        get_registry().create("sign_parser", "mock", {"annotations": str(bad)})
    assert err.value.line == 2 and err.value.path == str(bad)
    with pytest.raises(SignlocError, match="not found"):
        get_registry().create("sign_parser", "mock", {"annotations": str(tmp_path / "nope.jsonl")})
    with pytest.raises(SignlocError, match="spread"):
        get_registry().create("sign_parser", "mock", {"spread": 1.5})
    with pytest.raises(SignlocError, match="accepts: annotations, spread, once_per_frame"):
        get_registry().create("sign_parser", "mock", {"annotation": "x"})


def test_real_annotations_drive_the_mock():
    """The hand annotations of the real sign photos (Sign-Understanding layout)."""
    parser = MockParser(annotations=REAL)
    cues = parser.parse(CROP, [], {"image_name": "french.jpg"})
    assert len(cues) == 5
    assert {c.label: max(c.directions, key=c.directions.get) for c in cues}["Musée du LOUVRE"] == "RIGHT"


def test_cues_given_once_per_frame(ann_file):
    """Two sign regions of one frame (one shared context) do not duplicate the frame's cues."""
    parser = MockParser(annotations=ann_file)
    frame = {"image_name": "0001.jpg", "labels": []}
    assert len(parser.parse(CROP, [], frame)) == 2
    assert parser.parse(CROP, [], frame) == []          # second region of the same frame
    again = {"image_name": "0001.jpg", "labels": []}    # the same image in a later run
    assert len(parser.parse(CROP, [], again)) == 2
    assert len(parser.parse(CROP, [], {"image_name": "0002.jpg"})) == 1
    every = MockParser(annotations=ann_file, once_per_frame=False)
    assert len(every.parse(CROP, [], frame)) == 2 and len(every.parse(CROP, [], frame)) == 2


def test_annotation_path_is_relative_to_the_config_file(tmp_path):
    from signloc.config import load_config

    conf = tmp_path / "conf"
    conf.mkdir()
    (conf / "ann.jsonl").write_text('{"image": "a.jpg", "cues": [{"label": "Lift", "direction": "LEFT"}]}\n')
    (conf / "c.toml").write_text('[sign_parser]\nplugin = "mock"\nannotations = "ann.jsonl"\n')
    parser = load_config(conf / "c.toml").create("sign_parser")
    cues = parser.parse(None, [], {"image_name": "a.jpg"})
    assert [(c.label, max(c.directions, key=c.directions.get)) for c in cues] == [("Lift", "LEFT")]
