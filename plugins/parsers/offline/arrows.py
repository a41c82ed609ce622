"""Arrow glyphs on sign panels: foreground segmentation and shape analysis (no model).

An arrow is a filled glyph that is mirror-symmetric about its long axis, narrow at one
end (the tip), widest a little behind the tip (the head's base) and of roughly constant
width behind that (the shaft). Its pointing direction is the long axis oriented towards
the head. Letters, pictograms (stairs, lifts, info rings), triangles, borders and
dividers fail at least one of these tests.

Image angles are counter-clockwise from the image's +x with y up (pi/2 = towards the top
of the image). On a sign read head-on an arrow pointing up means STRAIGHT (docs/architecture.md §3;
docs/signs.md): relative angle = image angle − pi/2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from signloc.directions import PLANAR
from signloc.types import TextBox


@dataclass
class Arrow:
    """One arrow glyph: its box (x0, y0, x1, y1) in the crop, centre, image angle (radians),
    relative angle (0 = STRAIGHT) and a shape confidence in (0, 1]."""

    box: tuple[float, float, float, float]
    center: tuple[float, float]
    image_angle: float
    relative_angle: float
    confidence: float

    @property
    def direction(self) -> str:
        from signloc.directions import relative_name

        return relative_name(self.relative_angle)

    def distribution(self, base_sigma_deg: float = 13.0, min_prob: float = 0.01) -> dict[str, float]:
        """Probability over the 8 planar directions: a Gaussian in angle around the measured
        direction, wider when the shape is less clearly an arrow, so an arrow drawn between
        two of the 8 directions (or seen at an angle) spreads mass to both."""
        return angle_distribution(self.relative_angle, self.confidence, base_sigma_deg, min_prob)


def angle_distribution(relative_angle: float, confidence: float = 1.0, base_sigma_deg: float = 13.0,
                       min_prob: float = 0.01) -> dict[str, float]:
    """Distribution over PLANAR for a measured relative angle (see `Arrow.distribution`)."""
    sigma = math.radians(base_sigma_deg + 20.0 * (1.0 - float(np.clip(confidence, 0.0, 1.0))))
    k = np.arange(8) * (math.pi / 4)
    diff = np.angle(np.exp(1j * (relative_angle - k)))
    p = np.exp(-0.5 * (diff / sigma) ** 2)
    p /= p.sum()
    p[p < min_prob] = 0.0
    p /= p.sum()
    return {PLANAR[i]: float(round(p[i], 4)) for i in np.flatnonzero(p)}


@dataclass
class Segmentation:
    """Foreground mask of a sign crop and the colours it was built from."""

    mask: np.ndarray
    background: np.ndarray
    foreground: np.ndarray | None


def to_lab(colours: np.ndarray) -> np.ndarray:
    """BGR colour(s) (…, 3), any float or uint8 values in 0..255, as CIELAB (L in 0..100,
    a and b around 0): distances there follow perceived colour differences (in BGR a
    saturated red is closer to black than a grey is)."""
    import cv2

    c = np.clip(np.asarray(colours, dtype=np.float32), 0, 255) / 255.0
    shape = c.shape
    lab = cv2.cvtColor(c.reshape(-1, 1, 3), cv2.COLOR_BGR2LAB)
    return lab.reshape(shape)


def is_word(box: TextBox, min_alnum: int = 2) -> bool:
    """Whether a text box holds real text (OCR also "reads" arrows as symbols like ←, 个)."""
    return sum(c.isascii() and c.isalnum() for c in box.text) >= min_alnum


def _char_weight(c: str) -> float:
    """Rough width of a character in a text box, in average letters: a symbol the OCR read
    in place of an arrow or icon stands for a glyph several letters wide (and its gap)."""
    if c.isspace():
        return 0.6
    if c.isascii() and (c.isalnum() or c in "()@&-.,'"):
        return 1.0
    return 4.0


def word_boxes(texts: Sequence[TextBox]) -> list[TextBox]:
    """Text boxes of real text, each trimmed of symbol characters at its ends (an arrow the
    OCR read as part of the line, "← Library", must stay visible to the arrow finder)."""
    out = []
    for b in texts:
        if not is_word(b):
            continue
        t = b.text
        weights = np.array([_char_weight(c) for c in t])
        textual = np.flatnonzero([c.isascii() and (c.isalnum() or c in "()@&-.,'") for c in t])
        if textual.size and (textual[0] > 0 or textual[-1] < len(t) - 1):
            q = np.asarray(b.quad, dtype=np.float32)
            # quad order: top-left, top-right, bottom-right, bottom-left
            top, bot = q[1] - q[0], q[2] - q[3]
            total = float(weights.sum())
            a0 = float(weights[:textual[0]].sum()) / total
            a1 = 1.0 - float(weights[textual[-1] + 1:].sum()) / total
            q = np.array([q[0] + a0 * top, q[0] + a1 * top, q[3] + a1 * bot, q[3] + a0 * bot], np.float32)
            b = TextBox(q, t, b.score)
        out.append(b)
    return out


def text_height(texts: Sequence[TextBox]) -> float:
    """Median height of the real text boxes (pixels); 0 when there are none."""
    words = [b for b in texts if is_word(b)]
    if not words:
        return 0.0
    return float(np.median([b.bbox[3] - b.bbox[1] for b in words]))


def segment(crop: np.ndarray, texts: Sequence[TextBox] = ()) -> Segmentation:
    """Foreground (glyphs) vs. panel background.

    With text boxes, the panel colour is the median colour inside them (strokes cover a
    minority of a text box) and the glyph colour their most distant pixels; the threshold
    lies half way. Without text, Otsu on grey levels, the minority class as foreground.
    """
    import cv2

    img = crop.astype(np.float32)
    h, w = crop.shape[:2]
    texts = word_boxes(texts)
    samples = []
    for b in texts:
        x0, y0, x1, y1 = (int(round(v)) for v in b.bbox)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 - x0 >= 2 and y1 - y0 >= 2:
            samples.append(img[y0:y1, x0:x1].reshape(-1, 3))
    if samples:
        px = np.concatenate(samples)
        bg: np.ndarray = np.median(px, axis=0)
        d = np.linalg.norm(px - bg, axis=1)
        far = d >= np.percentile(d, 92)
        fg = px[far].mean(axis=0) if far.any() else None
        contrast = float(np.percentile(d, 96))
        if contrast >= 30:
            dist = np.linalg.norm(img - bg, axis=2)
            mask = (dist > 0.5 * contrast).astype(np.uint8) * 255
            return Segmentation(mask, bg, fg)
    gray = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    _, m = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    if (m > 0).mean() > 0.5:
        m = 255 - m
    bg = np.median(img[m == 0], axis=0) if (m == 0).any() else np.zeros(3)
    fg = np.median(img[m > 0], axis=0) if (m > 0).any() else None
    return Segmentation(m, bg, fg)


def _mask_texts(mask: np.ndarray, texts: Sequence[TextBox], pad: float = 2.0, trim: float = 0.3) -> np.ndarray:
    """Blank the text lines in a glyph mask. OCR boxes reach beyond the first and last
    letter (by about a third of their height): the box is trimmed at both ends by `trim`
    heights so that an arrow right next to the text keeps its shaft."""
    import cv2

    out = mask.copy()
    for b in texts:
        q = np.asarray(b.quad, dtype=np.float32)  # top-left, top-right, bottom-right, bottom-left
        along = (q[1] - q[0]) + (q[2] - q[3])
        length = float(np.linalg.norm(along)) / 2
        height = float(np.linalg.norm(q[3] - q[0]) + np.linalg.norm(q[2] - q[1])) / 2
        if length > 4 * trim * height:
            u = along / (2 * length)
            cut = trim * height
            q = np.array([q[0] + u * cut, q[1] - u * cut, q[2] - u * cut, q[3] + u * cut], np.float32)
        c = q.mean(axis=0)
        grow = (q - c) + np.sign(q - c) * pad
        cv2.fillPoly(out, [np.round(c + grow).astype(np.int32)], 0)
    return out


#: Largest mean offset of slice centres from the axis (share of the width) an arrow may
#: have: perspective shears a diagonal arrow so that no axis is a perfect mirror.
MAX_ASYMMETRY = 0.2


def _asymmetry(t: np.ndarray, s: np.ndarray, nb: int = 16) -> float:
    """Mean |offset| of the slices' centres from the axis, relative to their width."""
    edges = np.linspace(t.min(), t.max() + 1e-6, nb + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, nb - 1)
    counts = np.bincount(idx, minlength=nb).astype(float)
    mean_s = np.bincount(idx, weights=s, minlength=nb) / np.maximum(counts, 1)
    width = counts / max((t.max() - t.min()) / nb, 1e-6)
    v = counts > 0
    return float(np.sum(np.abs(mean_s[v]) * counts[v]) / max(np.sum(width[v] * counts[v]), 1e-6))


def analyze_shape(xs: np.ndarray, ys: np.ndarray) -> tuple[float, float] | None:
    """(image angle, confidence) if the pixel set is an arrow, else None.

    The long axis is searched among the most mirror-symmetric axes near the PCA axis (all
    orientations for squat glyphs): perspective skews an arrow so that its PCA axis, or
    even its most symmetric one, may be a little off; the first candidate axis along which
    the glyph has a head, a tip and a shaft wins.
    """
    import cv2

    n = xs.size
    if n < 40:
        return None
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    c = pts.mean(axis=0)
    d = pts - c
    cov = d.T @ d / n
    evals, evecs = np.linalg.eigh(cov)
    if evals[0] <= 0:
        return None
    hull = cv2.convexHull(pts.astype(np.float32))
    hull_area = float(cv2.contourArea(hull)) + 0.5 * float(cv2.arcLength(hull, True))
    solidity = n / max(hull_area, 1.0)
    if not 0.45 <= solidity <= 0.92:
        return None
    pca = math.atan2(evecs[1, 1], evecs[0, 1])
    span = 30.0 if evals[1] > 2.25 * evals[0] else 90.0
    cands = []
    for da in np.radians(np.arange(-span, span + 0.01, 2.5)):
        a = pca + da
        major = np.array([math.cos(a), math.sin(a)])
        t = d @ major
        s = d @ np.array([-major[1], major[0]])
        cands.append((_asymmetry(t, s), a, major, t, s))
    cands.sort(key=lambda x: x[0])
    tried: list[float] = []
    for _asym, a, major, t, s in cands:
        if len(tried) >= 4:
            break
        if any(abs(math.remainder(a - b, math.pi)) < math.radians(10) for b in tried):
            continue
        tried.append(a)
        res = _arrow_along(major, t, s)
        if res is not None:
            return res
    return None


def _arrow_along(major: np.ndarray, t: np.ndarray, s: np.ndarray) -> tuple[float, float] | None:
    """The head/tip/shaft tests along one axis (t: along, s: across)."""
    length = t.max() - t.min()
    if length < 8:
        return None
    nb = int(np.clip(length / 2.0, 8, 24))
    edges = np.linspace(t.min(), t.max() + 1e-6, nb + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, nb - 1)
    counts = np.bincount(idx, minlength=nb).astype(float)
    width = counts / (length / nb)
    # mirror symmetry about the long axis: per slice, the mean offset is ~0
    ssum = np.bincount(idx, weights=s, minlength=nb)
    mean_s = ssum / np.maximum(counts, 1)
    valid = counts > 0
    asym = float(np.sum(np.abs(mean_s[valid]) * counts[valid]) / np.sum(width[valid] * counts[valid]))
    if asym > MAX_ASYMMETRY:
        return None
    half = nb // 2
    first, second = width[:half], width[nb - half:]
    if first.max() >= second.max():
        head, tail, sign = first, second[::-1], -1.0  # head at the low-t end; tail[0] = tail end
    else:
        head, tail, sign = second[::-1], first, 1.0  # head[0] is the tip end
    max_head = head.max()
    # the shaft: the outer 80 % of the tail half (a long head may reach into that half)
    tail = tail[: max(2, int(round(0.8 * tail.size)))]
    tail_w = float(np.median(tail))
    if tail_w <= 0:
        return None
    ratio = max_head / tail_w
    tip = float(head[:2].mean())
    if ratio < 1.6 or tip > 0.6 * max_head:
        return None
    # the shaft is roughly constant
    if tail.size >= 3 and (tail.max() - tail.min()) > 0.9 * max_head:
        return None
    direction = major * sign
    angle = math.atan2(-direction[1], direction[0])
    conf = float(np.clip((ratio - 1.6) / 1.0, 0, 1) * 0.4 + (1 - min(asym / 0.12, 1.0)) * 0.3
                 + (1 - tip / (0.6 * max_head)) * 0.3)
    return angle, max(0.05, min(1.0, conf))


def analyze_chevron(xs: np.ndarray, ys: np.ndarray) -> tuple[float, float] | None:
    """(image angle, confidence) if the pixel set is a chevron ("‹", "›", "^"): two
    strokes meeting at an apex, mirror-symmetric about the axis through the apex, the
    extent across the axis growing steadily from the apex to the open end, where the
    strokes are apart (a narrow angle bracket, "〉", too: up to 3.5 times as high as
    deep). It points towards the apex. The confidence measures the fit (`find_arrows`
    lets the arrow classifier check doubtful ones)."""
    import cv2

    n = xs.size
    if n < 30:
        return None
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    hull = cv2.convexHull(pts.astype(np.float32))
    solidity = n / max(float(cv2.contourArea(hull)) + 0.5 * float(cv2.arcLength(hull, True)), 1.0)
    if not 0.2 <= solidity <= 0.65:
        return None
    d = pts - pts.mean(axis=0)
    nb = 8
    for a in np.radians(np.arange(0.0, 360.0, 7.5)):
        major = np.array([math.cos(a), math.sin(a)])  # candidate pointing direction (image x, y down)
        t = d @ major
        s = d @ np.array([-major[1], major[0]])
        length = t.max() - t.min()
        if length < 6:
            continue
        edges = np.linspace(t.min(), t.max() + 1e-6, nb + 1)
        idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, nb - 1)
        counts = np.bincount(idx, minlength=nb)
        if np.any(counts == 0):
            continue
        lo = np.full(nb, np.inf)
        hi = np.full(nb, -np.inf)
        np.minimum.at(lo, idx, s)
        np.maximum.at(hi, idx, s)
        ext = hi - lo
        mid = (hi + lo) / 2
        e_max = float(ext.max())
        if e_max < 0.6 * length or e_max > 3.5 * length:
            continue
        grows = ext[::-1]  # from the apex (high t, where `major` points) to the open end
        if grows[0] > 0.35 * e_max or grows[-1] < 0.75 * e_max:
            continue
        if np.mean(np.diff(grows) >= -0.08 * e_max) < 0.85 or np.abs(mid).max() > 0.15 * e_max:
            continue  # not steadily opening, or not symmetric about this axis
        if np.mean(np.abs(s[idx == 0]) < 0.15 * e_max) > 0.1:
            continue  # the open end is filled: a triangle, not two strokes
        # confidence from the fit: a printed chevron is a mirror image about its axis, with
        # a sharp apex, opening steadily; fragments of letters (a Hangul "ㅅ", a stroke of
        # a pictogram) pass the tests above with one arm off the mirror line
        steady = float(np.mean(np.diff(grows) >= -0.08 * e_max))
        conf = (0.5 * _fit(float(np.abs(mid).max()), 0.15 * e_max) + 0.25 * _fit(float(grows[0]), 0.35 * e_max)
                + 0.25 * steady)
        return math.atan2(-major[1], major[0]), float(np.clip(conf, 0.05, 0.85))
    return None


def _fit(off: float, gate: float) -> float:
    """How well a measure `off` passes its `gate` (the largest value the shape test lets
    through): 1 at 0, 0 at the gate, within [0, 1]."""
    return float(np.clip(1.0 - off / max(gate, 1e-9), 0.0, 1.0))


def _cut_out_arrow(sub: np.ndarray) -> tuple[float, float] | None:
    """(image angle, confidence) of an arrow cut out of a filled disk or square: the
    component is compact (about as wide as high, its outline convex) and its largest
    hole, a good share of its area, is an arrow."""
    import cv2

    h, w = sub.shape
    if not 0.6 <= w / max(h, 1) <= 1.6:
        return None
    padded = np.pad(sub, 1)
    filled = np.zeros_like(padded)
    cnts, _ = cv2.findContours(padded, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, cnts, -1, 1, thickness=-1)
    hull = cv2.convexHull(np.concatenate(cnts)) if cnts else None
    if hull is None or float(filled.sum()) < 0.85 * max(float(cv2.contourArea(hull)), 1.0):
        return None  # not a disk or a square
    holes = (filled > 0) & (padded == 0)
    num, lab, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
    if num < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < 0.15 * float(filled.sum()):
        return None
    ys, xs = np.nonzero(lab == k)
    return analyze_shape(xs, ys)


def _hole_fraction(sub: np.ndarray) -> float:
    """Share of a component's outline-enclosed area that is background (its holes)."""
    import cv2

    filled = np.zeros((sub.shape[0] + 2, sub.shape[1] + 2), np.uint8)
    cnts, _ = cv2.findContours(np.pad(sub, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, cnts, -1, 1, thickness=-1)
    total = int(filled.sum())
    return (total - int(sub.sum())) / total if total else 0.0


def find_arrows(crop: np.ndarray, texts: Sequence[TextBox] = (), seg: Segmentation | None = None,
                min_size: float | None = None, max_size: float | None = None,
                min_confidence: float = 0.18, max_ink_offset: float = 0.6,
                min_head: float = 0.25, chevrons: bool = True, learned_check: bool = True) -> list[Arrow]:
    """Arrows in a sign crop (BGR). Text boxes are masked out first and set the scale:
    an arrow is between 0.5 and 5 text heights long unless `min_size`/`max_size` say so.
    A sign prints its arrows in the ink of its text: a glyph whose mean colour is farther
    (in CIELAB, where a red and a black differ as much as they look) from the text's ink
    than `max_ink_offset` × the ink-to-panel contrast (a red emblem on
    a town sign, a coloured logo) is not taken as an arrow. Nor is a glyph narrower across
    its axis than `min_head` OCR box heights: sign arrows have heads at least about half as
    wide as letters are high (thin strokes of a picture, rules and edges pass the shape
    tests by chance). With `chevrons`, glyphs that are no arrow but a chevron
    (`analyze_chevron`) count too. With `learned_check`, the arrow classifier
    (`arrow_model`) checks the direction of doubtful shapes (`_LearnedCheck`)."""
    import cv2

    texts = word_boxes(texts)
    seg = seg or segment(crop, texts)
    mask = _mask_texts(seg.mask, texts) if texts else seg.mask
    th = text_height(texts) or max(12.0, min(crop.shape[:2]) / 8)
    lo = min_size if min_size is not None else 0.5 * th
    hi = max_size if max_size is not None else 5.0 * th
    num, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    ink = to_lab(seg.foreground) if texts and seg.foreground is not None else None
    contrast = float(np.linalg.norm(ink - to_lab(seg.background))) if ink is not None else 0.0
    out: list[Arrow] = []
    edges: _EdgeSharpness | None = None
    glyphs: list[tuple[float, float, float, float]] = []  # every glyph of an arrow's size
    learned = _LearnedCheck(crop) if learned_check and _LearnedCheck.available() else None
    for i in range(1, num):
        x, y, w, h, area = (int(v) for v in stats[i])
        size = math.hypot(w, h)
        if x <= 0 or y <= 0 or x + w >= mask.shape[1] or y + h >= mask.shape[0]:
            continue  # touches the crop's edge: the scene around the panel, not a glyph
        if size < lo or max(w, h) > hi or area < 0.08 * lo * lo:
            continue
        sub = (labels[y:y + h, x:x + w] == i).astype(np.uint8)
        glyphs.append((float(x), float(y), float(x + w), float(y + h)))
        if _hole_fraction(sub) > 0.08:
            # rings, outlined boxes, icons with counters: arrows are solid; but a disk or
            # square with an arrow cut out of it (a circled arrow) is the arrow
            circled = _circled_arrow(sub, x, y, w, h)
            if circled is not None:
                out.append(circled)
            continue
        ys, xs = np.nonzero(sub)
        off_ink = _off_ink(crop, xs + x, ys + y, ink, contrast, max_ink_offset)
        res = _verdict(sub, (xs, ys), x, y, off_ink, chevrons, learned)
        if res is None:
            continue
        angle, conf = res
        if conf < min_confidence:
            continue  # barely an arrow: pictograms (stairs, walking figures) end up here
        if edges is None:
            edges = _EdgeSharpness(crop, seg.mask, texts)
        if not edges.sharp(sub, x, y):
            continue  # a soft blob: glare or a reflection on a glossy panel, not print
        across = xs * math.sin(angle) + ys * math.cos(angle)  # image y points down
        if texts and float(across.max() - across.min()) + 1.0 < min_head * th:
            continue
        rel = float(math.remainder(angle - math.pi / 2, 2 * math.pi))
        out.append(Arrow((float(x), float(y), float(x + w), float(y + h)),
                         (float(xs.mean() + x), float(ys.mean() + y)), angle, rel, conf))
    return drop_glyph_runs(out, others=[g for g in glyphs if g not in {a.box for a in out}])


class _LearnedCheck:
    """The arrow classifier (`signloc_plugins.parsers.offline.arrow_model`) as a second
    opinion on the shape rules' verdict for one glyph. On a glyph a few pixels long the
    outline is a blob and the rules may find a tip in noise; the classifier reads the grey
    levels around it. Two independent readings decide where the rules alone are doubtful:

    - a doubtful arrow (rules' confidence under `doubt`) stays when the classifier gives
      its direction (or a neighbour of it) some support (`support`); else the classifier's
      direction replaces it when the classifier is sure (`sure`), and it is dropped
      when neither is sure (a fragment of a pictogram);
    - a clear arrow in another colour than the text (which the ink test alone rejects:
      coloured emblems pass the shape tests by chance) is kept when the classifier reads
      it the same way, more likely than not (`agree`): many signs print green or red
      arrows beside black text.
    """

    def __init__(self, crop: np.ndarray, doubt: float = 0.6, sure: float = 0.7, support: float = 0.1,
                 agree: float = 0.5) -> None:
        self.crop = crop
        self.grey: np.ndarray | None = None
        self.doubt, self.sure, self.support, self.agree = float(doubt), float(sure), float(support), float(agree)

    def probs(self, sub: np.ndarray, x: int, y: int) -> np.ndarray:
        """Class probabilities of the glyph `sub` at (x, y) (`arrow_model.classify`)."""
        import cv2
        from signloc_plugins.parsers.offline.arrow_model import classify, glyph_patch

        if self.grey is None:
            c = self.crop
            self.grey = (cv2.cvtColor(c, cv2.COLOR_BGR2GRAY) if c.ndim == 3 else c).astype(np.float32)
        return classify(glyph_patch(self.grey, sub, x, y)[None])[0]

    @staticmethod
    def available() -> bool:
        from signloc_plugins.parsers.offline.arrow_model import available

        return available()

    @staticmethod
    def _class(angle: float) -> int:
        from signloc.directions import quantize8

        return quantize8(angle - math.pi / 2)

    def check(self, sub: np.ndarray, x: int, y: int, res: tuple[float, float] | None) -> tuple[float, float] | None:
        """The rules' (angle, confidence), the classifier's direction in its place, or None."""
        if res is None or res[1] >= self.doubt:
            return res
        from signloc_plugins.parsers.offline.arrow_model import NONE, class_angle

        p = self.probs(sub, x, y)
        k = self._class(res[0])
        if p[k] + p[(k + 1) % 8] + p[(k - 1) % 8] >= self.support:
            return res
        best = int(np.argmax(p[:NONE]))
        return (class_angle(best), res[1]) if p[best] >= self.sure else None

    def rescue(self, sub: np.ndarray, x: int, y: int, res: tuple[float, float] | None) -> tuple[float, float] | None:
        """An off-ink glyph's verdict: kept when clear and read the same way by the classifier."""
        if res is None or res[1] < self.doubt:
            return None
        p = self.probs(sub, x, y)
        k = self._class(res[0])
        return res if int(np.argmax(p)) == k and p[k] >= self.agree else None


def _verdict(sub: np.ndarray, pixels: tuple[np.ndarray, np.ndarray], x: int, y: int, off_ink: bool,
             chevrons: bool, learned: _LearnedCheck | None) -> tuple[float, float] | None:
    """(angle, confidence) of glyph `sub` at (x, y) (its `pixels` xs, ys in the glyph's
    box): the shape rules, checked by the classifier when there is one; a glyph off the
    text's ink is none without it."""
    if off_ink and learned is None:
        return None
    xs, ys = pixels
    res = _arrow_or_chevron(xs + x, ys + y, chevrons)
    if learned is None:
        return res
    return learned.rescue(sub, x, y, res) if off_ink else learned.check(sub, x, y, res)


def _arrow_or_chevron(xs: np.ndarray, ys: np.ndarray, chevrons: bool) -> tuple[float, float] | None:
    """(angle, confidence) of the glyph's pixels as an arrow, else (with `chevrons`) as a
    chevron; None when it is neither."""
    res = analyze_shape(xs, ys)
    if res is None and chevrons:
        res = analyze_chevron(xs, ys)
    return res


def _circled_arrow(sub: np.ndarray, x: int, y: int, w: int, h: int) -> Arrow | None:
    """The arrow cut out of a disk or square (a circled arrow) in glyph `sub` at (x, y)."""
    cut = _cut_out_arrow(sub)
    if cut is None:
        return None
    angle, conf = cut
    rel = float(math.remainder(angle - math.pi / 2, 2 * math.pi))
    return Arrow((float(x), float(y), float(x + w), float(y + h)),
                 (x + w / 2.0, y + h / 2.0), angle, rel, conf)


def _off_ink(crop: np.ndarray, xs: np.ndarray, ys: np.ndarray, ink: np.ndarray | None,
             contrast: float, max_ink_offset: float) -> bool:
    """Is the mean colour of the glyph's pixels (`xs`, `ys` in `crop`) farther from the
    text's `ink` (CIELAB) than `max_ink_offset` × the ink-to-panel `contrast`?"""
    if ink is None or contrast <= 0 or max_ink_offset <= 0:
        return False
    colour = to_lab(crop[ys, xs].reshape(-1, 3).astype(np.float32).mean(axis=0))
    return float(np.linalg.norm(colour - ink)) > max_ink_offset * contrast


class _EdgeSharpness:
    """Edge sharpness of glyphs against the printed text of the same crop: printed arrows
    have edges as crisp as the letters' (both are in focus on one panel); glare and
    reflections on glossy panels have soft edges."""

    def __init__(self, crop: np.ndarray, mask: np.ndarray, texts: Sequence[TextBox], min_ratio: float = 0.45) -> None:
        import cv2

        grey = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY).astype(np.float32)
        self.grad = cv2.magnitude(cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3))
        self.min_ratio = float(min_ratio)
        self.reference = 0.0
        inside = np.zeros(mask.shape, np.uint8)
        for b in texts:
            cv2.fillPoly(inside, [np.round(np.asarray(b.quad)).astype(np.int32)], 1)
        text_ink = ((mask > 0) & (inside > 0)).astype(np.uint8)
        if text_ink.sum() >= 20:
            self.reference = self._boundary_mean(text_ink, 0, 0)

    def _boundary_mean(self, sub: np.ndarray, x: int, y: int) -> float:
        import cv2

        k = np.ones((3, 3), np.uint8)
        ring = cv2.dilate(sub, k) > cv2.erode(sub, k)
        h, w = sub.shape
        g = self.grad[y:y + h, x:x + w][ring]
        return float(g.mean()) if g.size else 0.0

    def sharp(self, sub: np.ndarray, x: int, y: int) -> bool:
        """Whether the component `sub` (its box at x, y) is about as crisp as the text."""
        if self.reference <= 0:
            return True
        return self._boundary_mean(sub, x, y) >= self.min_ratio * self.reference


def _runs(boxes: list[tuple[float, float, float, float]], linked) -> list[list[int]]:
    """Groups of boxes chained by the pairwise test `linked(a, b)` (union-find)."""
    parent = list(range(len(boxes)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            if linked(boxes[i], boxes[j]):
                parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(boxes)):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def _in_row(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Similar height, one row, a gap under half their height: letters of a word."""
    ha, hb = a[3] - a[1], b[3] - b[1]
    h = max(ha, hb, 1.0)
    return (min(ha, hb) >= h / 1.6 and min(a[3], b[3]) - max(a[1], b[1]) >= 0.5 * min(ha, hb)
            and max(a[0], b[0]) - min(a[2], b[2]) < 0.5 * h)


def _in_stack(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Bands of similar height, one above the other, a gap under a third of their height."""
    ha, hb = a[3] - a[1], b[3] - b[1]
    wa, wb = a[2] - a[0], b[2] - b[0]
    return (min(ha, hb) >= max(ha, hb, 1.0) / 1.6 and min(a[2], b[2]) - max(a[0], b[0]) >= 0.5 * min(wa, wb)
            and max(a[1], b[1]) - min(a[3], b[3]) < 0.3 * min(ha, hb))


def drop_glyph_runs(arrows: list[Arrow], min_run: int = 3,
                    others: Sequence[tuple[float, float, float, float]] = ()) -> list[Arrow]:
    """Arrows less those in a run of `min_run` or more glyphs (the arrows and the other
    glyph boxes `others`) packed like letters or the parts of a picture: of similar height
    in one row with gaps under half their height (text the OCR did not read, another
    script, whose letters pass the shape tests one by one) unless they are all arrows
    pointing the same way ("<<<"); or bands of similar height stacked with gaps under a
    third of their height that are not all arrows (the parts of an emblem or crest; a
    column of circled arrows stays)."""
    boxes = [a.box for a in arrows] + [(float(x0), float(y0), float(x1), float(y1))
                                       for x0, y0, x1, y1 in others]
    if not arrows or len(boxes) < min_run:
        return arrows
    n = len(arrows)
    drop: set[int] = set()
    for g in _runs(boxes, _in_row):
        if len(g) >= min_run and not (max(g) < n and len({arrows[i].direction for i in g}) == 1):
            drop.update(i for i in g if i < n)
    for g in _runs(boxes, _in_stack):
        if len(g) >= min_run and max(g) >= n:
            drop.update(i for i in g if i < n)
    return [a for i, a in enumerate(arrows) if i not in drop]


def find_dividers(seg: Segmentation, texts: Sequence[TextBox] = (), min_frac: float = 0.5) -> list[tuple[float, float]]:
    """Horizontal rules (dividers between groups of lines) in a crop, as lines
    y = b0 + b1·x (b1 ≠ 0 when the sign is seen rolled or at an angle), top to bottom."""
    import cv2

    texts = word_boxes(texts)
    mask = _mask_texts(seg.mask, texts) if texts else seg.mask
    H, W = mask.shape[:2]
    th = text_height(texts) or 20.0
    num, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = []
    for i in range(1, num):
        x, y, w, h, area = (int(v) for v in stats[i])
        if w >= min_frac * W and h <= max(0.35 * th, 0.1 * w) and area >= 0.5 * w * max(1, th / 15):
            ys, xs = np.nonzero(labels[y:y + h, x:x + w] == i)
            b1, b0 = np.polyfit(xs.astype(float) + x, ys.astype(float) + y, 1)
            resid = float(np.std(ys + y - (b0 + b1 * (xs + x))))
            if resid <= max(2.0, 0.2 * th):  # thin and straight: a rule, not a blob
                out.append((float(b0), float(b1)))
    return sorted(out, key=lambda d: d[0] + d[1] * W / 2)


#: Arrow and chevron characters the OCR reads in place of an arrow glyph, and the image
#: angle each points to (radians, counter-clockwise from +x, y up).
ARROW_CHARS: dict[str, float] = {
    **dict.fromkeys("←⟵⬅◀◄‹«<", math.pi), **dict.fromkeys("→⟶➡➔➜▶►›»>", 0.0),
    **dict.fromkeys("↑⬆▲", math.pi / 2), **dict.fromkeys("↓⬇▼", -math.pi / 2),
    **dict.fromkeys("↖⬉", 3 * math.pi / 4), **dict.fromkeys("↗⬈", math.pi / 4),
    **dict.fromkeys("↙⬋", -3 * math.pi / 4), **dict.fromkeys("↘⬊", -math.pi / 4),
}


def text_arrows(texts: Sequence[TextBox], confidence: float = 0.6) -> list[Arrow]:
    """Arrows the OCR read as characters ("← Hall A", "‹ 1F", a lone "→"): one `Arrow` per
    arrow or chevron character at either end of a text box (or making up the whole box),
    placed where the character sits along the box."""
    out: list[Arrow] = []
    for b in texts:
        t = b.text.strip()
        if not t:
            continue
        if sum(c in ARROW_CHARS for c in t) > 2:
            continue  # "←←→": a row of arrows read as one box, positions unknown
        ends = {0, len(t) - 1}
        hits = [k for k in sorted(ends) if t[k] in ARROW_CHARS]
        if not hits:
            continue
        weights = np.array([_char_weight(c) for c in t])
        total = float(weights.sum())
        q = np.asarray(b.quad, dtype=np.float32)  # top-left, top-right, bottom-right, bottom-left
        for k in hits:
            a0 = float(weights[:k].sum()) / total
            a1 = float(weights[:k + 1].sum()) / total
            top0, top1 = q[0] + a0 * (q[1] - q[0]), q[0] + a1 * (q[1] - q[0])
            bot0, bot1 = q[3] + a0 * (q[2] - q[3]), q[3] + a1 * (q[2] - q[3])
            pts = np.array([top0, top1, bot1, bot0])
            x0, y0 = pts.min(axis=0)
            x1, y1 = pts.max(axis=0)
            angle = ARROW_CHARS[t[k]]
            rel = float(math.remainder(angle - math.pi / 2, 2 * math.pi))
            out.append(Arrow((float(x0), float(y0), float(x1), float(y1)),
                             (float((x0 + x1) / 2), float((y0 + y1) / 2)), angle, rel, confidence))
    return out


def merge_arrows(glyphs: list[Arrow], read: list[Arrow]) -> list[Arrow]:
    """Glyph arrows plus OCR-read ones where no glyph was found: the recogniser writes
    "←" for many an arrow whatever its direction, so where the shape analysis found the
    glyph (a read arrow's box overlaps it) the glyph's direction wins; the characters
    fill in chevrons and arrows too small or too stylised for the shape tests."""
    def overlap(a: Arrow, b: Arrow) -> bool:
        return (min(a.box[2], b.box[2]) > max(a.box[0], b.box[0])
                and min(a.box[3], b.box[3]) > max(a.box[1], b.box[1]))

    return glyphs + [r for r in read if not any(overlap(r, g) for g in glyphs)]


def _end_taper(heights: np.ndarray, start: int, step: int, full: float,
               centres: np.ndarray | None = None) -> tuple[float, bool] | None:
    """Walking from `start` (inside the text span) in direction `step` along the column
    heights of a panel: (length over which the panel narrows from 85 % to 10 % of its
    height `full`, whether the walk hit the crop's edge first); None if it never narrows.
    With the columns' vertical `centres`, a narrowing that is not a point (not steadily
    narrower, or drifting off the panel's middle line: a slanted edge, clutter) counts
    as a square end (length 0)."""
    n = heights.size
    i = start
    last_full = None
    while 0 <= i < n:
        if heights[i] >= 0.85 * full:
            last_full = i
        if heights[i] < 0.1 * full:
            if last_full is None:
                return 0.0, False
            length = abs(i - last_full)
            if centres is not None and length >= 2:
                lo, hi = sorted((last_full, i - step))
                h = heights[lo:hi + 1]
                steady = np.mean(np.diff(h if step > 0 else h[::-1]) <= 0.05 * full) >= 0.8
                # the last columns of a tip are a few pixels tall: their centres are noise
                c = centres[lo:hi + 1][h >= 0.25 * full]
                centred = c.size == 0 or np.nanmax(np.abs(c - centres[last_full])) <= 0.2 * full
                if not (steady and centred and length <= 1.5 * full):
                    return 0.0, False
            return float(length), False
        i += step
    return None if last_full is None else (abs((n - 1 if step > 0 else 0) - last_full), True)


def blade_direction(crop: np.ndarray, seg: Segmentation, box: tuple[float, float, float, float],
                    line_height: float, min_point: float = 0.35) -> tuple[float, float] | None:
    """(image angle, confidence) of a finger-post blade: a panel hardly taller than its
    line of text whose one end is pointed (it narrows over `min_point` of its height or
    more) while the other is cut square. The pointed end is the direction
    (LEFT or RIGHT as seen). None for rectangular panels, rounded plaques and when the
    panel's colour cannot be told from its surroundings."""
    import cv2

    if seg.foreground is None or line_height <= 0:
        return None
    x0, y0, x1, y1 = box
    # look only at the line's surroundings: its blade, not the rest of the post
    wx0, wx1 = max(0, int(x0 - 8 * line_height)), min(crop.shape[1], int(x1 + 8 * line_height) + 1)
    wy0, wy1 = max(0, int(y0 - 3 * line_height)), min(crop.shape[0], int(y1 + 3 * line_height) + 1)
    crop = crop[wy0:wy1, wx0:wx1]
    box = (x0 - wx0, y0 - wy0, x1 - wx0, y1 - wy0)
    img = crop.astype(np.float32)
    contrast = float(np.linalg.norm(seg.foreground - seg.background))
    if contrast < 30:
        return None
    # the panel: its own colour (a uniform paint), with the text line itself filled in
    panel = (np.linalg.norm(img - seg.background, axis=2) < min(0.5 * contrast, 45.0)).astype(np.uint8)
    x0, y0, x1, y1 = box
    painted = cv2.morphologyEx(panel, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    panel[max(0, int(y0)):int(np.ceil(y1)) + 1, max(0, int(x0)):int(np.ceil(x1)) + 1] = 1
    panel = cv2.morphologyEx(panel, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    cx, cy = int(round((x0 + x1) / 2)), int(round((y0 + y1) / 2))
    H, W = panel.shape
    if not (0 <= cx < W and 0 <= cy < H):
        return None
    _, labels = cv2.connectedComponents(panel, connectivity=4)
    lab = labels[cy, cx]
    if lab == 0:
        return None
    band0, band1 = max(0, int(cy - 2.5 * line_height)), min(H, int(cy + 2.5 * line_height) + 1)
    comp = labels[band0:band1] == lab
    heights = comp.sum(axis=0).astype(float)
    rows = np.arange(comp.shape[0], dtype=float)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        centres = (comp * rows).sum(axis=0) / heights
    # a column's blade height is the extent of its paint (over and under the letters): an
    # OCR box taller than the blade, or reaching into its point, must not count as blade
    paint = comp & (painted[band0:band1] > 0)
    has = paint.any(axis=0)
    top = np.argmax(paint, axis=0)
    bottom = paint.shape[0] - np.argmax(paint[::-1], axis=0)
    heights = np.where(has, np.minimum(bottom - top, heights), heights)
    centres = np.where(has, (top + bottom - 1) / 2.0, centres)
    span = heights[max(0, int(x0)):min(W, int(x1) + 1)]
    if span.size == 0:
        return None
    full = float(np.median(span))
    if not 0.6 * line_height <= full <= 4.0 * line_height:  # (the OCR box may be taller)
        return None  # a big panel (or none): its ends are not a pointer
    if (comp[0].any() or comp[-1].any()) and full >= 0.9 * (band1 - band0):
        return None  # the panel fills the band: not a blade
    # from the middle of the line: its box may reach into the point
    right = _end_taper(heights, cx, 1, full, centres)
    left = _end_taper(heights, cx, -1, full, centres)
    if right is None or left is None:
        return None
    pointed = [(t >= min_point * full and not edge) for t, edge in (left, right)]
    # a cut end drops to nothing within one or two columns (one of them anti-aliased)
    square = [(t <= max(0.12 * full, 2.0) and not edge) for t, edge in (left, right)]
    if pointed[1] and (square[0] or left[1]) and not pointed[0]:
        return 0.0, 0.75 if square[0] else 0.5
    if pointed[0] and (square[1] or right[1]) and not pointed[1]:
        return math.pi, 0.75 if square[1] else 0.5
    return None


class PanelColours:
    """Panel colour around text lines and arrows of one crop (CIELAB), to tell whether an
    arrow sits on the same panel as a line: a glyph on another surface (a building's frame
    behind a pylon, a neighbouring sign, a poster) is no arrow of that line."""

    def __init__(self, crop: np.ndarray, seg: Segmentation, max_offset: float = 0.5) -> None:
        self.lab = to_lab(crop.astype(np.float32))
        self.background = seg.mask == 0
        self.max_offset = float(max_offset)

    def _median(self, x0: float, y0: float, x1: float, y1: float, which: np.ndarray) -> np.ndarray | None:
        H, W = which.shape
        a0, b0 = max(0, int(math.floor(x0))), max(0, int(math.floor(y0)))
        a1, b1 = min(W, int(math.ceil(x1))), min(H, int(math.ceil(y1)))
        if a1 <= a0 or b1 <= b0:
            return None
        sel = which[b0:b1, a0:a1]
        if sel.sum() < 4:
            return None
        return np.median(self.lab[b0:b1, a0:a1][sel], axis=0)

    def line(self, boxes: Sequence[TextBox]) -> tuple[np.ndarray, float] | None:
        """(panel colour, ink-to-panel contrast) inside a line's text boxes."""
        bgs, fgs = [], []
        for b in boxes:
            x0, y0, x1, y1 = b.bbox
            bg = self._median(x0, y0, x1, y1, self.background)
            fg = self._median(x0, y0, x1, y1, ~self.background)
            if bg is not None:
                bgs.append(bg)
            if fg is not None:
                fgs.append(fg)
        if not bgs:
            return None
        bg = np.median(np.array(bgs), axis=0)
        contrast = float(np.linalg.norm(np.median(np.array(fgs), axis=0) - bg)) if fgs else 0.0
        return bg, contrast

    def same_panel(self, line: tuple[np.ndarray, float] | None, arrow: Arrow) -> bool:
        """Whether the background right around `arrow` (a margin of a quarter of its size)
        has the colour of the line's panel (within `max_offset` × the line's contrast)."""
        if line is None or line[1] <= 0:
            return True
        x0, y0, x1, y1 = arrow.box
        m = 0.25 * max(x1 - x0, y1 - y0, 1.0)
        around = self._median(x0 - m, y0 - m, x1 + m, y1 + m, self.background)
        return around is None or float(np.linalg.norm(around - line[0])) <= self.max_offset * line[1]
