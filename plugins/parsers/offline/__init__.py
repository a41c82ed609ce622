"""Sign parser ``offline``: OCR lines + arrow glyphs + layout, no network and no VLM.

For one sign crop and the text lines spotted in it:
1. lines: text boxes on the same row and close together are one line; direction words
   ("Up", "Downstairs", ...) and stray symbols at the ends are cut from the label;
2. labels: translations in other scripts give way to the Latin-script form, distances
   and times ("2 km", "30 min") are cut (they stay in ``raw``); with the graph's place
   labels in the context, only lines that fuzzy-match one are kept; without a graph,
   lines that are not destinations (numbers, prices, notices, adverts: `signloc.signs.text`)
   are dropped. "You are in ZONE F" gives a LOCATIONAL cue for "ZONE F";
3. arrows: `signloc_plugins.parsers.offline.arrows.find_arrows` (shape analysis of the glyphs that are not
   text) plus arrow and chevron characters the OCR read ("←", "‹", ">");
4. association: each line takes the arrow nearest to its row (vertical gap first,
   horizontal distance as tie-break) not separated from it by a divider rule, so one
   arrow can serve a group of lines and a line's own arrow wins over its neighbours';
   a directory's header arrow (a row of its own above a rule) serves the names below the
   rule that have no arrow in their row; a column arrow (no name near it in its row:
   a name far along the row does not count, as it does for a header) serves the names listed below it on its side down to the next arrow (`_Columns`);
   boxes set apart by a vertical rule, or a line
   with an arrow pointing away at each end, are two lines (two columns);
   rows that continue one name (a two-row label) are joined: with a graph when together
   they match a place better, without one when they share their arrow and the lower row
   reads as a continuation ("du PALAIS-ROYAL", "401, 402, 403") or the sign is a plaque;
5. directions: the arrow's angle gives a distribution over the 8 planar directions (mass
   on neighbours by the angle's distance and the shape's confidence); a direction word on
   the line gives UP/DOWN; a sign with no arrow at all is a plaque: LOCATIONAL.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from signloc_plugins.parsers.offline.arrows import (
    Arrow,
    PanelColours,
    angle_distribution,
    blade_direction,
    find_arrows,
    find_dividers,
    is_word,
    merge_arrows,
    segment,
    text_arrows,
    text_height,
)

from signloc import hookimpl
from signloc.directions import DOWN, LOCATIONAL, PLANAR, UP
from signloc.labels import LabelIndex, normalize
from signloc.plugin_params import Field, PluginParams
from signloc.signs.text import (
    continues,
    is_here_marker,
    latin_part,
    latin_share,
    not_a_destination,
    place_here,
    strip_measures,
)
from signloc.types import Cue, TextBox

#: Words at either end of a line that say "change floor" (lower case, normalized).
VERTICAL_WORDS: dict[str, str] = {
    "up": UP, "upstairs": UP, "upward": UP, "upwards": UP, "go up": UP, "level up": UP,
    "down": DOWN, "downstairs": DOWN, "downward": DOWN, "downwards": DOWN, "go down": DOWN,
    "level down": DOWN,
}
_GLUED = re.compile(r"([^A-Za-z\s])(UP|Up|DOWN|D0WN|Down|D0wn|UPSTAIRS|Upstairs|DOWNSTAIRS|Downstairs)$")
#: symbols at the ends of a line (arrows, bullets, dashes); letters of any script stay
#: ("église", "Ärztehaus", "서울" keep their first and last letters)
_EDGE_JUNK = re.compile(r"^(?:[^\w(@]|_)+|(?:[^\w)]|_)+$")


def clean_line(text: str) -> tuple[str, str | None]:
    """(label text, UP/DOWN or None): strips direction words and symbols at the ends."""
    t = " ".join(str(text).split())
    # OCR often glues the direction word to the label: "Seminar Room 91(ALC)UP"
    t = _GLUED.sub(r"\1 \2", t)
    vertical = None
    changed = True
    while changed and t:
        changed = False
        t2 = _EDGE_JUNK.sub("", t).strip()
        if t2 != t:
            t, changed = t2, True
        words = t.split()
        for n in (2, 1):
            if len(words) > n:
                tail = normalize(" ".join(words[-n:])).replace("0", "o")
                head = normalize(" ".join(words[:n])).replace("0", "o")
                if tail in VERTICAL_WORDS:
                    vertical = vertical or VERTICAL_WORDS[tail]
                    t, changed = " ".join(words[:-n]), True
                    break
                if head in VERTICAL_WORDS:
                    vertical = vertical or VERTICAL_WORDS[head]
                    t, changed = " ".join(words[n:]), True
                    break
    whole = normalize(t).replace("0", "o")
    if whole in VERTICAL_WORDS:  # the whole line is "Downstairs"
        return "", VERTICAL_WORDS[whole]
    return t.strip(), vertical


def _box_union(boxes: list[TextBox]) -> tuple[float, float, float, float]:
    b = np.array([x.bbox for x in boxes])
    return float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())


def _centre_line(b: TextBox) -> tuple[float, float, float, float]:
    """(centre x, centre y, slope, height) of a text box from its quad."""
    q = np.asarray(b.quad, dtype=float)  # top-left, top-right, bottom-right, bottom-left
    c = q.mean(axis=0)
    dx = (q[1, 0] - q[0, 0]) + (q[2, 0] - q[3, 0])
    dy = (q[1, 1] - q[0, 1]) + (q[2, 1] - q[3, 1])
    slope = float(np.clip(dy / dx, -0.5, 0.5)) if abs(dx) > 1e-6 else 0.0
    h = 0.5 * (np.linalg.norm(q[3] - q[0]) + np.linalg.norm(q[2] - q[1]))
    return float(c[0]), float(c[1]), slope, float(h)


def ruled_apart(crop: np.ndarray, a: TextBox, b: TextBox, reach: float = 0.05) -> bool:
    """Whether a vertical rule stands between two text boxes of one row: a thin straight
    stroke that crosses the row (the height both boxes share) and `reach` × its height
    above and below: the divider of a two-column sign (a "|" or "/" set between words
    stays within the letters' height, which OCR boxes exceed)."""
    ax1, bx0 = int(np.ceil(a.bbox[2])), int(np.floor(b.bbox[0]))
    y0, y1 = max(a.bbox[1], b.bbox[1]), min(a.bbox[3], b.bbox[3])
    h = y1 - y0
    ys, ye = int(max(0, y0 - reach * h)), int(min(crop.shape[0], y1 + reach * h))
    if bx0 - ax1 < 3 or ye - ys < 4 or ys > y0 - 0.5 * reach * h or ye < y1 + 0.5 * reach * h:
        return False  # no room between them, or no room around the row to tell
    strip = crop[ys:ye, max(0, ax1):min(crop.shape[1], bx0)].astype(np.float32)
    if strip.size == 0:
        return False
    d = np.linalg.norm(strip - np.median(strip.reshape(-1, 3), axis=0), axis=2)
    ink = d > max(40.0, 0.5 * float(d.max()))
    rows = ink.any(axis=1)
    if rows.mean() < 0.9:
        return False
    # one thin stroke in each row, its rows in a straight line (a rule seen at an angle)
    width = ink[rows].sum(axis=1)
    cols = np.arange(ink.shape[1], dtype=float)
    centre = (ink[rows] * cols).sum(axis=1) / width
    y = np.flatnonzero(rows).astype(float)
    fit = np.polyval(np.polyfit(y, centre, 1), y)
    return bool(np.median(width) <= max(4.0, 0.3 * h) and np.std(centre - fit) <= 1.5)


def build_lines(texts: list[TextBox], max_gap: float = 1.5,
                apart: Callable[[TextBox, TextBox], bool] | None = None,
                ) -> list[tuple[str, tuple[float, float, float, float], list[TextBox]]]:
    """Join text boxes that continue one another on the same row (the next box starts
    where the previous ends, at most `max_gap` heights later, on its slanted centre line),
    unless `apart(previous, next)` says they are set apart (`ruled_apart`)."""
    boxes = sorted(texts, key=lambda b: b.bbox[0])
    lines: list[list[TextBox]] = []
    for b in boxes:
        bx, by, _, bh = _centre_line(b)
        x0 = b.bbox[0]
        placed = False
        for line in lines:
            last = line[-1]
            lx, ly, ls, lh = _centre_line(last)
            lx1 = last.bbox[2]
            h = max(bh, lh)
            on_row = abs(by - (ly + ls * (bx - lx))) < 0.5 * min(bh, lh)
            follows = -0.8 * h < x0 - lx1 < max_gap * h
            if on_row and follows and 0.55 < bh / max(lh, 1e-6) < 1.8 and not (apart and apart(last, b)):
                line.append(b)
                placed = True
                break
        if not placed:
            lines.append([b])
    out = []
    for line in lines:
        out.append((" ".join(b.text for b in line), _box_union(line), line))
    out.sort(key=lambda x: (_centre_line(x[2][0])[1], x[1][0]))
    return out


class _Line:
    """A text line's geometry: its extent and centre line y(x) from the OCR quads."""

    def __init__(self, members: list[TextBox]) -> None:
        qs = [np.asarray(b.quad, dtype=float) for b in members]
        pts = np.concatenate(qs)
        self.x0, self.x1 = float(pts[:, 0].min()), float(pts[:, 0].max())
        slopes, halves, centres = [], [], []
        for q in qs:  # quad order: top-left, top-right, bottom-right, bottom-left
            for a, b in ((q[0], q[1]), (q[3], q[2])):
                if abs(b[0] - a[0]) > 1e-6:
                    slopes.append((b[1] - a[1]) / (b[0] - a[0]))
            halves.append(0.25 * (np.linalg.norm(q[3] - q[0]) + np.linalg.norm(q[2] - q[1])))
            centres.append(q.mean(axis=0))
        self.slope = float(np.clip(np.median(slopes), -0.5, 0.5)) if slopes else 0.0
        self.half_height = float(np.mean(halves))
        rows = build_lines(members)
        if len(rows) > 1:  # a label written over several rows
            self.half_height = max(self.half_height, (float(pts[:, 1].max()) - float(pts[:, 1].min())) / 2)
        c = np.mean(centres, axis=0)
        self.cx, self.cy = float(c[0]), float(c[1])

    def y_at(self, x: float) -> float:
        return self.cy + self.slope * (x - self.cx)


#: Floor marks ("1F", "B2", "L3", "2nd"): never part of a name beside them.
_FLOOR_MARK = re.compile(r"(?i)\d{1,2}F|B\d{1,2}|L\d{1,2}|\d{1,2}(?:st|nd|rd|th)")

#: Words a notice's row may end with when its phrase goes on in the row below.
_DANGLING = frozenset({"with", "to", "from", "by", "for", "of", "and", "avec", "mit", "à", "de"})


def _dangling_notice(ln: _Text) -> bool:
    """Whether a line is a notice whose phrase is cut at the line's end ("Twinned with")."""
    words = ln.label.lower().split()
    return bool(words) and words[-1] in _DANGLING and (ln.notice or not_a_destination(ln.label) in (
        "a notice", "a notice or advert"))


#: What a lower row may be and still continue the name above it (not a notice or advert).
_CONTINUATIONS = (None, "a number, not a name", "too short")


@dataclass
class _Text:
    """One candidate line of a sign: the OCR text, the cleaned label, a direction word's
    UP/DOWN, its box and OCR boxes, whether it names the place here ("You are in ..."),
    and (once associated) its arrow and the gap to it in line heights."""

    raw: str
    label: str
    vertical: str | None
    box: tuple[float, float, float, float]
    members: list[TextBox]
    here: bool = False
    distance: bool = False
    notice: bool = False
    arrow: Arrow | None = None
    gap: float = field(default=float("inf"))
    _geo: tuple[list[TextBox], _Line] | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def geo(self) -> _Line:
        """The line's centre line and height (`_Line` of its members, built once for them)."""
        if self._geo is None or self._geo[0] is not self.members:
            self._geo = (self.members, _Line(self.members))
        return self._geo[1]


def _names(lines: list[_Text]) -> list[_Text]:
    """The lines that may name a destination: not a distance, not "you are here", not a
    notice, not a word that names no place ("Exit", a floor number)."""
    return [ln for ln in lines if not ln.distance and not ln.here and not ln.notice
            and not_a_destination(ln.label) is None]


#: A column arrow's least shape confidence.
SURE_HEAD = 0.5


class _Columns:
    """The column layout of a sign's names and arrows: an arrow with no name beside it in
    its row (`beside`: in the name's slanted band and within 1.5 line heights of its ends;
    a name far along the same row does not count) heads a column; it serves the names listed below it, aligned with it
    on its left or right side or centred under it, down to the next arrow in the column,
    each step of the list within `max_gap` line heights, never across a rule (`dividers`)
    or onto another panel (`own`: each name's arrows on its panel)."""

    def __init__(self, names: list[_Text], own: dict[int, list[Arrow]],
                 dividers: list[tuple[float, float]], max_gap: float) -> None:
        self.names, self.own, self.dividers, self.max_gap = names, own, dividers, max_gap
        self.geo = {id(n): n.geo for n in names}
        # only clear shapes head or break a column: a doubtful blob (a blurred word of
        # another script, a letter's stroke) serves at most the name beside it
        self.arrows = [a for a in {id(a): a for n in names for a in own.get(id(n), [])}.values()
                       if a.confidence >= SURE_HEAD]
        self.heads = [a for a in self.arrows if not any(self.beside(a, n) for n in names)]

    def height(self, n: _Text) -> float:
        return 2.0 * self.geo[id(n)].half_height

    def in_row(self, a: Arrow, n: _Text) -> bool:
        """Whether the arrow overlaps the name's row (its slanted band) by a good share."""
        g = self.geo[id(n)]
        y = g.y_at(a.center[0])
        overlap = min(a.box[3], y + g.half_height) - max(a.box[1], y - g.half_height)
        return overlap > 0.3 * min(a.box[3] - a.box[1], 2 * g.half_height)

    def beside(self, a: Arrow, n: _Text) -> bool:
        """Whether the arrow is in the name's row, at most 1.5 line heights from its ends."""
        return self.in_row(a, n) and max(0.0, a.box[0] - n.box[2], n.box[0] - a.box[2]) <= 1.5 * self.height(n)

    def aligned(self, a: Arrow, n: _Text) -> bool:
        h, (ax0, _, ax1, _), (x0, _, x1, _) = self.height(n), a.box, n.box
        return abs(ax0 - x0) <= h or abs(ax1 - x1) <= h or abs(ax0 + ax1 - x0 - x1) <= 2 * h

    def ruled(self, a: Arrow, n: _Text) -> bool:
        """Whether a rule runs between the arrow and the name."""
        cx = (n.box[0] + n.box[2]) / 2
        return any(a.center[1] < d[0] + d[1] * cx < self.geo[id(n)].y_at(cx) for d in self.dividers)

    def arrow_for(self, n: _Text) -> Arrow | None:
        """The column arrow serving name n, or None."""
        h = self.height(n)
        above = [a for a in self.heads if a in self.own.get(id(n), []) and a.box[3] <= n.box[1] + 0.25 * h
                 and self.aligned(a, n) and not self.ruled(a, n)]
        if not above:
            return None
        a = max(above, key=lambda b: b.box[3])
        top, bottom = a.center[1], self.geo[id(n)].cy
        chain = sorted((m for m in self.names if m is n or (self.aligned(a, m) and top < self.geo[id(m)].cy < bottom)),
                       key=lambda m: m.box[1])
        x0, x1 = min(a.box[0], n.box[0]) - h, max(a.box[2], n.box[2]) + h
        for b in self.arrows:
            if b is not a and top < b.center[1] < bottom and (
                    b.box[0] < x1 and b.box[2] > x0 or any(self.beside(b, m) for m in chain)):
                return None  # the next arrow down the column (a listed name's own) takes over
        edge = a.box[3]
        for m in chain:
            if (m.box[1] - edge) / max(self.height(m), 1.0) > self.max_gap:
                return None  # the list breaks off before this name
            edge = max(edge, m.box[3])
        return a


class OfflineParser:
    """Offline sign parser: OCR lines + arrow glyphs, associated by layout.

    Parameters (``[sign_parser]`` table with ``plugin = "offline"``): ``label_threshold``
    (a line is kept when it matches a place label at least this well; 0 keeps every line),
    ``max_arrow_gap`` (in line heights: farther arrows are not associated), ``sigma_deg``
    (angular spread of a clear arrow's distribution), ``locational_prob`` (mass on
    LOCATIONAL for lines of a sign without arrows), ``vertical_prob`` (mass on UP/DOWN when
    a line says "Up"/"Down"), ``min_chars`` (shorter lines are noise), ``min_text_height``
    (crops whose OCR text boxes are lower, in pixels, are enlarged before the glyph analysis),
    ``min_line_score`` (without a graph, lines the OCR recognised with a lower mean score
    are dropped: misreads of logos, blurred and unsupported scripts — no map can confirm or
    correct such a read; with a graph the label match decides. On the real photos every
    correct read scored ≥ 0.9 and none of the five lines read at 0.6–0.8 was a correct cue).
    """

    def __init__(self, label_threshold: float = 0.6, max_arrow_gap: float = 3.0, sigma_deg: float = 13.0,
                 locational_prob: float = 0.8, vertical_prob: float = 0.9, min_chars: int = 2,
                 min_text_height: float = 44.0, min_line_score: float = 0.8) -> None:
        for name, v in (("label_threshold", label_threshold), ("locational_prob", locational_prob),
                        ("vertical_prob", vertical_prob), ("min_line_score", min_line_score)):
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if float(max_arrow_gap) <= 0 or float(sigma_deg) <= 0:
            raise ValueError("max_arrow_gap and sigma_deg must be > 0")
        self.label_threshold = float(label_threshold)
        self.max_arrow_gap = float(max_arrow_gap)
        self.sigma_deg = float(sigma_deg)
        self.locational_prob = float(locational_prob)
        self.vertical_prob = float(vertical_prob)
        self.min_chars = int(min_chars)
        self.min_text_height = float(min_text_height)
        self.min_line_score = float(min_line_score)
        self._index_key: Any = None
        self._index: LabelIndex | None = None

    def _labels(self, context: dict[str, Any]) -> LabelIndex | None:
        labels = context.get("labels")
        if not labels:  # no graph: keep every line
            return None
        if isinstance(labels, LabelIndex):
            return labels
        key = id(labels), len(labels)
        if self._index_key != key:
            self._index = LabelIndex([(i, str(lab)) for i, lab in enumerate(labels)])
            self._index_key = key
        return self._index

    def parse(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """Cues of one sign (crop BGR, text boxes in crop coordinates)."""
        index = self._labels(context or {})
        lines = self._read_lines(texts, index, crop)
        if not lines:
            return []
        th = text_height(texts)
        f = 1.0
        if 0 < th < self.min_text_height:
            # small signs: analyse glyphs at a size where arrow shapes are measurable
            import cv2

            f = min(self.min_text_height / th, 4.0)

            def scaled(boxes: list[TextBox]) -> list[TextBox]:
                return [TextBox(np.asarray(b.quad, dtype=np.float32) * f, b.text, b.score) for b in boxes]

            crop = cv2.resize(crop, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
            texts = scaled(texts)
            for ln in lines:
                bx0, by0, bx1, by1 = ln.box
                ln.box = (bx0 * f, by0 * f, bx1 * f, by1 * f)
                ln.members = scaled(ln.members)
        seg = segment(crop, texts)
        arrows = merge_arrows(find_arrows(crop, texts, seg=seg), text_arrows(texts))
        lines = self._split_outward(lines, arrows, index)
        dividers = find_dividers(seg, texts) if arrows else []
        panels = PanelColours(crop, seg) if arrows else None
        own: dict[int, list[Arrow]] = {}
        for ln in lines:
            # only arrows on the line's own panel (not the scene or a neighbouring sign)
            colour = panels.line(ln.members) if panels is not None else None
            mine = [a for a in arrows if panels is None or panels.same_panel(colour, a)]
            own[id(ln)] = mine
            ln.arrow, ln.gap = (None, float("inf")) if ln.here else self._associate(ln.geo, mine, dividers)
            weak = ln.arrow is None or ln.arrow.confidence < 0.5
            if weak and not ln.here and ln.vertical is None and not ln.distance:
                # a finger-post's pointed blade is the line's arrow, surer than a doubtful
                # glyph beside the text (a pictogram on the blade: train, bus, museum)
                blade = self._blade(ln, crop, seg, context or {}, f)
                if blade is not None and (ln.arrow is None or blade.confidence > ln.arrow.confidence):
                    ln.arrow, ln.gap = blade, 0.0
                    arrows = [*arrows, blade]
        arrows += self._stacked_blades(lines, crop, seg, context or {}, f)
        self._take_headers(lines, own, dividers)
        self._take_columns(lines, own, dividers)
        lines = self._attach_distances(lines)
        if index is None:
            # numbers and notices may still be the second row of a name ("Hall" / "C2")
            lines = [ln for ln in self._join_rows(self._join_codes(lines), plaque=not arrows)
                     if ln.here or (not ln.notice and not_a_destination(ln.label) is None)]
        cues: list[Cue] = []
        for ln in lines:
            dist = self._distribution(ln, own.get(id(ln), arrows))
            if dist is None:
                continue  # arrows on the sign but none near this line: not a cue we can read
            total = sum(dist.values())
            cues.append(Cue(label=ln.label, directions={k: round(v / total, 4) for k, v in dist.items()}, raw=ln.raw))
        return cues

    def _split_outward(self, lines: list[_Text], arrows: list[Arrow], index: LabelIndex | None) -> list[_Text]:
        """Two destinations the OCR boxes set on one line, each with its arrow on its outer
        side ("← Gates A  Baggage claim →"): an arrow pointing away at each end of a line of
        two or more boxes splits it at its widest gap between boxes."""
        out = []
        for ln in lines:
            parts = self._outward_parts(ln, arrows)
            if parts is None:
                out.append(ln)
                continue
            out.extend(p for members in parts for p in self._read_lines(members, index))
        return out

    @staticmethod
    def _outward_parts(ln: _Text, arrows: list[Arrow]) -> list[list[TextBox]] | None:
        if len(ln.members) < 2 or ln.distance or ln.here:
            return None
        geo = _Line(ln.members)
        h = 2.0 * geo.half_height

        def at_end(a: Arrow, left: bool) -> bool:
            acx, acy = a.center
            in_row = abs(acy - geo.y_at(acx)) <= geo.half_height
            side = geo.x0 - 3 * h <= a.box[2] <= geo.x0 + 0.2 * h if left else geo.x1 - 0.2 * h <= a.box[0] <= geo.x1 + 3 * h
            away = math.sin(a.relative_angle) > 0.5 if left else math.sin(a.relative_angle) < -0.5  # LEFT is +pi/2
            return in_row and side and away

        if not (any(at_end(a, True) for a in arrows) and any(at_end(a, False) for a in arrows)):
            return None
        members = sorted(ln.members, key=lambda b: b.bbox[0])
        gaps = [members[i + 1].bbox[0] - members[i].bbox[2] for i in range(len(members) - 1)]
        k = int(np.argmax(gaps))
        if gaps[k] < 0.5 * h:
            return None  # letters of one name, not two names apart
        return [members[:k + 1], members[k + 1:]]

    @staticmethod
    def _take_headers(lines: list[_Text], own: dict[int, list[Arrow]],
                      dividers: list[tuple[float, float]]) -> None:
        """A directory's header: an arrow in a row of its own (no name anywhere across its
        row, unlike a column arrow's `_Columns.beside`; at most a floor mark: "‹ 1F") right above a rule serves the names listed below the rule that
        have no arrow in their own row. Without the rule the layout says nothing of it, and
        the nearest arrow stays (`_associate`)."""
        if not dividers:
            return
        names = _names(lines)  # vertical ones too: they are not headed, but fill a row

        def rule_y(d: tuple[float, float], x: float) -> float:
            return d[0] + d[1] * x

        def beside(y0: float, y1: float) -> bool:  # a name in the band [y0, y1]
            return any(min(n.box[3], y1) - max(n.box[1], y0) > 0.3 * (y1 - y0) for n in names)

        for ln in names:
            geo = ln.geo
            if ln.vertical is not None:
                continue
            if ln.arrow is not None and ln.arrow.center[1] < geo.y_at(ln.arrow.center[0]) + geo.half_height:
                continue  # an arrow in its own row, or a nearer header above it
            cx = (ln.box[0] + ln.box[2]) / 2
            above = [d for d in dividers if rule_y(d, cx) < geo.y_at(cx)]
            if not above:
                continue
            rule = max(above, key=lambda d: rule_y(d, cx))
            upper = [d for d in above if rule_y(d, cx) < rule_y(rule, cx) - 1.0]
            top = max((rule_y(d, cx) for d in upper), default=-math.inf)
            heads = []
            for a in own.get(id(ln), []):
                acx, acy = a.center
                if not top < acy < geo.y_at(acx) - geo.half_height or beside(a.box[1], a.box[3]):
                    continue  # not above the name in its part of the sign, or a name's own arrow
                below_rule = acy > rule_y(rule, acx)  # a nearer header whose rule is not seen
                if not below_rule and (a.box[3] > rule_y(rule, acx) + 1.0 or any(
                        a.box[3] < n.box[1] and n.box[3] < rule_y(rule, acx) for n in names)):
                    continue  # across the rule, or names between it and the rule
                heads.append(a)
            if heads:
                ln.arrow, ln.gap = max(heads, key=lambda a: a.box[3]), 1.0

    def _take_columns(self, lines: list[_Text], own: dict[int, list[Arrow]],
                      dividers: list[tuple[float, float]]) -> None:
        """Column arrows (mall, airport and hospital signs): an arrow with no name beside
        it in its row serves the names listed below it in its column (`_Columns`). A name
        takes its column's arrow when it has none in its own row, or when its row's arrow
        stands apart from it and is itself another column's arrow (a "›" at the right end
        of a row whose name, at the left, belongs to the "‹" above)."""
        names = [ln for ln in _names(lines) if ln.vertical is None]
        if not names:
            return
        cols = _Columns(names, own, dividers, self.max_arrow_gap)
        column = {id(n): cols.arrow_for(n) for n in names}
        serving = {id(a) for a in column.values() if a is not None}
        for n in names:
            a = column[id(n)]
            if a is None or a is n.arrow:
                continue
            row = n.arrow
            if row is None or not cols.in_row(row, n) or (id(row) in serving and not cols.beside(row, n)):
                n.arrow, n.gap = a, 1.0

    def _stacked_blades(self, lines: list[_Text], crop: np.ndarray, seg: Any, context: dict[str, Any],
                        f: float) -> list[Arrow]:
        """A hiking finger-post's blade holds several destinations, one a row, each with its
        walking time or distance ("Lac Blanc 1 h 30" over "Refuge 45 min"): rows stacked
        close together with no arrow of their own, two or more of them with a time or a
        distance (a plaque's rows have none), are tried as one blade, and its point serves
        each of them."""
        free = sorted((ln for ln in lines if ln.arrow is None and not ln.here and ln.vertical is None),
                      key=lambda ln: ln.box[1])
        stacks: list[list[_Text]] = []
        for ln in free:
            last = stacks[-1][-1] if stacks else None
            h = ln.box[3] - ln.box[1]
            if last is not None and 0 <= ln.box[1] - last.box[3] + 0.25 * h < h and min(
                    ln.box[2], last.box[2]) - max(ln.box[0], last.box[0]) > 0:
                stacks[-1].append(ln)
            else:
                stacks.append([ln])
        found = []
        for stack in (s for s in stacks if sum(bool(strip_measures(ln.raw)[1]) for ln in s) >= 2):
            members = [b for ln in stack for b in ln.members]
            x0, y0, x1, y1 = _box_union(members)
            whole = _Text("", "", None, (x0, y0, x1, y1), members)
            # a blade of several rows has a point short for its height (a right-angled tip)
            blade = self._blade(whole, crop, seg, context, f, min_point=0.25)
            if blade is not None:
                for ln in stack:
                    ln.arrow, ln.gap = blade, 0.0
                found.append(blade)
        return found

    @staticmethod
    def _blade(ln: _Text, crop: np.ndarray, seg: Any, context: dict[str, Any], f: float,
               min_point: float = 0.35) -> Arrow | None:
        """The line's finger-post blade as an arrow (`signloc_plugins.parsers.offline.arrows.blade_direction`),
        looked for in the whole frame when the pipeline gives it (a sign region's crop often
        cuts the blade's ends off)."""
        h = 2.0 * ln.geo.half_height
        frame = context.get("frame")
        if isinstance(frame, np.ndarray) and frame.ndim == 3:
            ox, oy = context.get("crop_origin", (0, 0))
            box = (ln.box[0] / f + ox, ln.box[1] / f + oy, ln.box[2] / f + ox, ln.box[3] / f + oy)
            found = blade_direction(frame, seg, box, h / f, min_point)
        else:
            found = blade_direction(crop, seg, ln.box, h, min_point)
        if found is None:
            return None
        angle, conf = found
        x0, y0, x1, y1 = ln.box
        return Arrow((x0, y0, x1, y1), ((x0 + x1) / 2, (y0 + y1) / 2), angle,
                     float(math.remainder(angle - math.pi / 2, 2 * math.pi)), conf)

    def _read_lines(self, texts: list[TextBox], index: LabelIndex | None, crop: np.ndarray | None = None) -> list[_Text]:
        """The sign's text lines that may be destinations, their labels cleaned; boxes
        with a vertical rule between them are two lines (`ruled_apart`)."""
        apart = (lambda a, b: ruled_apart(crop, a, b)) if crop is not None and crop.ndim == 3 else None
        lines: list[_Text] = []
        foreign: list[_Text] = []
        distances: list[_Text] = []
        # single characters count here ("COM" + "3"); arrow glyphs read as symbols do not
        for raw, box, members in build_lines([b for b in texts if is_word(b, min_alnum=1)], apart=apart):
            text = latin_part(raw)
            if is_here_marker(text):
                continue
            if index is None and float(np.mean([b.score for b in members])) < self.min_line_score:
                continue
            text, measures = strip_measures(text)
            if measures and not any(c.isalpha() for c in text):
                distances.append(_Text(raw, "", None, box, members, distance=True))
                continue
            here = place_here(text)
            label, vertical = clean_line(here or text)
            if sum(c.isalnum() for c in label) < self.min_chars:
                continue
            ln = _Text(raw, label, vertical, box, members, here=here is not None)
            (foreign if latin_share(label) < 0.5 else lines).append(ln)
        lines = lines or foreign  # translations give way to the Latin-script form
        if index is not None:
            lines = self._merge_rows(lines, index)
            if self.label_threshold > 0:
                lines = [ln for ln in lines if index.best(ln.label, threshold=self.label_threshold) is not None]
        return lines + distances if lines else []

    def _attach_distances(self, lines: list[_Text]) -> list[_Text]:
        """A row holding only a distance or time ("← 56 km") belongs to the name right
        above it: its arrow is that name's arrow. The distance rows themselves are dropped."""
        names = [ln for ln in lines if not ln.distance]
        for d in (ln for ln in lines if ln.distance and ln.arrow is not None):
            above = [n for n in names if self._stacked(n, d)]
            if above:
                n = max(above, key=lambda x: x.box[3])
                n.arrow, n.gap = d.arrow, d.gap
        return names

    def _distribution(self, ln: _Text, arrows: list[Arrow]) -> dict[str, float] | None:
        """A line's direction distribution from its direction word, arrow or the plaque rule."""
        arrow, gap = ln.arrow, ln.gap
        if ln.here:
            return {LOCATIONAL: 1.0}
        if ln.vertical is not None:
            dist = {ln.vertical: self.vertical_prob}
            rest = 1.0 - self.vertical_prob
            if rest > 0:
                if arrow is not None:
                    for k, p in arrow.distribution(self.sigma_deg).items():
                        dist[k] = dist.get(k, 0.0) + rest * p
                else:
                    dist[LOCATIONAL] = rest
            return dist
        if arrow is not None:
            # a far arrow is a less certain association: widen the spread
            conf = arrow.confidence * (1.0 if gap <= 1.0 else max(0.3, 1.0 - 0.25 * (gap - 1.0)))
            return angle_distribution(arrow.relative_angle, conf, self.sigma_deg)
        if not arrows:
            rest = (1.0 - self.locational_prob) / len(PLANAR)
            return {LOCATIONAL: self.locational_prob, **({d: rest for d in PLANAR} if rest > 0 else {})}
        return None

    def _join_rows(self, lines: list[_Text], plaque: bool) -> list[_Text]:
        """Without a graph: join a row with the row right below it when they are one name
        set on two rows: the same height, aligned, close, the same arrow (or none), and the
        lower row continues the upper (`signloc.signs.text.continues`) or the sign is a
        plaque (no arrows: a plaque names one place)."""
        out = sorted(lines, key=lambda ln: (ln.box[1], ln.box[0]))
        i = 0
        while i < len(out) - 1:
            a = out[i]
            # on a plaque a smaller word may sit over the name ("Gallery" over "BIEN")
            j = next((k for k in range(i + 1, len(out)) if self._stacked(a, out[k], smaller_above=plaque)), None)
            if j is not None and _dangling_notice(a):
                # "Twinned with" / "Eppingen, Germany": the notice goes on in the row below
                b = out[j]
                out[i] = _Text(f"{a.raw} {b.raw}", f"{a.label} {b.label}", None, a.box, a.members + b.members,
                               notice=True)
                del out[j]
                continue
            if j is not None:
                b = out[j]
                same_arrow = a.arrow is b.arrow
                if same_arrow and a.vertical is None and not a.here and not b.here and (
                        not_a_destination(a.label) is None) and not_a_destination(b.label) in _CONTINUATIONS and (
                        plaque or continues(a.label, b.label)):
                    out[i] = _Text(f"{a.raw} {b.raw}", f"{a.label} {b.label}", b.vertical,
                                   (min(a.box[0], b.box[0]), min(a.box[1], b.box[1]),
                                    max(a.box[2], b.box[2]), max(a.box[3], b.box[3])),
                                   a.members + b.members, arrow=a.arrow, gap=min(a.gap, b.gap))
                    del out[j]
                    continue
            i += 1
        return out

    @staticmethod
    def _join_codes(lines: list[_Text]) -> list[_Text]:
        """Without a graph: a code ("C2", "401", "B12") set right after a name on the same
        row but in another size (a small "Hall" beside a big "C2") is part of that name:
        "Hall C2". Same-size codes are already on the name's line; floor marks ("1F") are
        not part of a name."""
        out = list(lines)
        for b in sorted(lines, key=lambda ln: ln.box[0]):
            if b not in out or b.here or b.distance or not_a_destination(b.label) != "a number, not a name":
                continue
            if _FLOOR_MARK.fullmatch(b.label.strip()):
                continue  # "Toilets" beside a big "1F": the floor, not part of the name
            bh = b.box[3] - b.box[1]
            for a in out:
                if a is b or a.here or a.distance or a.arrow is not b.arrow or not_a_destination(a.label) is not None:
                    continue
                ah = a.box[3] - a.box[1]
                small = min(ah, bh)
                overlap_y = min(a.box[3], b.box[3]) - max(a.box[1], b.box[1])
                gap = b.box[0] - a.box[2]
                starts_after = b.box[0] > a.box[0] + 0.5 * (a.box[2] - a.box[0])
                if overlap_y >= 0.5 * small and gap <= 0.5 * small and starts_after:
                    box = (a.box[0], min(a.box[1], b.box[1]), max(a.box[2], b.box[2]), max(a.box[3], b.box[3]))
                    out[out.index(a)] = _Text(f"{a.raw} {b.raw}", f"{a.label} {b.label}", a.vertical or b.vertical,
                                              box, a.members + b.members, arrow=a.arrow, gap=min(a.gap, b.gap))
                    out.remove(b)
                    break
        return out

    @staticmethod
    def _stacked(a: _Text, b: _Text, smaller_above: bool = False) -> bool:
        """Whether line b sits right below line a, of the same height (with `smaller_above`,
        a may be down to a third of b's height) and aligned with it."""
        ha = _centre_line(a.members[-1])[3]
        hb = _centre_line(b.members[0])[3]
        h = max(ha, hb)
        if not (0.3 if smaller_above else 0.7) <= ha / max(hb, 1e-6) <= 1.45:
            return False
        # OCR boxes of tightly set rows overlap: the rows' centres tell "right below"
        dy = (b.box[1] + b.box[3]) / 2 - (a.box[1] + a.box[3]) / 2
        if not 0.5 * h <= dy <= 0.5 * (a.box[3] - a.box[1]) + 0.5 * (b.box[3] - b.box[1]) + 0.9 * h:
            return False
        ax0, _, ax1, _ = a.box
        bx0, _, bx1, _ = b.box
        overlap = min(ax1, bx1) - max(ax0, bx0)
        aligned = (abs(ax0 - bx0) < 1.0 * h or abs(ax1 - bx1) < 1.0 * h
                   or abs((ax0 + ax1) - (bx0 + bx1)) < 2.0 * h)
        return aligned and overlap > 0

    def _merge_rows(self, lines: list[_Text], index: LabelIndex) -> list[_Text]:
        """Join a row with the row directly below it when together they match a place
        label (nearly) as well as either alone and that label is a longer one: a long label
        written on two rows ("Théâtre" / "du PALAIS-ROYAL")."""
        def best(text: str) -> tuple[float, int]:
            m = index.best(text, threshold=0.0)
            return (m.score, len(m.text)) if m else (0.0, 0)

        out = list(lines)
        i = 0
        while i < len(out) - 1:
            a, b = out[i], out[i + 1]
            ax, ay, aslope, ah = _centre_line(a.members[0])
            bx, by, _, bh = _centre_line(b.members[0])
            h = max(ah, bh)
            below = 0.6 * h < by - (ay + aslope * (bx - ax)) < 2.0 * h
            ax0, bx0 = a.box[0], b.box[0]
            aligned = abs(ax0 - bx0) < 1.5 * h or abs((a.box[0] + a.box[2]) - (b.box[0] + b.box[2])) < 3.0 * h
            if below and aligned and a.vertical is None:
                label = f"{a.label} {b.label}"
                (s_ab, n_ab), (s_a, n_a), (s_b, n_b) = best(label), best(a.label), best(b.label)
                better = s_ab > max(s_a, s_b) + 0.02
                as_good_longer = s_ab + 0.05 >= max(s_a, s_b) and n_ab > max(n_a, n_b)
                if s_ab >= self.label_threshold and (better or as_good_longer):
                    x0, y0, x1, y1 = a.box
                    u0, v0, u1, v1 = b.box
                    box = (min(x0, u0), min(y0, v0), max(x1, u1), max(y1, v1))
                    out[i] = _Text(f"{a.raw} {b.raw}", label, b.vertical, box, a.members + b.members,
                                   here=a.here or b.here)
                    del out[i + 1]
                    continue
            i += 1
        return out

    def _associate(self, line: _Line, arrows: list[Arrow],
                   dividers: list[tuple[float, float]]) -> tuple[Arrow | None, float]:
        """The arrow for a line: smallest vertical gap between the arrow and the line's
        centre line extended to the arrow (signs seen at an angle have slanted rows), then
        centre distance and horizontal distance; never across a divider rule."""
        if not arrows:
            return None, float("inf")
        h = max(2.0 * line.half_height, 1.0)
        best, best_cost, best_gap = None, float("inf"), float("inf")
        for a in arrows:
            ax0, ay0, ax1, ay1 = a.box
            acx, acy = (ax0 + ax1) / 2, (ay0 + ay1) / 2
            dv = abs(acy - line.y_at(acx))
            gap = max(0.0, dv - (ay1 - ay0) / 2 - line.half_height) / h
            gh = max(0.0, ax0 - line.x1, line.x0 - ax1) / h
            inside = ax0 > line.x0 + 0.5 * h and ax1 < line.x1 - 0.5 * h  # an arrow within the text
            # a doubtful shape (a pictogram beside the text) yields to a clear arrow in the row
            cost = gap + 0.15 * dv / h + 0.05 * gh + max(0.0, 0.3 - a.confidence) + (5.0 if inside else 0.0)
            lx = min(max(acx, line.x0), line.x1)
            for b0, b1 in dividers:  # y = b0 + b1 * x
                if (line.y_at(lx) - (b0 + b1 * lx)) * (acy - (b0 + b1 * acx)) < 0:
                    cost += 10.0
                    break
            if cost < best_cost:
                best, best_cost, best_gap = a, cost, gap
        if best is None or best_gap > self.max_arrow_gap or best_cost >= 10.0:
            return None, float("inf")
        return best, best_gap


class OfflineParams(PluginParams):
    label_threshold: float = Field(0.6, ge=0, le=1, description="keep a line that matches a place "
                                   "label at least this well (0: every line)")
    max_arrow_gap: float = Field(3.0, gt=0, description="farther arrows are not associated, in "
                                 "line heights")
    sigma_deg: float = Field(13.0, gt=0, description="angular spread of a clear arrow's distribution")
    locational_prob: float = Field(0.8, ge=0, le=1, description="mass on LOCATIONAL for lines of a "
                                   "sign without arrows")
    vertical_prob: float = Field(0.9, ge=0, le=1, description="mass on UP/DOWN when a line says "
                                 "'Up'/'Down'")
    min_chars: int = Field(2, description="shorter lines are noise")
    min_text_height: float = Field(44.0, description="crops with lower text boxes (pixels) are "
                                   "enlarged before the glyph analysis")
    min_line_score: float = Field(0.8, ge=0, le=1, description="without a graph, drop lines read "
                                  "with a lower mean OCR score")


@hookimpl
def register_sign_parsers(register):
    register("offline", OfflineParser, params=OfflineParams, description="offline sign parser: OCR lines + arrow glyphs (no VLM)")
