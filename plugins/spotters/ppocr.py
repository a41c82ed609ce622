"""Text spotter ``ppocr``: PP-OCR detection + recognition on onnxruntime via `rapidocr`.

The ONNX models (PP-OCRv6 small det/rec; the rec model carries its own character table)
ship inside the rapidocr wheel, so nothing is downloaded: the spotter checks that the
model files exist before building the engine and refuses to run otherwise.
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.plugin_params import ConfigPath, Field, PluginParams
from signloc.types import TextBox


class PPOCRSpotter:
    """PP-OCR (rapidocr, onnxruntime): text lines as quads, strings and scores.

    Parameters (``[text_spotter]`` table): ``threads`` (onnxruntime intra-op threads,
    default 1 — the pipeline target is one core), ``max_side`` (the detector input's
    longer side, pixels; text smaller than ~10 px at that scale is missed), ``min_score``
    (drop lines recognised with a lower score), ``box_thresh``/``unclip_ratio`` (DB
    detector post-processing), ``use_cls`` (the 180° text-direction classifier; off by
    default, signs are upright), ``log_level`` (rapidocr's own logger; silenced by default),
    ``model_dir`` (a folder with other PP-OCR ONNX models of the same file names; a
    relative path is taken relative to the config file), ``upscale_below`` (images whose
    longer side is shorter are enlarged, at most ``max_upscale`` times, towards
    ``max_side`` before detection: crops and low-resolution frames carry text of a few
    pixels that the detector misses at native size; 0 turns this off), ``vertical``
    (text running up or down a tall narrow panel — "Mensa" up a pillar — is read both
    ways: PP-OCR turns a tall box a quarter turn one way only, so text running the other
    way comes out upside down; the better-scored read is kept. Costs one recognition per
    tall box).
    """

    def __init__(self, threads: int = 1, max_side: int = 960, min_score: float = 0.5,
                 box_thresh: float = 0.5, unclip_ratio: float = 1.6, use_cls: bool = False,
                 log_level: str = "critical", model_dir: str | os.PathLike[str] | None = None,
                 upscale_below: int = 640, max_upscale: float = 4.0, vertical: bool = True) -> None:
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        if int(max_side) < 64:
            raise ValueError(f"max_side must be >= 64, got {max_side}")
        if not 0.0 <= float(min_score) <= 1.0:
            raise ValueError(f"min_score must be in [0, 1], got {min_score}")
        if int(upscale_below) < 0 or float(max_upscale) < 1.0:
            raise ValueError(f"upscale_below must be >= 0 and max_upscale >= 1, got {upscale_below}, {max_upscale}")
        self.vertical = bool(vertical)
        self.upscale_below = int(upscale_below)
        self.max_upscale = float(max_upscale)
        self.threads = int(threads)
        self.max_side = int(max_side)
        self.min_score = float(min_score)
        self.box_thresh = float(box_thresh)
        self.unclip_ratio = float(unclip_ratio)
        self.use_cls = bool(use_cls)
        self.log_level = str(log_level)
        self.model_dir = None if model_dir is None else str(model_dir)
        self._engine: Any = None
        self._lock = threading.Lock()

    # ----- model ------------------------------------------------------------------
    def _model_root(self) -> Path:
        if self.model_dir:
            return Path(self.model_dir).expanduser()
        import rapidocr

        return Path(rapidocr.__file__).resolve().parent / "models"

    def _build(self) -> Any:
        from signloc.errors import SignlocError

        logging.getLogger("RapidOCR").setLevel(self.log_level.upper())
        from rapidocr import RapidOCR

        logging.getLogger("RapidOCR").setLevel(self.log_level.upper())
        root = self._model_root()
        needed = ["PP-OCRv6_det_small.onnx", "PP-OCRv6_rec_small.onnx"]
        if self.use_cls:
            needed.append("ch_ppocr_mobile_v2.0_cls_mobile.onnx")
        missing = [n for n in needed if not (root / n).is_file()]
        if missing:  # rapidocr would try to download them: never at run time
            raise SignlocError(f"PP-OCR model files missing: {', '.join(missing)} "
                               "(reinstall rapidocr >= 3.10, which bundles them)", path=root)
        params = {
            "Global.log_level": self.log_level,
            "Global.use_cls": self.use_cls,
            # tall boxes may read better turned the other way: filter after that (spot)
            "Global.text_score": min(self.min_score, 0.3) if self.vertical else self.min_score,
            "Global.model_root_dir": str(root),
            "Global.max_side_len": max(2000, self.max_side),
            "Det.limit_type": "max",
            "Det.limit_side_len": self.max_side,
            "Det.box_thresh": self.box_thresh,
            "Det.unclip_ratio": self.unclip_ratio,
            "EngineConfig.onnxruntime.intra_op_num_threads": self.threads,
            "EngineConfig.onnxruntime.inter_op_num_threads": 1,
        }
        engine = RapidOCR(params=params)
        # load the models now (once), not inside the first frame's timing
        engine._load_det_model()
        engine._load_rec_model()
        if self.use_cls:
            engine._load_cls_model()
        return engine

    @property
    def engine(self) -> Any:
        """The rapidocr engine, built on first use (lazy: importing costs nothing)."""
        if self._engine is None:
            with self._lock:
                if self._engine is None:
                    self._engine = self._build()
        return self._engine

    # ----- spotting ----------------------------------------------------------------
    def spot(self, image: np.ndarray) -> list[TextBox]:
        """Text lines of a BGR uint8 image, in reading order (top to bottom, left to right)."""
        img = np.asarray(image)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] < 8 or img.shape[1] < 8:
            return []
        if img.shape[2] == 4:
            img = img[:, :, :3]
        img = np.ascontiguousarray(img, dtype=np.uint8)
        longest = max(img.shape[:2])
        f = 1.0
        if 0 < longest < self.upscale_below:
            import cv2

            f = min(self.max_upscale, self.max_side / longest)
            img = cv2.resize(img, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
        out = self.engine(img)
        if out is None or getattr(out, "boxes", None) is None or getattr(out, "txts", None) is None:
            return []
        boxes: list[TextBox] = []
        for quad, text, score in zip(out.boxes, out.txts, out.scores, strict=False):
            if self.vertical:
                text, score = self._read_vertical(img, np.asarray(quad, dtype=np.float32).reshape(4, 2), text, score)
            text = str(text).strip()
            if not text or float(score) < self.min_score:
                continue
            quad = np.asarray(quad, dtype=np.float32).reshape(4, 2) / np.float32(f)
            boxes.append(TextBox(quad, text, float(score)))
        boxes.sort(key=lambda b: (round(b.bbox[1] / 8), b.bbox[0]))
        return boxes

    def _read_vertical(self, img: np.ndarray, quad: np.ndarray, text: str, score: float) -> tuple[str, float]:
        """A tall box's text read turned the other way too (see ``vertical``): the
        better-scored of the two reads."""
        from rapidocr.utils.process_img import get_rotate_crop_image

        w = max(np.linalg.norm(quad[0] - quad[1]), np.linalg.norm(quad[2] - quad[3]))
        h = max(np.linalg.norm(quad[0] - quad[3]), np.linalg.norm(quad[1] - quad[2]))
        if h < 1.5 * w:  # rapidocr turns crops at 1.5 and more
            return text, score
        crop = get_rotate_crop_image(img, quad.astype(np.float32))
        res = self.engine.recognize_txt([np.ascontiguousarray(np.rot90(crop, 2))])  # recognition only
        txts, scores = getattr(res, "txts", None), getattr(res, "scores", None)
        if txts and scores and float(scores[0]) > float(score):
            return str(txts[0]), float(scores[0])
        return text, score


class PPOCRParams(PluginParams):
    threads: int = Field(1, ge=1, description="onnxruntime intra-op threads")
    max_side: int = Field(960, ge=64, description="the detector input's longer side, pixels")
    min_score: float = Field(0.5, ge=0, le=1, description="drop lines recognised with a lower score")
    box_thresh: float = Field(0.5, description="DB detector box threshold")
    unclip_ratio: float = Field(1.6, description="DB detector unclip ratio")
    use_cls: bool = Field(False, description="run the 180° text-direction classifier")
    log_level: str = Field("critical", description="rapidocr's own log level")
    model_dir: ConfigPath | None = Field(None, description="a folder with other PP-OCR ONNX models "
                                         "of the same file names (relative to the config file)")
    upscale_below: int = Field(640, ge=0, description="enlarge images whose longer side is shorter "
                               "(0: never)")
    max_upscale: float = Field(4.0, ge=1, description="at most this many times")
    vertical: bool = Field(True, description="read tall narrow text boxes both ways up")


@hookimpl
def register_text_spotters(register):
    register("ppocr", PPOCRSpotter, params=PPOCRParams, description="PP-OCR text spotting (rapidocr ONNX models, offline)")
