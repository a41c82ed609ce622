"""A learned check of arrow glyphs: a small MLP (ONNX, run with OpenCV's dnn module) that
tells, from a glyph's patch, whether it is an arrow and which of the 8 ways it points.

The shape rules of `signloc_plugins.parsers.offline.arrows` measure a glyph's outline; on
glyphs a few pixels long (a 6–10 px arrow on a small finger-post) the outline is a blob
and the rules guess the tip from noise. The classifier looks at the grey levels around
the glyph instead. It was trained on rendered glyph crops only (`scripts/train_arrow_classifier.py`:
arrows of several styles, chevrons, circled and boxed arrows, bare heads, against letters,
digits, pictograms, bars and blobs; blur, noise, perspective, 6–40 px), with a fixed seed;
the model file beside this module is that script's output.

Classes: 0..7 are the planar directions in `signloc.directions.PLANAR` order (class k =
relative angle k·π/4, 0 = STRAIGHT = an arrow pointing to the top of the image), 8 = no arrow.
"""

from __future__ import annotations

import logging
import math
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

#: Side of the square patch the classifier reads, in pixels.
PATCH = 20
#: The "not an arrow" class.
NONE = 8
MODEL_PATH = Path(__file__).with_name("arrow_classifier.onnx")


def glyph_patch(grey: np.ndarray, sub: np.ndarray, x: int, y: int) -> np.ndarray:
    """The classifier's input for the glyph `sub` (its mask, box at x, y) in the grey image
    `grey`: a square window around the glyph (a quarter of its size as margin), grey levels
    scaled so that the panel is 0 and the glyph's ink 1 (whatever their polarity), and the
    glyph's own mask, both resized to PATCH × PATCH: shape (2, PATCH, PATCH), float32."""
    import cv2

    h, w = sub.shape
    side = int(math.ceil(1.25 * max(w, h))) + 2
    cx, cy = x + w / 2.0, y + h / 2.0
    x0, y0 = int(round(cx - side / 2)), int(round(cy - side / 2))
    H, W = grey.shape
    win = np.zeros((side, side), np.float32)
    msk = np.zeros((side, side), np.uint8)
    a0, b0, a1, b1 = max(0, x0), max(0, y0), min(W, x0 + side), min(H, y0 + side)
    win[b0 - y0:b1 - y0, a0 - x0:a1 - x0] = grey[b0:b1, a0:a1]
    msk[y - y0:y - y0 + h, x - x0:x - x0 + w] = sub
    inside = np.zeros_like(msk)
    inside[b0 - y0:b1 - y0, a0 - x0:a1 - x0] = 1
    ink = win[msk > 0]
    ring = (cv2.dilate(msk, np.ones((3, 3), np.uint8), iterations=2) == 0) & (inside > 0)
    panel = win[ring] if ring.any() else win[msk == 0]
    bg = float(np.median(panel)) if panel.size else 0.0
    fg = float(ink.mean()) if ink.size else bg + 1.0
    scale = fg - bg if abs(fg - bg) >= 1.0 else math.copysign(1.0, fg - bg or 1.0)
    norm = np.clip((win - bg) / scale, -0.5, 1.5)
    norm[inside == 0] = 0.0
    interp = cv2.INTER_AREA if side > PATCH else cv2.INTER_LINEAR
    a = cv2.resize(norm, (PATCH, PATCH), interpolation=interp)
    m = cv2.resize(msk.astype(np.float32), (PATCH, PATCH), interpolation=interp)
    return np.stack([a, m]).astype(np.float32)


_local = threading.local()  # an OpenCV dnn Net is not safe to share between threads


@lru_cache(maxsize=4)
def _model_bytes(path: str) -> bytes:
    return Path(path).read_bytes()


def _net(path: str) -> Any:
    import cv2

    nets = _local.__dict__.setdefault("nets", {})
    if path not in nets:
        nets[path] = cv2.dnn.readNetFromONNX(np.frombuffer(_model_bytes(path), np.uint8))
    return nets[path]


def available(path: Path | str | None = None) -> bool:
    """Whether the model (default `MODEL_PATH`) loads (a broken install leaves the parser
    with its shape rules alone, and says so once in the log)."""
    path = MODEL_PATH if path is None else path
    try:
        _net(str(path))
        return True
    except Exception as exc:  # OSError, cv2.error
        if str(path) not in _warned:
            _warned.add(str(path))
            log.warning("arrow classifier %s not loaded (%s); arrows are read by their shape alone", path, exc)
        return False


_warned: set[str] = set()


def classify(patches: np.ndarray, path: Path | str | None = None) -> np.ndarray:
    """Class probabilities (N, 9) for patches (N, 2, PATCH, PATCH) from `glyph_patch`,
    by the model at `path` (default `MODEL_PATH`)."""
    path = MODEL_PATH if path is None else path
    x = np.ascontiguousarray(np.asarray(patches, np.float32).reshape(len(patches), -1))
    if x.shape[0] == 0:
        return np.zeros((0, NONE + 1), np.float32)
    net = _net(str(path))
    net.setInput(x)
    return np.asarray(net.forward(), np.float32).reshape(x.shape[0], NONE + 1)


def class_angle(k: int) -> float:
    """Image angle (radians, counter-clockwise from +x, y up) of direction class k."""
    return float(math.remainder(k * math.pi / 4 + math.pi / 2, 2 * math.pi))
