"""Sign annotation files (docs/architecture.md §6b): reading, validation with file and line, writing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SHARED

from signloc.errors import SignlocError
from signloc.signs.annotations import lookup, read_annotations, write_annotations
from signloc.types import Cue

REAL = SHARED / "signs" / "easyocr_examples" / "annotations.json"


def write(tmp_path, text: str, name: str = "ann.jsonl"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_read_valid_file_in_order(tmp_path):
    p = write(tmp_path, "\n".join([
        json.dumps({"image": "b.jpg", "cues": [{"label": "Central Library", "direction": "LEFT"},
                                               {"label": "Lift  Lobby", "direction": "up"}]}),
        "",
        json.dumps({"image": "a.jpg", "cues": [], "note": "no sign"}),
        json.dumps({"image": "c.jpg", "cues": [{"label": "Café Ü", "direction": "straight_left"}]},
                   ensure_ascii=False),
    ]) + "\n")
    ann = read_annotations(p)
    assert list(ann) == ["b.jpg", "a.jpg", "c.jpg"]
    assert ann["b.jpg"] == [("Central Library", "LEFT"), ("Lift Lobby", "UP")]
    assert ann["a.jpg"] == []
    assert ann["c.jpg"] == [("Café Ü", "STRAIGHT-LEFT")]


def test_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.jsonl"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps({"image": "x.jpg", "cues": []}).encode() + b"\n")
    assert read_annotations(p) == {"x.jpg": []}


@pytest.mark.parametrize("line,match", [
    ('{"image": "x.jpg", "cues": [}', "invalid JSON"),
    ('{"image": "x.jpg", "cues": [{"label": "Lib", "direction": "SIDEWAYS"}]}', "unknown direction 'SIDEWAYS'"),
    ('{"image": "x.jpg", "cues": [{"label": "Lib", "direction": 3}]}', "unknown direction 3"),
    ('{"image": "x.jpg", "cues": [{"label": "Lib"}]}', "has no direction"),
    ('{"image": "x.jpg", "cues": [{"label": "", "direction": "LEFT"}]}', "label must be a non-empty string"),
    ('{"image": "x.jpg", "cues": ["Lib LEFT"]}', "must be an object"),
    ('{"image": "x.jpg"}', "'cues' must be a list"),
    ('{"cues": []}', "'image' must be a non-empty string"),
    ('["x.jpg", []]', "expected a JSON object"),
    ('{"image": "a.jpg", "cues": []}', "listed twice \\(first on line 1\\)"),
])
def test_bad_line_names_file_and_line(tmp_path, line, match):
    p = write(tmp_path, '{"image": "a.jpg", "cues": []}\n\n' + line + "\n")
    with pytest.raises(SignlocError, match=match) as err:
        read_annotations(p)
    assert err.value.path == str(p) and err.value.line == 3
    assert str(err.value).startswith(f"{p}:3: ")


def test_unreadable_files(tmp_path):
    with pytest.raises(SignlocError, match="not found"):
        read_annotations(tmp_path / "missing.jsonl")
    with pytest.raises(SignlocError, match="folder"):
        read_annotations(tmp_path)
    p = tmp_path / "latin1.jsonl"
    p.write_bytes(b'{"image": "a.jpg", "cues": []}\n{"image": "caf\xe9.jpg", "cues": []}\n')
    with pytest.raises(SignlocError, match="not UTF-8") as err:
        read_annotations(p)
    assert err.value.line == 2


def test_empty_file_is_no_images(tmp_path):
    assert read_annotations(write(tmp_path, "")) == {}


def test_real_sign_understanding_layout():
    """The hand annotations of the real sign photos use the paper's Sign-Understanding layout."""
    ann = read_annotations(REAL)
    assert set(ann) == {"french.jpg", "korean.png", "thai.jpg", "example3.png"}
    assert ann["french.jpg"] == [("Mairie du Ier", "LEFT"), ("Palais du LOUVRE", "RIGHT"),
                                 ("LES ARTS DÉCORATIFS", "RIGHT"), ("Musée du LOUVRE", "RIGHT"),
                                 ("Théâtre du PALAIS-ROYAL", "LEFT")]
    assert ann["thai.jpg"][0][1] == "LOCATIONAL"


def test_write_then_read_round_trip(tmp_path):
    items = {
        "frames/0001.jpg": [("Central Library", "left"), {"label": "Lift Lobby", "direction": "UP"}],
        "0002.jpg": [Cue("Canteen", {"BACK": 0.7, "BACK-LEFT": 0.3})],
        "0003.jpg": [],
    }
    p = write_annotations(tmp_path / "out" / "ann.jsonl", items)
    lines = p.read_text(encoding="utf-8").splitlines()
    assert len(lines) == 3
    assert json.loads(lines[0]) == {"image": "frames/0001.jpg", "cues": [
        {"label": "Central Library", "direction": "LEFT"}, {"label": "Lift Lobby", "direction": "UP"}]}
    assert read_annotations(p) == {"frames/0001.jpg": [("Central Library", "LEFT"), ("Lift Lobby", "UP")],
                                   "0002.jpg": [("Canteen", "BACK")], "0003.jpg": []}
    # pairs work too, and non-ASCII stays readable
    q = write_annotations(tmp_path / "pairs.jsonl", [("é.jpg", [("Théâtre", "RIGHT")])])
    assert "Théâtre" in q.read_text(encoding="utf-8")


def test_write_validates_before_touching_the_file(tmp_path):
    p = write(tmp_path, "keep me\n", "ann.jsonl")
    with pytest.raises(SignlocError, match="unknown direction 'NORTH'"):
        write_annotations(p, {"a.jpg": [("Lib", "LEFT")], "b.jpg": [("Lib", "NORTH")]})
    with pytest.raises(SignlocError, match="given twice"):
        write_annotations(p, [("a.jpg", []), ("a.jpg", [])])
    with pytest.raises(SignlocError, match="cues must be a list"):
        write_annotations(p, {"a.jpg": "Lib LEFT"})
    with pytest.raises(SignlocError, match="non-empty string"):
        write_annotations(p, {"": []})
    assert p.read_text() == "keep me\n"
    assert [f.name for f in tmp_path.iterdir()] == ["ann.jsonl"]  # no temp files left


def test_lookup_by_name_path_and_tail():
    ann = {"a.jpg": 1, "seq1/0001.jpg": 2, "seq2/0001.jpg": 3, "deep/x/b.png": 4}
    assert lookup(ann, "a.jpg") == 1
    assert lookup(ann, "/data/run/a.jpg") == 1
    assert lookup(ann, "/data/seq1/0001.jpg") == 2
    assert lookup(ann, "0001.jpg") is None  # ambiguous
    assert lookup(ann, "/mnt/deep/x/b.png") == 4
    assert lookup(ann, "nothing.jpg") is None
    assert lookup(ann, "") is None


def test_cue_written_from_distribution_uses_most_probable_direction(tmp_path):
    c = Cue("Hall", {"LEFT": 0.2, "STRAIGHT": 0.5, "RIGHT": 0.3}, raw=None, place=np.int64(3))
    p = write_annotations(tmp_path / "a.jsonl", {"x.jpg": [c]})
    assert read_annotations(p) == {"x.jpg": [("Hall", "STRAIGHT")]}
