"""The sign pipeline: image file → navigational cues (the paper's Sec. "Sign Parsing").

read (safely) → spot text (slot ``text_spotter``) → shortlist (text matches a place
label?) → detect signs (slot ``sign_detector``) → parse each sign (slot ``sign_parser``)
→ snap each cue's label to a place (`signloc.labels.LabelIndex`).

A frame that cannot be read, has no text, or no text matching a place is not an error for
a run: `SignResult.skipped` / `SignResult.error` say why and the frame has no cues.
"""

from __future__ import annotations

import inspect
import io
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.config import Config, load_config
from signloc.errors import SignlocError
from signloc.labels import LabelIndex
from signloc.signs.shortlist import shortlist
from signloc.types import Cue, SignRegion, TextBox

if TYPE_CHECKING:
    from collections.abc import Callable

    from signloc.graph.model import NavGraph
    from signloc.registry import Registry

log = logging.getLogger(__name__)


@dataclass
class SignResult:
    """What the pipeline found in one image (docs/architecture.md §6b).

    ``signs``: one entry per parsed sign, ``{"box": [x0, y0, x1, y1], "cues": [Cue]}`` (box in
    the pixels of the original image); ``cues``: all signs' cues; ``skipped``: why the frame
    has no cues (shortlisted out, unreadable, ...); ``error``: set when the frame failed
    (unreadable file, plugin failure) rather than just having nothing useful.
    """

    image: str
    signs: list[dict[str, Any]] = field(default_factory=list)
    cues: list[Cue] = field(default_factory=list)
    skipped: str | None = None
    error: str | None = None
    texts: list[TextBox] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The object `signloc parse-sign` prints."""
        return {
            "image": self.image,
            "signs": [{"box": [round(float(v), 1) for v in s["box"]],
                       "cues": [c.to_json() for c in s["cues"]]} for s in self.signs],
            "skipped": self.skipped,
            **({"error": self.error} if self.error else {}),
        }


def read_image(path: str | os.PathLike[str], max_pixels: int = 100_000_000, max_side: int = 1920,
               max_bytes: int = 64 * 1024 * 1024) -> tuple[np.ndarray, float]:
    """Decode an image file to BGR uint8, downscaled so its longer side ≤ `max_side`.

    Returns the image and the scale applied (≤ 1). The pixel count is read from the file's
    header first: images over `max_pixels` are refused before decoding (decompression
    bombs). Raises SignlocError (naming the file) for missing, empty, non-image files.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise SignlocError("image file not found", path=p) from None
    except OSError as exc:
        raise SignlocError(f"cannot read image: {exc.strerror}", path=p) from None
    if p.is_dir():
        raise SignlocError("is a folder, not an image", path=p)
    if size == 0:
        raise SignlocError("image file is empty", path=p)
    if size > max_bytes:
        raise SignlocError(f"image file too large ({size} bytes > {max_bytes})", path=p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SignlocError(f"cannot read image: {exc.strerror}", path=p) from None
    return decode_image(data, p, max_pixels=max_pixels, max_side=max_side)


def _header_size(data: bytes, p: str | os.PathLike[str], max_pixels: int) -> tuple[int, int] | None:
    """(w, h) from the image header (PIL), checked against `max_pixels`; None when PIL
    cannot tell (OpenCV then decodes and checks)."""
    try:
        import warnings

        from PIL import Image

        with warnings.catch_warnings():  # only the header is read; we check the size below
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as im:
                w, h = im.size
    except ImportError:  # pragma: no cover - PIL comes with matplotlib
        return None
    except Image.DecompressionBombError:  # over twice PIL's own limit
        if max_pixels <= 2 * int(Image.MAX_IMAGE_PIXELS or 0):
            raise SignlocError(f"image too large: more than {max_pixels} pixels "
                               "(decompression bomb?)", path=p) from None
        return None  # the configured limit is higher than PIL's: OpenCV's applies
    except (OSError, ValueError):  # PIL's UnidentifiedImageError is an OSError
        return None  # not a format PIL knows: let OpenCV try
    if w <= 0 or h <= 0:
        raise SignlocError("image has no pixels", path=p)
    if w * h > max_pixels:
        raise SignlocError(f"image too large: {w}x{h} = {w * h} pixels exceeds the limit of "
                           f"{max_pixels} (decompression bomb?)", path=p)
    return w, h


def _decode_flag(size: tuple[int, int] | None, max_side: int) -> int:
    """OpenCV's decode flag: at 1/2, 1/4 or 1/8 directly when the image is much larger
    than needed."""
    import cv2

    if size is not None:
        longest = max(size)
        for factor, f in ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4),
                          (2, cv2.IMREAD_REDUCED_COLOR_2)):
            if longest / factor >= max_side:
                return f
    return cv2.IMREAD_COLOR


def _imdecode_bgr(data: bytes, flag: int, p: str | os.PathLike[str]) -> np.ndarray:
    """The decoded image as 3-channel BGR, at least 8 pixels a side."""
    import cv2

    try:
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flag)
    except cv2.error as exc:
        raise SignlocError(f"cannot decode image: {str(exc).strip().splitlines()[-1]}", path=p) from None
    if img is None:
        raise SignlocError("not an image OpenCV can read (unknown format or corrupt file)", path=p)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    if img.size == 0 or min(img.shape[:2]) < 8:
        raise SignlocError(f"image too small ({img.shape[1]}x{img.shape[0]} pixels)", path=p)
    return img


def decode_image(data: bytes, p: str | os.PathLike[str], max_pixels: int = 100_000_000,
                 max_side: int = 1920) -> tuple[np.ndarray, float]:
    """`read_image` of encoded bytes already in memory (`p` names them in messages)."""
    import cv2

    if not data:
        raise SignlocError("image file is empty", path=p)
    size = _header_size(data, p, max_pixels)
    img = _imdecode_bgr(data, _decode_flag(size, max_side), p)
    orig_w = size[0] if size is not None else img.shape[1]
    longest = max(img.shape[:2])
    if longest > max_side:
        f = max_side / longest
        img = cv2.resize(img, (max(1, round(img.shape[1] * f)), max(1, round(img.shape[0] * f))),
                         interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img), img.shape[1] / float(orig_w)


class SignPipeline:
    """Runs the configured spotter, detector and parser on images.

    ``graph`` gives the place labels (shortlisting, the parser's context, snapping); without
    one, nothing is shortlisted out and labels are not snapped. Plugins are created on
    first use, once.
    """

    def __init__(self, config: Config | None = None, graph: NavGraph | None = None,
                 registry: Registry | None = None) -> None:
        self.config = config if config is not None else load_config(None)
        self.settings = self.config.section("signs")
        self.graph = graph
        self.registry = registry
        self.index = LabelIndex.from_graph(graph) if graph is not None else None
        self.labels: list[str] = sorted({str(graph.node(n)["label"]) for n in graph.labelled_nodes()}) if graph is not None else []
        self._plugins: dict[str, Any] = {}
        self._refine_takes: tuple[Any, Any, bool] | None = None  # (spotter, refine, takes panels=)

    def prepare(self) -> SignPipeline:
        """Create the spotter, detector and parser now, so that a bad plugin name or
        parameter is reported once (SignlocError) instead of failing every frame."""
        for slot in ("text_spotter", "sign_detector", "sign_parser"):
            self.plugin(slot)
        return self

    def plugin(self, slot: str) -> Any:
        """The plugin instance of a slot (created once)."""
        if slot not in self._plugins:
            self._plugins[slot] = self.config.create(slot, registry=self.registry, graph=self.graph)
        return self._plugins[slot]

    def _takes_panels(self, spotter: Any, refine: Callable[..., Any]) -> bool:
        """Whether the spotter's ``refine`` takes ``panels=`` (worked out once per spotter
        and refine function; False where its signature cannot be read)."""
        func = getattr(refine, "__func__", refine)  # a bound method is new on each lookup
        cached = self._refine_takes
        if cached is None or cached[0] is not spotter or cached[1] is not func:
            try:
                takes = "panels" in inspect.signature(refine).parameters
            except (TypeError, ValueError):
                takes = False
            cached = self._refine_takes = (spotter, func, takes)
        return cached[2]

    def process(self, image_path: str | os.PathLike[str]) -> SignResult:
        """Cues found in one image file; never raises for a bad image (see SignResult)."""
        s = self.settings
        return self._decode_and_run(Path(image_path).name, lambda: read_image(
            image_path, max_pixels=int(s["max_pixels"]), max_side=int(s["max_side"]),
            max_bytes=int(s["max_bytes"])))

    def process_bytes(self, data: bytes, name: str) -> SignResult:
        """Like `process` for an encoded image in memory (an upload, a bag message): the
        same checks and limits, no temporary file."""
        s = self.settings

        def decode() -> tuple[np.ndarray, float]:
            if len(data) > int(s["max_bytes"]):
                raise SignlocError(f"image file too large ({len(data)} bytes > {s['max_bytes']})", path=name)
            return decode_image(data, name, max_pixels=int(s["max_pixels"]), max_side=int(s["max_side"]))

        return self._decode_and_run(name, decode)

    def _decode_and_run(self, name: str, decode: Any) -> SignResult:
        res = SignResult(image=name)
        t0 = time.perf_counter()
        try:
            image, scale = decode()
        except SignlocError as exc:
            res.error = res.skipped = exc.format()
            return res
        res.timings["read"] = time.perf_counter() - t0
        self._run_guarded(image, scale, res)
        res.timings["total"] = time.perf_counter() - t0
        return res

    def process_array(self, image: np.ndarray, name: str = "<array>") -> SignResult:
        """Like `process` for an image already in memory (BGR uint8)."""
        res = SignResult(image=name)
        self._run_guarded(image, 1.0, res)
        return res

    def _run_guarded(self, image: np.ndarray, scale: float, res: SignResult) -> None:
        """`_run`, with a failure recorded in `res` (no cues) instead of raised."""
        try:
            self._run(image, scale, res)
        except SignlocError as exc:  # a plugin's bad config or a failing service
            res.error = res.skipped = f"{res.image}: {exc.format()}"
            res.signs, res.cues = [], []
        except Exception as exc:
            log.warning("sign pipeline failed on %s (%s: %s); a plugin error ends only this "
                        "frame, which gives no cues", res.image, type(exc).__name__, exc)
            log.debug("sign pipeline failure on %s", res.image, exc_info=True)
            res.error = res.skipped = f"{res.image}: sign pipeline failed: {type(exc).__name__}: {exc}"
            res.signs, res.cues = [], []

    def _run(self, image: np.ndarray, scale: float, res: SignResult) -> None:
        image = np.ascontiguousarray(image)  # a no-op for the images `read_image` returns
        s = self.settings
        t = time.perf_counter()
        spotter = self.plugin("text_spotter")
        texts = list(spotter.spot(image))
        res.timings["spot"] = time.perf_counter() - t
        res.texts = texts
        if self.index is not None:
            sl = shortlist(texts, self.index, threshold=float(s["shortlist_threshold"]),
                           min_chars=int(s["min_text_chars"]))
            if not sl.keep:
                res.skipped = f"shortlisted out: {sl.reason}"
                return
        elif not texts:
            res.skipped = "shortlisted out: no text found"
            return
        refine = getattr(spotter, "refine", None)
        if callable(refine):  # a second read where the first found small text (kept frames only)
            t = time.perf_counter()
            # the detector's own rule for the sign panel behind a line, where both offer it
            panels = getattr(self.plugin("sign_detector"), "panel_around", None)
            takes = callable(panels) and self._takes_panels(spotter, refine)
            texts = list(refine(image, texts, panels=panels) if takes else refine(image, texts))
            res.timings["refine"] = time.perf_counter() - t
            res.texts = texts
        t = time.perf_counter()
        regions: list[SignRegion] = list(self.plugin("sign_detector").detect(image, texts))
        res.timings["detect"] = time.perf_counter() - t
        if not regions:
            res.skipped = "no sign panel found around the text"
            return
        parser = self.plugin("sign_parser")
        context: dict[str, Any] = {"image_name": res.image, "labels": self.labels, "graph": self.graph, "frame": image}
        t = time.perf_counter()
        H, W = image.shape[:2]
        margin = float(s["region_margin"])
        for region in regions:
            x0, y0, x1, y1 = region.box
            mx, my = margin * (x1 - x0), margin * (y1 - y0)
            cx0, cy0 = int(max(0, np.floor(x0 - mx))), int(max(0, np.floor(y0 - my)))
            cx1, cy1 = int(min(W, np.ceil(x1 + mx))), int(min(H, np.ceil(y1 + my)))
            if cx1 - cx0 < 4 or cy1 - cy0 < 4:
                continue
            crop = image[cy0:cy1, cx0:cx1]
            inside = region.texts or [b for b in texts if cx0 <= b.quad[:, 0].mean() <= cx1
                                      and cy0 <= b.quad[:, 1].mean() <= cy1]
            local = [TextBox(np.asarray(b.quad, dtype=np.float32) - np.array([cx0, cy0], np.float32), b.text, b.score)
                     for b in inside]
            context["crop_origin"] = (cx0, cy0)  # where the crop sits in context["frame"]
            cues = self._new_cues(parser.parse(crop, local, context), res.cues)
            for c in cues:
                self._snap(c)
            if cues:
                box = [v / scale for v in (x0, y0, x1, y1)]
                res.signs.append({"box": box, "cues": cues})
                res.cues.extend(cues)
        res.timings["parse"] = time.perf_counter() - t
        if not res.cues:
            res.skipped = "no cue could be read from the sign(s)"

    @staticmethod
    def _new_cues(cues: list[Cue], seen: list[Cue]) -> list[Cue]:
        """A region's cues less those already read in the frame (the same name on a shop
        front and its poster, on two faces of a cube sign, or part of it read again in a
        second region with the same direction, a name of several words read again in a
        second copy of the sign, or read a letter off in another region with the same
        direction): one cue per destination."""
        from signloc.directions import top_direction
        from signloc.labels import normalize

        known = {normalize(c.label) for c in seen}
        earlier = [(set(normalize(c.label).split()), top_direction(c)) for c in seen]
        read_before = {(normalize(c.label), top_direction(c)) for c in seen}
        out = []
        for c in cues:
            key = normalize(c.label)
            words, d = set(key.split()), top_direction(c)
            # a name of two or more words all inside an earlier one is that name read again
            # (a second, smaller copy of the sign), whatever arrow it got there
            if key and (key in known or any(words <= w and (d == wd or len(words) >= 2) for w, wd in earlier)):
                continue
            # the same name read twice, once a letter off ("Grand Ballroom" on two faces of
            # a sign, one read "Srand Ballroom"): one destination. Only against another
            # region's cue with the same direction: the rows of one directory are different
            # places however alike they read ("Radiology" / "Cardiology")
            if any(_misread_of(key, k) and d == kd for k, kd in read_before):
                continue
            known.add(key)
            out.append(c)
        return out

    def _snap(self, cue: Cue) -> None:
        """Fill ``cue.place`` (and the canonical label) from the best-matching place."""
        if self.index is None or self.graph is None or cue.place is not None:
            return
        m = self.index.best(cue.label, threshold=float(self.settings["snap_threshold"]))
        if m is None:
            return
        if cue.raw is None:
            cue.raw = cue.label
        cue.place = m.node
        cue.label = str(self.graph.node(m.node).get("label", cue.label))


def _misread_of(a: str, b: str) -> bool:
    """Whether two normalized names are one name read twice a letter or two apart: word by
    word the same, but for long words read alike ("srand ballroom" / "grand ballroom"). Codes
    and numbers must agree ("terminal a" / "terminal b", "room 13" / "room 14" are two places)."""
    from signloc.labels import similarity

    wa, wb = a.split(), b.split()
    if a == b or len(wa) != len(wb) or not wa:
        return False
    for x, y in zip(wa, wb, strict=True):
        if x != y and (min(len(x), len(y)) < 4 or any(ch.isdigit() for ch in x + y) or similarity(x, y) < 0.75):
            return False
    return True
