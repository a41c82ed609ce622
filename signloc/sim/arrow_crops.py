"""Rendered glyph crops for training and testing the arrow classifier
(`signloc_plugins.parsers.offline.arrow_model`): arrows of many styles pointing one of the 8
ways, and glyphs that are no arrow, each as the parser sees it (small, blurred, noisy,
seen at an angle, upscaled for the glyph analysis) with the mask of its connected component.

Arrow kinds: filled arrows (the renderer's four styles and random proportions), font
arrows (DejaVu ←↑→...), thin line arrows with open heads, chevrons, bare heads (a long
triangle), arrows cut out of a disk or a square. Other kinds: letters and digits (Hershey
and DejaVu), pictograms (stairs, lift, info), bars and rules, disks, rings, boxes,
crosses, random blobs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from signloc.directions import PLANAR, relative_name
from signloc.sim.render_signs import (
    ARROW_STYLES,
    arrow_polygon,
    draw_arrow_glyph,
    draw_icon,
    fill_poly,
)

ARROW_KINDS = ("filled", "filled", "filled", "font", "line", "chevron", "head", "circled", "boxed")
OTHER_KINDS = ("letter", "letter", "letter", "font_letter", "icon", "bar", "disk", "ring", "box", "cross", "blob")
_LETTERS = "ABCDEFGHIJKLMNOPQRSTUWXYZabcdefghijkmnopqrstuwxyz0123456789&@%?"
#: class index of "no arrow" (classes 0..7 follow PLANAR)
NONE = len(PLANAR)
_S = 96  # side of the high-resolution canvas


@dataclass
class GlyphCrop:
    """One crop: grey image, the candidate's component mask (its box at x, y) and class."""

    grey: np.ndarray
    sub: np.ndarray
    x: int
    y: int
    label: int


def _image_angle(k: int) -> float:
    return k * math.pi / 4 + math.pi / 2


def _rot(pts: np.ndarray, angle: float, c: float = _S / 2) -> np.ndarray:
    """Points given for a glyph pointing at image angle 0 (+x), turned to `angle`."""
    ca, sa = math.cos(angle), math.sin(angle)
    x, y = pts[:, 0] - c, pts[:, 1] - c
    return np.stack([c + x * ca + y * sa, c - x * sa + y * ca], axis=1)


def _draw_arrow(img: np.ndarray, kind: str, angle: float, L: float, fg: int, bg: int,
                rng: np.random.Generator) -> None:
    import cv2

    c = _S / 2
    if kind == "filled":
        style = str(rng.choice(list(ARROW_STYLES)))
        fill_poly(img, arrow_polygon((c, c), L, angle, style), fg)
    elif kind == "font":
        d = relative_name(angle - math.pi / 2)
        img[:] = draw_arrow_glyph(np.ascontiguousarray(np.repeat(img[..., None], 3, 2)), (c, c), L, d,
                                  (fg, fg, fg))[..., 0]
    elif kind == "line":
        t = max(2, int(L * rng.uniform(0.06, 0.14)))
        p = _rot(np.array([[c - L / 2, c], [c + L / 2, c]]), angle)
        cv2.arrowedLine(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), fg, t,
                        cv2.LINE_AA, tipLength=float(rng.uniform(0.3, 0.5)))
    elif kind == "chevron":
        t = max(2, int(L * rng.uniform(0.1, 0.22)))
        a = L * rng.uniform(0.25, 0.4)
        p = _rot(np.array([[c - a, c - L / 2.2], [c + a, c], [c - a, c + L / 2.2]]), angle)
        cv2.polylines(img, [np.round(p).astype(np.int32)], False, fg, t, cv2.LINE_AA)
    elif kind == "head":
        w = L * rng.uniform(0.35, 0.5)
        fill_poly(img, _rot(np.array([[c + L / 2, c], [c - L / 2, c - w], [c - L / 2, c + w]]), angle), fg)
    else:  # circled / boxed: a disk or square in the ink, the arrow cut out in the panel's colour
        r = int(L * 0.62)
        if kind == "circled":
            cv2.circle(img, (int(c), int(c)), r, fg, -1, cv2.LINE_AA)
        else:
            cv2.rectangle(img, (int(c - r), int(c - r)), (int(c + r), int(c + r)), fg, -1)
        fill_poly(img, arrow_polygon((c, c), 1.3 * r, angle, "bold"), bg)


def _draw_other(img: np.ndarray, kind: str, L: float, fg: int, bg: int, rng: np.random.Generator) -> None:
    import cv2

    c = int(_S / 2)
    h = int(L / 2)
    t = max(2, int(L * rng.uniform(0.08, 0.2)))
    if kind == "letter":
        font = int(rng.choice([cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX]))
        ch = str(rng.choice(list(_LETTERS)))
        scale = L / 30.0
        (w, hh), _ = cv2.getTextSize(ch, font, scale, t)
        cv2.putText(img, ch, (c - w // 2, c + hh // 2), font, scale, fg, t, cv2.LINE_AA)
    elif kind == "font_letter":
        from signloc.sim.render_signs import _Font

        f = _Font("DejaVuSans-Bold.ttf", max(8, int(L * 0.8)))
        ch = str(rng.choice(list(_LETTERS)))
        w, hh = f.size(ch)
        img[:] = f.draw(np.ascontiguousarray(np.repeat(img[..., None], 3, 2)), ch, c - w // 2, c - hh // 2,
                        (fg, fg, fg))[..., 0]
    elif kind == "icon":
        draw_icon(img, str(rng.choice(["stairs", "lift", "info"])), (c - h, c - h, c + h, c + h),
                  (fg, fg, fg), (bg, bg, bg))
    elif kind == "bar":
        a = rng.uniform(0, math.pi)
        p = _rot(np.array([[c - L / 2, c - t / 2], [c + L / 2, c - t / 2], [c + L / 2, c + t / 2],
                           [c - L / 2, c + t / 2]]), a)
        fill_poly(img, p, fg)
    elif kind == "disk":
        cv2.ellipse(img, (c, c), (h, int(h * rng.uniform(0.6, 1.0))), float(rng.uniform(0, 180)), 0, 360, fg, -1)
    elif kind == "ring":
        cv2.circle(img, (c, c), h, fg, t, cv2.LINE_AA)
    elif kind == "box":
        cv2.rectangle(img, (c - h, c - int(h * rng.uniform(0.5, 1))), (c + h, c + h), fg,
                      -1 if rng.random() < 0.5 else t)
    elif kind == "cross":
        cv2.line(img, (c - h, c), (c + h, c), fg, t)
        cv2.line(img, (c, c - h), (c, c + h), fg, t)
    else:  # blob: a random star-shaped polygon
        n = int(rng.integers(5, 11))
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        rad = h * rng.uniform(0.4, 1.0, n)
        fill_poly(img, np.stack([c + rad * np.cos(ang), c + rad * np.sin(ang)], 1), fg)


def _canvas(rng: np.random.Generator) -> tuple[np.ndarray, int, int]:
    """A panel (flat, with a gradient or a texture) and the ink's grey level."""
    import cv2

    bg = int(rng.integers(0, 256))
    fg = int(rng.integers(0, 256))
    while abs(fg - bg) < 70:
        fg = int(rng.integers(0, 256))
    img = np.full((_S, _S), bg, np.float32)
    if rng.random() < 0.4:
        g = np.linspace(-1, 1, _S, dtype=np.float32)
        img += float(rng.uniform(-15, 15)) * g[None, :] + float(rng.uniform(-15, 15)) * g[:, None]
    if rng.random() < 0.3:
        tex = np.asarray(cv2.GaussianBlur(rng.normal(0, 1, (_S, _S)).astype(np.float32), (0, 0),
                                          float(rng.uniform(2, 8))), np.float32)
        img += tex / max(float(tex.std()), 1e-6) * float(rng.uniform(3, 12))
    return np.clip(img, 0, 255).astype(np.uint8), bg, fg


def _clutter(img: np.ndarray, fg: int, L: float, rng: np.random.Generator) -> None:
    """A letter or a rule beside the glyph (its neighbours on the sign)."""
    import cv2

    side = int(rng.integers(0, 4))
    off = int(_S / 2 + L * rng.uniform(0.7, 1.0))
    pos = [(off, _S // 2), (_S - off, _S // 2), (_S // 2, off), (_S // 2, _S - off)][side]
    ch = str(rng.choice(list(_LETTERS)))
    cv2.putText(img, ch, (pos[0] - int(L / 4), pos[1] + int(L / 4)), cv2.FONT_HERSHEY_SIMPLEX, L / 40.0, fg,
                max(2, int(L / 10)), cv2.LINE_AA)


def _smudge(img: np.ndarray, fg: int, bg: int, L: float, rng: np.random.Generator) -> None:
    """A soft patch of a colour between panel and ink touching the glyph (a shadow, dirt,
    the panel's edge): it may merge with the glyph in the parser's mask."""
    import cv2

    c = _S / 2
    a = rng.uniform(0, 2 * math.pi)
    r = L * rng.uniform(0.35, 0.6)
    centre = (int(c + r * math.cos(a)), int(c + r * math.sin(a)))
    layer = np.zeros_like(img, np.float32)
    cv2.ellipse(layer, centre, (int(L * rng.uniform(0.1, 0.3)), int(L * rng.uniform(0.1, 0.3))),
                float(rng.uniform(0, 180)), 0, 360, 1.0, -1)
    layer = np.asarray(cv2.GaussianBlur(layer, (0, 0), L * 0.05), np.float32)
    level = bg + float(rng.uniform(0.4, 0.8)) * (fg - bg)
    img[:] = np.clip(img * (1 - layer) + level * layer, 0, 255).astype(np.uint8)


def _perspective(img: np.ndarray, truth: np.ndarray, rng: np.random.Generator, amount: float) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    src = np.array([[0, 0], [_S, 0], [_S, _S], [0, _S]], np.float32)
    dst = src + rng.uniform(-amount, amount, (4, 2)).astype(np.float32) * _S
    M = cv2.getPerspectiveTransform(src, dst)
    return (cv2.warpPerspective(img, M, (_S, _S), borderMode=cv2.BORDER_REPLICATE),
            cv2.warpPerspective(truth, M, (_S, _S)))


def _degrade(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    import cv2

    out = img.astype(np.float32)
    if rng.random() < 0.7:
        out = np.asarray(cv2.GaussianBlur(out, (0, 0), float(rng.uniform(0.3, 1.0))), np.float32)
    out += rng.normal(0, float(rng.uniform(0.5, 6)), out.shape).astype(np.float32)
    out8 = np.clip(out, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        ok, buf = cv2.imencode(".jpg", out8, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(35, 95))])
        out8 = np.asarray(cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE), np.uint8)
    return out8


def _component(grey: np.ndarray, truth: np.ndarray, frac: float = 0.5) -> tuple[np.ndarray, int, int] | None:
    """The glyph's component as the parser finds it: ink is what lies farther from the
    panel's grey level than `frac` × the contrast (the parser's threshold comes from the
    text's ink, which may be darker or lighter than the glyph's); the component
    overlapping the drawn glyph most."""
    import cv2

    g = grey.astype(np.float32)
    bg = float(np.median(g))
    d = np.abs(g - bg)
    thr = frac * float(np.percentile(d, 99.5))
    if thr < 10:
        return None
    num, lab, stats, _ = cv2.connectedComponentsWithStats((d > thr).astype(np.uint8), connectivity=8)
    if num < 2:
        return None
    hits = np.bincount(lab[truth > 0].ravel(), minlength=num)
    hits[0] = 0
    k = int(np.argmax(hits))
    if hits[k] < 6:
        return None
    x, y, w, h = (int(v) for v in stats[k, :4])
    return (lab[y:y + h, x:x + w] == k).astype(np.uint8), x, y


def render_crop(rng: np.random.Generator, arrow: bool | None = None, min_px: float = 5.0,
                max_px: float = 40.0) -> GlyphCrop | None:
    """One random crop (an arrow with probability 0.6 unless `arrow` says); None when the
    degraded glyph fell apart (the caller draws again)."""
    import cv2

    arrow = bool(rng.random() < 0.6) if arrow is None else arrow
    img, bg, fg = _canvas(rng)
    L = float(rng.uniform(44, 62))
    blank = img.copy()
    if arrow:
        k = int(rng.integers(0, 8))
        kind = str(rng.choice(ARROW_KINDS))
        angle = _image_angle(k) + math.radians(float(np.clip(rng.normal(0, 5), -12, 12)))
        _draw_arrow(img, kind, angle, L, fg, bg, rng)
        label = k
    else:
        _draw_other(img, str(rng.choice(OTHER_KINDS)), L, fg, bg, rng)
        label = NONE
    truth = (np.abs(img.astype(np.int16) - blank.astype(np.int16)) > 0.5 * abs(fg - bg)).astype(np.uint8)
    if rng.random() < 0.3:
        _clutter(img, fg, L, rng)
    if rng.random() < 0.25:
        _smudge(img, fg, bg, L, rng)
    if rng.random() < 0.5:
        img, truth = _perspective(img, truth, rng, 0.08)
    native = float(np.exp(rng.uniform(math.log(min_px), math.log(max_px))))
    f = native / L
    small = cv2.resize(img, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    small = _degrade(small, rng)
    up = min(4.0, max(1.0, 40.0 / native))  # the parser enlarges small signs before the analysis
    grey = cv2.resize(small, None, fx=up, fy=up, interpolation=cv2.INTER_CUBIC) if up > 1 else small
    truth = np.asarray(cv2.resize(truth, (grey.shape[1], grey.shape[0]), interpolation=cv2.INTER_NEAREST), np.uint8)
    comp = _component(grey, truth, float(rng.uniform(0.3, 0.6)))
    if comp is None:
        return None
    sub, x, y = comp
    return GlyphCrop(grey, sub, x, y, label)


def render_crops(n: int, seed: int = 0, **kw) -> list[GlyphCrop]:
    """`n` crops drawn with a fixed seed."""
    rng = np.random.default_rng(seed)
    out: list[GlyphCrop] = []
    while len(out) < n:
        c = render_crop(rng, **kw)
        if c is not None:
            out.append(c)
    return out
