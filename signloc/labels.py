"""Fuzzy matching of sign text against the place labels of a graph (rapidfuzz).

Used by the observation model (top-k matches of a cue's label, with normalized scores),
by the sign pipeline (shortlisting frames, snapping parsed labels to places) and by
evaluation (is a parsed label the annotated one). Matching is case-, accent- and
punctuation-insensitive; each place is matched by its label and its aliases.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

_NON_WORD = re.compile(r"[^0-9a-z]+")
#: normalized labels shorter than this are not indexed, and queries shorter than this
#: match nothing: one character ("1." on a plan, a stray OCR glyph) names no place
MIN_LABEL_CHARS = 2


def normalize(text: str) -> str:
    """Lower case, accents stripped, punctuation to spaces, whitespace collapsed."""
    t = unicodedata.normalize("NFKD", str(text))
    t = "".join(c for c in t if not unicodedata.combining(c)).lower()
    return " ".join(_NON_WORD.sub(" ", t).split())


SCORERS = ("ratio", "wratio", "token_set", "token_sort")


def _scorer(name: str):
    from rapidfuzz import fuzz

    table = {"ratio": fuzz.ratio, "wratio": fuzz.WRatio, "token_set": fuzz.token_set_ratio,
             "token_sort": fuzz.token_sort_ratio}
    try:
        return table[name]
    except KeyError:
        raise ValueError(f"unknown label scorer {name!r} (one of {', '.join(SCORERS)})") from None


def similarity(a: str, b: str, scorer: str = "ratio") -> float:
    """Normalized similarity in [0, 1] of two labels.

    The default ``ratio`` is the normalized Levenshtein similarity the paper uses; it keeps
    "Seminar Room 13" apart from "Seminar Room 14" better than the partial scorers.
    """
    na, nb = normalize(a), normalize(b)
    if not na or not nb:
        return 0.0
    return float(_scorer(scorer)(na, nb)) / 100.0


@dataclass(frozen=True)
class Match:
    """A place whose label matches a query: its node id, the matched text and the score."""

    node: Any
    text: str
    score: float


class LabelIndex:
    """The labelled places of a graph, ready for fuzzy lookup.

    ``groups`` maps each distinct normalized label to the places that carry it, so a label
    shared by several places (three "Greenhouse" buildings) is one candidate whose route
    goes to the nearest of them.
    """

    def __init__(self, entries: Iterable[tuple[Any, str]], scorer: str = "ratio") -> None:
        self._score_fn = _scorer(scorer)
        texts: list[str] = []
        owners: list[Any] = []
        for node, text in entries:
            norm = normalize(text)
            if len(norm) >= MIN_LABEL_CHARS:
                texts.append(norm)
                owners.append(node)
        self.texts = texts
        self.owners = owners
        self.groups: dict[str, list[Any]] = {}
        for node, norm in zip(owners, texts, strict=True):
            self.groups.setdefault(norm, [])
            if node not in self.groups[norm]:
                self.groups[norm].append(node)

    @classmethod
    def from_graph(cls, graph: NavGraph, scorer: str = "ratio") -> LabelIndex:
        entries: list[tuple[Any, str]] = []
        for n in graph.labelled_nodes():
            d = graph.node(n)
            entries.append((n, d["label"]))
            entries.extend((n, a) for a in d.get("aliases", []) or [])
        return cls(entries, scorer=scorer)

    def __len__(self) -> int:
        return len(self.texts)

    def scores(self, query: str) -> np.ndarray:
        """Similarity (0..1) of `query` to every indexed text."""
        from rapidfuzz import process

        q = normalize(query)
        if len(q) < MIN_LABEL_CHARS or not self.texts:
            return np.zeros(len(self.texts))
        return process.cdist([q], self.texts, scorer=self._score_fn, workers=1)[0] / 100.0

    def match(self, query: str, k: int = 5, threshold: float = 0.6) -> list[Match]:
        """Up to k places best matching `query`, best first, one entry per place,
        keeping only those scoring at least `threshold`."""
        s = self.scores(query)
        if s.size == 0:
            return []
        order = np.argsort(-s, kind="stable")
        out: list[Match] = []
        seen: set[Any] = set()
        for i in order:
            if s[i] < threshold:
                break
            node = self.owners[i]
            if node in seen:
                continue
            seen.add(node)
            out.append(Match(node, self.texts[i], float(s[i])))
            if len(out) >= k:
                break
        return out

    def best(self, query: str, threshold: float = 0.6) -> Match | None:
        m = self.match(query, k=1, threshold=threshold)
        return m[0] if m else None
