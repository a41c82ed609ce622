"""Building cues: tolerant direction names, spread, and distributions from samples.

The paper prompts a VLM several times and turns the answers into an empirical
distribution over directions per label (Sec. "Sign Parsing"). `empirical_cues` does
that for any source of repeated readings: labels are grouped across samples by fuzzy
similarity (`signloc.labels.similarity`), a label found in fewer than ``min_support``
of the samples is dropped as a hallucination, and each kept label's directions are the
share of samples voting for each.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import islice

from signloc.directions import ALL, LOCATIONAL, PLANAR, normalize_name
from signloc.labels import normalize, similarity
from signloc.types import Cue

#: Reading of a sample: (label, {direction: weight}) pairs.
SampleCues = list[tuple[str, dict[str, float]]]

_ARROWS = {
    "↑": "STRAIGHT", "⬆": "STRAIGHT", "🡑": "STRAIGHT", "^": "STRAIGHT",
    "↓": "BACK", "⬇": "BACK",
    "←": "LEFT", "⬅": "LEFT", "<-": "LEFT", "<": "LEFT",
    "→": "RIGHT", "➡": "RIGHT", "->": "RIGHT", ">": "RIGHT",
    "↖": "STRAIGHT-LEFT", "⬉": "STRAIGHT-LEFT", "↗": "STRAIGHT-RIGHT", "⬈": "STRAIGHT-RIGHT",
    "↙": "BACK-LEFT", "⬋": "BACK-LEFT", "↘": "BACK-RIGHT", "⬊": "BACK-RIGHT",
}
_WORDS = {
    "STRAIGHT AHEAD": "STRAIGHT", "GO STRAIGHT": "STRAIGHT", "FORWARDS": "STRAIGHT", "NORTH": None,
    "UP LEFT": "STRAIGHT-LEFT", "UPPER LEFT": "STRAIGHT-LEFT", "FRONT LEFT": "STRAIGHT-LEFT",
    "LEFT STRAIGHT": "STRAIGHT-LEFT", "AHEAD LEFT": "STRAIGHT-LEFT", "DIAGONAL LEFT": "STRAIGHT-LEFT",
    "SLIGHT LEFT": "STRAIGHT-LEFT", "BEAR LEFT": "STRAIGHT-LEFT",
    "UP RIGHT": "STRAIGHT-RIGHT", "UPPER RIGHT": "STRAIGHT-RIGHT", "FRONT RIGHT": "STRAIGHT-RIGHT",
    "RIGHT STRAIGHT": "STRAIGHT-RIGHT", "AHEAD RIGHT": "STRAIGHT-RIGHT", "DIAGONAL RIGHT": "STRAIGHT-RIGHT",
    "SLIGHT RIGHT": "STRAIGHT-RIGHT", "BEAR RIGHT": "STRAIGHT-RIGHT",
    "DOWN LEFT": "BACK-LEFT", "LOWER LEFT": "BACK-LEFT", "LEFT BACK": "BACK-LEFT",
    "BACKWARD LEFT": "BACK-LEFT", "BACKWARDS LEFT": "BACK-LEFT",
    "DOWN RIGHT": "BACK-RIGHT", "LOWER RIGHT": "BACK-RIGHT", "RIGHT BACK": "BACK-RIGHT",
    "BACKWARD RIGHT": "BACK-RIGHT", "BACKWARDS RIGHT": "BACK-RIGHT",
    "BACKWARDS": "BACK", "TURN AROUND": "BACK", "U TURN": "BACK",
    "UPSTAIRS": "UP", "UPWARD": "UP", "UPWARDS": "UP", "UP STAIRS": "UP", "LEVEL UP": "UP",
    "DOWNSTAIRS": "DOWN", "DOWNWARD": "DOWN", "DOWNWARDS": "DOWN", "DOWN STAIRS": "DOWN",
    "LOCATION": LOCATIONAL, "CURRENT LOCATION": LOCATIONAL, "THIS WAY": None, "NONE": None,
    "YOU ARE HERE": LOCATIONAL, "HERE": LOCATIONAL, "AT THIS LOCATION": LOCATIONAL,
}
_PREFIX = re.compile(r"^(?:TURN|GO|HEAD|KEEP|WALK|ARROW|POINTING|POINTS)\s+(?:TO\s+(?:THE\s+)?)?")
_SUFFIX = re.compile(r"\s+(?:ARROW|DIRECTION|SIDE|WARDS?)$")


def direction_name(text: object) -> str | None:
    """Canonical direction for a name as a model or a person writes it, or None.

    Forgives case, separators (``straight_left``, ``Straight Left``), common phrasings
    ("turn left", "up-left", "upstairs", "you are here") and arrow glyphs (← ↗ ...).
    """
    if not isinstance(text, str):
        return None
    t = text.strip()
    if not t or len(t) > 40:
        return None
    if t in _ARROWS:
        return _ARROWS[t]
    canon = normalize_name(t)
    if canon is not None:
        return canon
    key = " ".join(re.sub(r"[-_/.,;:!()\[\]]+", " ", t.upper()).split())
    if key in _WORDS:
        return _WORDS[key]
    stripped = _SUFFIX.sub("", _PREFIX.sub("", key)).strip()
    if stripped != key:
        canon = normalize_name(stripped) or _WORDS.get(stripped)
        if canon is not None:
            return canon
    hyphen = key.replace(" ", "-")
    return normalize_name(hyphen)


def spread(direction: str, amount: float = 0.0) -> dict[str, float]:
    """A distribution with `amount` of the mass moved to the two neighbouring planar
    directions (half each side); UP, DOWN and LOCATIONAL have no neighbours."""
    canon = normalize_name(direction)
    if canon is None:
        raise ValueError(f"unknown direction {direction!r} (expected one of {', '.join(ALL)})")
    if not 0.0 <= amount < 1.0:
        raise ValueError(f"spread must be in [0, 1), got {amount}")
    if amount == 0.0 or canon not in PLANAR:
        return {canon: 1.0}
    k = PLANAR.index(canon)
    return {canon: 1.0 - amount, PLANAR[(k + 1) % 8]: amount / 2, PLANAR[(k - 1) % 8]: amount / 2}


def smooth(directions: Mapping[str, float], amount: float) -> dict[str, float]:
    """Apply `spread` to every direction of a distribution (a mixture), renormalized."""
    if amount == 0.0:
        return dict(directions)
    out: dict[str, float] = {}
    for name, p in directions.items():
        for n2, q in spread(name, amount).items():
            out[n2] = out.get(n2, 0.0) + p * q
    total = sum(out.values())
    return {k: v / total for k, v in out.items()}


_DIGITS = re.compile(r"\d+")


def same_label(a: str, b: str, threshold: float) -> bool:
    """Whether two readings name the same place: fuzzy similarity at least `threshold`
    and the same numbers and letters ("Seminar Room 13" is not "Seminar Room 14",
    "Block A" is not "Block B")."""
    na, nb = normalize(a), normalize(b)
    if na == nb:
        return True
    if _identifiers(na) != _identifiers(nb):
        return False
    return similarity(na, nb) >= threshold


def _identifiers(norm: str) -> list[str]:
    """The tokens that tell places apart: numbers and single letters ("Block B", "L2")."""
    return [t for t in norm.split() if len(t) == 1 or _DIGITS.search(t)]


@dataclass
class _Group:
    names: Counter = field(default_factory=Counter)  # label -> readings, in first-seen order
    votes: dict[int, dict[str, float]] = field(default_factory=dict)  # sample -> summed weights
    first: int = 0

    def representative(self) -> str:
        """The most frequent reading (the first seen among equals)."""
        return max(self.names, key=self.names.__getitem__)


def _matching_group(groups: list[_Group], label: str, taken: set[int],
                    merge_threshold: float) -> int | None:
    """Index of the group that `label` joins (None: a new group); `taken` are the groups
    the same sample already voted in."""
    for gi, g in enumerate(groups):
        if any(same_label(label, n, merge_threshold) for n in islice(g.names, 5)):
            # two different labels of one sample are two places, not one
            if gi in taken and not any(normalize(label) == normalize(n) for n in g.names):
                continue
            return gi
    return None


def empirical_cues(
    samples: Sequence[SampleCues | None],
    *,
    min_support: float = 0.5,
    merge_threshold: float = 0.85,
    smoothing: float = 0.0,
) -> list[Cue]:
    """Cues from repeated readings of one sign (None = a reading that failed to parse).

    Each valid sample casts one vote per label (split across directions if it gave
    several); a label is kept when it appears in at least `min_support` of the valid
    samples, and its distribution is the share of votes per direction (optionally
    smoothed towards neighbouring directions). Ordered by support, then first seen.
    """
    valid = [s for s in samples if s is not None]
    if not valid:
        return []
    groups: list[_Group] = []
    seq = 0
    for si, cues in enumerate(valid):
        taken: set[int] = set()
        for label, dist in cues:
            total = sum(dist.values())
            if not label or total <= 0:
                continue
            target = _matching_group(groups, label, taken, merge_threshold)
            if target is None:
                target = len(groups)
                groups.append(_Group(first=seq))
            seq += 1
            taken.add(target)
            group = groups[target]
            group.names[label] += 1
            vote = group.votes.setdefault(si, {})
            for d, w in dist.items():
                vote[d] = vote.get(d, 0.0) + w / total
    out: list[tuple[float, int, Cue]] = []
    n = len(valid)
    for g in groups:
        support = len(g.votes) / n
        if support + 1e-9 < min_support:
            continue
        acc: dict[str, float] = {}
        for vote in g.votes.values():
            vt = sum(vote.values())
            for d, w in vote.items():
                acc[d] = acc.get(d, 0.0) + w / vt
        total = sum(acc.values())
        dist = {d: acc[d] / total for d in ALL if d in acc}
        dist = smooth(dist, smoothing)
        label = g.representative()
        out.append((support, g.first, Cue(label=label, directions=dist, raw=label)))
    out.sort(key=lambda t: (-t[0], t[1]))
    return [c for _, _, c in out]


def one_hot_cues(pairs: Iterable[tuple[str, str]], smoothing: float = 0.0) -> list[Cue]:
    """Cues from (label, direction) pairs, each direction certain (or spread)."""
    return [Cue(label=lab, directions=spread(d, smoothing), raw=lab) for lab, d in pairs]
