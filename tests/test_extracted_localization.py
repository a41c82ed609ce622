"""Localizing on a graph extracted from a rendered plan (real PP-OCR labels) vs its truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from signloc.eval.extracted_localization import compare
from signloc.eval.extraction import match_nodes
from signloc.graph.load import load_graph

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed, style", [(101, "venue"), (102, "lines")])
def test_extracted_graph_localizes_like_the_truth(tmp_path, seed, style):
    pytest.importorskip("signloc_plugins.spotters.ppocr")
    from signloc.mapping.floorplan import extract_floor
    from signloc.sim.render_plan import write_plan

    r = write_plan(tmp_path, seed, style)
    params = json.loads(Path(r["params"]).read_text())
    params["ocr"] = True
    extracted = extract_floor(r["image"], params).graph
    truth = load_graph(r["graph"])
    labelled = [n for n in extracted.labelled_nodes() if extracted.node(n)["kind"] == "place"]
    assert len(labelled) >= 0.8 * sum(1 for n in truth.labelled_nodes() if truth.node(n)["kind"] == "place")
    matched = match_nodes(extracted, truth)
    assert len(matched) >= 0.9 * len(truth)
    # no door where the plan draws none (plan 102 has a closed, unnamed void by a corridor)
    extra_portals = [n for n in extracted.nodes("portal") if n not in matched]
    assert extra_portals == []
    res = compare(truth, extracted, n=10, seed=3)
    assert res["truth"]["success_rate"] >= 0.9
    assert res["extracted"]["success_rate"] >= res["truth"]["success_rate"] - 0.1
    assert res["extracted"]["localized_by_sign_2"] >= res["truth"]["localized_by_sign_2"] - 0.2
