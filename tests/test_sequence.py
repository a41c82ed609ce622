"""Sequence and result files: round trip, validation, bad-input exits of the CLI."""

from __future__ import annotations

import json

import pytest

from signloc.cli import main
from signloc.errors import SignlocError
from signloc.sequence import ResultWriter, read_results, read_sequence, write_sequence

GOOD = [
    {"type": "sign", "cues": [{"label": "Central Library", "directions": {"LEFT": 0.8, "straight left": 0.2}}],
     "gt": {"node": 224, "heading": 0.43}},
    {"type": "action", "moves": ["STRAIGHT", "left", "UP"], "turn": 1.57, "t": 3.0},
    {"type": "odometry", "delta": [1.2, 0.0, 0.0, 0.05]},
    {"type": "image", "path": "frames/000123.jpg", "gt": {"node": 224, "heading": 0.43}},
]


def test_round_trip_and_canonical_names(tmp_path, campus):
    p = tmp_path / "s.jsonl"
    write_sequence(p, GOOD)
    events = read_sequence(p, campus)
    assert [e.type for e in events] == ["sign", "action", "odometry", "image"]
    assert [e.index for e in events] == [0, 1, 2, 3]
    assert events[0].cues[0].directions == {"LEFT": 0.8, "STRAIGHT-LEFT": pytest.approx(0.2)}
    assert events[1].data["moves"] == ["STRAIGHT", "LEFT", "UP"] and events[1].t == 3.0
    assert events[0].gt.node == 224 and events[0].gt.heading == 0.43


def test_unnormalized_directions_are_normalized(tmp_path):
    p = tmp_path / "s.jsonl"
    write_sequence(p, [{"type": "sign", "cues": [{"label": "X", "directions": {"LEFT": 2, "RIGHT": 2}}]}])
    ev = read_sequence(p)[0]
    assert ev.cues[0].directions == {"LEFT": 0.5, "RIGHT": 0.5}


BAD = [
    ("{not json", "not JSON"),
    ('{"type": "teleport"}', "unknown event type"),
    ('{"type": "sign", "cues": [{"label": "X", "directions": {"SIDEWAYS": 1}}]}', "unknown direction"),
    ('{"type": "sign", "cues": [{"label": "X", "directions": {"LEFT": -0.5, "RIGHT": 1}}]}', ">= 0"),
    ('{"type": "sign", "cues": [{"label": "X", "directions": {"LEFT": 0}}]}', "all zero"),
    ('{"type": "sign", "cues": [], "gt": {"node": 99999999}}', "not in the graph"),
    ('{"type": "action", "moves": ["JUMP"]}', "unknown move"),
    ('{"type": "odometry", "delta": [1, 2]}', "odometry delta"),
]


@pytest.mark.parametrize("line,message", BAD)
def test_bad_lines_name_file_and_line(tmp_path, campus, line, message):
    p = tmp_path / "bad.jsonl"
    p.write_text(json.dumps(GOOD[1]) + "\n" + line + "\n")
    with pytest.raises(SignlocError) as err:
        read_sequence(p, campus)
    assert err.value.line == 2 and err.value.path == str(p)
    assert message in str(err.value)


@pytest.mark.parametrize("line,message", BAD[:3] + BAD[5:6])
def test_localize_exits_2_on_bad_input(tmp_path, capsys, line, message):
    p = tmp_path / "bad.jsonl"
    p.write_text(json.dumps(GOOD[0]).replace("224", "35") + "\n" + line + "\n")
    rc = main(["localize", "--graph", "campus", "--sequence", str(p), "--out", str(tmp_path / "r.jsonl")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{p}:2:" in err and message in err
    assert "Traceback" not in err


def test_missing_sequence_file_exits_2(tmp_path, capsys):
    rc = main(["localize", "--sequence", str(tmp_path / "nope.jsonl"), "--out", str(tmp_path / "r.jsonl")])
    assert rc == 2 and "not found" in capsys.readouterr().err


def test_result_writer_and_reader(tmp_path):
    p = tmp_path / "r.jsonl"
    with ResultWriter(p) as w:
        w.write({"event": 0, "node": 224, "heading": 0.41, "x": 1.0, "y": 2.0, "z": 3.0,
                 "confidence": 0.62, "converged": True})
    recs = read_results(p)
    assert recs[0]["node"] == 224 and recs[0]["converged"] is True
    p.write_text('{"node": 1}\n')
    with pytest.raises(SignlocError, match="integer event"):
        read_results(p)


def test_events_are_typed_dicts_of_a_discriminated_union():
    from signloc.sequence import EVENT_TYPES, parse_typed

    ev = parse_typed({"type": "action", "moves": ["left"], "frame": 7})
    assert ev == {"type": "action", "moves": ["LEFT"], "turn": 0.0}  # unknown fields dropped
    ev = parse_typed({"type": "odometry", "delta": [1, 0, 0, 0], "t": None})
    assert ev == {"type": "odometry", "delta": [1.0, 0.0, 0.0, 0.0]}
    cue = parse_typed({"type": "sign", "cues": [{"label": "Lib", "direction": "left"}]})["cues"][0]
    assert cue["directions"] == {"LEFT": 1.0}
    assert EVENT_TYPES == ("sign", "action", "odometry", "image")


@pytest.mark.parametrize("obj, message", [
    ({"type": "odometry", "delta": [0, float("nan"), 0, 0]}, "odometry delta[1]: must be a finite number"),
    ({"type": "odometry", "delta": ["1", 0, 0, 0]}, "odometry delta[0]: expected float, got str"),
    ({"type": "odometry", "delta": [0, 0, 0, 1e9]}, "not plausible"),
    ({"type": "action", "turn": True}, "action turn: expected float, got bool"),
    ({"type": "sign", "cues": [{"label": " ", "directions": {"LEFT": 1}}]}, "cues[0].label: must be a non-empty"),
    ({"type": "sign", "cues": [], "gt": {"node": 1.5}}, "gt.node: expected int or str, got float"),
    ({"type": "image", "path": 3}, "image path: expected str"),
    ([1], "an event must be a JSON object"),
])
def test_bad_events_name_the_field(obj, message):
    from signloc.sequence import parse_event

    with pytest.raises(ValueError) as exc:
        parse_event(obj)
    assert message in str(exc.value), str(exc.value)
