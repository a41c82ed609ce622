"""End to end: rendered sign images in a sequence, read by the real pipeline (PP-OCR,
text-cluster, offline parser) inside `signloc localize`."""

from __future__ import annotations

import json

import pytest

from signloc.cli import main
from signloc.graph.load import load_graph
from signloc.sequence import write_sequence
from signloc.sim.simulate import simulate

pytestmark = pytest.mark.slow


def test_localize_image_events_with_the_offline_parser(tmp_path):
    pytest.importorskip("signloc_plugins.spotters.ppocr")
    from signloc.sim.render_signs import render_sequence_images

    graph = load_graph("campus")
    seq = simulate(graph, n=1, signs=4, noise="clean", seed=11)[0]
    events = render_sequence_images(seq, graph, tmp_path / "frames", seed=3)
    events = [{k: v for k, v in e.items() if k != "truth"} for e in events]
    # a frame without any sign, and an unreadable one: both count as "no sign"
    (tmp_path / "frames" / "broken.jpg").write_bytes(b"not an image")
    events.insert(2, {"type": "image", "path": "frames/broken.jpg"})
    seq_path = tmp_path / "seq.jsonl"
    write_sequence(seq_path, events)
    out = tmp_path / "res.jsonl"
    rc = main(["localize", "--graph", "campus", "--sequence", str(seq_path), "--out", str(out),
               "--set", 'sign_parser.plugin="offline"'])
    assert rc == 0
    recs = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(recs) == 5
    broken = next(r for r in recs if r["event"] == 2)
    assert broken["ignored"] is True and "not an image" in broken["error"]
    signed = [r for r in recs if r["event"] != 2]
    assert not any(r.get("ignored") for r in signed)  # every rendered sign was read
    last, gt = signed[-1], [e["gt"] for e in events if e.get("gt")][-1]
    assert last["node"] == gt["node"] and last["converged"]
