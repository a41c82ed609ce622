"""Text spotter ``ppocr``: PP-OCR detection + recognition on onnxruntime via `rapidocr`.

The ONNX models (PP-OCRv6 small det/rec; the rec model carries its own character table)
ship inside the rapidocr wheel, so nothing is downloaded: the spotter checks that the
model files exist before building the engine and refuses to run otherwise.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from signloc import hookimpl
from signloc.plugin_params import ConfigPath, Field, PluginParams
from signloc.signs.panels import Panel
from signloc.types import TextBox

#: Finds the sign panel behind a text line: (image, line box, text height, window, boxes
#: read or None) -> a panel (`signloc.signs.panels.Panel`) or None.
PanelFinder = Callable[..., "Panel | None"]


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

    The enlarged second read (`refine`, which the sign pipeline calls on frames it keeps):
    around a line read surely (score ≥ ``zoom_anchor_score``) that the detector saw under
    ``zoom_below`` pixels high, its sign panel (`signloc.signs.panels`) and a
    window of ``zoom_context`` line heights of scene are read again enlarged so that the
    line comes out ``zoom_to`` high (at most ``max_zoom`` times the detector's scale, at
    most ``zoom_side`` pixels a side); around a sure line of good size whose panel carries
    small words nobody read, the panel near it, so that they come out ``zoom_to`` high.
    Panels and scene windows each read at most ``zoom_windows`` windows' worth of
    pixels per frame. With ``zoom_invert`` a window around light text on a dark panel is
    read inverted too (the detector finds light text on dark far less surely; it costs a
    second read). Each full window costs about one detection of a frame.

    Then (`refine` too) each doubtful line (score under ``reread_below``) is recognised
    again from crops ``reread_heights`` times its box's height, and takes the text of the
    best of those reads that scores ``reread_gain`` better than its own (keeping its own
    score): the detector's box of a display
    face is often its x-height, cutting off the ascenders and descenders that tell its
    letters apart (real_014's "quantum" read "cganfum"). Recognition only: a few
    milliseconds a line.
    """

    def __init__(self, threads: int = 1, max_side: int = 960, min_score: float = 0.5,
                 box_thresh: float = 0.5, unclip_ratio: float = 1.6, use_cls: bool = False,
                 log_level: str = "critical", model_dir: str | os.PathLike[str] | None = None,
                 upscale_below: int = 640, max_upscale: float = 4.0, vertical: bool = True,
                 zoom_below: float = 20.0, zoom_to: float = 64.0, zoom_windows: int = 1,
                 zoom_context: float = 8.0, max_zoom: float = 4.0, zoom_invert: bool = False,
                 zoom_anchor_score: float = 0.9, zoom_side: int = 960, reread_below: float = 0.9,
                 reread_heights: Sequence[float] | None = None, reread_gain: float = 0.05) -> None:
        reread_heights = REREAD_HEIGHTS if reread_heights is None else reread_heights
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        if int(max_side) < 64:
            raise ValueError(f"max_side must be >= 64, got {max_side}")
        if not 0.0 <= float(min_score) <= 1.0:
            raise ValueError(f"min_score must be in [0, 1], got {min_score}")
        if int(upscale_below) < 0 or float(max_upscale) < 1.0:
            raise ValueError(f"upscale_below must be >= 0 and max_upscale >= 1, got {upscale_below}, {max_upscale}")
        if float(zoom_below) < 0 or int(zoom_windows) < 0 or float(zoom_context) <= 0 or float(max_zoom) < 1:
            raise ValueError("zoom_below and zoom_windows must be >= 0, zoom_context > 0 and max_zoom >= 1")
        if not 0.0 <= float(reread_below) <= 1.0 or float(reread_gain) < 0 or any(float(k) < 1 for k in reread_heights):
            raise ValueError("reread_below must be in [0, 1], reread_gain >= 0 and reread_heights >= 1, "
                             f"got {reread_below}, {reread_gain}, {list(reread_heights)}")
        self.vertical = bool(vertical)
        self.zoom_below = float(zoom_below)
        self.zoom_to = float(zoom_to)
        self.zoom_windows = int(zoom_windows)
        self.zoom_context = float(zoom_context)
        self.max_zoom = float(max_zoom)
        self.zoom_invert = bool(zoom_invert)
        self.zoom_anchor_score = float(zoom_anchor_score)
        self.zoom_side = min(int(zoom_side), int(max_side))
        self.reread_below = float(reread_below)
        self.reread_heights = tuple(float(v) for v in reread_heights)
        self.reread_gain = float(reread_gain)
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
        img = _bgr(image)
        if img is None:
            return []
        f = self._upscale(max(img.shape[:2]))
        boxes = [TextBox(b.quad / np.float32(f), b.text, b.score) for b in self._read(_resized(img, f))]
        return _reading_order(boxes)

    def _read(self, img: np.ndarray) -> list[TextBox]:
        """The engine's lines of `img` (quads in its pixels) scored at least ``min_score``."""
        out = self.engine(img)
        if out is None or getattr(out, "boxes", None) is None or getattr(out, "txts", None) is None:
            return []
        boxes: list[TextBox] = []
        for quad, text, score in zip(out.boxes, out.txts, out.scores, strict=False):
            quad = np.asarray(quad, dtype=np.float32).reshape(4, 2)
            if self.vertical:
                text, score = self._read_vertical(img, quad, text, score)
            text = str(text).strip()
            if text and float(score) >= self.min_score:
                boxes.append(TextBox(quad, text, float(score)))
        return boxes

    # ----- the enlarged second read around small text ---------------------------------
    def refine(self, image: np.ndarray, texts: list[TextBox], panels: PanelFinder | None = None) -> list[TextBox]:
        """`texts` (this spotter's lines of `image`) completed by a second, enlarged read
        around small text (see ``zoom_below``): each line read in both passes keeps its
        better-scored read; lines found only enlarged are added when they lie on the sign
        panel that was read, or (a window of scene) when they are rows of a sign with other
        lines. `panels`: how to find the sign panel behind a line (the sign detector's
        `panel_around`, so that its colour rule holds here too; by default
        `signloc.signs.panels.panel_around`)."""
        img = _bgr(image)
        if img is None or not texts:
            return list(texts)
        zoomed = self._zoom_read(img, texts, panels)
        # a line the enlarged read gave is read again from the image enlarged as much (the
        # recogniser's own resize of a few-pixel crop reads it worse than the window did)
        zoom = [1.0 if any(t is u for u in texts) else max(1.0, self.zoom_to / max(_line_height(t), 1.0))
                for t in zoomed]
        return self._reread_taller(img, zoomed, zoom)

    def _zoom_read(self, img: np.ndarray, texts: list[TextBox], panels: PanelFinder | None) -> list[TextBox]:
        """`texts` merged with the enlarged reads of `_zoom_windows` (see `refine`)."""
        if self.zoom_below <= 0 or self.zoom_windows < 1:
            return list(texts)
        windows = self._zoom_windows(img, texts, panels)
        if not windows:
            return list(texts)
        found: list[TextBox] = []
        on_panel: list[tuple[int, int, int, int]] = []
        # the scene around a small line is read for the small text of its sign beyond its
        # panel: not where the panel reads found new lines, or several small lines (the
        # sign's small text is its panel's, read already)
        s = self._det_scale(img.shape)
        panel_new: list[TextBox] = []
        panel_small: list[TextBox] = []
        for w in windows:  # panels first
            if not w.panel and (_inside(w.box, panel_new) or len(_inside(w.box, panel_small)) >= 2):
                continue
            x0, y0, x1, y1 = w.box
            crop = _resized(np.ascontiguousarray(img[y0:y1, x0:x1]), w.zoom)
            reads = self._read(crop) if w.plain else []
            if w.invert:
                # the detector finds light text on a dark panel far less surely: read it
                # inverted too (the panel may hold dark-on-light plaques as well)
                reads = merge_reads(reads, self._read(np.ascontiguousarray(255 - crop)))
            origin = np.array([x0, y0], np.float32)
            # a line the window's edge cuts is read in part ("Downstai"): not a better read
            reads = [b for b in reads if not _cut(b, crop.shape, w.box, img.shape)]
            reads = [TextBox(b.quad / np.float32(w.zoom) + origin, b.text, b.score) for b in reads]
            found += reads
            if w.panel:
                on_panel.append(w.box)
                panel_new += [b for b in reads if all(_areas(b, t)[0] <= 0 for t in texts)]
                panel_small += [b for b in reads if _line_height(b) * min(s, 1.0) < self.zoom_below]
        merged = merge_reads(list(texts), found)
        # a line only the enlarged read found counts when it lies on a sign panel read, or is
        # one row of several (a directory, a plaque board): a lone small word in a window of
        # scene is as often the print of a poster
        new = [b for b in merged if all(_areas(b, t)[0] <= 0 for t in texts)]
        lone = [b for b in new if not _inside_any(b, on_panel)
                and not any(_rows_of_one_sign(b, t) for t in merged if t is not b)]
        return _reading_order([b for b in merged if all(b is not u for u in lone)])

    def _reread_taller(self, img: np.ndarray, texts: list[TextBox], zoom: list[float] | None = None) -> list[TextBox]:
        """Doubtful lines (score under ``reread_below``, three letters or more) recognised
        again from crops ``reread_heights`` times their box's height: the detector's box
        of a line in a display face is often its x-height alone, cutting the ascenders and
        descenders that tell the letters apart ("quantum" read "cganfum"). A taller read
        replaces the line's text when it scores ``reread_gain`` better; the box and the
        first read's score stay. `zoom`: how much to enlarge the image around each line
        before cropping it (1 each by default)."""
        if self.reread_below <= 0 or not self.reread_heights:
            return texts
        from rapidocr.utils.process_img import get_rotate_crop_image

        H, W = img.shape[:2]
        todo = [i for i, t in enumerate(texts) if t.score < self.reread_below
                and sum(c.isalpha() for c in t.text) >= 3 and not _tall(t.quad)]
        crops, owner = [], []
        for i in todo:
            q = np.asarray(texts[i].quad, dtype=np.float32)
            up = q[[0, 1]] - q[[3, 2]]  # bottom to top, at each end
            for k in self.reread_heights:
                d = up * (k - 1) / 2
                qq = np.vstack([q[[0, 1]] + d, q[[2, 3]] - d[::-1]])
                qq[:, 0], qq[:, 1] = qq[:, 0].clip(0, W - 1), qq[:, 1].clip(0, H - 1)
                crop = _enlarged_crop(img, qq, zoom[i] if zoom else 1.0, get_rotate_crop_image)
                if min(crop.shape[:2]) >= 2:
                    crops.append(np.ascontiguousarray(crop))
                    owner.append(i)
        if not crops:
            return texts
        res = self.engine.recognize_txt(crops)
        txts, scores = getattr(res, "txts", None), getattr(res, "scores", None)
        if not txts or not scores or len(txts) != len(crops) or len(scores) != len(crops):
            return texts  # the recogniser gave nothing usable back: keep the first reads
        best: dict[int, tuple[str, float]] = {}
        for i, text, score in zip(owner, txts, scores, strict=True):
            text = str(text).strip()
            if text and float(score) >= texts[i].score + self.reread_gain and float(score) > best.get(i, ("", 0.0))[1]:
                best[i] = (text, float(score))
        # the line keeps its first score: a taller crop scores any read higher (more
        # context), so it says which letters, not whether the line is text (a logo's
        # reflection read 'SS KICHEN' 0.78 would pass the parser's line score)
        return [TextBox(t.quad, best[i][0], t.score) if i in best else t for i, t in enumerate(texts)]

    def _det_scale(self, shape: tuple[int, ...]) -> float:
        """How much the detector enlarges (> 1) or shrinks (< 1) an image of this shape."""
        longest = max(shape[:2])
        f = self._upscale(longest)
        return f * min(1.0, self.max_side / (longest * f))

    def _upscale(self, longest: int) -> float:
        """How much `spot` enlarges an image whose longer side is `longest` before reading."""
        return min(self.max_upscale, self.max_side / longest) if 0 < longest < self.upscale_below else 1.0

    def _zoom_windows(self, img: np.ndarray, texts: list[TextBox], panels: PanelFinder | None = None) -> list[_Window]:
        """Windows of `img` to read again and their enlargement: around the lines seen under
        ``zoom_below`` pixels high (at the detector's scale, or in the image itself when the
        detector enlarged it: interpolation adds no detail), so that they come out
        ``zoom_to`` high. Small text seldom comes alone (a directory, a plaque board, the
        rows of a far sign): what the first pass found marks where smaller text may be.
        The sign panel a line sits on (found by `panels`, the sign detector's
        `panel_around`; `panels.panel_around` by default) is read first, then the scene
        around the line (`_windows_around`); `_within_budget` chooses among them."""
        if panels is None:
            from signloc.signs.panels import panel_around

            panels = panel_around
        s = self._det_scale(img.shape)
        # a window is anchored on a word read surely (a sign's header, a name); doubtful
        # small reads are as often texture, a logo or the print of a poster
        sure = [(t, _line_height(t)) for t in texts
                if t.score >= self.zoom_anchor_score and sum(c.isalpha() for c in t.text) >= 2]
        seeds = [t for t, h in sure if 0 < h * min(s, 1.0) < self.zoom_below]
        read = [t.bbox for t in texts]
        # lines read doubtfully: rows of a sign the first read saw but could not make out
        doubtful = [t for t in texts if t.score < self.zoom_anchor_score and not _tall(t.quad)]
        cands: list[_Window] = []
        for t, h in sure:
            windows, seed = self._windows_around(img, t, h, s, read, panels, doubtful)
            cands += windows
            if seed:
                seeds.append(t)
        return self._within_budget(cands, seeds)

    def _windows_around(self, img: np.ndarray, t: TextBox, h: float, s: float,
                        read: list[tuple[float, float, float, float]],
                        panels: PanelFinder, doubtful: list[TextBox] | None = None) -> tuple[list[_Window], bool]:
        """The windows to read again around one sure line `t` (`h` high; `s`: the
        detector's scale; `read`: the boxes of every line read) — its panel and, for a
        small line, the scene around it — and whether `t` marks small text of a line of good
        size (its panel carries small words nobody read: then it counts as a small line)."""
        H, W = img.shape[:2]
        small = 0 < h * min(s, 1.0) < self.zoom_below
        z = min(self.zoom_to / h, self.max_zoom * s)  # on `image`'s pixels
        target = h  # the height of the text to bring to zoom_to
        # small only in the image itself: enlarging again reads what the detector saw;
        # the inverted panel (below) is a read it did not make
        gain = small and h * s < self.zoom_below and z / s > 1.25
        seed = False
        cx, cy = t.quad.mean(axis=0)
        reach = 2 * self.zoom_context * h
        side = self.zoom_side / z  # the window enlarged is at most zoom_side pixels a side
        half_w, half_h = min(side, (t.bbox[2] - t.bbox[0]) + reach) / 2, min(side, reach) / 2
        around = (int(max(0, cx - half_w)), int(max(0, cy - half_h)), int(min(W, cx + half_w)), int(min(H, cy + half_h)))
        invert = small and self.zoom_invert and _light_on_dark(img, t)
        if small:
            panel = panels(img, t.bbox, h, around)
        else:  # its panel near it: small words of its own sign (a title, a unit number)
            x0, y0, x1, y1 = t.bbox
            nx, ny = NEAR[0] * h, NEAR[1] * h
            near = (int(max(0, x0 - nx)), int(max(0, y0 - ny)), int(min(W, x1 + nx)), int(min(H, y1 + ny)))
            panel = panels(img, t.bbox, h, near, read)
        if panel is not None and not small and panel.unread_height is not None:
            # a sure line of good size on a panel holding glyph rows nobody read (the
            # small "Gallery" over a big "BIEN"): read the panel so that they come out
            # zoom_to high (a line box is about 1.6 glyph heights)
            target = UNREAD_LINE * panel.unread_height
            z = min(self.zoom_to / target, self.max_zoom * s)
            # only words the detector sees under zoom_below, as for the lines above
            gain = seed = target * s < self.zoom_below and z / s > 1.25
        scene_z, scene_gain = z, gain
        rows = None if panel is None or not small else self._small_rows(panel, t, h, doubtful or [])
        if rows is not None and panel is not None:
            # a small line's panel whose smaller rows were read doubtfully, small in the
            # image itself (even where the detector enlarged them): a tight crop of those
            # rows, enlarged so that they come out zoom_to high, reads what the whole frame
            # did not (its detector's thresholds follow the scene)
            target, block = rows
            z = self.zoom_to / target  # held by the panel's zoom_side below, not max_zoom
            gain = z / s > 1.25
            # the panel is bounded by its colour, which may run on into the scene: read the
            # block of its rows, one row pitch beyond them (the rows no one read), on the
            # panel looked for twice as far as the window around the line
            wide = (int(max(0, cx - 2 * half_w)), int(max(0, cy - 2 * half_h)),
                    int(min(W, cx + 2 * half_w)), int(min(H, cy + 2 * half_h)))
            found = panels(img, t.bbox, h, wide) or panel
            fb = found.box
            box = (max(fb[0], block[0]), max(fb[1], block[1]), min(fb[2], block[2]), min(fb[3], block[3]))
            panel = replace(found, box=box) if box[2] > box[0] and box[3] > box[1] else None
        out: list[_Window] = []
        if panel is not None and _box_area(panel.box) > 2.0 * _box_area(t.bbox) and (gain or invert):
            pad = int(np.ceil(0.5 * h))  # arrows sit at a panel's edge
            px0, py0, px1, py1 = panel.box
            box = (max(0, px0 - pad), max(0, py0 - pad), min(W, px1 + pad), min(H, py1 + pad))
            # the panel enlarged is at most zoom_side pixels a side, as a window is
            zp = min(z, self.zoom_side / max(box[2] - box[0], box[3] - box[1]))
            # a panel too large to bring its small text near zoom_to is not read
            plain = gain and zp / s > 1.25 and zp * target >= 0.5 * self.zoom_to
            if plain or invert:
                out.append(_Window(box, zp if plain else s, panel=True, plain=plain, invert=invert))
        if small and scene_gain and around[2] - around[0] >= 8 and around[3] - around[1] >= 8:
            out.append(_Window(around, scene_z, panel=False, plain=True, invert=invert))
        return out, seed

    def _small_rows(self, panel: Any, t: TextBox, h: float,
                    doubtful: list[TextBox]) -> tuple[float, tuple[int, int, int, int]] | None:
        """The smallest lines read doubtfully (`doubtful`) on the `panel` of a small line `t`
        (`h` high), lower than it and than ``zoom_below`` in the image itself: (their
        height, the block of `t` and those rows grown by one row pitch on each side); None
        when there are none."""
        rows = [b for b in _inside(panel.box, doubtful) if 0 < _line_height(b) < min(h, self.zoom_below)]
        if not rows:
            return None
        lines = [t, *rows]
        cys = np.sort([b.quad[:, 1].mean() for b in lines])
        pitch = float(np.median(np.diff(cys)))
        x0, y0 = min(b.bbox[0] for b in lines) - pitch, min(b.bbox[1] for b in lines) - pitch
        x1, y1 = max(b.bbox[2] for b in lines) + pitch, max(b.bbox[3] for b in lines) + pitch
        return min(_line_height(b) for b in rows), (int(x0), int(y0), int(np.ceil(x1)), int(np.ceil(y1)))

    def _within_budget(self, cands: list[_Window], seeds: list[TextBox]) -> list[_Window]:
        """The windows to read among `cands`: those covering the most small lines (`seeds`)
        with letters that no chosen window of their kind covers yet come first (every panel
        before every scene window), while their enlarged pixels fit in ``zoom_windows``
        windows of ``zoom_side`` pixels a side, for panels and for scene windows each (the
        first of each kind is always read)."""
        chosen: list[_Window] = []
        budget = {True: self.zoom_windows * float(self.zoom_side) ** 2, False: self.zoom_windows * float(self.zoom_side) ** 2}
        left = {True: list(seeds), False: list(seeds)}  # the seeds no panel / no scene window read yet

        def rank(w: _Window) -> tuple[bool, int]:
            return w.panel, sum(sum(ch.isalpha() for ch in t.text) for t in _inside(w.box, left[w.panel]))

        cands = list(cands)
        while cands:
            best = max(cands, key=rank)
            cands.remove(best)
            inside = _inside(best.box, left[best.panel])
            first = all(w.panel != best.panel for w in chosen)
            if not inside or (not first and best.cost > budget[best.panel]):
                continue  # nothing left to read there / it does not fit what is left
            chosen.append(best)
            budget[best.panel] -= best.cost
            left[best.panel] = [t for t in left[best.panel] if all(t is not u for u in inside)]
        return chosen

    def _read_vertical(self, img: np.ndarray, quad: np.ndarray, text: str, score: float) -> tuple[str, float]:
        """A tall box's text read turned the other way too (see ``vertical``): the
        better-scored of the two reads."""
        from rapidocr.utils.process_img import get_rotate_crop_image

        if not _tall(quad):
            return text, score
        crop = get_rotate_crop_image(img, quad.astype(np.float32))
        res = self.engine.recognize_txt([np.ascontiguousarray(np.rot90(crop, 2))])  # recognition only
        txts, scores = getattr(res, "txts", None), getattr(res, "scores", None)
        if txts and scores and float(scores[0]) > float(score):
            return str(txts[0]), float(scores[0])
        return text, score



#: The heights of the crops a doubtful line is recognised again from (its box's heights).
REREAD_HEIGHTS = (1.25, 1.5, 1.75)
#: A line's box is about this many times the height of its glyphs.
UNREAD_LINE = 1.6
#: Unread small words are looked for this far around a line of good size (line heights,
#: sideways and up/down): the words of its own sign.
NEAR = (4.0, 2.0)


@dataclass
class _Window:
    """A window to read again: its box in the image, its enlargement, whether it is the
    sign panel of the line it is placed around (else the scene around that line), and
    whether it is read as it is (`plain`) and inverted."""

    box: tuple[int, int, int, int]
    zoom: float
    panel: bool
    plain: bool = True
    invert: bool = False

    @property
    def cost(self) -> float:
        """The pixels read: the window's area enlarged, once per read."""
        return _box_area(self.box) * self.zoom ** 2 * (int(self.plain) + int(self.invert))


def _tall(quad: np.ndarray) -> bool:
    """Whether a line's quad is tall and narrow (text running up or down: rapidocr turns
    such crops a quarter turn, see ``vertical``)."""
    w = max(np.linalg.norm(quad[0] - quad[1]), np.linalg.norm(quad[2] - quad[3]))
    h = max(np.linalg.norm(quad[0] - quad[3]), np.linalg.norm(quad[1] - quad[2]))
    return bool(h >= 1.5 * w)  # rapidocr turns crops at 1.5 and more


def _enlarged_crop(img: np.ndarray, quad: np.ndarray, f: float, crop_quad: Callable[..., np.ndarray]) -> np.ndarray:
    """The crop of `quad` (image pixels) from `img` enlarged `f` times (cubic) around it;
    `crop_quad`: rapidocr's rotated crop."""
    if f <= 1.0:
        return crop_quad(img, quad)
    x0, y0 = np.floor(quad.min(axis=0)).astype(int) - 2
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + 3
    x0, y0 = max(int(x0), 0), max(int(y0), 0)
    patch = _resized(np.ascontiguousarray(img[y0:int(y1), x0:int(x1)]), f)
    return crop_quad(patch, ((quad - np.array([x0, y0], np.float32)) * np.float32(f)).astype(np.float32))


def _box_area(box: tuple[float, float, float, float]) -> float:
    return max(0.0, box[2] - box[0]) * max(0.0, box[3] - box[1])


def _inside_any(b: TextBox, boxes: list[tuple[int, int, int, int]]) -> bool:
    """Whether a line's centre lies in one of `boxes`."""
    return any(_inside(box, [b]) for box in boxes)


def _cut(b: TextBox, crop_shape: tuple[int, ...], box: tuple[int, int, int, int], shape: tuple[int, ...]) -> bool:
    """Whether a line read in a window's crop reaches an edge of the window that is not an
    edge of the image (the line goes on outside the window)."""
    x0, y0, x1, y1 = b.bbox
    h, w = crop_shape[:2]
    m = 2.0
    return bool((x0 <= m and box[0] > 0) or (y0 <= m and box[1] > 0)
                or (x1 >= w - 1 - m and box[2] < shape[1]) or (y1 >= h - 1 - m and box[3] < shape[0]))


def _bgr(image: np.ndarray) -> np.ndarray | None:
    """`image` as contiguous 3-channel uint8 (grey and BGRA accepted), None when it is no image."""
    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] < 8 or img.shape[1] < 8:
        return None
    return np.ascontiguousarray(img[:, :, :3], dtype=np.uint8)


def _resized(img: np.ndarray, f: float) -> np.ndarray:
    if f == 1.0:
        return img
    import cv2

    return cv2.resize(img, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)


def _reading_order(boxes: list[TextBox]) -> list[TextBox]:
    return sorted(boxes, key=lambda b: (round(b.bbox[1] / 8), b.bbox[0]))


def _line_height(b: TextBox) -> float:
    """A line's height from its quad (top-left, top-right, bottom-right, bottom-left),
    not from its axis-aligned box, which a slanted line makes taller."""
    q = np.asarray(b.quad, dtype=float)
    return float(0.5 * (np.linalg.norm(q[3] - q[0]) + np.linalg.norm(q[2] - q[1])))


def _light_on_dark(img: np.ndarray, b: TextBox) -> bool:
    """Whether a line's ink is lighter than its background (white letters on a dark panel):
    the pixels of its box farthest from the box's median grey are mostly the lighter ones."""
    x0, y0, x1, y1 = (int(round(v)) for v in b.bbox)
    box = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)]
    if box.size < 12:
        return False
    grey = box.mean(axis=2).ravel()
    d = grey - np.median(grey)
    far = np.abs(d) >= np.percentile(np.abs(d), 80)
    return bool(np.mean(d[far] > 0) > 0.5)


def _rows_of_one_sign(a: TextBox, b: TextBox) -> bool:
    """Whether two lines are rows of one sign: about the same height, the gap between them
    under 1.5 heights, side by side in one row or stacked with an edge or centre aligned."""
    ha, hb = _line_height(a), _line_height(b)
    if not 0.6 < ha / max(hb, 1e-6) < 1.6:
        return False
    h = max(ha, hb)
    ax0, ay0, ax1, ay1 = a.bbox
    bx0, by0, bx1, by1 = b.bbox
    vgap = max(0.0, by0 - ay1, ay0 - by1)
    hgap = max(0.0, bx0 - ax1, ax0 - bx1)
    if vgap > 1.5 * h:
        return False
    if vgap == 0.0:
        return hgap < 1.5 * h
    return min(abs(ax0 - bx0), abs(ax1 - bx1), abs((ax0 + ax1) - (bx0 + bx1)) / 2) < h


def _inside(box: tuple[int, int, int, int], texts: list[TextBox]) -> list[TextBox]:
    """The lines whose centre lies in `box`."""
    return [t for t in texts if box[0] <= t.quad[:, 0].mean() <= box[2] and box[1] <= t.quad[:, 1].mean() <= box[3]]


def _areas(a: TextBox, b: TextBox) -> tuple[float, float, float]:
    """(intersection, area of a, area of b) of two lines' boxes."""
    ax0, ay0, ax1, ay1 = a.bbox
    bx0, by0, bx1, by1 = b.bbox
    inter = max(0.0, min(ax1, bx1) - max(ax0, bx0)) * max(0.0, min(ay1, by1) - max(ay0, by0))
    return inter, max((ax1 - ax0) * (ay1 - ay0), 1e-6), max((bx1 - bx0) * (by1 - by0), 1e-6)


def merge_reads(first: list[TextBox], again: list[TextBox]) -> list[TextBox]:
    """Two reads of one image merged, one read per line: a line of `again` that is the same
    line as one of the result (their boxes overlap by more than half their union) keeps the
    better-scored of the two reads; one that lies within a line of the result is a part of
    it (a word of "Devil's Door") and gives way; one that holds lines of the result of about
    its own height (the words of a line read apart) replaces them when it is read better
    than each; one that meets no line is added. The better-scored lines of `again` go first."""
    out = list(first)
    for b in sorted(again, key=lambda t: -t.score):
        hb = _line_height(b)
        same, part, holds = [], False, []
        for t in out:
            inter, at, ab = _areas(t, b)
            if inter <= 0:
                continue
            if inter / (at + ab - inter) > 0.5:
                same.append(t)
            elif inter / ab > 0.5:
                part = True
            elif inter / at > 0.5 and 0.67 < _line_height(t) / hb < 1.5:
                holds.append(t)
        rivals = same + holds
        if part or (rivals and max(t.score for t in rivals) >= b.score):
            continue
        out = [t for t in out if all(t is not u for u in rivals)] + [b]
    return out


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
    zoom_below: float = Field(20.0, ge=0, description="read the surroundings of lines the detector saw "
                              "lower than this (pixels) again, enlarged (0: never)")
    zoom_to: float = Field(64.0, gt=0, description="enlarge those lines to this height (pixels)")
    zoom_windows: int = Field(1, ge=0, description="read at most this many windows' worth of enlarged "
                              "pixels (zoom_side a side) per image, for panels and for scene each")
    zoom_context: float = Field(8.0, gt=0, description="a window reaches this many line heights "
                                "around its line")
    max_zoom: float = Field(4.0, ge=1, description="enlarge at most this many times the detector's scale")
    zoom_invert: bool = Field(False, description="read a window around light text on a dark panel "
                              "with its colours inverted")
    zoom_side: int = Field(960, ge=64, description="an enlarged window is at most this many pixels "
                           "a side (its cost)")
    zoom_anchor_score: float = Field(0.9, ge=0, le=1, description="windows are placed around small "
                                     "lines read with at least this score")
    reread_below: float = Field(0.9, ge=0, le=1, description="recognise lines read with a lower score "
                                "again from taller crops (0: never)")
    reread_heights: list[Annotated[float, Field(ge=1)]] | None = Field(None, description="those crops' heights, in the line "
                                               "box's heights (each >= 1; default [1.25, 1.5, 1.75])")
    reread_gain: float = Field(0.05, ge=0, description="a taller read replaces the line's read when it "
                               "scores this much better")


@hookimpl
def register_text_spotters(register):
    register("ppocr", PPOCRSpotter, params=PPOCRParams, description="PP-OCR text spotting (rapidocr ONNX models, offline)")
