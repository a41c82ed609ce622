"""Synthetic wayfinding signs with exact annotations (test data and tuning data).

A sign is a panel of lines (a place label, an arrow, sometimes an icon) in one of several
layouts — one arrow per line (left or right of the text), one arrow shared by a group of
lines, a door plaque without arrows (LOCATIONAL); column-arrow panels (`render_column_panel`:
an arrow alone on a row over the names it serves, thin chevrons) — drawn with offline fonts (DejaVu TTFs
bundled with matplotlib through PIL, or OpenCV's Hershey fonts) in one of several colour
schemes, then put into a scene with perspective, blur, noise, JPEG artefacts and partial
occlusion of the panel's margins. The annotation is exact because it is what was drawn.

Conventions (docs/signs.md): an arrow is drawn for every planar direction, pointing up for
STRAIGHT and down for BACK; UP and DOWN are written as a word after the label ("Up",
"Down", "Upstairs", "Downstairs") next to an up/down arrow; LOCATIONAL cues are plaques.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.directions import ANGLE, DOWN, LOCATIONAL, PLANAR, UP

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

#: (background, foreground) BGR colour schemes of real wayfinding signs.
SCHEMES: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...] = (
    ((110, 50, 10), (255, 255, 255)),    # navy / white
    ((60, 110, 20), (255, 255, 255)),    # green / white
    ((245, 245, 245), (30, 30, 30)),     # white / black
    ((20, 200, 250), (20, 20, 20)),      # yellow / black
    ((25, 25, 25), (20, 200, 250)),      # black / yellow
    ((90, 90, 90), (255, 255, 255)),     # grey / white
    ((40, 40, 180), (255, 255, 255)),    # red / white
    ((230, 225, 215), (110, 50, 10)),    # off-white / navy
)

TTF_FONTS: tuple[str, ...] = (
    "DejaVuSans-Bold.ttf", "DejaVuSans.ttf", "DejaVuSerif-Bold.ttf", "DejaVuSansMono-Bold.ttf",
    "DejaVuSans-Oblique.ttf", "DejaVuSerif.ttf",
)
HERSHEY_FONTS: tuple[int, ...] = (2, 0, 3)  # DUPLEX, SIMPLEX, TRIPLEX (cv2 constants)

LAYOUTS: tuple[str, ...] = ("arrow-left", "arrow-right", "grouped", "icons", "plaque")

#: How often each direction is drawn (straight/left/right dominate real signs).
DIRECTION_WEIGHTS: dict[str, float] = {
    "STRAIGHT": 0.2, "LEFT": 0.2, "RIGHT": 0.2, "STRAIGHT-LEFT": 0.07, "STRAIGHT-RIGHT": 0.07,
    "BACK": 0.04, "BACK-LEFT": 0.04, "BACK-RIGHT": 0.04, UP: 0.07, DOWN: 0.07,
}

VERTICAL_WORDS: dict[str, tuple[str, ...]] = {UP: ("Up", "Upstairs", "UP"), DOWN: ("Down", "Downstairs", "DOWN")}

DISTRACTORS: tuple[str, ...] = ("EXIT", "NO SMOKING", "FIRE EXTINGUISHER", "PUSH", "CAUTION WET FLOOR",
                                "AUTHORISED PERSONNEL ONLY", "CCTV IN OPERATION")


@dataclass
class RenderedSign:
    """A rendered image and what is on it: ``cues`` as (label, direction) pairs, the panel's
    box (x0, y0, x1, y1) in the image, the layout and the style used."""

    image: np.ndarray
    cues: list[tuple[str, str]]
    panel_box: tuple[int, int, int, int] | None
    layout: str
    style: dict[str, Any] = field(default_factory=dict)

    def annotation(self, name: str) -> dict[str, Any]:
        """The docs/architecture.md §6b annotation line (plus optional ``layout`` and ``panel``)."""
        return {"image": name, "cues": [{"label": lab, "direction": d} for lab, d in self.cues],
                "layout": self.layout, "panel": list(self.panel_box) if self.panel_box else None}


# ----- labels ---------------------------------------------------------------------------
def sign_labels(graph: NavGraph, min_len: int = 4, max_len: int = 28) -> list[str]:
    """Place labels of `graph` that look like sign text: short, with a real word, distinct."""
    from signloc.labels import normalize

    seen: set[str] = set()
    out: list[str] = []
    for n in graph.labelled_nodes():
        lab = str(graph.node(n).get("label", "")).strip()
        norm = normalize(lab)
        if not (min_len <= len(lab) <= max_len) or norm in seen:
            continue
        if not any(len(w) >= 3 and w.isalpha() for w in norm.split()):
            continue
        seen.add(norm)
        out.append(lab)
    return sorted(out)


def pick_labels(labels: Sequence[str], k: int, rng: np.random.Generator,
                max_similarity: float = 0.7) -> list[str]:
    """k labels from `labels`, mutually dissimilar so each cue is unambiguous on the sign."""
    from signloc.labels import similarity

    chosen: list[str] = []
    for i in rng.permutation(len(labels)):
        cand = labels[int(i)]
        if all(similarity(cand, c) < max_similarity for c in chosen):
            chosen.append(cand)
            if len(chosen) == k:
                break
    return chosen


def random_direction(rng: np.random.Generator) -> str:
    names = list(DIRECTION_WEIGHTS)
    p = np.array([DIRECTION_WEIGHTS[n] for n in names])
    return names[int(rng.choice(len(names), p=p / p.sum()))]


# ----- glyphs ---------------------------------------------------------------------------
ARROW_STYLES: dict[str, tuple[float, float, float, float]] = {
    # shaft width, head width, head length, sweep of the head's barbs (fractions of the length)
    "standard": (0.28, 0.75, 0.45, 0.0),
    "bold": (0.36, 0.80, 0.45, 0.0),
    "slim": (0.18, 0.60, 0.38, 0.0),
    "swept": (0.24, 0.72, 0.36, 0.12),  # barbed head, as on many airport/transit signs
}


def arrow_polygon(center: tuple[float, float], length: float, image_angle: float,
                  style: str = "standard") -> np.ndarray:
    """The 7 corners of a filled arrow pointing at `image_angle` (radians, counter-clockwise
    from the image's +x with y up, i.e. pi/2 points to the top of the image)."""
    w, W, h, sweep = ARROW_STYLES[style]
    L = 1.0
    pts = np.array([(-L / 2, -w / 2), (L / 2 - h, -w / 2), (L / 2 - h - sweep, -W / 2), (L / 2, 0.0),
                    (L / 2 - h - sweep, W / 2), (L / 2 - h, w / 2), (-L / 2, w / 2)]) * length
    c, s = math.cos(image_angle), math.sin(image_angle)
    x = center[0] + pts[:, 0] * c - pts[:, 1] * s
    y = center[1] - (pts[:, 0] * s + pts[:, 1] * c)
    return np.stack([x, y], axis=1)


def direction_image_angle(direction: str) -> float:
    """Image angle of the arrow drawn for a direction (STRAIGHT points up; UP up, DOWN down)."""
    if direction == UP:
        return math.pi / 2
    if direction == DOWN:
        return -math.pi / 2
    return ANGLE[direction] + math.pi / 2


#: Unicode arrows (DejaVu has them) for the "glyph" style: arrows set in the sign's font.
ARROW_GLYPHS: dict[str, str] = {
    "STRAIGHT": "\u2191", "STRAIGHT-LEFT": "\u2196", "LEFT": "\u2190", "BACK-LEFT": "\u2199",
    "BACK": "\u2193", "BACK-RIGHT": "\u2198", "RIGHT": "\u2192", "STRAIGHT-RIGHT": "\u2197",
    UP: "\u2191", DOWN: "\u2193",
}


def draw_arrow_glyph(img: np.ndarray, center: tuple[float, float], length: float, direction: str,
                     color: tuple[int, int, int]) -> np.ndarray:
    """Draw the arrow of `direction` as a DejaVu Sans Bold character centred at `center`."""
    import matplotlib
    from PIL import Image, ImageDraw, ImageFont

    path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
    font = ImageFont.truetype(str(path), size=max(8, int(length * 1.25)))
    pil = Image.fromarray(img)
    ImageDraw.Draw(pil).text(center, ARROW_GLYPHS[direction], font=font, fill=tuple(int(c) for c in color),
                             anchor="mm")
    return np.asarray(pil).copy()


def fill_poly(img: np.ndarray, pts: np.ndarray, color: int | tuple[int, int, int]) -> None:
    import cv2

    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], color, lineType=cv2.LINE_AA, shift=4)


def draw_icon(img: np.ndarray, kind: str, box: tuple[int, int, int, int], color: tuple[int, int, int],
              bg: tuple[int, int, int]) -> None:
    """Pictograms that are not arrows (the parser must not read them as arrows)."""
    import cv2

    x0, y0, x1, y1 = box
    s = min(x1 - x0, y1 - y0)
    t = max(2, s // 10)
    if kind == "stairs":  # an open staircase stroke
        n = 4
        pts = []
        for i in range(n):
            pts += [(x0 + i * s // n, y1 - i * s // n), (x0 + (i + 1) * s // n, y1 - i * s // n)]
        pts.append((x0 + s, y1 - s))
        cv2.polylines(img, [np.array(pts, np.int32)], False, color, t, cv2.LINE_AA)
    elif kind == "lift":  # a car outline with two small triangles inside
        cv2.rectangle(img, (x0, y0), (x0 + s, y0 + s), color, t, cv2.LINE_AA)
        m = x0 + s // 2
        cv2.fillPoly(img, [np.array([(m, y0 + s // 5), (m - s // 6, y0 + 2 * s // 5), (m + s // 6, y0 + 2 * s // 5)], np.int32)], color)
        cv2.fillPoly(img, [np.array([(m, y0 + 4 * s // 5), (m - s // 6, y0 + 3 * s // 5), (m + s // 6, y0 + 3 * s // 5)], np.int32)], color)
    elif kind == "info":  # a ring with an "i"
        c = (x0 + s // 2, y0 + s // 2)
        cv2.circle(img, c, s // 2 - t, color, t, cv2.LINE_AA)
        cv2.circle(img, (c[0], y0 + s // 3), max(2, s // 14), color, -1, cv2.LINE_AA)
        cv2.line(img, (c[0], y0 + s // 2 - s // 20), (c[0], y0 + 3 * s // 4), color, max(2, s // 9))
    else:
        raise ValueError(f"unknown icon {kind!r}")


# ----- text ---------------------------------------------------------------------------
class _Font:
    """A TTF (through PIL) or a Hershey font with a common measure/draw interface."""

    def __init__(self, spec: str | int, height: int) -> None:
        self.spec = spec
        self.height = height  # cap height target in pixels
        if isinstance(spec, str):
            import matplotlib
            from PIL import ImageFont

            path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / spec
            self.font = ImageFont.truetype(str(path), size=int(height * 1.38))
        else:
            import cv2

            (_, h0), _ = cv2.getTextSize("H", spec, 1.0, 1)
            self.scale = height / h0
            self.thick = max(1, int(round(height / 14)))

    def size(self, text: str) -> tuple[int, int]:
        if isinstance(self.spec, str):
            x0, y0, x1, y1 = self.font.getbbox(text)
            return int(x1 - x0), self.height
        import cv2

        (w, _), _ = cv2.getTextSize(text, self.spec, self.scale, self.thick)
        return w, self.height

    def draw(self, img: np.ndarray, text: str, left: int, cap_top: int, color: tuple[int, int, int]) -> np.ndarray:
        """Draw `text` with its capital letters' top at `cap_top`; returns the image."""
        if isinstance(self.spec, str):
            from PIL import Image, ImageDraw

            pil = Image.fromarray(img)
            d = ImageDraw.Draw(pil)
            bx0, by0, _, _ = self.font.getbbox("H")
            d.text((left - bx0, cap_top - by0), text, font=self.font, fill=tuple(int(c) for c in color))
            return np.asarray(pil).copy()
        import cv2

        cv2.putText(img, text, (left, cap_top + self.height), self.spec, self.scale, color, self.thick, cv2.LINE_AA)
        return img


# ----- panels ---------------------------------------------------------------------------
def _wrap(label: str, wrap_chars: int) -> list[str]:
    """One row, or two split at the space nearest the middle when the label is long."""
    if len(label) <= wrap_chars or " " not in label.strip():
        return [label]
    spaces = [i for i, c in enumerate(label) if c == " "]
    cut = min(spaces, key=lambda i: abs(i - len(label) / 2))
    return [label[:cut].strip(), label[cut + 1:].strip()]


def render_panel(cues: Sequence[tuple[str, str]], rng: np.random.Generator, layout: str | None = None,  # noqa: C901 - next to split (layout, rows, arrows, border): simulator code, left for lack of time
                 scheme: int | None = None, font: str | int | None = None,
                 text_height: int = 30, wrap_chars: int = 24, circled: float = 0.0,
                 ) -> tuple[np.ndarray, dict[str, Any]]:
    """Draw a sign panel (BGR) for `cues`; returns it and the style used. Labels longer
    than `wrap_chars` are written on two rows (as real signs do), sharing one arrow.
    With probability `circled` the arrows are cut out of filled disks (circled arrows)."""
    import cv2

    if not cues:
        raise ValueError("a sign needs at least one cue")
    dirs = [d for _, d in cues]
    if layout is None:
        if all(d == LOCATIONAL for d in dirs):
            layout = "plaque"
        else:
            layout = str(rng.choice(["arrow-left", "arrow-right", "grouped", "icons"]))
    if layout == "grouped":
        # lines sharing an arrow must be adjacent: order by direction, groups of equal ones
        order = sorted(range(len(cues)), key=lambda i: (PLANAR + (UP, DOWN, LOCATIONAL)).index(dirs[i]))
        cues = [cues[i] for i in order]
        dirs = [d for _, d in cues]
    scheme = int(rng.integers(len(SCHEMES))) if scheme is None else scheme
    bg, fg = SCHEMES[scheme]
    if font is None:
        pool: list[str | int] = list(TTF_FONTS) + list(HERSHEY_FONTS)
        font = pool[int(rng.integers(len(pool)))]
    H = int(text_height)
    f = _Font(font, H)
    arrow_style = str(rng.choice(list(ARROW_STYLES) + ["glyph"]))
    if circled > 0 and rng.random() < circled:
        arrow_style = "circled"
    pad = int(H * 0.9)
    pitch = int(H * 2.1)
    gap = int(H * 0.9)

    texts: list[list[str]] = []  # the rows of each cue: long labels wrap onto two rows
    for label, d in cues:
        rows = _wrap(label, wrap_chars)
        if d in (UP, DOWN):
            word = VERTICAL_WORDS[d][int(rng.integers(len(VERTICAL_WORDS[d])))]
            rows[-1] = f"{rows[-1]}  {word}"
        texts.append(rows)
    widths = [f.size(r)[0] for rows in texts for r in rows]
    text_w = max(widths)
    n = len(cues)
    row_pitch = int(H * 1.45)
    blocks = [H + (len(rows) - 1) * row_pitch for rows in texts]

    # groups of consecutive lines sharing a direction (grouped layout only)
    groups: list[list[int]] = []
    for i in range(n):
        if layout == "grouped" and groups and dirs[groups[-1][-1]] == dirs[i] and len(groups[-1]) < 3:
            groups[-1].append(i)
        else:
            groups.append([i])
    group_gap = int(H * 0.8) if layout == "grouped" else 0
    arrow_len = int(H * 1.7)
    icon_kinds = ("stairs", "lift", "info")
    icon_lines = set()
    if layout == "icons":
        icon_lines = {i for i in range(n) if rng.random() < 0.6} or {0}
    icon_w = int(H * 1.3) + gap if icon_lines else 0
    has_arrows = layout != "plaque"
    arrow_w = (int(H * 2.4) if layout == "grouped" else arrow_len) + gap if has_arrows else 0
    plaque_icon = layout == "plaque" and rng.random() < 0.5
    if plaque_icon:
        icon_w = int(H * 1.3) + gap
    width = pad * 2 + arrow_w + icon_w + text_w
    height = pad * 2 + sum(blocks) + (n - 1) * (pitch - H) + group_gap * (len(groups) - 1) + int(H * 0.2)
    panel = np.empty((height, width, 3), np.uint8)
    panel[:] = bg
    arrow_right = layout == "arrow-right"
    text_x = pad + (0 if arrow_right else arrow_w) + icon_w
    arrow_cx = (width - pad - arrow_w / 2 + gap / 2) if arrow_right else (pad + (arrow_w - gap) / 2)

    y = pad
    line_tops: list[int] = []
    for gi, g in enumerate(groups):
        tops = []
        for i in g:
            tops.append(y)
            y += blocks[i] + (pitch - H)
        line_tops += tops
        if has_arrows:
            d = dirs[g[0]]
            if d != LOCATIONAL:
                bottom = tops[-1] + blocks[g[-1]]
                if layout == "grouped":
                    length = min(max(arrow_len, (bottom - tops[0]) * 0.9), H * 2.6)
                else:
                    length = arrow_len
                cy = (tops[0] + bottom) / 2
                if arrow_style == "glyph":
                    panel = draw_arrow_glyph(panel, (arrow_cx, cy), length, d, fg)
                elif arrow_style == "circled":
                    cv2.circle(panel, (int(arrow_cx), int(cy)), int(length * 0.5), fg, -1, cv2.LINE_AA)
                    fill_poly(panel, arrow_polygon((arrow_cx, cy), length * 0.7, direction_image_angle(d),
                                                    "standard"), bg)
                else:
                    fill_poly(panel, arrow_polygon((arrow_cx, cy), length, direction_image_angle(d), arrow_style), fg)
        if gi < len(groups) - 1:
            y += group_gap
        if layout == "grouped" and gi < len(groups) - 1:
            ly = int(y - group_gap / 2 - (pitch - H) / 2)
            cv2.line(panel, (pad // 2, ly), (width - pad // 2, ly), fg, max(2, H // 12), cv2.LINE_AA)
    for i, (rows, top) in enumerate(zip(texts, line_tops, strict=True)):
        for r, row in enumerate(rows):
            panel = f.draw(panel, row, text_x, top + r * row_pitch, fg)
        if i in icon_lines:
            kind = icon_kinds[int(rng.integers(len(icon_kinds)))]
            ix = text_x - icon_w
            draw_icon(panel, kind, (ix, top - H // 6, ix + int(H * 1.3), top + int(H * 1.15)), fg, bg)
    if plaque_icon:
        kind = icon_kinds[int(rng.integers(len(icon_kinds)))]
        draw_icon(panel, kind, (pad, pad - H // 6, pad + int(H * 1.3), pad + int(H * 1.15)), fg, bg)
    # a thin border in the foreground colour on some signs
    if rng.random() < 0.4:
        b = max(2, H // 10)
        cv2.rectangle(panel, (b, b), (width - 1 - b, height - 1 - b), fg, b)
    style = {"layout": layout, "scheme": scheme, "font": font, "arrow_style": arrow_style,
             "order": [lab for lab, _ in cues]}
    return panel, style


# ----- scenes ---------------------------------------------------------------------------
def draw_chevron(img: np.ndarray, center: tuple[float, float], height: float, direction: str,
                 color: tuple[int, int, int], depth: float = 0.4, stroke: float = 0.14) -> None:
    """Draw an open chevron ("‹", "›", "^", an angle bracket when `depth` is small) of
    `height` (across its axis) pointing the way of `direction`; `depth` and `stroke` are
    shares of the height."""
    import cv2

    poly = np.round(_chevron_points(center, height, direction, depth) * 16).astype(np.int32)
    cv2.polylines(img, [poly], False, color, _chevron_stroke(height, stroke), cv2.LINE_AA, shift=4)


def _chevron_points(center: tuple[float, float], height: float, direction: str, depth: float) -> np.ndarray:
    """The three points (3×2, image pixels) of the chevron `draw_chevron` draws."""
    a = direction_image_angle(direction)
    d, h = depth * height, height / 2
    pts = np.array([(-d / 2, -h), (d / 2, 0.0), (-d / 2, h)])
    c, s = math.cos(a), math.sin(a)
    x = center[0] + pts[:, 0] * c - pts[:, 1] * s
    y = center[1] - (pts[:, 0] * s + pts[:, 1] * c)
    return np.stack([x, y], axis=1)


def _chevron_stroke(height: float, stroke: float) -> int:
    """The line width (pixels) of a chevron of `height` and `stroke` share."""
    return max(2, int(round(stroke * height)))


def _column_arrow_width(direction: str, ah: float, chevron: tuple[float, float] | None) -> float:
    """The width (pixels) of a column panel's arrow as `render_column_panel` draws it: a
    chevron of height 1.3·`ah` with (depth, stroke) shares `chevron`, else a filled arrow
    1.2·`ah` long."""
    if chevron is None:
        xs = arrow_polygon((0.0, 0.0), ah * 1.2, direction_image_angle(direction))[:, 0]
        return float(xs.max() - xs.min())
    xs = _chevron_points((0.0, 0.0), ah * 1.3, direction, chevron[0])[:, 0]
    return float(xs.max() - xs.min()) + _chevron_stroke(ah * 1.3, chevron[1])


def render_column_panel(groups: Sequence[tuple[str, Sequence[str]]], rng: np.random.Generator,
                        scheme: int | None = None, font: str | int | None = None, text_height: int = 28,
                        chevrons: bool = True, stagger: bool = False, header: str | None = None,
                        ) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """A panel of column arrows (malls, airports, hospital corridors): each group
    (direction, names) is an arrow alone on a row, on the side it points to (left for the
    left-hand directions, else right), with the names it serves listed below it, aligned on
    that side, until the next group's arrow. `chevrons`: LEFT/RIGHT/STRAIGHT arrows are thin
    angle brackets ("‹", "›"), as on many mall signs, else filled arrows. `stagger`: a
    group's arrow sits on the row of the previous group's last name when they are on
    opposite sides (the previous names end on the other side). `header`: a title row at
    the top ("ROUTE 7"), centred. Returns the panel (BGR) and the cues drawn, in order."""
    if not groups or any(not names for _, names in groups):
        raise ValueError("render_column_panel needs at least one group, each with at least one name")
    scheme = int(rng.integers(len(SCHEMES))) if scheme is None else scheme
    bg, fg = SCHEMES[scheme]
    if font is None:
        pool: list[str | int] = list(TTF_FONTS[:3])
        font = pool[int(rng.integers(len(pool)))]
    H = int(text_height)
    f = _Font(font, H)
    ah = 1.5 * H
    # each group's arrow: (chevron depth, stroke) or None for a filled arrow, drawn in order
    shapes = [(float(rng.uniform(0.3, 0.5)), float(rng.uniform(0.1, 0.15)))
              if chevrons and d in ("LEFT", "RIGHT", "STRAIGHT") else None for d, _ in groups]
    widths = [_column_arrow_width(d, ah, shape) for (d, _), shape in zip(groups, shapes, strict=True)]
    pad, pitch, aw = int(H * 1.0), int(H * 2.2), int(math.ceil(max(widths) + 0.2 * H))
    text_w = max(f.size(n)[0] for _, names in groups for n in names)
    W = 2 * pad + max(text_w + aw, int(1.6 * text_w))
    slots: list[tuple[int, str, str | None]] = []  # (row, side, text or None for the arrow)
    row = 1 if header else 0
    prev_side: str | None = None
    for d, names in groups:
        side = "left" if "LEFT" in d else "right"
        if stagger and prev_side is not None and side != prev_side:
            row -= 1  # the arrow shares the row of the other side's last name
        slots.append((row, side, None))
        for n in names:
            row += 1
            slots.append((row, side, n))
        row += 1
        prev_side = side
    panel = np.empty((2 * pad + pitch * row, W, 3), np.uint8)
    panel[:] = bg
    if header:
        hf = _Font(font, int(H * 0.8))
        panel = hf.draw(panel, header, (W - hf.size(header)[0]) // 2, pad, fg)
    cues: list[tuple[str, str]] = []
    gi = -1
    for r, side, text in slots:
        top = pad + r * pitch
        if text is None:
            gi += 1
            d, shape, half = groups[gi][0], shapes[gi], widths[gi] / 2
            ax = pad + half if side == "left" else W - pad - half
            if shape is not None:
                draw_chevron(panel, (ax, top + H / 2), ah * 1.3, d, fg, depth=shape[0], stroke=shape[1])
            else:
                fill_poly(panel, arrow_polygon((ax, top + H / 2), ah * 1.2, direction_image_angle(d)), fg)
            continue
        x = pad if side == "left" else W - pad - f.size(text)[0]
        panel = f.draw(panel, text, x, top, fg)
        cues.append((text, groups[gi][0]))
    return panel, cues


def _background(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    import cv2

    base = rng.integers(60, 220, size=3)
    ramp = np.linspace(0.75, 1.15, h)[:, None, None]
    img = np.clip(np.broadcast_to(base, (h, w, 3)) * ramp, 0, 255).astype(np.uint8).copy()
    for _ in range(int(rng.integers(1, 5))):  # doors, windows, pillars
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        x1, y1 = x0 + int(rng.integers(w // 10, w // 3)), y0 + int(rng.integers(h // 8, h // 2))
        c = tuple(int(v) for v in rng.integers(30, 230, size=3))
        cv2.rectangle(img, (x0, y0), (x1, y1), c, -1)
    return img


def _occlude(img: np.ndarray, quad: np.ndarray, keep: list[np.ndarray], rng: np.random.Generator) -> bool:
    """Cover part of the panel's margin (a pole, a head, a shadow) without touching any
    text or arrow (their quads in `keep`), so the annotation stays exact."""
    import cv2

    h, w = img.shape[:2]
    keep_mask: np.ndarray = np.zeros((h, w), np.uint8)
    for k in keep:
        cv2.fillPoly(keep_mask, [np.round(k).astype(np.int32)], 255)
    keep_mask = cv2.dilate(keep_mask, np.ones((9, 9), np.uint8))
    x0, y0 = quad.min(axis=0)
    x1, y1 = quad.max(axis=0)
    for _ in range(20):
        corner = quad[int(rng.integers(4))]
        rw = float(rng.uniform(0.08, 0.25)) * (x1 - x0)
        rh = float(rng.uniform(0.15, 0.5)) * (y1 - y0)
        cx = corner[0] + rng.uniform(-0.5, 0.5) * rw
        cy = corner[1] + rng.uniform(-0.5, 0.5) * rh
        m: np.ndarray = np.zeros((h, w), np.uint8)
        cv2.ellipse(m, (int(cx), int(cy)), (int(rw / 2), int(rh / 2)), float(rng.uniform(0, 180)), 0, 360, 255, -1)
        if not (m & keep_mask).any() and m.any():
            color = np.array(rng.integers(10, 120, size=3), np.uint8)
            img[m > 0] = color
            return True
    return False


def place_in_scene(panel: np.ndarray, rng: np.random.Generator, size: tuple[int, int] = (640, 480),
                   width_frac: tuple[float, float] = (0.5, 0.85), perspective: float = 0.12,
                   distractor: float = 0.3, text_height: int = 30,
                   min_text: float = 16.0, roll_deg: float = 4.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Warp a panel into a scene of `size` (w, h): panel width a `width_frac` share of the
    image (but its text at least `min_text` px high), yaw up to `perspective`, roll up to
    `roll_deg`, a distractor notice with probability `distractor`. Returns the image, the
    homography from panel to image and the panel's quad in the image."""
    import cv2

    W, Hh = size
    img = _background(Hh, W, rng)
    ph, pw = panel.shape[:2]
    scale = float(rng.uniform(*width_frac)) * W / pw
    scale = max(scale, min_text / max(text_height, 1))  # keep the text readable
    scale = min(scale, 0.94 * W / pw, 0.9 * Hh / ph)
    tw, th = pw * scale, ph * scale
    x0 = float(rng.uniform(0.03 * W, max(0.03 * W, W - tw - 0.03 * W)))
    y0 = float(rng.uniform(0.03 * Hh, max(0.03 * Hh, Hh - th - 0.03 * Hh)))
    dst = np.array([[x0, y0], [x0 + tw, y0], [x0 + tw, y0 + th], [x0, y0 + th]], np.float32)
    # perspective: the far side shorter (yaw), a little pitch, jitter
    yaw = float(rng.uniform(-perspective, perspective))
    if yaw > 0:
        dst[1, 1] += yaw * th
        dst[2, 1] -= yaw * th
    else:
        dst[0, 1] -= yaw * th
        dst[3, 1] += yaw * th
    dst += rng.uniform(-0.02, 0.02, size=(4, 2)).astype(np.float32) * np.array([tw, th], np.float32)
    # camera roll: a few degrees
    roll = math.radians(float(rng.uniform(-roll_deg, roll_deg)))
    c0 = dst.mean(axis=0)
    rot = np.array([[math.cos(roll), -math.sin(roll)], [math.sin(roll), math.cos(roll)]], np.float32)
    dst = (dst - c0) @ rot.T + c0
    src = np.array([[0, 0], [pw, 0], [pw, ph], [0, ph]], np.float32)
    Hm = cv2.getPerspectiveTransform(src, dst)
    warped = cv2.warpPerspective(panel, Hm, (W, Hh), flags=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    mask = cv2.warpPerspective(np.full((ph, pw), 255, np.uint8), Hm, (W, Hh))
    img[mask > 127] = warped[mask > 127]
    if distractor and rng.random() < distractor:
        text = DISTRACTORS[int(rng.integers(len(DISTRACTORS)))]
        f = _Font("DejaVuSans-Bold.ttf", int(max(12, rng.uniform(0.02, 0.035) * Hh * 1.5)))
        tw2, _ = f.size(text)
        for _ in range(10):
            tx, ty = int(rng.uniform(0, max(1, W - tw2))), int(rng.uniform(0, Hh - f.height * 2))
            box = np.zeros((Hh, W), np.uint8)
            box[max(0, ty - 10):ty + f.height * 2, max(0, tx - 10):tx + tw2 + 10] = 1
            if not (box & (mask > 0)).any():
                bgc = np.array(rng.integers(180, 255, size=3), np.uint8)
                img[max(0, ty - 6):ty + f.height + 6, max(0, tx - 6):tx + tw2 + 6] = bgc
                img = f.draw(img, text, tx, ty, (20, 20, 160))
                break
    return img, Hm, dst


def degrade(img: np.ndarray, rng: np.random.Generator, blur: float = 1.0, noise: float = 6.0) -> np.ndarray:
    """Camera effects: defocus or motion blur, brightness/contrast, sensor noise."""
    import cv2

    out: np.ndarray = img.astype(np.float32)
    gain, bias = float(rng.uniform(0.8, 1.15)), float(rng.uniform(-20, 20))
    out = out * gain + bias
    if blur > 0:
        if rng.random() < 0.3:
            k = int(rng.integers(3, 6))
            kern: np.ndarray = np.zeros((k, k), np.float32)
            kern[k // 2, :] = 1.0 / k
            M = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
            kern = cv2.warpAffine(kern, M, (k, k))
            kern = (kern / max(float(kern.sum()), 1e-6)).astype(np.float32)
            out = cv2.filter2D(out, -1, kern)
        else:
            out = cv2.GaussianBlur(out, (0, 0), float(rng.uniform(0.3, blur)))
    if noise > 0:
        out += rng.normal(0, float(rng.uniform(1, noise)), size=out.shape).astype(np.float32)
    return np.clip(out, 0, 255).astype(np.uint8)


def render_sign(cues: Sequence[tuple[str, str]], rng: np.random.Generator, size: tuple[int, int] = (640, 480),
                layout: str | None = None, width_frac: tuple[float, float] = (0.55, 0.9),
                effects: bool = True, circled: float = 0.0) -> RenderedSign:
    """A scene (BGR, `size` = (w, h)) with one sign showing `cues` (`circled`: the
    probability of circled arrows, see `render_panel`)."""
    import cv2

    text_height = int(rng.integers(26, 36))
    panel, style = render_panel(cues, rng, layout=layout, text_height=text_height, circled=circled)
    img, Hm, quad = place_in_scene(panel, rng, size=size, width_frac=width_frac,
                                   perspective=0.18 if effects else 0.0,
                                   distractor=0.3 if effects else 0.0, text_height=text_height,
                                   roll_deg=4.0 if effects else 0.0)
    if effects and rng.random() < 0.35:
        # protect the panel's content (everything not the background colour)
        bg = np.array(SCHEMES[style["scheme"]][0], np.int16)
        content = (np.abs(panel.astype(np.int16) - bg).max(axis=2) > 40).astype(np.uint8) * 255
        num, _, stats, _ = cv2.connectedComponentsWithStats(content, connectivity=8)
        keep = []
        for i in range(1, num):
            x, y, w, h = (int(v) for v in stats[i][:4])
            box = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], np.float32)[None]
            keep.append(cv2.perspectiveTransform(box, Hm)[0])
        # the border line is content too, but it may be hidden: keep only compact parts
        keep = [k for k in keep if (k[:, 0].max() - k[:, 0].min()) < 0.9 * (quad[:, 0].max() - quad[:, 0].min())]
        _occlude(img, quad.astype(np.float32), keep, rng)
        style["occluded"] = True
    if effects:
        img = degrade(img, rng)
    x0, y0 = np.floor(quad.min(axis=0)).astype(int)
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int)
    bbox = (max(0, int(x0)), max(0, int(y0)), min(size[0], int(x1)), min(size[1], int(y1)))
    ordered = [(lab, d) for lab, d in cues]  # as tuples, in the order given
    return RenderedSign(img, ordered, bbox, style["layout"], style)


def random_sign_cues(labels: Sequence[str], rng: np.random.Generator, layout: str | None = None,
                     ) -> tuple[list[tuple[str, str]], str]:
    """Random cues (and a layout) for one sign, as real signs look: 1–5 lines."""
    if layout is None:
        layout = str(rng.choice(LAYOUTS, p=[0.25, 0.2, 0.25, 0.15, 0.15]))
    if layout == "plaque":
        return [(lab, LOCATIONAL) for lab in pick_labels(labels, 1, rng)], layout
    k = int(rng.integers(2, 6)) if layout != "icons" else int(rng.integers(2, 5))
    labs = pick_labels(labels, k, rng)
    if layout == "grouped":
        n_groups = max(1, min(len(labs), int(rng.integers(1, 4))))
        gdirs: list[str] = []
        while len(gdirs) < n_groups:
            d = random_direction(rng)
            if d not in gdirs:
                gdirs.append(d)
        cues = [(lab, gdirs[min(i * n_groups // len(labs), n_groups - 1)]) for i, lab in enumerate(labs)]
    else:
        cues = [(lab, random_direction(rng)) for lab in labs]
    return cues, layout


def render_dataset(out_dir: str | Path, n: int, seed: int = 0, graph: NavGraph | None = None,
                   size: tuple[int, int] = (640, 480), quality: int = 85, prefix: str = "sign",
                   no_sign: int = 0, width_frac: tuple[float, float] = (0.55, 0.9)) -> Path:
    """Write `n` sign images (JPEG) and ``annotations.jsonl`` under `out_dir`; plus `no_sign`
    frames without any sign (annotated with no cues). Returns the annotation file."""

    from signloc.graph.load import load_graph

    graph = graph if graph is not None else load_graph("campus")
    labels = sign_labels(graph)
    if len(labels) < 5:
        raise ValueError("the graph has too few sign-like place labels to render signs")
    from signloc.atomic import ensure_dir, write_bytes, write_text

    out = ensure_dir(out_dir, what="image folder")
    rng = np.random.default_rng(seed)
    lines = []
    for i in range(n):
        cues, layout = random_sign_cues(labels, rng)
        sign = render_sign(cues, rng, size=size, layout=layout, width_frac=width_frac)
        name = f"{prefix}_{i:04d}.jpg"
        write_bytes(out / name, _jpeg(sign.image, quality), what="sign image")
        lines.append(sign.annotation(name))
    for j in range(no_sign):
        img = _background(size[1], size[0], rng)
        if rng.random() < 0.7:
            f = _Font("DejaVuSans-Bold.ttf", int(size[1] * 0.04))
            text = DISTRACTORS[int(rng.integers(len(DISTRACTORS)))]
            tx, ty = int(size[0] * 0.2), int(size[1] * 0.4)
            img[ty - 8:ty + f.height + 8, tx - 8:tx + f.size(text)[0] + 8] = (240, 240, 240)
            img = f.draw(img, text, tx, ty, (20, 20, 160))
        img = degrade(img, rng)
        name = f"{prefix}_nosign_{j:04d}.jpg"
        write_bytes(out / name, _jpeg(img, quality), what="sign image")
        lines.append({"image": name, "cues": [], "layout": "none", "panel": None})
    ann = out / "annotations.jsonl"
    write_text(ann, "".join(json.dumps(rec) + "\n" for rec in lines), what="annotations")
    return ann


def _jpeg(img: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of a BGR image."""
    import cv2

    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("could not encode a JPEG image")
    return buf.tobytes()


def render_sequence_images(sequence_events: Iterable[dict[str, Any]], graph: NavGraph | None,
                           out_dir: str | Path, seed: int = 0, size: tuple[int, int] = (1280, 720),
                           quality: int = 85) -> list[dict[str, Any]]:
    """Render an image for every ``sign`` event's cues and rewrite it as an ``image`` event.

    The cue's most probable direction is drawn; the label is drawn as is. The new event keeps
    ``t`` and ``gt`` and gets ``path`` relative to `out_dir` and ``cues`` renamed to
    ``truth`` (what the picture shows, for checking). Other events pass through unchanged.
    Write the returned events next to `out_dir` (paths are relative to it).
    """

    from signloc.atomic import ensure_dir, write_bytes
    from signloc.directions import ALL, distribution_vector

    out = ensure_dir(out_dir, what="image folder")
    rng = np.random.default_rng(seed)
    result: list[dict[str, Any]] = []
    k = 0
    for ev in sequence_events:
        if ev.get("type") != "sign":
            result.append(dict(ev))
            continue
        cues: list[tuple[str, str]] = []
        for c in ev.get("cues", []):
            vec = distribution_vector(c.get("directions") or {c.get("direction", LOCATIONAL): 1.0})
            cues.append((str(c["label"]), ALL[int(np.argmax(vec))]))
        new = {key: v for key, v in ev.items() if key not in ("cues", "type")}
        new["type"] = "image"
        if cues:
            layout = "plaque" if all(d == LOCATIONAL for _, d in cues) else str(
                rng.choice(["arrow-left", "arrow-right", "icons", "grouped"]))
            sign = render_sign(cues, rng, size=size, layout=layout, width_frac=(0.3, 0.55))
            img = sign.image
        else:
            img = degrade(_background(size[1], size[0], rng), rng)
        name = f"{k:06d}.jpg"
        write_bytes(out / name, _jpeg(img, quality), what="sign image")
        new["path"] = f"{out.name}/{name}"
        new["truth"] = [{"label": lab, "direction": d} for lab, d in cues]
        result.append(new)
        k += 1
    return result


#: Adverts and notices put beside a sign in photo-like scenes: text that is not a cue.
ADVERTS: tuple[str, ...] = ("SEASON OFF", "30% OFF", "TAKE OUT", "SALE", "OPEN", "NO SMOKING", "SPEED LIMIT")


def render_fingerpost(cues: Sequence[tuple[str, str]], rng: np.random.Generator,
                      size: tuple[int, int] = (640, 480), distances: float = 0.6, advert: float = 0.5,
                      effects: bool = True) -> RenderedSign:
    """A finger-post: one blade per cue on a pole, each blade pointed at one end (its
    direction, LEFT or RIGHT as seen) and drawn with no arrow glyph, as on French and
    hiking signposts. With probability `distances` a blade also carries a distance or a
    walking time ("0.2 km", "15 min": not part of the label), and with probability
    `advert` a poster with a notice ("SEASON OFF") hangs beside the post (not a cue)."""
    import cv2

    if not cues or any(d not in ("LEFT", "RIGHT") for _, d in cues):
        raise ValueError("finger-post blades point LEFT or RIGHT")
    W, H = size
    img = _background(H, W, rng)
    scheme = int(rng.integers(len(SCHEMES)))
    bg, fg = SCHEMES[scheme]
    th = int(rng.integers(18, 28))
    font = _Font(list(TTF_FONTS)[int(rng.integers(len(TTF_FONTS)))], th)
    pole_x = int(rng.uniform(0.35, 0.6) * W)
    cv2.rectangle(img, (pole_x - 6, int(0.1 * H)), (pole_x + 6, H), (70, 70, 70), -1)
    y = int(rng.uniform(0.12, 0.25) * H)
    blade_h = int(th * 1.9)
    point = int(blade_h * 0.6)
    boxes = []
    for label, d in cues:
        text = label
        if rng.random() < distances:
            text = f"{label}  {rng.choice(['0.2 km', '1.5 km', '300 m', '15 min', '5 min'])}"
        tw = font.size(text)[0]
        length = tw + 2 * th + point
        x0 = pole_x - length + th if d == "LEFT" else pole_x - th
        x0 = int(np.clip(x0, 4, W - length - 4))
        x1 = x0 + length
        y0, y1, ym = y, y + blade_h, y + blade_h // 2
        if d == "LEFT":
            poly = [(x0, ym), (x0 + point, y0), (x1, y0), (x1, y1), (x0 + point, y1)]
            tx = x0 + point + th // 2
        else:
            poly = [(x0, y0), (x1 - point, y0), (x1, ym), (x1 - point, y1), (x0, y1)]
            tx = x0 + th
        cv2.fillPoly(img, [np.array(poly, np.int32)], bg, cv2.LINE_AA)
        cv2.polylines(img, [np.array(poly, np.int32)], True, fg, max(1, th // 12), cv2.LINE_AA)
        img = font.draw(img, text, tx, y0 + (blade_h - th) // 2, fg)
        boxes.append((x0, y0, x1, y1))
        y = y1 + int(th * rng.uniform(0.5, 1.2))
        if y + blade_h > H - 4:
            break
    n = len(boxes)
    if rng.random() < advert:
        notice = str(rng.choice(ADVERTS))
        ax = 10 if pole_x > W / 2 else W - 10 - font.size(notice)[0] - 2 * th
        ay = int(rng.uniform(0.55, 0.8) * H)
        cv2.rectangle(img, (ax, ay), (ax + font.size(notice)[0] + 2 * th, ay + 2 * th), (40, 40, 200), -1)
        img = font.draw(img, notice, ax + th, ay + th // 2, (255, 255, 255))
    if effects:
        img = degrade(img, rng)
    xs = [b[0] for b in boxes] + [b[2] for b in boxes]
    ys = [b[1] for b in boxes] + [b[3] for b in boxes]
    box = (min(xs), min(ys), max(xs), max(ys))
    return RenderedSign(img, [(lab, d) for lab, d in cues[:n]], box, "fingerpost",
                        {"layout": "fingerpost", "scheme": scheme, "text_height": th})
