"""Sign detector ``onnx``: a generic YOLO-style ONNX object detector on onnxruntime.

For an exported detector (a YOLO model fine-tuned on signs, or an open-set detector
exported with a fixed "sign" prompt). The image is letterboxed to the model's input size
(aspect kept, padded with grey), fed as float32 NCHW RGB in [0, 1] (or BGR/0..255 by
option), and the output is read as rows ``[x, y, w, h, score, ...]`` in input pixels:
``layout = "xywh-score"`` (YOLOv5 style: score × best class score when classes follow,
``[x, y, w, h, obj, c1..cK]``) or ``"xywh-classes"`` (YOLOv8 style: ``[x, y, w, h, c1..cK]``,
score = best class). ``(1, N, C)`` and ``(1, C, N)`` outputs are both accepted.
Boxes above ``score_threshold`` go through non-maximum suppression (cv2.dnn.NMSBoxes)
and are mapped back to the original image.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.errors import SignlocError
from signloc.plugin_params import ConfigPath, Field, PluginParams
from signloc.types import SignRegion, TextBox

LAYOUTS = ("xywh-score", "xywh-classes")


def letterbox(image: np.ndarray, size: tuple[int, int], color: int = 114) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resize keeping the aspect ratio and pad to `size` (w, h). Returns the image, the
    scale and the (x, y) padding, so that original = (letterboxed − pad) / scale."""
    import cv2

    h, w = image.shape[:2]
    tw, th = size
    scale = min(tw / w, th / h)
    nw, nh = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    out = np.full((th, tw, 3), color, dtype=np.uint8)
    px, py = (tw - nw) // 2, (th - nh) // 2
    out[py:py + nh, px:px + nw] = resized
    return out, scale, (float(px), float(py))



def _ort_errors() -> tuple[type[BaseException], ...]:
    """What onnxruntime raises: its own exception types (none shares a base but Exception)
    and the standard ones its bindings translate to."""
    from onnxruntime.capi import onnxruntime_pybind11_state as st

    own = tuple(v for v in vars(st).values() if isinstance(v, type) and issubclass(v, Exception))
    return own + (RuntimeError, OSError, ValueError, TypeError)

class OnnxDetector:
    """Generic YOLO-style ONNX sign detector (user-supplied model).

    Parameters (``[sign_detector]`` with ``plugin = "onnx"``): ``model`` (path to the .onnx
    file; required), ``input_size`` ([w, h] or one int; default: from the model, else 640),
    ``layout`` ("xywh-score" or "xywh-classes"), ``classes`` (class indices that are signs;
    empty = all), ``score_threshold``, ``nms_threshold``, ``max_detections``, ``rgb`` (feed
    RGB, default true), ``normalize`` (scale pixels to [0, 1], default true), ``threads``,
    ``channels_first`` (output is (1, C, N); default: true for "xywh-classes" when C < N).
    A relative ``model`` path is taken relative to the config file (`ConfigPath`).
    """

    def __init__(self, model: str | None = None, input_size: int | list[int] | None = None,
                 layout: str = "xywh-score", classes: list[int] | None = None,
                 score_threshold: float = 0.25, nms_threshold: float = 0.45, max_detections: int = 20,
                 rgb: bool = True, normalize: bool = True, threads: int = 1,
                 channels_first: bool | None = None) -> None:
        if not model:
            raise ValueError("the onnx detector needs 'model', the path of an .onnx file")
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
        if not 0 <= float(score_threshold) <= 1 or not 0 <= float(nms_threshold) <= 1:
            raise ValueError("score_threshold and nms_threshold must be in [0, 1]")
        self.model_path = Path(model).expanduser()
        if not self.model_path.is_file():
            raise SignlocError("ONNX detector model not found", path=self.model_path)
        if input_size is None:
            self.input_size: tuple[int, int] | None = None
        elif isinstance(input_size, int):
            self.input_size = (int(input_size), int(input_size))
        else:
            vals = [int(v) for v in input_size]
            if len(vals) != 2 or min(vals) < 8:
                raise ValueError(f"input_size must be an int or [w, h], got {input_size!r}")
            self.input_size = (vals[0], vals[1])
        self.layout = layout
        self.classes = [int(c) for c in classes] if classes else []
        self.score_threshold = float(score_threshold)
        self.nms_threshold = float(nms_threshold)
        self.max_detections = int(max_detections)
        self.rgb = bool(rgb)
        self.normalize = bool(normalize)
        self.threads = int(threads)
        self.channels_first = None if channels_first is None else bool(channels_first)
        self._session: Any = None
        self._lock = threading.Lock()

    @property
    def session(self) -> Any:
        """The onnxruntime session, created once on first use."""
        if self._session is None:
            with self._lock:
                if self._session is None:
                    import onnxruntime as ort

                    opts = ort.SessionOptions()
                    opts.intra_op_num_threads = self.threads
                    opts.inter_op_num_threads = 1
                    opts.log_severity_level = 3
                    try:
                        sess = ort.InferenceSession(str(self.model_path), sess_options=opts,
                                                    providers=["CPUExecutionProvider"])
                    except _ort_errors() as exc:
                        raise SignlocError(f"cannot load ONNX model: {exc}", path=self.model_path) from None
                    shape = sess.get_inputs()[0].shape
                    if self.input_size is None:
                        h, w = (shape[2], shape[3]) if len(shape) == 4 else (None, None)
                        self.input_size = (int(w), int(h)) if isinstance(w, int) and isinstance(h, int) else (640, 640)
                    self._session = sess
        return self._session

    def _rows(self, out: np.ndarray) -> np.ndarray:
        a = np.asarray(out, dtype=np.float32)
        if a.ndim == 3:
            a = a[0]
        if a.ndim != 2:
            raise SignlocError(f"ONNX detector output has shape {np.shape(out)}; expected (1, N, C) or (1, C, N)",
                               path=self.model_path)
        transpose = self.channels_first
        if transpose is None:  # YOLOv8-style exports are (C, N) with N (anchors) > C
            transpose = self.layout == "xywh-classes" and a.shape[0] < a.shape[1]
        if transpose:
            a = a.T
        if a.shape[1] < 5:
            raise SignlocError(f"ONNX detector rows have {a.shape[1]} values; need at least [x, y, w, h, score]",
                               path=self.model_path)
        return a

    def _scores(self, rows: np.ndarray) -> np.ndarray:
        if self.layout == "xywh-score":
            score = rows[:, 4]
            if rows.shape[1] > 5:
                cls = rows[:, 5:]
                if self.classes:
                    cls = cls[:, [c for c in self.classes if c < cls.shape[1]]]
                score = score * (cls.max(axis=1) if cls.size else 0.0)
            return score
        cls = rows[:, 4:]
        if self.classes:
            cls = cls[:, [c for c in self.classes if c < cls.shape[1]]]
        return cls.max(axis=1) if cls.size else np.zeros(len(rows))

    def detect(self, image: np.ndarray, texts: list[TextBox]) -> list[SignRegion]:
        """Sign boxes in original image pixels, best first, with the text inside each."""
        import cv2

        sess = self.session
        assert self.input_size is not None
        lb, scale, (px, py) = letterbox(image, self.input_size)
        x = cv2.cvtColor(lb, cv2.COLOR_BGR2RGB) if self.rgb else lb
        x = x.astype(np.float32)
        if self.normalize:
            x /= 255.0
        x = np.ascontiguousarray(x.transpose(2, 0, 1)[None])
        try:
            out = sess.run(None, {sess.get_inputs()[0].name: x})[0]
        except _ort_errors() as exc:
            raise SignlocError(f"ONNX detector failed to run: {exc}", path=self.model_path) from None
        rows = self._rows(out)
        scores = self._scores(rows)
        keep = np.flatnonzero(np.isfinite(scores) & (scores >= self.score_threshold))
        if keep.size == 0:
            return []
        r = rows[keep]
        s = scores[keep]
        boxes = [[float(cx - w / 2), float(cy - h / 2), float(w), float(h)] for cx, cy, w, h in r[:, :4]]
        idx = cv2.dnn.NMSBoxes(boxes, [float(v) for v in s], self.score_threshold, self.nms_threshold)
        keep_idx = np.asarray(idx, dtype=int).reshape(-1)[: self.max_detections]
        H, W = image.shape[:2]
        regions = []
        for i in keep_idx:
            bx, by, bw, bh = boxes[i]
            x0 = float(np.clip((bx - px) / scale, 0, W))
            y0 = float(np.clip((by - py) / scale, 0, H))
            x1 = float(np.clip((bx + bw - px) / scale, 0, W))
            y1 = float(np.clip((by + bh - py) / scale, 0, H))
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            inside = [t for t in texts if x0 <= float(np.mean(t.quad[:, 0])) <= x1
                      and y0 <= float(np.mean(t.quad[:, 1])) <= y1]
            regions.append(SignRegion((x0, y0, x1, y1), float(s[i]), inside))
        return regions


class OnnxParams(PluginParams):
    model: ConfigPath | None = Field(None, description="the .onnx file (required; relative to "
                                     "the config file)")
    input_size: int | list[int] | None = Field(None, description="[w, h] or one int (default: "
                                               "from the model, else 640)")
    layout: str = Field("xywh-score", description="output layout: 'xywh-score' or 'xywh-classes'")
    classes: list[int] | None = Field(None, description="class indices that are signs (empty: all)")
    score_threshold: float = Field(0.25, ge=0, le=1, description="drop weaker detections")
    nms_threshold: float = Field(0.45, ge=0, le=1, description="IoU of non-maximum suppression")
    max_detections: int = Field(20, ge=1, description="most regions per image")
    rgb: bool = Field(True, description="feed RGB (false: BGR)")
    normalize: bool = Field(True, description="scale pixels to [0, 1]")
    threads: int = Field(1, ge=1, description="onnxruntime intra-op threads")
    channels_first: bool | None = Field(None, description="output is (1, C, N) (default: true for "
                                        "'xywh-classes' when C < N)")


@hookimpl
def register_sign_detectors(register):
    register("onnx", OnnxDetector, params=OnnxParams, description="generic YOLO-style ONNX detector (user model)")
