"""Extraction on rendered plans (ground truth known) and the metrics themselves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from signloc.eval.extraction import evaluate, match_nodes
from signloc.graph.load import load_graph
from signloc.mapping.floorplan import extract_floor
from signloc.sim.render_plan import generate_plan, plan_graph, write_plan


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    out = tmp_path_factory.mktemp("plans")
    return [write_plan(out, seed, style) for seed in (11, 12) for style in ("lines", "venue")]


def test_ground_truth_graph_is_consistent(plans):
    for r in plans:
        g = load_graph(r["graph"])
        c = g.counts()["nodes"]
        assert c["place"] == c["portal"] > 5 and c["floor"] == 1
        # every place reachable: its portal joins the walkable graph
        for p in g.nodes("place"):
            (portal,) = [v for _, v, d in g.g.out_edges(p, data=True) if d["kind"] == "access"]
            assert any(d["kind"] == "path" for _, _, d in g.g.out_edges(portal, data=True))
        cats = {g.node(p).get("category") for p in g.nodes("place")}
        assert {"stairs", "lift", "room"} <= cats


@pytest.mark.parametrize("i", range(4))
@pytest.mark.slow
def test_rendered_plan_nodes_recovered(plans, i):
    r = plans[i]
    params = json.loads(open(r["params"]).read())
    ex = extract_floor(r["image"], params)
    res = evaluate(ex.graph, load_graph(r["graph"]), tol=1.5)
    assert res["node_recall"] >= 0.9, res
    assert res["node_precision"] >= 0.75, res
    assert res["edge_recall"] >= 0.85, res
    assert res["dir8_agreement"] >= 0.85, res
    # stairs and the lift are recognised by their symbols
    cats = [ex.graph.node(n).get("category") for n in ex.graph.nodes("place")]
    assert "stairs" in cats and "lift" in cats
    # the graph is metric in the truth frame and every node knows its floor
    assert all(d.get("floor") == "F0" for _, d in ex.graph.g.nodes(data=True))
    # the frame maps back to the image (used by the overlay)
    pos = np.array([ex.graph.node(n)["pos"][:2] for n in ex.graph.nodes("place")])
    back = ex.frame.xy(ex.frame.px(pos))
    assert np.allclose(back, pos)


@pytest.mark.slow
def test_overlay_drawn(plans, tmp_path):
    from signloc.mapping.floorplan.overlay import draw_overlay

    r = plans[1]
    ex = extract_floor(r["image"], json.loads(open(r["params"]).read()))
    img = draw_overlay(ex, tmp_path / "o.png")
    assert (tmp_path / "o.png").is_file() and img.shape[:2] == ex.raster.rgb.shape[:2]


def test_match_nodes_is_one_to_one_and_respects_tolerance():
    truth = plan_graph(generate_plan(3, "L"))
    ext = plan_graph(generate_plan(3, "L"))
    rng = np.random.default_rng(0)
    for n in list(ext.g.nodes):
        ext.update_node(n, pos=[v + float(rng.normal(0, 0.3)) if k < 2 else v
                                for k, v in enumerate(ext.node(n)["pos"])])
    m = match_nodes(ext, truth, tol=1.5)
    assert len(set(m.values())) == len(m)
    assert len(m) >= 0.95 * sum(1 for n in truth.g.nodes if truth.node(n)["kind"] != "floor")
    # shifted far away: nothing matches
    for n in ext.g.nodes:
        ext.g.nodes[n]["pos"][0] += 50.0
    assert match_nodes(ext, truth, tol=1.5) == {}
    res = evaluate(truth, truth)
    assert res["node_precision"] == res["node_recall"] == res["edge_recall"] == 1.0
    assert res["dir8_agreement"] == 1.0 and res["label_accuracy"] == 1.0


def test_render_plan_cli(tmp_path, capsys):
    from signloc.cli import main

    assert main(["render-plan", "--out", str(tmp_path), "--seed", "4", "--style", "all"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert {r["style"] for r in lines} == {"lines", "venue"}
    assert (tmp_path / "plan_4_venue.png").is_file()
    assert main(["render-plan", "--out", str(tmp_path), "--style", "nope"]) == 2


def test_frame_flips_y_and_applies_north():
    from signloc.mapping.floorplan.graph_build import Frame

    f = Frame(px_per_m=20.0, north_deg=0.0)
    # image y points down: a pixel below the origin is south (negative y)
    assert np.allclose(f.xy(np.array([[40.0, 60.0]])), [[2.0, -3.0]])
    f = Frame(px_per_m=20.0, north_deg=90.0, origin=(100.0, 50.0))
    # the image's up points east: one metre up in the image is +x in the world
    d = f.xy(np.array([[0.0, -20.0]])) - f.xy(np.array([[0.0, 0.0]]))
    assert np.allclose(d, [[1.0, 0.0]])
    pts = np.random.default_rng(1).uniform(-500, 500, (20, 2))
    assert np.allclose(f.px(f.xy(pts)), pts)
    from shapely.geometry import Point

    assert np.allclose(f.geom(Point(0, -20)).coords[0], f.xy(np.array([[0.0, -20.0]]))[0])


@pytest.mark.slow
def test_jpeg_compressed_venue_map(plans, tmp_path):
    """JPEG noise and ringing must not split rooms or lose the corridor colour."""
    from PIL import Image

    r = plans[1]  # a venue-style plan
    jpg = tmp_path / "plan.jpg"
    Image.open(r["image"]).convert("RGB").save(jpg, quality=60)
    ex = extract_floor(jpg, json.loads(open(r["params"]).read()))
    res = evaluate(ex.graph, load_graph(r["graph"]), tol=1.5)
    assert res["node_recall"] >= 0.9 and res["node_precision"] >= 0.85, res


def test_scale_bar_label_values():
    from signloc.mapping.floorplan.scale import scale_bar_value

    assert scale_bar_value("10 m") == 10.0
    assert scale_bar_value("0 5 10 m") == 10.0
    assert scale_bar_value("2,5m") == 2.5
    assert scale_bar_value("Room 10") is None and scale_bar_value("10 min") is None


@pytest.mark.slow
def test_scale_read_from_a_scale_bar(tmp_path):
    """Without px_per_m, a "10 m" label beside a bar gives the scale (OCR injected)."""
    from signloc.types import TextBox

    r = write_plan(tmp_path, 9, "venue", scale_bar=True)
    params = json.loads(open(r["params"]).read())
    bx0, by0, bx1, by1 = params.pop("scale_bar")
    true_ppm = params.pop("px_per_m")
    yc = (by0 + by1) / 2

    class Spotter:  # what OCR reads there: the bar's label to the right of its end
        def spot(self, image):
            q = np.array([[bx1 + 10, yc - 8], [bx1 + 55, yc - 8], [bx1 + 55, yc + 8],
                          [bx1 + 10, yc + 8]], float)
            return [TextBox(q, "10 m", 0.95)]

    ex = extract_floor(r["image"], params, spotter=Spotter())
    assert ex.graph.meta["scale_source"] == "scale bar"
    assert ex.graph.meta["px_per_m"] == pytest.approx(true_ppm, rel=0.03)
    res = evaluate(ex.graph, load_graph(r["graph"]), tol=1.5)
    assert res["node_recall"] >= 0.9, res
