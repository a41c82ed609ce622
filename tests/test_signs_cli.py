"""parse-sign, eval-signs and render-signs through the real command line entry point."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from signloc.cli import main

DATA = Path(__file__).resolve().parent / "data" / "signs"


@pytest.mark.slow
def test_eval_signs_cli_table_json_and_failures(tmp_path, capsys):
    lines = (DATA / "annotations.jsonl").read_text().splitlines()[:3]
    images = tmp_path / "imgs"
    images.mkdir()
    for rec in map(json.loads, lines):
        shutil.copy(DATA / rec["image"], images / rec["image"])
    (images / "broken.jpg").write_text("no image here")
    lines.append(json.dumps({"image": "broken.jpg", "cues": [{"label": "COM 3", "direction": "LEFT"}]}))
    lines.append(json.dumps({"image": "absent.jpg", "cues": [{"label": "COM 3", "direction": "LEFT"}]}))
    ann = tmp_path / "ann.jsonl"
    ann.write_text("\n".join(lines) + "\n")
    out = tmp_path / "m.json"
    rc = main(["eval-signs", "--images", str(images), "--annotations", str(ann), "--json", str(out),
               "--graph", "campus", "--details"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "Cue precision" in text and "Sign accuracy" in text and "failed frames: 2" in text
    assert "not an image" in text and "not found" in text
    m = json.loads(out.read_text())
    assert set(m) >= {"cue_precision", "cue_recall", "sign_accuracy", "images", "failed"}
    assert m["images"] == 5 and m["failed"] == 2
    assert m["cue_precision"] >= 0.85 and m["sign_accuracy"] <= 0.6  # 2 of 5 signs failed
    # the two failed frames' cues are "label not read"; --details names them per image
    assert m["errors"]["label not read"] >= 2 and set(m["errors"]) >= {"spurious", "split", "merged"}
    assert "errors: label not read" in text
    assert "broken.jpg: 0/1 correct" in text and "absent.jpg: 0/1 correct" in text
    assert m["per_image"]["broken.jpg"]["errors"] == ["missed 'COM 3' (LEFT)"]


def test_eval_signs_bad_annotations(tmp_path, capsys):
    ann = tmp_path / "a.jsonl"
    ann.write_text('{"image": "x.jpg", "cues": []}\n{"image": "y.jpg", "cues": [{"label": "A", "direction": "SIDEWAYS"}]}\n')
    rc = main(["eval-signs", "--images", str(tmp_path), "--annotations", str(ann)])
    err = capsys.readouterr().err
    assert rc == 2 and "a.jsonl:2" in err


@pytest.mark.slow
def test_parse_sign_needs_no_graph(tmp_path, capsys, monkeypatch):
    """With no --graph (and no [graph] default in a config) no map is loaded: labels stay
    as read, nothing is shortlisted out; --graph snaps them to places; --no-graph wins
    over a config that names one."""
    import signloc.graph.load as gl

    loaded = []
    real_load = gl.load_graph
    monkeypatch.setattr(gl, "load_graph", lambda name, *a, **k: loaded.append(name) or real_load(name, *a, **k))
    rec = json.loads((DATA / "annotations.jsonl").read_text().splitlines()[0])
    assert main(["parse-sign", str(DATA / rec["image"])]) == 0
    out = json.loads(capsys.readouterr().out)
    assert loaded == [] and out["skipped"] is None
    cues = [c for s in out["signs"] for c in s["cues"]]
    assert cues and all(c.get("place") is None for c in cues)
    assert main(["parse-sign", str(DATA / rec["image"]), "--graph", "campus"]) == 0
    snapped = [c for s in json.loads(capsys.readouterr().out)["signs"] for c in s["cues"]]
    assert loaded == ["campus"] and any(c.get("place") is not None for c in snapped)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[graph]\ndefault = "campus"\n')
    assert main(["parse-sign", str(DATA / rec["image"]), "--config", str(cfg), "--no-graph"]) == 0
    capsys.readouterr()
    assert loaded == ["campus"]
    assert main(["parse-sign", str(DATA / rec["image"]), "--config", str(cfg)]) == 0
    capsys.readouterr()
    assert loaded == ["campus", "campus"]


@pytest.mark.slow
def test_parse_sign_cli(tmp_path, capsys):
    name = json.loads((DATA / "annotations.jsonl").read_text().splitlines()[0])["image"]
    assert main(["parse-sign", str(DATA / name)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["image"] == name and out["skipped"] is None and out["signs"][0]["cues"]
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG garbage")
    assert main(["parse-sign", str(bad)]) == 2
    cap = capsys.readouterr()
    assert json.loads(cap.out)["skipped"] and "bad.png" in cap.err


def test_render_signs_cli_and_sequence_images(tmp_path, campus, capsys):
    from signloc.eval.signs import read_annotations
    from signloc.sim.render_signs import render_sequence_images

    assert main(["render-signs", "--out", str(tmp_path / "r"), "--n", "3", "--seed", "5", "--no-sign", "1"]) == 0
    truth = read_annotations(tmp_path / "r" / "annotations.jsonl")
    assert len(truth) == 4 and sum(1 for v in truth.values() if not v) == 1
    for name, cues in truth.items():
        assert (tmp_path / "r" / name).stat().st_size > 1000
        labels = {str(campus.node(n)["label"]) for n in campus.labelled_nodes()}
        assert all(lab in labels for lab, _ in cues)
    assert main(["render-signs", "--out", str(tmp_path / "x"), "--size", "big"]) == 2
    events = [{"type": "sign", "cues": [{"label": "COM 3", "directions": {"LEFT": 0.7, "STRAIGHT-LEFT": 0.3}}],
               "gt": {"node": 1, "heading": 0.0}, "t": 1.0},
              {"type": "action", "moves": ["STRAIGHT"]}]
    out = render_sequence_images(events, campus, tmp_path / "seq" / "frames", seed=1, size=(640, 360))
    assert out[1] == events[1]
    assert out[0]["type"] == "image" and out[0]["gt"] == events[0]["gt"] and out[0]["t"] == 1.0
    assert (tmp_path / "seq" / out[0]["path"]).is_file()
    assert out[0]["truth"] == [{"label": "COM 3", "direction": "LEFT"}]


def test_renderer_wraps_long_labels_and_annotates_exactly():
    import numpy as np

    from signloc.sim.render_signs import _wrap, render_panel, render_sign

    assert _wrap("Executive Education Room (Alpha) B1-27", 24) == ["Executive Education", "Room (Alpha) B1-27"]
    assert _wrap("COM 3", 24) == ["COM 3"]
    rng = np.random.default_rng(0)
    cues = [("Executive Education Room (Alpha) B1-27", "LEFT"), ("COM 3", "UP")]
    for layout in ("arrow-left", "arrow-right", "grouped", "icons"):
        panel, style = render_panel(cues, rng, layout=layout)
        assert panel.ndim == 3 and style["layout"] == layout
    sign = render_sign([("COM 3", "LOCATIONAL")], rng, size=(320, 240))
    assert sign.layout == "plaque" and sign.image.shape == (240, 320, 3)
    x0, y0, x1, y1 = sign.panel_box
    assert 0 <= x0 < x1 <= 320 and 0 <= y0 < y1 <= 240
    assert sign.annotation("a.jpg")["cues"] == [{"label": "COM 3", "direction": "LOCATIONAL"}]
