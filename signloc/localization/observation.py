"""The sign observation model (docs/architecture.md §8, the paper's Sec. "Sign-Centric Localization").

For a state (node v, heading θ) and a sign with cues (label_j, D_j):

* label_j is fuzzy-matched against the graph's place labels (`signloc.labels`); the
  top-k distinct labels scoring at least ``match_threshold`` and within ``match_margin``
  of the best are kept, with normalized weights p(u | label_j). A label shared by
  several places is one candidate routed to the nearest of them.
* per candidate u, one cached `Route` gives for every node the first edge of the shortest
  walkable path toward u; its world angle a(v) is compared with θ turned by each planar
  direction d: ``L_planar = Σ_d D(d) exp(-(wrap(a(v) - θ - angle_d)/σ)²)``. The sum over d
  depends only on a(v) - θ, so it is tabulated once per cue (``angle_bins`` bins) and
  looked up per particle. With ``sector_halfwidth`` h > 0 the angular error is measured
  from the edge of the direction's sector (|Δ| - h, at least 0): a sign quantizes the way
  to 8 names, so any edge within ±h of the named direction fits equally well.
  ``direction_confusion`` c: a parsed direction is one sector off the true one with
  probability c (c/2 each side), so the table is (1 - c) T(Δ) + c/2 (T(Δ - π/4) + T(Δ + π/4)).
* UP/DOWN: ``D(UP)`` counts where the shortest way from v toward u starts with a vertical
  connector going up (DOWN: down): its first vertical edge goes up and is reached within
  ``vertical_reach`` metres; otherwise ``vertical_miss`` times that mass. The first
  vertical edge is found for all nodes at once by pointer jumping along next_hop.
* LOCATIONAL: ``D(LOC) · exp(-dist(v, u) / locational_scale)``.
* cue likelihood ``l_j = floor + (1 - floor) Σ_u p(u) L_u``; the sign's likelihood is the
  product of the l_j (cues independent given the state; the default) or their geometric
  mean (the paper).

Cues whose label matches nothing are ignored and reported. Everything is vectorized over
the particle arrays; per-target arrays are cached next to the router's routes.
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from cachetools import LRUCache

from signloc.directions import ALL, ANGLE, DOWN, LOCATIONAL, PLANAR, UP, distribution_vector
from signloc.labels import LabelIndex
from signloc.localization.actions import vertical_edges
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

_I_UP, _I_DOWN, _I_LOC = ALL.index(UP), ALL.index(DOWN), ALL.index(LOCATIONAL)
TWO_PI = 2.0 * math.pi
MATCH_CACHE_SIZE = 100_000  # labels (a few hundred bytes each)
TABLE_CACHE_SIZE = 10_000  # direction tables (3 x angle_bins floats each)


@dataclass
class Target:
    """Per-node arrays toward one candidate (a group of places sharing a label)."""

    places: tuple[Any, ...]
    angle: np.ndarray  # world angle of the first edge toward the target (0 where none)
    ok: np.ndarray  # bool: there is a first edge (not at the target, reachable)
    at: np.ndarray  # bool: the node is one of the target's access nodes
    dist: np.ndarray  # walking distance (inf where unreachable)
    next_hop: np.ndarray
    edge: np.ndarray
    comb: np.ndarray  # int32: angle bin of the first edge + bins * (0 ok, 1 at target, 2 none)
    _vertical: tuple[np.ndarray, np.ndarray] | None = None
    _within: tuple[float, np.ndarray] | None = None  # (reach, vertical() for that reach)

    def vertical(self, walk_dz: np.ndarray, vertical_edge: np.ndarray,
                 reach: float = math.inf) -> np.ndarray:
        """int8 per node: +1/-1 if the first vertical edge on the way goes up/down and is
        reached within `reach` metres of walking (the way *starts* with a vertical
        connector), else 0."""
        if self._vertical is None:
            self._vertical = first_vertical(self.next_hop, self.edge, walk_dz, vertical_edge)
        sgn, vnode = self._vertical
        if not math.isfinite(reach):
            return sgn
        if self._within is not None and self._within[0] == reach:
            return self._within[1]
        ok = vnode >= 0
        d = np.full(sgn.shape[0], np.inf)
        d[ok] = self.dist[ok] - self.dist[vnode[ok]]
        out = np.where(d <= reach, sgn, 0).astype(np.int8)
        self._within = (reach, out)
        return out


def first_vertical(next_hop: np.ndarray, edge: np.ndarray, walk_dz: np.ndarray,
                   vertical_edge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every node, the sign of the first vertical edge along its route (0: none) and
    the node where that edge starts (-1: none).

    Pointer jumping: each round, a node not yet resolved looks twice as far along the
    route tree, so the whole tree is resolved in O(log path length) vectorized rounds.
    """
    n = next_hop.shape[0]
    has = edge >= 0
    is_v = np.zeros(n, dtype=bool)
    is_v[has] = vertical_edge[edge[has]]
    vnode = np.where(is_v, np.arange(n), -1).astype(np.int64)
    resolved = is_v | ~has
    ptr = np.where(has, next_hop, np.arange(n)).astype(np.int64)
    for _ in range(64):
        todo = ~resolved
        if not todo.any():
            break
        j = ptr[todo]
        vnode[todo] = vnode[j]
        resolved_new = resolved.copy()
        resolved_new[todo] = resolved[j]
        ptr_new = ptr.copy()
        ptr_new[todo] = ptr[j]
        resolved, ptr = resolved_new, ptr_new
    sgn = np.zeros(n, dtype=np.int8)
    ok = vnode >= 0
    sgn[ok] = np.where(walk_dz[edge[vnode[ok]]] > 0, 1, -1)
    return sgn, vnode


@dataclass
class PreparedCue:
    """A cue ready for evaluation: its direction vector, angular table and candidates."""

    label: str
    vector: np.ndarray
    table: np.ndarray
    planar: float
    up: float
    down: float
    loc: float
    targets: list[tuple[Target, float]]
    matches: list[tuple[str, float]]
    confidence: float = 1.0  # how sure the label match is (1: fully; 0: the cue says nothing)


@dataclass
class PreparedSign:
    cues: list[PreparedCue]
    unmatched: list[str] = field(default_factory=list)

    @property
    def empty(self) -> bool:
        return not self.cues

    def report(self) -> list[dict[str, Any]]:
        return [{"label": c.label, "matches": [[t, round(s, 3)] for t, s in c.matches]}
                for c in self.cues]


class SignObservation:
    """Likelihood of signs for arrays of (node index, heading) states."""

    def __init__(self, graph: NavGraph, params: dict[str, Any],
                 labels: LabelIndex | None = None, cache_size: int = 4096) -> None:
        self.graph = graph
        self.arrays = graph.arrays()
        self.router = graph.router()
        self.p = params
        self.labels = labels if labels is not None else LabelIndex.from_graph(graph)
        self.group_texts = list(self.labels.groups)
        first: dict[Any, Any] = {}
        for i, t in enumerate(self.labels.texts):
            first.setdefault(t, i)
        self._first = np.array([first[t] for t in self.group_texts], dtype=np.int64)
        # bounded LRU caches (cachetools): labels read by OCR are open-ended.
        # label -> (candidates, best score; 1.0 when the graph has no labels)
        self._match_cache: LRUCache[str, tuple[list[tuple[str, float]], float]] = \
            LRUCache(MATCH_CACHE_SIZE)
        self._targets: OrderedDict[tuple[int, ...], Target] = OrderedDict()
        self._text_targets: dict[str, Target] = {}
        self._table_cache: LRUCache[tuple[float, ...], np.ndarray] = LRUCache(TABLE_CACHE_SIZE)
        # per-cue likelihood over a fixed state table (the filter's candidate states)
        self._state_cache: OrderedDict[tuple[Any, ...], tuple[Any, ...]] = OrderedDict()
        # per target ~38 bytes per node: keep the cache within ~512 MB on large graphs
        self.cache_size = max(16, min(cache_size, int(512e6 // (38 * max(self.arrays.n, 1)))))
        bins = int(params["angle_bins"])
        if bins < 8 or bins & (bins - 1):
            raise ValueError(f"filter.angle_bins must be a power of two >= 8, got {bins}")
        self.bins = bins
        self._vertical_edge = vertical_edges(graph)
        self._walk_dz = self.arrays.walk_dz

    # ----- matching and targets ----------------------------------------------------------
    def match(self, label: str) -> list[tuple[str, float]]:
        """(normalized label, weight p(u | label)) of the kept candidates, best first."""
        hit = self._match_cache.get(label)
        if hit is not None:
            return hit[0]
        p = self.p
        out: list[tuple[str, float]] = []
        best = 1.0
        if self.group_texts:
            s = self.labels.scores(label)[self._first]
            k = min(int(p["top_k"]), s.size)
            top = np.argpartition(-s, k - 1)[:k] if k < s.size else np.arange(s.size)
            top = top[np.argsort(-s[top], kind="stable")]
            best = float(s[top[0]]) if top.size else 0.0
            keep = [int(i) for i in top
                    if s[i] >= p["match_threshold"] and s[i] >= best - p["match_margin"]]
            if keep:
                sc = s[keep]
                t = float(p["match_temperature"])
                w = np.exp((sc - sc.max()) / t) if t > 0 else sc.astype(float)
                w = w / w.sum()
                # candidates with negligible weight cost a route each and change nothing
                sel = w >= float(p["match_min_weight"])
                keep = [i for i, s_ in zip(keep, sel, strict=True) if s_]
                w = w[sel] / w[sel].sum()
                out = [(self.group_texts[i], float(wi)) for i, wi in zip(keep, w, strict=True)]
        self._match_cache[label] = (out, best)
        return out

    def match_confidence(self, best: float) -> float:
        """0 at ``match_threshold``, rising linearly to 1 at ``match_full_score``."""
        lo, hi = float(self.p["match_threshold"]), float(self.p["match_full_score"])
        if hi <= lo:
            return 1.0
        return float(min(max((best - lo) / (hi - lo), 0.0), 1.0))

    def target(self, text: str) -> Target:
        """The cached per-node arrays toward the places labelled `text` (normalized)."""
        hit = self._text_targets.get(text)
        if hit is not None and hit.places == tuple(self.labels.groups[text]):
            return hit
        places = tuple(self.labels.groups[text])
        route = self.router.route_to_places(places)
        key = route.sources
        hit = self._targets.get(key)
        if hit is not None:
            self._targets.move_to_end(key)
            self._text_targets[text] = hit
            return hit
        a = self.arrays
        ok = route.edge >= 0
        angle = np.zeros(a.n)
        angle[ok] = a.walk_angle[route.edge[ok]]
        at = np.zeros(a.n, dtype=bool)
        at[list(route.sources)] = True
        bins = self.bins
        base = np.floor(angle * (bins / TWO_PI)).astype(np.int64) % bins
        off = np.where(ok, 0, np.where(at, bins, 2 * bins))
        comb = (base + off).astype(np.int32)
        tgt = Target(places, angle, ok, at, route.dist, route.next_hop, route.edge, comb)
        self._targets[key] = tgt
        self._text_targets[text] = tgt
        if len(self._targets) > self.cache_size:
            old = self._targets.popitem(last=False)[1]
            self._text_targets = {t: v for t, v in self._text_targets.items() if v is not old}
        return tgt

    def _table(self, vec: np.ndarray) -> np.ndarray:
        key = tuple(np.round(vec[: len(PLANAR)], 6))
        hit = self._table_cache.get(key)
        if hit is not None:
            return hit
        bins = self.bins
        rel = (np.arange(bins) + 0.5) * (TWO_PI / bins)
        table = np.zeros(bins)
        sigma = float(self.p["sigma"])
        half = float(self.p["sector_halfwidth"])
        for k, name in enumerate(PLANAR):
            if vec[k] > 0:
                d = (rel - ANGLE[name] + math.pi) % TWO_PI - math.pi
                d = np.maximum(np.abs(d) - half, 0.0)
                table += vec[k] * np.exp(-((d / sigma) ** 2))
        conf = float(self.p["direction_confusion"])
        if conf > 0:  # the named direction is a neighbour of the true one: conf/2 each side
            s = bins // 8
            table = (1.0 - conf) * table + 0.5 * conf * (np.roll(table, s) + np.roll(table, -s))
        at_value = float(self.p["at_target"]) * float(vec[: len(PLANAR)].sum())
        table = np.concatenate([table, np.full(bins, at_value), np.zeros(bins)])
        self._table_cache[key] = table
        return table

    def prepare(self, cues: list[Cue]) -> PreparedSign:
        """Match the cues' labels and fetch (or compute) the routes of their candidates."""
        out = PreparedSign([])
        for cue in cues:
            matches = self.match(cue.label)
            if not matches:
                out.unmatched.append(cue.label)
                continue
            vec = distribution_vector(cue.directions)
            targets = [(self.target(text), w) for text, w in matches]
            planar = float(vec[: len(PLANAR)].sum())
            out.cues.append(PreparedCue(
                label=cue.label, vector=vec, table=self._table(vec), planar=planar,
                up=float(vec[_I_UP]), down=float(vec[_I_DOWN]), loc=float(vec[_I_LOC]),
                targets=targets, matches=[(t, w) for t, w in matches],
                confidence=self.match_confidence(self._match_cache[cue.label][1]),
            ))
        return out

    # ----- evaluation --------------------------------------------------------------------
    def heading_bins(self, heading: np.ndarray) -> np.ndarray:
        """Headings as int32 angle bins (shared by every cue of a sign)."""
        return np.floor(heading * (self.bins / TWO_PI)).astype(np.int32)

    def cue_likelihood(self, cue: PreparedCue, node: np.ndarray, heading: np.ndarray,
                       hb: np.ndarray | None = None) -> np.ndarray:
        """Σ_u p(u) L_u for every state (before the floor)."""
        bins = self.bins
        lo = np.int32(bins - 1)
        hi = np.int32(~(bins - 1))
        if hb is None:
            hb = self.heading_bins(heading)
        total = None
        for tgt, w in cue.targets:
            if cue.planar > 0:
                # bin of (edge angle - heading), plus the block for at-target / unreachable
                # (ndarray.take: a third of the cost of fancy indexing)
                c = tgt.comb.take(node)
                idx = c - hb
                idx &= lo
                c &= hi
                idx |= c
                like = cue.table.take(idx)
            else:
                like = np.zeros(node.shape[0])
            if cue.up > 0 or cue.down > 0:
                v = tgt.vertical(self._walk_dz, self._vertical_edge,
                                 float(self.p["vertical_reach"])).take(node)
                miss = float(self.p["vertical_miss"])
                like = like + cue.up * np.where(v > 0, 1.0, miss) + cue.down * np.where(v < 0, 1.0, miss)
            if cue.loc > 0:
                like = like + cue.loc * np.exp(-tgt.dist.take(node) / float(self.p["locational_scale"]))
            if total is None:
                total = like if w == 1.0 else like * w
            else:
                total += like * w
        return total if total is not None else np.zeros(node.shape[0])

    def _cue_factor(self, cue: PreparedCue, node: np.ndarray, heading: np.ndarray,
                    hb: np.ndarray) -> np.ndarray:
        """One cue's factor of the sign likelihood: clipped, confidence-weighted, floored."""
        floor = float(self.p["likelihood_floor"])
        lc = self.cue_likelihood(cue, node, heading, hb)
        np.minimum(lc, 1.0, out=lc)  # every term is >= 0
        if cue.confidence < 1.0:  # a doubtful match moves the cue toward "no information"
            lc *= cue.confidence
            lc += 1.0 - cue.confidence
        lc *= 1.0 - floor
        lc += floor
        return lc

    def _cached_factor(self, cue: PreparedCue, node: np.ndarray, heading: np.ndarray,
                       hb: np.ndarray) -> np.ndarray:
        """The log of `_cue_factor` over a fixed state table (`node` the same array object
        every call), cached per cue: a sign read again (the next video frame, the next pass)
        scores the states once. Entries are checked against the cue's current targets
        (weakly held)."""
        key = (cue.label, cue.vector.tobytes(), cue.confidence)
        ent = self._state_cache.get(key)
        if ent is not None:
            ref_node, refs, lc = ent
            if (ref_node() is node and len(refs) == len(cue.targets)
                    and all(r() is t and rw == w for (r, rw), (t, w) in zip(refs, cue.targets, strict=True))):
                self._state_cache.move_to_end(key)
                return lc
        lc = _log(self._cue_factor(cue, node, heading, hb))
        lc.flags.writeable = False
        try:
            ref_node = weakref.ref(node)
        except TypeError:
            return lc
        self._state_cache[key] = (ref_node, [(weakref.ref(t), w) for t, w in cue.targets], lc)
        limit = max(16, int(16e6 // (8 * max(node.shape[0], 1))))  # ~16 MB of tables
        while len(self._state_cache) > limit:
            self._state_cache.popitem(last=False)
        return lc

    @staticmethod
    def cue_count(sign: PreparedSign) -> float:
        """The sign's effective number of cues J: the sum of its cues' match confidences
        (at least 1), so that near-zero-confidence cues (which say almost nothing) count
        for almost nothing."""
        return max(1.0, float(sum(c.confidence for c in sign.cues)))

    def fit_power(self, sign: PreparedSign) -> float:
        """The power that brings a ratio of this sign's likelihoods to one cue's scale (1/J
        for ``combine="product"``; 1 for "geometric", whose likelihood is already rooted):
        fit thresholds then mean the same for any number of cues."""
        return 1.0 if self.p["combine"] == "geometric" else 1.0 / self.cue_count(sign)

    def log_likelihood(self, sign: PreparedSign, node: np.ndarray, heading: np.ndarray,
                       hb: np.ndarray | None = None, fixed_states: bool = False) -> np.ndarray:
        """The log of the sign's likelihood for every state: the sum of its cues' log
        factors (``combine="product"``; divided by J for "geometric"). Finite with a
        positive floor; -inf where a floor of 0 rules a state out. Never underflows,
        whatever the number of cues. Arguments as for `likelihood`."""
        n = node.shape[0]
        if sign.empty:
            return np.zeros(n)
        if hb is None:
            hb = self.heading_bins(heading)
        total: np.ndarray | None = None
        for cue in sign.cues:
            lc = (self._cached_factor(cue, node, heading, hb) if fixed_states
                  else _log(self._cue_factor(cue, node, heading, hb)))
            if total is None:
                total = lc.copy() if fixed_states else lc
            else:
                total += lc
        assert total is not None
        if self.p["combine"] == "geometric" and len(sign.cues) > 1:
            total *= 1.0 / self.cue_count(sign)
        return total

    def likelihood(self, sign: PreparedSign, node: np.ndarray, heading: np.ndarray,
                   hb: np.ndarray | None = None, fixed_states: bool = False) -> np.ndarray:
        """The sign's likelihood for every state (the exp of `log_likelihood`: in
        [floor^J or floor, ~1]; may underflow for signs of very many cues, where the
        filter works with `log_likelihood`); `hb`: the headings' bins when known
        (`heading_bins`). `fixed_states`: `node`, `heading` are a state table passed again
        as the same arrays (cue factors cached)."""
        return np.exp(self.log_likelihood(sign, node, heading, hb, fixed_states))


def _log(x: np.ndarray) -> np.ndarray:
    """In-place natural log (-inf at 0, without a warning)."""
    with np.errstate(divide="ignore"):
        return np.log(x, out=x)
