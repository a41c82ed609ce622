"""Sign parser ``offline``: OCR lines + arrow glyphs + layout, no network and no VLM.

For one sign crop and the text lines spotted in it:
1. lines: text boxes on the same row and close together are one line; direction words
   ("Up", "Downstairs", ...) and stray symbols at the ends are cut from the label;
2. labels: with the graph's place labels in the context, only lines that fuzzy-match one
   are kept (headers, "EXIT", icons read as characters are dropped);
3. arrows: `signloc.signs.arrows.find_arrows` (shape analysis of the glyphs that are not text);
4. association: each line takes the arrow nearest to its row (vertical gap first,
   horizontal distance as tie-break) not separated from it by a divider rule, so one
   arrow can serve a group of lines and a line's own arrow wins over its neighbours';
5. directions: the arrow's angle gives a distribution over the 8 planar directions (mass
   on neighbours by the angle's distance and the shape's confidence); a direction word on
   the line gives UP/DOWN; a sign with no arrow at all is a plaque: LOCATIONAL.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.directions import DOWN, LOCATIONAL, PLANAR, UP
from signloc.labels import LabelIndex, normalize
from signloc.signs.arrows import (
    Arrow,
    angle_distribution,
    find_arrows,
    find_dividers,
    is_word,
    segment,
)
from signloc.types import Cue, TextBox

#: Words at either end of a line that say "change floor" (lower case, normalized).
VERTICAL_WORDS: dict[str, str] = {
    "up": UP, "upstairs": UP, "upward": UP, "upwards": UP, "go up": UP, "level up": UP,
    "down": DOWN, "downstairs": DOWN, "downward": DOWN, "downwards": DOWN, "go down": DOWN,
    "level down": DOWN,
}
_EDGE_JUNK = re.compile(r"^[^0-9A-Za-z(@]+|[^0-9A-Za-z)]+$")


def clean_line(text: str) -> tuple[str, str | None]:
    """(label text, UP/DOWN or None): strips direction words and symbols at the ends."""
    t = " ".join(str(text).split())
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
                tail = normalize(" ".join(words[-n:]))
                head = normalize(" ".join(words[:n]))
                if tail in VERTICAL_WORDS:
                    vertical = vertical or VERTICAL_WORDS[tail]
                    t, changed = " ".join(words[:-n]), True
                    break
                if head in VERTICAL_WORDS:
                    vertical = vertical or VERTICAL_WORDS[head]
                    t, changed = " ".join(words[n:]), True
                    break
    return t.strip(), vertical


def _box_union(boxes: list[TextBox]) -> tuple[float, float, float, float]:
    b = np.array([x.bbox for x in boxes])
    return float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())


def build_lines(texts: list[TextBox], max_gap: float = 1.5) -> list[tuple[str, tuple[float, float, float, float], list[TextBox]]]:
    """Join text boxes on the same row that are at most `max_gap` heights apart."""
    boxes = sorted(texts, key=lambda b: b.bbox[0])
    lines: list[list[TextBox]] = []
    for b in boxes:
        x0, y0, x1, y1 = b.bbox
        h = y1 - y0
        placed = False
        for line in lines:
            lx0, ly0, lx1, ly1 = _box_union(line)
            lh = ly1 - ly0
            overlap = min(y1, ly1) - max(y0, ly0)
            if overlap > 0.5 * min(h, lh) and x0 - lx1 < max_gap * max(h, lh) and 0.55 < h / max(lh, 1e-6) < 1.8:
                line.append(b)
                placed = True
                break
        if not placed:
            lines.append([b])
    out = []
    for line in lines:
        line.sort(key=lambda b: b.bbox[0])
        out.append((" ".join(b.text for b in line), _box_union(line), line))
    out.sort(key=lambda x: (x[1][1], x[1][0]))
    return out


class OfflineParser:
    """Offline sign parser: OCR lines + arrow glyphs, associated by layout.

    Parameters (``[sign_parser]`` table with ``plugin = "offline"``): ``label_threshold``
    (a line is kept when it matches a place label at least this well; 0 keeps every line),
    ``max_arrow_gap`` (in line heights: farther arrows are not associated), ``sigma_deg``
    (angular spread of a clear arrow's distribution), ``locational_prob`` (mass on
    LOCATIONAL for lines of a sign without arrows), ``vertical_prob`` (mass on UP/DOWN when
    a line says "Up"/"Down"), ``min_chars`` (shorter lines are noise).
    """

    def __init__(self, label_threshold: float = 0.6, max_arrow_gap: float = 3.0, sigma_deg: float = 13.0,
                 locational_prob: float = 0.8, vertical_prob: float = 0.9, min_chars: int = 2) -> None:
        for name, v in (("label_threshold", label_threshold), ("locational_prob", locational_prob),
                        ("vertical_prob", vertical_prob)):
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
        self._index_key: Any = None
        self._index: LabelIndex | None = None

    def _labels(self, context: dict[str, Any]) -> LabelIndex | None:
        labels = context.get("labels")
        if labels is None:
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
        lines = []
        for raw, box, members in build_lines([b for b in texts if is_word(b)]):
            label, vertical = clean_line(raw)
            if sum(c.isalnum() for c in label) < self.min_chars:
                continue
            if index is not None and self.label_threshold > 0:
                m = index.best(label, threshold=self.label_threshold)
                if m is None:
                    continue
            lines.append((raw, label, vertical, box, members))
        if not lines:
            return []
        seg = segment(crop, texts)
        arrows = find_arrows(crop, texts, seg=seg)
        dividers = find_dividers(seg, texts) if arrows else []
        cues: list[Cue] = []
        for raw, label, vertical, box, _members in lines:
            arrow, gap = self._associate(box, arrows, dividers)
            dist: dict[str, float]
            if vertical is not None:
                dist = {vertical: self.vertical_prob}
                rest = 1.0 - self.vertical_prob
                if rest > 0:
                    if arrow is not None:
                        for k, p in arrow.distribution(self.sigma_deg).items():
                            dist[k] = dist.get(k, 0.0) + rest * p
                    else:
                        dist[LOCATIONAL] = rest
            elif arrow is not None:
                # a far arrow is a less certain association: widen the spread
                conf = arrow.confidence * (1.0 if gap <= 1.0 else max(0.3, 1.0 - 0.25 * (gap - 1.0)))
                dist = angle_distribution(arrow.relative_angle, conf, self.sigma_deg)
            elif not arrows:
                rest = (1.0 - self.locational_prob) / len(PLANAR)
                dist = {LOCATIONAL: self.locational_prob, **({d: rest for d in PLANAR} if rest > 0 else {})}
            else:
                continue  # arrows on the sign but none near this line: not a cue we can read
            total = sum(dist.values())
            cues.append(Cue(label=label, directions={k: round(v / total, 4) for k, v in dist.items()}, raw=raw))
        return cues

    def _associate(self, box: tuple[float, float, float, float], arrows: list[Arrow],
                   dividers: list[float]) -> tuple[Arrow | None, float]:
        if not arrows:
            return None, float("inf")
        x0, y0, x1, y1 = box
        h = max(y1 - y0, 1.0)
        cy = (y0 + y1) / 2
        best, best_cost, best_gap = None, float("inf"), float("inf")
        for a in arrows:
            ax0, ay0, ax1, ay1 = a.box
            acy = (ay0 + ay1) / 2
            gv = max(0.0, ay0 - y1, y0 - ay1) / h
            gh = max(0.0, ax0 - x1, x0 - ax1) / h
            inside = ax0 > x0 + 0.5 * h and ax1 < x1 - 0.5 * h  # an arrow in the middle of text
            cost = gv + 0.05 * gh + (5.0 if inside else 0.0)
            lo, hi = min(cy, acy), max(cy, acy)
            if any(lo < d < hi for d in dividers):
                cost += 10.0
            if cost < best_cost:
                best, best_cost, best_gap = a, cost, gv
        if best is None or best_cost > self.max_arrow_gap:
            return None, float("inf")
        return best, best_gap


@hookimpl
def register_sign_parsers(register):
    register("offline", OfflineParser, description="offline sign parser: OCR lines + arrow glyphs (no VLM)")
