"""Sign detectors: text-cluster on a rendered scene, onnx with a model built by the test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from signloc.types import TextBox

DATA = Path(__file__).resolve().parent / "data" / "signs"


def _box(x0, y0, x1, y1, text):
    return TextBox(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32), text, 0.99)


def _iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_text_cluster_finds_panels_and_separates_signs():
    import cv2
    from signloc_plugins.detectors.text_cluster import TextClusterDetector

    img = np.full((400, 700, 3), (150, 170, 160), np.uint8)
    cv2.rectangle(img, (40, 40), (360, 220), (110, 50, 10), -1)   # navy panel, 3 lines + arrows
    cv2.rectangle(img, (420, 300), (660, 360), (240, 240, 240), -1)  # a white plate
    texts = [_box(120, 60, 330, 90, "Central Library"), _box(120, 110, 300, 140, "COM 3"),
             _box(120, 160, 340, 190, "Seminar Room 13"), _box(440, 315, 640, 345, "NO SMOKING")]
    for t in texts:
        x0, _, _, y1 = t.bbox
        col = (255, 255, 255) if x0 < 400 else (20, 20, 160)
        cv2.putText(img, t.text, (int(x0), int(y1) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.7, col, 2)
    regions = TextClusterDetector().detect(img, texts)
    assert len(regions) == 2
    big, small = regions
    assert _iou(big.box, (40, 40, 361, 221)) > 0.85, big.box  # the panel, arrows' column included
    assert [t.text for t in big.texts] == ["Central Library", "COM 3", "Seminar Room 13"]
    assert [t.text for t in small.texts] == ["NO SMOKING"]


@pytest.mark.slow
def test_text_cluster_on_rendered_scene():
    """Real OCR boxes of a committed image: the region covers the annotated panel."""
    import json

    import cv2
    from signloc_plugins.detectors.text_cluster import TextClusterDetector
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    from signloc.eval.signs import read_annotations

    lines = [json.loads(x) for x in (DATA / "annotations.jsonl").read_text().splitlines()]
    rec = next(r for r in lines if r["layout"] == "arrow-right")
    assert read_annotations(DATA / "annotations.jsonl")[rec["image"]]
    img = cv2.imread(str(DATA / rec["image"]))
    texts = PPOCRSpotter().spot(img)
    regions = TextClusterDetector().detect(img, texts)
    assert max(_iou(r.box, rec["panel"]) for r in regions) > 0.75


def _yolo_model(path: Path, rows: np.ndarray, size: int = 64) -> None:
    """An ONNX graph whose output is `rows` (1, N, C) plus 0 × mean(input) (so it is a real
    function of the image) — enough to test letterbox, scoring, NMS and mapping."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inp = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, size, size])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(rows.shape))
    nodes = [
        helper.make_node("Constant", [], ["rows"], value=numpy_helper.from_array(rows.astype(np.float32))),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Constant", [], ["zero"], value=numpy_helper.from_array(np.float32(0.0))),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["rows", "z"], ["output0"]),
    ]
    graph = helper.make_graph(nodes, "tiny_yolo", [inp], [out])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


@pytest.mark.slow
def test_onnx_detector_letterbox_scores_nms(tmp_path):
    from signloc_plugins.detectors.onnx_detector import OnnxDetector

    rows = np.array([[
        [32, 32, 20, 10, 0.9, 0.1, 0.95],   # kept: score 0.9 * 0.95
        [33, 32, 20, 10, 0.8, 0.1, 0.90],   # overlaps the first: suppressed by NMS
        [10, 40, 8, 8, 0.9, 0.9, 0.20],     # class 0 only: dropped when classes = [1]
        [50, 20, 6, 6, 0.1, 0.0, 0.99],     # low objectness
    ]], np.float32)
    model = tmp_path / "tiny.onnx"
    _yolo_model(model, rows)
    det = OnnxDetector(model=str(model), classes=[1], score_threshold=0.3)
    img = np.zeros((64, 128, 3), np.uint8)  # letterboxed to 64×64: scale 0.5, pad y 16
    texts = [_box(50, 24, 70, 40, "COM 3"), _box(0, 0, 10, 10, "far")]
    regions = det.detect(img, texts)
    assert len(regions) == 1
    r = regions[0]
    assert r.score == pytest.approx(0.855, abs=1e-3)
    assert r.box == pytest.approx((44.0, 22.0, 84.0, 42.0), abs=0.5)
    assert [t.text for t in r.texts] == ["COM 3"]
    det_all = OnnxDetector(model=str(model), score_threshold=0.3)
    assert len(det_all.detect(img, [])) == 2


def test_onnx_detector_yolov8_layout_and_errors(tmp_path):
    from signloc_plugins.detectors.onnx_detector import OnnxDetector

    from signloc.errors import SignlocError

    rows = np.zeros((1, 6, 40), np.float32)  # (1, C, N): 4 box values + 2 classes, 40 anchors
    rows[0, :, 3] = [32, 32, 16, 16, 0.1, 0.8]
    model = tmp_path / "v8.onnx"
    _yolo_model(model, rows)
    regions = OnnxDetector(model=str(model), layout="xywh-classes").detect(np.zeros((64, 64, 3), np.uint8), [])
    assert len(regions) == 1 and regions[0].box == pytest.approx((24, 24, 40, 40), abs=0.5)
    with pytest.raises(SignlocError, match="not found"):
        OnnxDetector(model=str(tmp_path / "none.onnx"))
    with pytest.raises(ValueError, match="layout"):
        OnnxDetector(model=str(model), layout="xyxy")
    (tmp_path / "bad.onnx").write_bytes(b"not a model")
    with pytest.raises(SignlocError, match="cannot load ONNX model"):
        OnnxDetector(model=str(tmp_path / "bad.onnx")).detect(np.zeros((64, 64, 3), np.uint8), [])


def test_detector_plugins_registered():
    from signloc.registry import Registry

    reg = Registry()
    assert {"text-cluster", "onnx"} <= set(reg.names("sign_detector"))
    assert "ppocr" in reg.names("text_spotter") and "offline" in reg.names("sign_parser")


@pytest.mark.slow
def test_onnx_detector_from_config_relative_model(tmp_path, campus):
    """The onnx plugin through the config and the pipeline: model path relative to the
    config file; the pipeline parses the region it returns."""
    import cv2

    from signloc.config import load_config
    from signloc.signs.pipeline import SignPipeline

    rows = np.array([[[320, 320, 640, 480, 0.9, 0.99]]], np.float32)  # the 640×480 frame, letterboxed
    (tmp_path / "models").mkdir()
    _yolo_model(tmp_path / "models" / "whole.onnx", rows, size=640)
    cfg_path = tmp_path / "c.toml"
    cfg_path.write_text('[sign_detector]\nplugin = "onnx"\nmodel = "models/whole.onnx"\n'
                        '[sign_parser]\nplugin = "offline"\n')
    pipe = SignPipeline(load_config(cfg_path), campus).prepare()
    name = sorted(p.name for p in DATA.glob("*.jpg"))[0]
    img = cv2.imread(str(DATA / name))
    r = pipe.process(DATA / name)
    assert r.error is None and r.cues
    assert r.signs[0]["box"] == pytest.approx([0, 0, img.shape[1], img.shape[0]], abs=1)


@pytest.mark.slow
def test_text_cluster_panels_around_small_text(shared_data):
    """Text 6–10 px high (a far sign, a low-resolution frame): the panel is found in an
    enlarged window, so the blade reaches its arrow or pictogram beside the text. At
    native size a 3×3 opening cut the blade apart and the region shrank to the text box
    (real_001: x0 46 instead of 26; the rendered set at 1/5 scale: 23 of 30 panels found
    instead of 27)."""
    import json

    import cv2
    from signloc_plugins.detectors.text_cluster import TextClusterDetector
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    spot, det = PPOCRSpotter(), TextClusterDetector()
    folder = shared_data / "signs" / "real_dev"
    # French finger-posts, blades 10-13 px high: the green ↑ at x 28-36, the train pictogram at x 58-66
    for image, word, blade_x0 in (("real_001.jpg", "ostr", 30), ("real_002.jpg", "SNCF", 60)):
        img = cv2.imread(str(folder / image))
        regions = [r for r in det.detect(img, spot.spot(img)) if any(word in t.text for t in r.texts)]
        assert len(regions) == 1 and regions[0].box[0] <= blade_x0, (image, [r.box for r in regions])
    found = 0
    for rec in (json.loads(x) for x in (DATA / "annotations.jsonl").read_text().splitlines()):
        img = cv2.resize(cv2.imread(str(DATA / rec["image"])), None, fx=0.2, fy=0.2, interpolation=cv2.INTER_AREA)
        panel = [v * 0.2 for v in rec["panel"]]
        found += max([_iou(r.box, panel) for r in det.detect(img, spot.spot(img))] or [0.0]) > 0.75
    assert found >= 26, found


def test_text_cluster_keeps_a_plaque_inside_a_facade_apart():
    """real_014: the colour region of a facade lettering is the whole frame, and a pylon's
    plaque inside it is a sign of its own: it is not merged into the facade's region, and
    its lines go to the plaque's region only. Regions of comparable size on one panel merge."""
    from signloc_plugins.detectors.text_cluster import _merge

    from signloc.types import SignRegion

    facade, plaque = SignRegion((0, 0, 1600, 655), 0.5), SignRegion((1270, 364, 1365, 386), 0.7)
    assert len(_merge([facade, plaque])) == 2
    assert len(_merge([SignRegion((0, 0, 300, 200), 0.5), SignRegion((20, 20, 280, 150), 0.7)])) == 1


def test_text_cluster_gives_each_line_to_the_smallest_region():
    from signloc_plugins.detectors.text_cluster import TextClusterDetector

    img = np.full((600, 1000, 3), (200, 200, 200), np.uint8)
    img[400:440, 700:860] = (250, 250, 250)  # a white plaque on the grey facade
    big = _box(100, 100, 700, 300, "quantum")
    small = _box(710, 410, 850, 430, "Garmin GmbH")
    for b, ink in ((big, (255, 255, 255)), (small, (30, 30, 30))):
        x0, y0, x1, y1 = (int(v) for v in b.bbox)
        img[y0 + 4:y1 - 4:3, x0 + 4:x1 - 4:5] = ink
    regions = TextClusterDetector().detect(img, [big, small])
    owners = [[t.text for t in r.texts] for r in regions]
    assert ["Garmin GmbH"] in owners and all(len(o) == 1 for o in owners), (owners, [r.box for r in regions])


def _panel_scene():
    """A dark panel with two rows far apart (each under a row the OCR did not read, drawn
    as blurred blobs) above a second dark panel, a strip of wall between them."""
    import cv2

    img = np.full((420, 300, 3), (200, 205, 210), np.uint8)
    cv2.rectangle(img, (40, 20), (260, 250), (35, 30, 30), -1)    # the sign
    cv2.rectangle(img, (40, 300), (260, 400), (35, 30, 30), -1)   # another sign below the wall strip
    texts = [_box(60, 40, 200, 60, "Library"), _box(60, 150, 220, 170, "Gourmet Street"),
             _box(60, 330, 200, 350, "Parking")]
    for t in texts:
        x0, _, _, y1 = (int(v) for v in t.bbox)
        cv2.putText(img, t.text, (x0, y1 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (240, 240, 240), 1)
    for y in (95, 120):  # rows of another script between the names, not read
        img[y:y + 8, 60:190:6] = (150, 150, 150)
    return img, texts


def test_text_cluster_joins_rows_of_one_panel_not_two_signs():
    """Rows of one sign set far apart (another script's row between each name) came out as
    regions of their own, each a part of the sign (real_015's ROUTE 7 panel: its chevron
    in one region, the names it points for in the next): regions stacked on one panel are
    one sign; a sign below it, with wall between, stays apart."""
    from signloc_plugins.detectors.text_cluster import TextClusterDetector

    img, texts = _panel_scene()
    regions = TextClusterDetector().detect(img, texts)
    owners = sorted(sorted(t.text for t in r.texts) for r in regions)
    assert owners == [["Gourmet Street", "Library"], ["Parking"]], (owners, [r.box for r in regions])
    # without the join the first sign is two regions (the rows are > max_line_gap apart)
    det = TextClusterDetector()
    det._join_rows = lambda image, regs: regs  # type: ignore[method-assign]
    assert len(det.detect(img, texts)) == 3


@pytest.mark.slow
def test_text_cluster_real_mall_panel_is_one_sign(shared_data):
    """real_015: after the panel's second read, the ROUTE 7 panel's rows ("ROUTE7", the
    names under it) are one sign region, apart from the poster below it."""
    import cv2
    from signloc_plugins.detectors.text_cluster import TextClusterDetector
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    spot = PPOCRSpotter(threads=1)
    img = cv2.imread(str(shared_data / "signs" / "real_dev" / "real_015.jpg"))
    texts = spot.refine(img, spot.spot(img))
    regions = TextClusterDetector().detect(img, texts)
    panel = [r for r in regions if any(t.text.replace(" ", "") == "ROUTE7" for t in r.texts)]
    assert len(panel) == 1, [(r.box, [t.text for t in r.texts]) for r in regions]
    names = [t.text for t in panel[0].texts]
    assert any("Street" in n for n in names) and not any("OFF" in n for n in names), names
