"""Bad input to the floor-plan map source: clear messages, never a traceback."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from signloc.errors import SignlocError
from signloc.registry import get_registry


def _src(**params):
    return get_registry().create("map_source", "floorplan", params)


def test_plugin_is_registered_with_image_suffixes():
    info = get_registry().info("map_source", "floorplan")
    assert {".png", ".jpg", ".jpeg", ".tif"} <= set(info.factory.suffixes)


def test_not_an_image(tmp_path):
    p = tmp_path / "plan.png"
    p.write_text("this is not a png")
    with pytest.raises(SignlocError, match="not a readable image") as e:
        _src(px_per_m=20).load(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("value,what", [(255, "blank"), (0, "ink")])
def test_blank_and_black_plans(tmp_path, value, what):
    p = tmp_path / f"plan_{value}.png"
    Image.fromarray(np.full((300, 400, 3), value, np.uint8)).save(p)
    with pytest.raises(SignlocError, match=what):
        _src(px_per_m=20).load(p)


def test_no_walkable_area(tmp_path):
    img = np.full((300, 400, 3), 255, np.uint8)
    img[100:104, 50:350] = 0  # one lonely wall
    p = tmp_path / "wall.png"
    Image.fromarray(img).save(p)
    with pytest.raises(SignlocError, match="no walkable area"):
        _src(px_per_m=20, walkable_color="none").load(p)


def test_bad_parameters():
    with pytest.raises(SignlocError, match="unknown floor-plan parameter 'nonsense'"):
        _src(nonsense=1)
    with pytest.raises(SignlocError, match="walkable_color"):
        _src(walkable_color="#zzzzzz")
    with pytest.raises(SignlocError, match="px_per_m"):
        _src(px_per_m=-3)


@pytest.mark.slow
def test_optional_steps_fail_clearly_when_missing(tmp_path, monkeypatch):
    from signloc.sim.render_plan import write_plan

    r = write_plan(tmp_path, 1, "lines")
    reg = get_registry()
    if "ppocr" not in reg.names("text_spotter"):
        with pytest.raises(SignlocError, match="ocr = true needs the text spotter"):
            _src(px_per_m=20, ocr=True).load(r["image"])
    with pytest.raises(SignlocError, match="vlm"):
        _src(px_per_m=20, vlm=True).load(r["image"])


@pytest.mark.slow
def test_injected_spotter_gives_labels_and_erases_text(tmp_path):
    """Any object with spot() can be injected; its boxes label the rooms they fall in."""
    import json

    from signloc.graph.load import load_graph
    from signloc.mapping.floorplan import extract_floor
    from signloc.sim.render_plan import write_plan
    from signloc.types import TextBox

    r = write_plan(tmp_path, 2, "venue")
    params = json.loads(open(r["params"]).read())
    truth = load_graph(r["graph"])
    ox, oy = params["origin"]
    ppm = params["px_per_m"]

    class Oracle:  # reads the truth labels at the room centres, like a perfect OCR
        def spot(self, image):
            out = []
            for n in truth.nodes("place"):
                x, y, _ = truth.node(n)["pos"]
                c, rr = (x - ox) * ppm, (oy - y) * ppm
                quad = np.array([[c - 20, rr - 6], [c + 20, rr - 6], [c + 20, rr + 6],
                                 [c - 20, rr + 6]])
                out.append(TextBox(quad, truth.node(n)["label"], 0.99))
            return out

    ex = extract_floor(r["image"], params, spotter=Oracle())
    from signloc.eval.extraction import evaluate

    res = evaluate(ex.graph, truth)
    assert res["label_accuracy"] >= 0.85
    cats = {ex.graph.node(n).get("category") for n in ex.graph.nodes("place")}
    assert {"stairs", "lift"} <= cats


@pytest.mark.slow
def test_ppocr_labels_rendered_plan(tmp_path):
    pytest.importorskip("signloc_plugins.spotters.ppocr")
    import json

    from signloc.eval.extraction import evaluate
    from signloc.graph.load import load_graph
    from signloc.mapping.floorplan import extract_floor
    from signloc.sim.render_plan import write_plan

    r = write_plan(tmp_path, 3, "lines")
    params = json.loads(open(r["params"]).read())
    ex = extract_floor(r["image"], {**params, "ocr": True})
    res = evaluate(ex.graph, load_graph(r["graph"]))
    assert res["label_accuracy"] >= 0.8, res


@pytest.mark.slow
def test_graph_info_warns_when_the_scale_is_assumed(tmp_path, capsys):
    from signloc.cli import main
    from signloc.sim.render_plan import write_plan

    r = write_plan(tmp_path, 102, "lines")
    assert main(["graph", "info", r["image"]]) == 0
    err = capsys.readouterr().err
    assert "warning: scale assumed (10 px/m)" in err


@pytest.mark.parametrize("params, words", [
    ({"z": float("nan")}, "map_source.z: must be a number, got nan"),
    ({"north_deg": True}, "map_source.north_deg: expected float, got bool"),
    ({"ink_threshold": 300}, "map_source.ink_threshold: must be <= 255"),
    ({"assume_doors": "some"}, "map_source.assume_doors: must be 'labelled', 'all' or 'none'"),
    ({"outline_walls": "yes"}, "map_source.outline_walls: must be True, False or 'auto'"),
    ({"origin": [1, "a"]}, "map_source.origin[1]: expected float"),
    ({"footprint_px": [[0, 0], [1, 0]]}, "map_source.footprint_px: must be a polygon"),
])
def test_parameter_messages_name_the_key(params, words):
    from signloc.mapping.floorplan import FloorplanParams

    with pytest.raises(SignlocError) as exc:
        FloorplanParams.from_dict(params)
    assert words in str(exc.value), str(exc.value)
    assert FloorplanParams.from_dict({"crop_span_m": float("inf"), "origin": [1, 2]}).origin == (1.0, 2.0)


@pytest.mark.parametrize("params", [{"door_swing_min_m": 1.5}, {"door_swing_min_m": 0.9, "door_swing_max_m": 0.7}])
def test_door_swing_range_is_checked_against_the_default_too(params):
    """A minimum leaf above the maximum, given or default, is refused naming the key."""
    from signloc.mapping.floorplan.params import FloorplanParams

    with pytest.raises(SignlocError, match="door_swing_max_m: must be at least door_swing_min_m"):
        FloorplanParams.from_dict(params)
