"""The sign-centric particle filter over (node, heading), optionally topometric (x, y, z).

Usage::

    pf = ParticleFilter(graph, params=cfg.section("filter"), motion=[model], seed=0)
    pf.init_global()
    info = pf.update_sign(cues)   # reweight, maybe resample; info.ignored / info.lost
    pf.move(event)                # an action or odometry event dict (docs/architecture.md §5)
    est = pf.estimate()

States: the traversable nodes × ``headings`` evenly spaced headings (278 × 16 = 4448 on
the campus graph). Particles may also stand on other walkable nodes (doors, stairs) that
motion takes them through.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.directions import wrap_angle, wrap_near
from signloc.localization.config import filter_params
from signloc.localization.estimate import Estimate, estimate
from signloc.localization.observation import SignObservation
from signloc.localization.resample import (
    NormalPool,
    contradicts,
    effective_sample_size,
    low_variance,
    moved_share,
    reciprocal_draw,
    reciprocal_share,
)
from signloc.localization.topometric import EdgeGeometry
from signloc.particles import Particles
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph
    from signloc.labels import LabelIndex


@dataclass
class SignUpdate:
    """What one sign did to the filter."""

    ignored: bool = False  # every cue matched nothing: the filter is unchanged
    unmatched: list[str] = field(default_factory=list)
    resampled: bool = False
    lost: bool = False  # the belief contradicted the sign; particles were re-spread
    ess: float = 0.0
    fit: float = 1.0  # how well the prior belief explains the sign vs. the best state (0..1)
    reciprocal: int = 0  # particles drawn from the best states and the sign-only posterior
    moved: float = 0.0  # posterior probability that the robot moved unreported (see `moved_share`)
    matches: list[dict[str, Any]] = field(default_factory=list)


class ParticleFilter:
    """Monte Carlo localization on a `NavGraph` with sign observations."""

    def __init__(self, graph: NavGraph, params: dict[str, Any] | None = None,
                 motion: Mapping[str, Any] | Iterable[Any] | None = None, seed: int | None = None,
                 rng: np.random.Generator | None = None, labels: LabelIndex | None = None) -> None:
        self.graph = graph
        self.arrays = graph.arrays()
        self.p = filter_params(params)
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.obs = SignObservation(graph, self.p, labels=labels)
        #: event type → the motion model that handles it (see `add_motion`)
        self.motion: dict[str, Any] = {}
        if isinstance(motion, Mapping):
            self.motion.update(motion)
        else:
            for model in motion or ():
                self.add_motion(model)
        h = int(self.p["headings"])
        if h < 1:
            raise ValueError("filter.headings must be >= 1")
        trav = np.nonzero(self.arrays.traversable)[0]
        if trav.size == 0:
            trav = np.nonzero(np.diff(self.arrays.walk_ptr) > 0)[0]
        if trav.size == 0:
            raise ValueError("the graph has no traversable nodes to localize on")
        self.state_nodes = trav.astype(np.int64)
        self.state_headings = np.arange(h) * (2 * math.pi / h) - math.pi
        self.n_states = trav.size * h
        self.particles: Particles | None = None
        self.lost = False
        self.converged = False  # the last estimate() was converged
        self.topometric = False
        self._geo: EdgeGeometry | None = None
        self._noise = NormalPool(self.rng)
        self._all_states: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ----- initialization ----------------------------------------------------------------
    def _state(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = self.state_headings.size
        return self.state_nodes[k // h], self.state_headings[k % h]

    def _set(self, node: np.ndarray, heading: np.ndarray, weight: np.ndarray | None = None) -> None:
        n = node.shape[0]
        w = np.full(n, 1.0 / n) if weight is None else weight / weight.sum()
        self.particles = Particles(node.astype(np.int64), wrap_angle(heading.astype(float)), w)
        if self.topometric:
            self._place_on_graph(self.particles)
        self.lost = False
        self.converged = False

    @property
    def geometry(self) -> EdgeGeometry:
        """Per-edge arrays for topometric particles (built on first use)."""
        if self._geo is None:
            self._geo = EdgeGeometry.for_graph(self.graph)
        return self._geo

    def _place_on_graph(self, p: Particles) -> None:
        """Give particles that only know their node an edge, a fraction and a position."""
        p.edge, p.frac = self.geometry.at_node(p.node)
        p.resid = np.zeros((len(p), 4))
        p.xyz = self.arrays.pos[p.node].copy()

    def init_global(self, n: int | None = None, topometric: bool | None = None) -> None:
        """Uniform over traversable nodes × headings: one particle per state when n is 0 or
        None and `particles` is 0, else n states drawn uniformly (random headings)."""
        if topometric is not None:
            self.topometric = topometric
        n = int(n if n is not None else self.p["particles"])
        if n <= 0:
            k = np.arange(self.n_states)
            node, heading = self._state(k)
        else:
            node = self.state_nodes[self.rng.integers(0, self.state_nodes.size, n)]
            heading = self.rng.uniform(-math.pi, math.pi, n)
        self._set(node, heading)

    def init_prior(self, *, floor: str | None = None, building: str | None = None,
                   node: Any = None, xy: tuple[float, float] | None = None, sigma: float = 5.0,
                   heading: float | None = None, heading_sigma: float = 0.3,
                   n: int | None = None) -> None:
        """Initialize from a prior: a floor name, a building (name or node id), and/or a
        known pose (a node id or x, y) with positional uncertainty `sigma` (m) and a heading
        with `heading_sigma` (rad). Raises ValueError when no state fits the prior."""
        a = self.arrays
        cand = self.state_nodes
        if floor is not None:
            cand = np.array([i for i in cand if self.graph.node(a.ids[i]).get("floor") == floor],
                            dtype=np.int64)
        if building is not None:
            names = {str(building)}
            if building in self.graph:
                names.add(str(self.graph.node(building).get("label")))
            cand = np.array([i for i in cand
                             if str(self.graph.node(a.ids[i]).get("building")) in names],
                            dtype=np.int64)
        weight = np.ones(cand.size)
        if node is not None or xy is not None:
            if node is not None:
                if node not in self.graph:
                    raise ValueError(f"prior node {node!r} is not in the graph")
                centre = a.pos[a.index[node], :2]
            else:
                centre = np.asarray(xy, dtype=float)
            d2 = ((a.pos[cand, :2] - centre) ** 2).sum(axis=1)
            weight = np.exp(-0.5 * d2 / max(sigma, 1e-6) ** 2)
            keep = weight > 1e-6
            cand, weight = cand[keep], weight[keep]
        if cand.size == 0:
            raise ValueError("no traversable node matches the prior")
        n = int(n if n is not None else self.p["particles"]) or cand.size * self.state_headings.size
        pick = cand[low_variance(weight / weight.sum(), n, self.rng)]
        if heading is None:
            hd = self.rng.uniform(-math.pi, math.pi, n)
        else:
            hd = heading + self.rng.normal(0.0, heading_sigma, n)
        self._set(pick, hd)

    # ----- observation -------------------------------------------------------------------
    def share_caches(self, other: ParticleFilter) -> None:
        """Use `other`'s sign observation model and candidate state table (their caches of
        matches, routes and per-cue likelihoods), e.g. for many filters on one graph. Both
        must have the same graph and parameters; the estimates do not change."""
        if other.graph is not self.graph or other.p != self.p:
            raise ValueError("share_caches needs a filter on the same graph with the same parameters")
        self.obs = other.obs
        if other.n_states <= int(other.p["reciprocal_candidates"]):
            other.candidate_states()  # the fixed state table (no random draw)
        self._all_states = other._all_states

    def _require(self) -> Particles:
        if self.particles is None:
            self.init_global()
        assert self.particles is not None
        return self.particles

    def candidate_states(self) -> tuple[np.ndarray, np.ndarray]:
        """The (node, heading) states scored for reciprocal sampling: all of them when there
        are at most ``reciprocal_candidates``, else that many drawn uniformly."""
        m = int(self.p["reciprocal_candidates"])
        if self.n_states <= m:
            if self._all_states is None:
                node, heading = self._state(np.arange(self.n_states))
                self._all_states = (node, heading, self.obs.heading_bins(heading))
            return self._all_states[0], self._all_states[1]
        node = self.state_nodes[self.rng.integers(0, self.state_nodes.size, m)]
        return node, self.rng.uniform(-math.pi, math.pi, m)

    def update_sign(self, cues: list[Cue]) -> SignUpdate:
        """Reweight by a sign's likelihood; resample (with reciprocal sampling) when needed.
        Lost when the sign contradicts a converged estimate (`contradicts`: its likelihood
        under the belief against the uniform prior and the best state); the Bayes share of
        an unreported move (`moved_share`, ``kidnap_prior``) is re-seeded from the
        sign-only posterior."""
        p = self._require()
        sign = self.obs.prepare(cues)
        info = SignUpdate(unmatched=list(sign.unmatched), matches=sign.report())
        if sign.empty:
            info.ignored = True
            info.ess = effective_sample_size(p.weight)
            return info
        ll = self.obs.log_likelihood(sign, p.node, p.heading)
        cnode, chead = self.candidate_states()
        states = self._all_states
        fixed = states is not None and cnode is states[0]
        chb = states[2] if states is not None and fixed else None
        cll = self.obs.log_likelihood(sign, cnode, chead, chb, fixed_states=fixed)
        lik, top = _relative(ll)
        clik, log_best = _relative(cll)
        # the belief's (B) and the uniform prior's (U) mean likelihood against the best
        # state's (M), in logs (a product of many cues underflows). The fit and the
        # contradiction rule see them rooted to one cue's scale (`fit_power`), so their
        # thresholds mean the same for any number of cues; the kidnap share (Bayes) sees
        # the whole sign's evidence B/U (rooting it measured worse on held-out kidnaps)
        power = self.obs.fit_power(sign)
        log_b = _log_mean(float(np.dot(p.weight, lik)), top - log_best)
        log_u = _log_mean(float(clik.mean()) if clik.size else 0.0, 0.0)
        belief, uniform = math.exp(log_b * power), math.exp(log_u * power)
        fit = min(belief, 1.0)
        # a sign that the last reported (converged) estimate explains worse than the best
        # state does, by more than it explains it better than the uniform prior does,
        # contradicts it: report lost rather than a confident pose
        contradicted = self.converged and (contradicts(belief, uniform, 1.0)
                                           or fit < float(self.p["contradiction_fit"]))
        moved = (moved_share(math.exp(min(log_b - log_u, 700.0)), 1.0, float(self.p["kidnap_prior"]))
                 if log_u > -math.inf else 0.0)
        w = p.weight * lik
        tot = float(w.sum())
        n = len(p)
        if not math.isfinite(tot) or tot <= 0:
            # Cannot happen with a positive floor; never leave an empty or NaN filter.
            w = np.full(n, 1.0 / n)
            fit = 0.0
        else:
            w /= tot
        p.weight = w
        info.fit = fit
        info.moved = moved
        info.ess = effective_sample_size(w)
        lost = fit < float(self.p["lost_fit"]) or contradicted or (self.converged and moved > 0.5)
        # the share of the posterior on "moved unreported" is drawn from the sign-only
        # posterior. Only from a converged belief: a spread one already holds the sign-only
        # posterior (from a uniform one it is the same), and mixing it in again adds only
        # sampling noise; below the standing reciprocal share it calls for no resampling
        inject = (self.converged and moved >= float(self.p["reciprocal_share"])
                  and round(moved * n) > 0)
        if (info.ess < float(self.p["resample_ess"]) * n or fit < float(self.p["resample_fit"])
                or lost or inject):
            share = reciprocal_share(fit, float(self.p["reciprocal_share"]),
                                     float(self.p["reciprocal_max_share"]), float(self.p["resample_fit"]))
            if lost:
                share = float(self.p["reciprocal_max_share"])
            m = int(round(share * n))
            # the Bayes mixture: a share `moved` of what the reciprocal draw leaves
            m_moved = int(round(moved * (n - m))) if inject else 0
            rec = reciprocal_draw(clik, m, float(self.p["reciprocal_relative"]), self.rng)
            if m_moved:
                rec = np.concatenate([rec, reciprocal_draw(clik, m_moved, 0.0, self.rng)])
            self._resample(rec, cnode, chead)
            info.resampled = True
            info.reciprocal = int(rec.size)
        info.lost = lost
        self.lost = lost
        return info

    def _resample(self, rec: np.ndarray, cnode: np.ndarray, chead: np.ndarray) -> None:
        """Low-variance resampling of the posterior plus the reciprocal draws `rec` (indices
        into the candidate states), with heading (and position) jitter."""
        p = self.particles
        assert p is not None
        n = len(p)
        keep = low_variance(p.weight, n - rec.size, self.rng)
        k = keep.size
        rnode = cnode.take(rec)
        # gathered straight into the new arrays (no concatenation of temporaries); the
        # indices are valid, and take(out=) without mode="clip" buffers its output
        node = np.empty(n, dtype=np.int64)
        p.node.take(keep, out=node[:k], mode="clip")
        node[k:] = rnode
        heading = np.empty(n)
        p.heading.take(keep, out=heading[:k], mode="clip")
        chead.take(rec, out=heading[k:], mode="clip")
        if rec.size and self.state_headings.size > 1:
            # spread reciprocal headings over their sector
            half = math.pi / self.state_headings.size
            heading[k:] += self.rng.uniform(-half, half, rec.size)
        jit = float(self.p["heading_jitter"])
        if jit > 0:
            heading += jit * self._noise.normal(n)
        if jit > 1.0 or self.state_headings.size < 4:  # may land more than 2π out
            heading[:] = wrap_angle(heading)
        else:
            wrap_near(heading)
        w = np.full(n, 1.0 / n)
        if p.edge is not None:
            edge, frac, resid = self._resample_topometric(p, keep, rnode)
            geo = self.geometry
            self.particles = Particles(geo.nearer_node(edge, frac), heading, w,
                                       geo.position(edge, frac), edge, frac, resid)
            return
        xyz = None
        if p.xyz is not None:
            xyz = np.concatenate([p.xyz[keep], self.arrays.pos[rnode]])
            xj = float(self.p["xyz_jitter"])
            if xj > 0:
                xyz[:, :2] += self.rng.normal(0.0, xj, (n, 2))
        self.particles = Particles(node, heading, w, xyz)

    def _resample_topometric(self, p: Particles, keep: np.ndarray,
                             new_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(edge, frac, resid) of the resampled particles: kept ones jittered by
        ``xyz_jitter`` metres along their edge, reciprocal ones at their node."""
        geo = self.geometry
        assert p.edge is not None and p.frac is not None
        e_new, f_new = geo.at_node(new_nodes)
        edge = np.concatenate([p.edge[keep], e_new])
        frac = np.concatenate([p.frac[keep], f_new])
        resid = np.zeros((edge.size, 4))
        if p.resid is not None:
            resid[:keep.size] = p.resid[keep]
        xj = float(self.p["xyz_jitter"])
        if xj > 0 and keep.size:
            step = self.rng.normal(0.0, xj, keep.size)
            frac[:keep.size] = geo.along(edge[:keep.size], frac[:keep.size], step)
        return edge, frac, resid

    # ----- motion ------------------------------------------------------------------------
    def add_motion(self, model: Any, types: Iterable[str] | None = None) -> None:
        """Dispatch events of `types` (default: the model's ``events``) to `model`."""
        for etype in (model.events if types is None else types):
            self.motion[etype] = model

    def move(self, event: dict[str, Any]) -> None:
        """Apply a motion event with the motion model registered for its type. A model
        whose ``topometric`` attribute is true walks particles along edges: particles that
        only know their node are placed on the graph first."""
        p = self._require()
        model = self.motion.get(event["type"])
        if model is None:
            raise ValueError(f"no motion model handles {event['type']!r} events")
        if getattr(model, "topometric", False) and p.edge is None:
            self._place_on_graph(p)
            self.topometric = True
        q = model.move(p, event, self.rng)
        if self.topometric and q.edge is None:  # a topological move: back onto the graph
            self._place_on_graph(q)
        w = np.asarray(q.weight, dtype=float)
        tot = float(w.sum())
        if not math.isfinite(tot) or tot <= 0:
            w = np.full(len(q), 1.0 / len(q))
        else:
            w = w / tot
        q.weight = w
        h = np.asarray(q.heading, dtype=float)
        if h.size and (h.min() < -math.pi or h.max() >= math.pi):
            h = wrap_angle(h)
        q.heading = h
        self.particles = q

    # ----- state (snapshots) -------------------------------------------------------------
    PARTICLE_ARRAYS = ("node", "heading", "weight", "xyz", "edge", "frac", "resid")

    def get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(meta, arrays) from which `set_state` continues exactly: the particles (every
        array they carry), the flags, the random generator and the jitter pool."""
        p = self._require()
        arrays = {k: getattr(p, k) for k in self.PARTICLE_ARRAYS if getattr(p, k) is not None}
        meta = {"lost": bool(self.lost), "converged": bool(self.converged),
                "topometric": bool(self.topometric), "rng": self.rng.bit_generator.state,
                "noise": self._noise.get_state()}
        return meta, arrays

    def set_state(self, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore `get_state` (older snapshots without edges, flags or pool also load)."""
        self.topometric = bool(meta.get("topometric", False))
        self.particles = Particles(arrays["node"], arrays["heading"], arrays["weight"],
                                   *(arrays.get(k) for k in self.PARTICLE_ARRAYS[3:]))
        if self.topometric and self.particles.edge is None:
            self._place_on_graph(self.particles)
        self.lost = bool(meta.get("lost", False))
        self.converged = bool(meta.get("converged", False))
        if meta.get("rng") is not None:
            self.rng.bit_generator.state = meta["rng"]
        self._noise.set_state(meta.get("noise") or {})

    # ----- estimate ----------------------------------------------------------------------
    def estimate(self) -> Estimate:
        """The current estimate; never converged right after a sign that made it lost."""
        est = estimate(self._require(), self.arrays, float(self.p["converged_mass"]))
        if self.lost:
            est.converged = False
        self.converged = est.converged
        return est


def _relative(loglik: np.ndarray) -> tuple[np.ndarray, float]:
    """Likelihoods relative to the largest (exp of `loglik` minus its max) and that max
    (-inf when every state is ruled out; then all zeros)."""
    top = float(loglik.max()) if loglik.size else -math.inf
    if not math.isfinite(top):
        return np.zeros(loglik.shape[0]), -math.inf
    return np.exp(loglik - top), top


def _log_mean(mean: float, log_offset: float) -> float:
    """log(mean · e^log_offset); -inf for a zero mean or a non-finite offset."""
    if not (mean > 0 and math.isfinite(mean)) or not math.isfinite(log_offset):
        return -math.inf
    return math.log(mean) + log_offset
