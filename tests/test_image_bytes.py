"""Frames as bytes in memory (service uploads, bag messages): the same checks, limits and
results as image files, the upload's name in every message, no temporary file."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_signs_pipeline import _png_header_only

from signloc.config import load_config
from signloc.signs.image_bytes import parse_bytes
from signloc.signs.pipeline import SignPipeline

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"

@pytest.fixture(scope="module")
def pipeline(campus):
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    cfg.set("signs.max_bytes", 4096)
    return SignPipeline(cfg, campus)

def test_bad_bytes_are_no_sign_named_by_the_upload(pipeline, tmp_path, monkeypatch):
    _png_header_only(tmp_path / "bomb.png", 50_000, 50_000)
    ok, enc = cv2.imencode(".png", np.full((64, 64, 3), 128, np.uint8))
    cases = {"notes.jpg": (b"not an image at all", "not an image"), "empty.png": (b"", "empty"),
             "bomb.png": ((tmp_path / "bomb.png").read_bytes(), "decompression bomb"),
             "big.jpg": (b"\xff" * 5000, "too large")}
    monkeypatch.setattr(tempfile, "mkdtemp", lambda *a, **k: pytest.fail("a temporary file was made"))
    for name, (data, words) in cases.items():
        r = parse_bytes(pipeline, data, f"../../{name}")
        assert r.error and r.skipped and r.cues == [] and name in r.error and words in r.error, r.error
        assert "/" not in r.image
    r = parse_bytes(pipeline, enc.tobytes(), "grey.png")
    assert ok and r.error is None and r.skipped == "shortlisted out: no text found"

@pytest.mark.slow

def test_bytes_and_file_give_the_same_result(campus, tmp_path):
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    pipe = SignPipeline(cfg, campus)
    img = np.full((240, 480, 3), 240, np.uint8)
    cv2.putText(img, "Central Library", (20, 130), cv2.FONT_HERSHEY_DUPLEX, 1.4, (20, 20, 160), 3)
    cv2.imwrite(str(tmp_path / "sign.png"), img)
    a = pipe.process(tmp_path / "sign.png").to_json()
    b = parse_bytes(pipe, (tmp_path / "sign.png").read_bytes(), "sign.png").to_json()
    a.pop("timings", None)
    b.pop("timings", None)
    assert a == b
