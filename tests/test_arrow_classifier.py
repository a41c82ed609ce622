"""The learned arrow check of the offline parser: the shipped classifier on held-out
rendered crops, its training script, its part in `find_arrows`, and the real case it fixes."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from signloc_plugins.parsers.offline.arrow_model import (
    MODEL_PATH,
    NONE,
    class_angle,
    classify,
    glyph_patch,
)
from signloc_plugins.parsers.offline.arrows import _LearnedCheck, find_arrows

from signloc.directions import PLANAR
from signloc.sim.arrow_crops import render_crops
from signloc.sim.render_signs import arrow_polygon, direction_image_angle
from signloc.types import TextBox
from tests.conftest import ROOT


def _patches(crops):
    return np.stack([glyph_patch(c.grey.astype(np.float32), c.sub, c.x, c.y) for c in crops])


def test_classifier_on_held_out_rendered_crops():
    """Crops of a seed the model never saw (training used 0, its held-out check 1000):
    arrows of every style, 5–40 px, blurred, noisy, at an angle; and glyphs that are none."""
    crops = render_crops(500, seed=4321)
    y = np.array([c.label for c in crops])
    pred = np.argmax(classify(_patches(crops)), axis=1)
    arrow = y != NONE
    assert arrow.sum() > 200 and (~arrow).sum() > 120
    assert np.mean(pred[arrow] == y[arrow]) >= 0.88
    assert np.mean(pred[~arrow] != NONE) <= 0.12
    # a wrong direction is rare, and one 135° or more off rarer still
    wrong = arrow & (pred != y) & (pred != NONE)
    assert wrong.sum() <= 0.05 * arrow.sum()
    assert np.sum(np.abs((pred[wrong] - y[wrong] + 4) % 8 - 4) >= 3) <= 0.01 * arrow.sum()


def test_training_script_runs_and_is_reproducible(tmp_path):
    """A tiny configuration of scripts/train_arrow_classifier.py: it writes an ONNX model
    OpenCV runs, and the same seed gives the same file."""
    spec = importlib.util.spec_from_file_location("train_arrow_classifier", ROOT / "scripts" / "train_arrow_classifier.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    outs = []
    for name in ("a.onnx", "b.onnx"):
        out = tmp_path / name
        assert mod.main(["--train", "300", "--test", "60", "--epochs", "2", "--hidden", "16", "--out", str(out)]) == 0
        outs.append(out)
    assert outs[0].read_bytes() == outs[1].read_bytes()
    p = classify(_patches(render_crops(20, seed=7)), path=outs[0])
    assert p.shape == (20, NONE + 1) and np.allclose(p.sum(axis=1), 1.0, atol=1e-4)
    assert MODEL_PATH.stat().st_size < 1_000_000  # the shipped model stays small


def _arrow_sub(direction: str, size: int = 60):
    """A clean filled arrow on a grey panel: (grey image, its mask, x, y)."""
    import cv2

    img = np.full((size + 40, size + 40), 60, np.uint8)
    c = (size + 40) / 2
    pts = arrow_polygon((c, c), size, direction_image_angle(direction), "standard")
    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], 230, cv2.LINE_AA, shift=4)
    mask = (img > 145).astype(np.uint8)
    ys, xs = np.nonzero(mask)
    x0, y0 = int(xs.min()), int(ys.min())
    return img, mask[y0:ys.max() + 1, x0:xs.max() + 1], x0, y0


@pytest.mark.parametrize("direction", ["STRAIGHT", "LEFT", "BACK-RIGHT"])
def test_learned_check_overrules_a_doubtful_wrong_reading(direction):
    img, sub, x, y = _arrow_sub(direction)
    check = _LearnedCheck(img)
    right = class_angle(PLANAR.index(direction))
    wrong = right + math.pi
    got = check.check(sub, x, y, (wrong, 0.3))  # a doubtful reading the wrong way round
    assert got is not None and abs(math.remainder(got[0] - right, 2 * math.pi)) < 1e-6
    assert check.check(sub, x, y, (wrong, 0.9)) == (wrong, 0.9)  # a clear reading stands
    assert check.check(sub, x, y, (right + 0.05, 0.3)) == (right + 0.05, 0.3)  # agreement stands


def _text_and_arrow(arrow_colour):
    """A white plate with black text and an up-arrow in `arrow_colour` left of it."""
    import cv2

    img = np.full((90, 330, 3), 235, np.uint8)
    cv2.putText(img, "Library", (110, 60), cv2.FONT_HERSHEY_SIMPLEX, 1.3, (20, 20, 20), 3, cv2.LINE_AA)
    pts = arrow_polygon((60, 45), 50, direction_image_angle("STRAIGHT"), "standard")
    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], arrow_colour, cv2.LINE_AA, shift=4)
    quad = np.array([[105, 25], [270, 25], [270, 68], [105, 68]], np.float32)
    return img, [TextBox(quad, "Library", 0.99)]


def test_arrow_in_another_colour_than_the_text():
    """A green arrow beside black text: the ink test alone rejects it (a coloured emblem);
    the classifier reads it as the same arrow, so it stays."""
    img, texts = _text_and_arrow((60, 140, 0))  # BGR: green
    assert find_arrows(img, texts, learned_check=False) == []
    arrows = find_arrows(img, texts)
    assert [a.direction for a in arrows] == ["STRAIGHT"]


def test_without_the_model_the_shape_rules_read_alone(monkeypatch, tmp_path, caplog):
    """A broken install (model file missing) is no failure: the rules read alone, and the
    log says so."""
    from signloc_plugins.parsers.offline import arrow_model

    monkeypatch.setattr(arrow_model, "MODEL_PATH", tmp_path / "missing.onnx")
    img, texts = _text_and_arrow((60, 140, 0))
    assert find_arrows(img, texts) == []
    img, texts = _text_and_arrow((20, 20, 20))
    assert [a.direction for a in find_arrows(img, texts)] == ["STRAIGHT"]
    assert "not loaded" in caplog.text


def test_coloured_blob_beside_text_stays_rejected():
    import cv2

    img, texts = _text_and_arrow((235, 235, 235))  # no arrow
    cv2.circle(img, (60, 45), 22, (0, 0, 200), -1)  # a red disk (an emblem)
    assert find_arrows(img, texts) == []


@pytest.mark.slow
def test_real_small_green_arrow(shared_data):
    """real_001: an 8 px green ↑ beside grey text on a finger-post in a 140×190 photo. The
    shape rules read a fragment of the bike pictogram beside it as BACK, and the arrow itself
    failed the ink test; with the classifier the line reads STRAIGHT."""
    from signloc.config import load_config
    from signloc.directions import top_direction
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    r = SignPipeline(cfg, None).prepare().process(shared_data / "signs" / "real_dev" / "real_001.jpg")
    got = {c.label: top_direction(c) for c in r.cues}
    port = [d for lab, d in got.items() if "ostr" in lab.lower()]
    assert port == ["STRAIGHT"], got
