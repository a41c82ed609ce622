"""Graph-constrained topometric odometry: particles walk along the walkable graph.

A particle stands on a directed walkable edge at a fraction of its length
(`signloc.localization.topometric`). For an ``odometry`` event ``delta = [forward,
sideways, up, rotation]`` (robot frame at the start of the increment; the rotation applies
after the translation) every particle samples its own increment and then

1. **orients** itself: its travel direction (heading + the increment's direction in the
   robot frame) is compared with its edge. When it is more than ``switch_angle`` off, the
   particle may turn onto the reverse edge or, within ``branch_reach`` metres of a node,
   onto any edge leaving that node (so a turn at a junction is recognized whether the
   rotation came before, with or after the few centimetres that crossed the node);
2. **walks** the travelled distance along the graph: the distance along its edge is the
   translation projected on the edge, the rest is sideways drift; at each node it takes
   the out-edge nearest to its travel direction (within ``max_branch_turn``), or a vertical
   edge (stairs, lift, escalator) going the way of the ``up`` component while there is
   height left to climb. Vertical edges are climbed by height, planar ones by distance;
3. is **weighed** by how much of the motion the graph cannot explain: sideways drift and
   motion past a dead end (or a climb where there are no stairs), accumulated per edge in
   metres r, weight factor g(r) = exp(-(r/``graph_sigma``)²) down to ``offgraph_weight``
   and a log-linear tail from there (`_log_g`: one bad increment costs little, walking on
   into a wall keeps costing), applied as g(r_new)/g(r_old) so that the product does not
   depend on how the motion was split into increments;
4. **pulls its heading** toward the direction of its edge, by a share 1 − (1 −
   ``heading_snap``)^(distance/``snap_length``) when within ``snap_angle``. Off stairs or a
   lift the heading says little (switchback stairs, lifts with doors on two sides): a share
   ``vertical_heading_spread`` of the particles gets a uniform heading on arrival (for a
   sign read there), and the same share of those that walk off a vertical edge leaves by
   an exit drawn uniformly from the landing's planar edges, facing along it, so the walk
   rather than a guessed heading decides.

Noise: translation σ = hypot(``trans_noise``·d, ``min_trans_noise``·√d), up σ =
``trans_noise``·|up|, rotation σ = hypot(``rot_noise``·|r|, ``rot_per_m``·√d,
``min_rot_noise``·√|r|); the √ terms add up to the same variance however the motion is
split. Every step is vectorized over the particles; a walk loops over edges crossed (a
handful of rounds), never over particles.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from signloc_plugins.motion.branches import BranchTable

from signloc import hookimpl
from signloc.directions import wrap_angle, wrap_near
from signloc.graph.model import NavGraph
from signloc.localization.topometric import EdgeGeometry
from signloc.particles import Particles
from signloc.plugin_params import Field, PluginParams

log = logging.getLogger(__name__)

#: cos and sin of the particles' travel directions
Trig = tuple[np.ndarray, np.ndarray]

#: parameters of the former snap-to-nearest-edge model, accepted and ignored
LEGACY_KEYS = ("snap", "step", "z_scale", "grid_cell", "grid_max_cells")
_EPS = 1e-6


def _gain(log_ratio: np.ndarray) -> np.ndarray:
    """The weight factor g(r_new)/g(r_old) from its log, capped at e^300: leaving an edge after hundreds
    of metres of unexplained motion would otherwise overflow to inf, and inf times a weight
    that had underflowed to 0 is NaN (the cap is never reached by plausible motion)."""
    return np.exp(np.minimum(log_ratio, 300.0))


class OdometryParams(PluginParams):
    """The odometry model's parameters: their one definition, defaults and bounds."""

    trans_noise: float = Field(0.08, ge=0, le=10, description="translation σ per metre travelled (and of the up component)")
    rot_noise: float = Field(0.08, ge=0, le=10, description="rotation σ per radian turned")
    rot_per_m: float = Field(0.01, ge=0, le=10, description="rotation σ per √metre travelled (radians)")
    min_trans_noise: float = Field(0.02, ge=0, le=10, description="translation σ per √metre travelled")
    min_rot_noise: float = Field(0.01, ge=0, le=10, description="rotation σ per √radian turned")
    graph_sigma: float = Field(1.5, gt=0, le=1e4, description="metres of motion the graph cannot explain per e-fold of weight, "
                               "g(r) = exp(-(r/graph_sigma)²)")
    offgraph_weight: float = Field(0.05, gt=0, le=1, description="floor of that weight factor")
    heading_snap: float = Field(0.5, ge=0, le=1, description="share of the heading error pulled toward the edge "
                                "direction per snap_length metres")
    snap_angle: float = Field(0.6, ge=0, le=math.pi, description="radians within which the heading is pulled")
    snap_length: float = Field(2.0, gt=0, le=1e4, description="metres over which heading_snap applies")
    switch_angle: float = Field(0.6, ge=0, le=math.pi, description="radians off its edge at which a particle may "
                                "turn onto another edge")
    branch_reach: float = Field(3.0, ge=0, le=1e4, description="metres from a node within which any leaving "
                                "edge may be taken")
    max_branch_turn: float = Field(1.2, ge=0, le=math.pi, description="radians the out-edge taken at a node may be off the "
                                   "travel direction")
    vertical_min: float = Field(0.01, gt=0, le=100, description="metres of 'up' below which an increment is planar")
    vertical_heading_spread: float = Field(0.5, ge=0, le=1, description="share of particles given a uniform "
                                           "heading after a vertical move")
    max_edges: int = Field(64, ge=1, le=10**6, description="most edges a particle crosses in one increment")
    snap: Any = Field(None, description="ignored (a parameter of the former model)")
    step: Any = Field(None, description="ignored (a parameter of the former model)")
    z_scale: Any = Field(None, description="ignored (a parameter of the former model)")
    grid_cell: Any = Field(None, description="ignored (a parameter of the former model)")
    grid_max_cells: Any = Field(None, description="ignored (a parameter of the former model)")


class OdometryMotion:
    """Odometry increments walked along the walkable graph (see the module docstring)."""

    events: tuple[str, ...] = ("odometry",)
    #: particles walk along edges (edge, fraction): the filter places them on the graph
    topometric = True

    def __init__(self, graph: NavGraph, trans_noise: float = 0.08, rot_noise: float = 0.08,
                 rot_per_m: float = 0.01, min_trans_noise: float = 0.02,
                 min_rot_noise: float = 0.01, graph_sigma: float = 1.5,
                 offgraph_weight: float = 0.05, heading_snap: float = 0.5,
                 snap_angle: float = 0.6, snap_length: float = 2.0, switch_angle: float = 0.6,
                 branch_reach: float = 3.0, max_branch_turn: float = 1.2,
                 vertical_min: float = 0.01, vertical_heading_spread: float = 0.5,
                 max_edges: int = 64, snap: Any = None, step: Any = None, z_scale: Any = None,
                 grid_cell: Any = None, grid_max_cells: Any = None) -> None:
        # the bounds live in OdometryParams alone (the registry validates config tables with
        # it, strictly; direct construction is validated here by the same model, laxly:
        # numpy scalars and integral floats are fine from Python callers)
        given = locals()
        p = OdometryParams.model_validate({k: given[k] for k in OdometryParams.model_fields},
                                          strict=False)
        legacy = [k for k in LEGACY_KEYS if getattr(p, k) is not None]
        if legacy:
            log.info("odometry: ignoring parameters of the former model: %s", ", ".join(legacy))
        self.trans_noise = p.trans_noise
        self.rot_noise = p.rot_noise
        self.rot_per_m = p.rot_per_m
        self.min_trans_noise = p.min_trans_noise
        self.min_rot_noise = p.min_rot_noise
        self.graph_sigma = p.graph_sigma
        self.offgraph_weight = p.offgraph_weight
        self.heading_snap = p.heading_snap
        self.snap_angle = p.snap_angle
        self.snap_length = p.snap_length
        self.switch_angle = p.switch_angle
        self.branch_reach = p.branch_reach
        self.max_branch_turn = p.max_branch_turn
        self.vertical_min = p.vertical_min
        self.vertical_heading_spread = p.vertical_heading_spread
        self.max_edges = p.max_edges
        self._tail_c2 = math.log(1.0 / self.offgraph_weight)
        self.graph = graph
        self.geo = geo = EdgeGeometry.for_graph(graph)
        # per edge, with a sentinel at index -1 for "no edge": direction cosines and the
        # cost of walking it on the flat when its direction does not count
        m = geo.angle.size
        self._cos = np.append(np.cos(geo.angle), 0.0)
        self._sin = np.append(np.sin(geo.angle), 0.0)
        self._directed = np.append(geo.sets_heading, False)
        flat = np.where(geo.vertical, math.pi, self.max_branch_turn)  # lift / zero-length
        self._flat_cost = np.append(flat, np.inf)
        self._sentinel = m
        # `_misfits` on the flat: cos(edge - travel) below this is a misfit (directed edges:
        # cos(switch_angle); the others always or never, by their constant cost)
        self._misfit_cos = np.where(self._directed, math.cos(self.switch_angle),
                                    np.where(self._flat_cost > self.switch_angle, np.inf, -np.inf))
        # per edge, the candidates of a turn (`_orient`): the edge, its reverse and the
        # out-edges of its two end nodes (-1: none), with their cost terms, gathered by row
        k = geo.nbr.shape[1]
        self._cand = np.concatenate([np.arange(m)[:, None], geo.rev[:, None],
                                     geo.nbr[geo.src], geo.nbr[geo.dst]], axis=1)
        self._cand_cos = self._cos.take(self._cand)
        self._cand_sin = self._sin.take(self._cand)
        self._cand_directed = self._directed.take(self._cand)
        self._cand_flat = self._flat_cost.take(self._cand)
        self._k = k
        self._branches = BranchTable.build(geo, self._directed, self._flat_cost)

    # ----- costs -------------------------------------------------------------------------
    def _cost(self, e: np.ndarray, phi: np.ndarray, up: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """How badly edge(s) `e` explain travel direction `phi` and climb `up` (radians;
        inf for a missing edge). Broadcasts: e may be (M, K) with phi (M, 1)."""
        if not np.any(np.abs(up) >= self.vertical_min) and np.all(moving):
            return self._flat_walk_cost(e, phi)
        geo = self.geo
        ec = np.where(e >= 0, e, 0)
        climb = np.abs(up) >= self.vertical_min
        vert = geo.vertical.take(ec)
        raw = np.abs(wrap_angle(geo.angle.take(ec) - phi))
        ang = np.where(geo.sets_heading.take(ec), raw, self.max_branch_turn)  # zero-length: last resort
        planar = np.where(moving, ang, 0.0) + np.where(climb, 1.0, 0.0)
        good_way = np.sign(geo.dz.take(ec)) == np.sign(up)
        tie = np.where(moving, 0.1 * raw / math.pi, 0.0)  # two ways up: the one ahead
        vcost = np.where(climb, np.where(good_way, tie, math.pi), np.where(moving, math.pi, 0.0))
        return np.where(e >= 0, np.where(vert, vcost, planar), np.inf)

    def _flat_walk_cost(self, e: np.ndarray, phi: np.ndarray, trig: Trig | None = None) -> np.ndarray:
        """`_cost` for the common case, walking without climbing: the angle between travel
        and edge direction, a constant for edges whose direction does not count (`trig`:
        cos and sin of `phi`, when known)."""
        cphi, sphi = (np.cos(phi), np.sin(phi)) if trig is None else trig
        # e = -1 takes the sentinel at the end of each per-edge array
        c = self._cos.take(e)
        c *= cphi
        c += self._sin.take(e) * sphi
        np.clip(c, -1.0, 1.0, out=c)
        return np.where(self._directed.take(e), np.arccos(c), self._flat_cost.take(e))

    # ----- the model ---------------------------------------------------------------------
    def move(self, particles: Particles, event: dict[str, Any], rng: np.random.Generator) -> Particles:
        geo = self.geo
        n = len(particles)
        f, s, u, r = (float(v) for v in event["delta"])
        if particles.edge is None or particles.frac is None:
            edge, frac = geo.at_node(particles.node)
        else:
            edge, frac = particles.edge.astype(np.int64, copy=True), particles.frac.astype(float, copy=True)
        resid = (np.zeros((n, 4)) if particles.resid is None
                 else particles.resid.astype(float, copy=True))
        heading = particles.heading.astype(float, copy=True)
        d0 = math.hypot(f, s)
        sr = math.sqrt((self.rot_noise * r) ** 2 + self.rot_per_m ** 2 * d0
                       + self.min_rot_noise ** 2 * abs(r))
        # scale noise on the travelled distance plus a random walk (one normal of their
        # combined σ); the sideways part of the increment is the robot's own measurement
        # (its noise would be rate-dependent sideways drift). Only the noise terms that
        # are not zero are drawn.
        st = math.hypot(self.trans_noise * d0, self.min_trans_noise * math.sqrt(d0))
        zt, zu, zr = self._noise(rng, n, (st, self.trans_noise * abs(u), sr))
        if zt is None:
            dist = np.full(n, d0)
        else:
            dist = zt * st
            dist += d0
            np.maximum(dist, 0.0, out=dist)
        un = u + self.trans_noise * abs(u) * zu if zu is not None else np.full(n, u)
        moving = dist > _EPS
        if self.vertical_heading_spread > 0 and abs(u) < self.vertical_min and d0 > _EPS:
            self._depart_vertical(edge, frac, heading, resid, moving, math.atan2(s, f), rng)
        phi = heading + math.atan2(s, f)
        # walking on the flat (the common case): the travel direction's cos and sin, once
        flat = not np.any(np.abs(un) >= self.vertical_min) and bool(moving.all())
        trig = (np.cos(phi), np.sin(phi)) if flat else None
        fac = np.ones(n)
        lg_old = self._log_g(resid)

        edge, frac, flipped, reset = self._orient(edge, frac, phi, un, moving, resid, fac, trig)
        if reset.size:
            fac[reset] *= _gain(self._log_g(resid[reset]) - lg_old[reset])
            lg_old[reset] = 0.0
            resid[reset] = 0.0
        resid[flipped, 0] *= -1.0
        # along / across the (possibly new) edge; vertical edges take the planar part as is
        off = wrap_near(phi - geo.angle.take(edge))
        vert0 = geo.vertical.take(edge) | ~geo.sets_heading.take(edge)
        along = np.where(vert0, dist, dist * np.cos(off))
        resid[:, 0] += np.where(vert0 | ~moving, 0.0, self._drift(off, dist))
        # walking backwards along an edge that `_orient` kept (no better edge was in
        # reach) goes nowhere on the graph: unexplained motion like a dead end's
        resid[:, 1] -= np.minimum(along, 0.0)
        resid[:, 2] += dist
        walked, spread = self._walk(edge, frac, np.maximum(along, 0.0), un.copy(), phi,
                                    moving, resid, fac, lg_old, trig)
        fac *= _gain(self._log_g(resid) - lg_old)
        heading = self._snap(heading, phi, edge, walked)
        if spread.any() and self.vertical_heading_spread > 0:
            pick = spread & (rng.random(n) < self.vertical_heading_spread)
            heading[pick] = rng.uniform(-math.pi, math.pi, int(pick.sum()))
        rn = r + sr * zr if zr is not None else np.full(n, r)
        heading += rn
        if abs(r) + 6.0 * sr < 2.0 * math.pi:
            wrap_near(heading)  # heading + rn is within 3π of 0
        if heading.min() < -math.pi or heading.max() >= math.pi:
            heading = wrap_angle(heading)
        resid[:, 3] = np.where(moving, rn, resid[:, 3] + rn)
        if abs(r) > 0:
            self._turn_at_node(edge, frac, resid, fac)
        node = geo.nearer_node(edge, frac)
        xyz = geo.position(edge, frac)
        weight = particles.weight * fac
        return Particles(node.astype(np.int64), heading, weight, xyz, edge, frac, resid)

    def _depart_vertical(self, edge: np.ndarray, frac: np.ndarray, heading: np.ndarray,
                         resid: np.ndarray, moving: np.ndarray, travel: float,
                         rng: np.random.Generator) -> None:
        """Walking off stairs or a lift: the robot's heading there says little (switchback
        stairs, lift doors on two sides), so a share ``vertical_heading_spread`` of the
        particles on a vertical edge leaves by an exit drawn uniformly from the planar
        edges at its end, facing along it (in place). The other particles trust their
        heading and choose the exit by it (`_orient`)."""
        geo = self.geo
        idx = np.nonzero(geo.vertical.take(edge) & moving)[0]
        if idx.size == 0:
            return
        idx = idx[rng.random(idx.size) < self.vertical_heading_spread]
        if idx.size == 0:
            return
        e, fr = edge[idx], frac[idx]
        at = np.where(fr >= 0.5, geo.dst.take(e), geo.src.take(e))
        cand = np.take(geo.nbr, at, axis=0)
        ok = (cand >= 0) & self._directed.take(cand)
        key = np.where(ok, rng.random(cand.shape), -1.0)
        j = np.argmax(key, axis=1)
        rows = np.arange(idx.size)
        has = ok[rows, j]
        i, new = idx[has], cand[rows, j][has]
        edge[i] = new
        frac[i] = 0.0
        resid[i] = 0.0
        heading[i] = geo.angle.take(new) - travel

    @staticmethod
    def _noise(rng: np.random.Generator, n: int, sds: tuple[float, ...]) -> list[np.ndarray | None]:
        """Standard normal rows for the noise terms whose σ is not zero (None for the rest)."""
        need = [sd > 0 for sd in sds]
        z = iter(rng.standard_normal((sum(need), n)))
        return [next(z) if k else None for k in need]

    def _drift(self, off: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Sideways drift over `dist` metres walked with heading error `off` that the heading
        pull shrinks by (1 − heading_snap) every snap_length metres: the integral, so that
        it is the same however the walk is split."""
        q = 1.0 - self.heading_snap
        pulled = np.abs(off) < self.snap_angle
        if 0.0 < q < 1.0:
            lam = self.snap_length / math.log(1.0 / q)
            eff = np.expm1(dist * (-1.0 / lam))  # q^(dist/snap_length) - 1
            eff *= -lam
        elif q <= 0.0:
            eff = np.zeros_like(dist)
        else:
            eff = dist
        return np.sin(off) * np.where(pulled, eff, dist)

    def _log_g(self, resid: np.ndarray) -> np.ndarray:
        """Log weight of r metres of unexplained motion: exp(-(r/σ)²) down to
        ``offgraph_weight``, from there on exp(-(2·c·r - c²)/σ²) (the Gaussian's tangent
        in log space, c where the two meet): heavy-tailed, so that one bad increment does
        not kill a hypothesis, but never flat, so that walking on into a wall keeps
        costing (as every stuck action does in the topological model)."""
        r2 = resid[..., 0] * resid[..., 0]
        r2 += resid[..., 1] * resid[..., 1]
        r2 *= 1.0 / self.graph_sigma ** 2
        c2 = self._tail_c2
        tail = r2 > c2
        if tail.any():
            r2[tail] = 2.0 * np.sqrt(c2 * r2[tail]) - c2
        return np.negative(r2, out=r2)

    def _orient(self, edge: np.ndarray, frac: np.ndarray, phi: np.ndarray, up: np.ndarray,
                moving: np.ndarray, resid: np.ndarray, fac: np.ndarray, trig: Trig | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Turn particles whose edge does not fit the travel direction onto the reverse edge
        or onto an edge leaving one of its end nodes. A turn happens at a node: the node may
        be as far as the distance walked since the last turn is uncertain (``branch_reach``
        + 3 σ, σ = ``trans_noise`` × distance), and the particle pays exp(-(d/σ')²/2) for a
        node d metres away (into `fac`, in place). Returns (edge, frac, indices of the
        particles that turned onto the reverse edge, indices of those that switched to
        another edge; `edge` and `frac` are changed in place)."""
        geo = self.geo
        idx, cur_idx = self._misfits(edge, phi, up, moving, trig)
        if idx.size == 0:
            none = np.zeros(0, dtype=np.int64)
            return edge, frac, none, none
        e, fr, ph, uu, mv = edge[idx], frac[idx], phi[idx][:, None], up[idx][:, None], moving[idx][:, None]
        sig = self.branch_reach + self.trans_noise * resid[idx, 2]
        reach = self.branch_reach + 3.0 * self.trans_noise * resid[idx, 2]
        plen = geo.reach_len.take(e)
        d_src, d_dst = fr * plen, (1.0 - fr) * plen
        k = self._k
        far_src, far_dst = ~(d_src <= reach), ~(d_dst <= reach)
        flat = trig is not None or (not np.any(np.abs(uu) >= self.vertical_min) and np.all(mv))
        if flat and self._branches is not None:
            best, j = self._orient_table(e, ph[:, 0], cur_idx, d_src / sig, d_dst / sig,
                                         far_src, far_dst)
            return self._turned(edge, frac, idx, best, j, fr, d_src, d_dst, sig, fac)
        cand = np.take(self._cand, e, axis=0)
        if flat:
            # `_flat_walk_cost` from the per-edge candidate tables (row gathers)
            c = np.take(self._cand_cos, e, axis=0)
            c *= np.cos(ph)
            c += np.take(self._cand_sin, e, axis=0) * np.sin(ph)
            np.clip(c, -1.0, 1.0, out=c)
            cost = np.where(np.take(self._cand_directed, e, axis=0), np.arccos(c),
                            np.take(self._cand_flat, e, axis=0))
            cost[:, 2:2 + k][far_src] = np.inf
            cost[:, 2 + k:][far_dst] = np.inf
        else:
            cand[:, 2:2 + k][far_src] = -1
            cand[:, 2 + k:][far_dst] = -1
            cost = self._cost(cand, ph, uu, mv)
        # the distance to the node where a branch is taken (0 for the edge and its reverse)
        pen_src = 0.1 * (d_src / sig) ** 2
        pen_dst = 0.1 * (d_dst / sig) ** 2
        cost[:, 2:2 + k] += pen_src[:, None]
        cost[:, 2 + k:] += pen_dst[:, None]
        j = np.argmin(cost, axis=1)
        best = cand[np.arange(idx.size), j]
        # candidate columns: 0 the edge, 1 its reverse, then k at the source, k at the end
        j = np.where(j < 2, j, np.where(j < 2 + k, 2, 3))
        return self._turned(edge, frac, idx, best, j, fr, d_src, d_dst, sig, fac)

    def _misfits(self, edge: np.ndarray, phi: np.ndarray, up: np.ndarray,
                 moving: np.ndarray, trig: Trig | None) -> tuple[np.ndarray, np.ndarray]:
        """The particles whose edge is more than ``switch_angle`` off their travel
        direction, and that cost (on the flat from the cosine, arccos only for them;
        `trig`: cos and sin of `phi` when every particle walks on the flat, else None)."""
        if trig is None:
            cur = self._cost(edge, phi, up, moving)
            idx = np.nonzero(cur > self.switch_angle)[0]
            return idx, cur[idx]
        cphi, sphi = trig
        c = self._cos.take(edge)
        c *= cphi
        c += self._sin.take(edge) * sphi
        idx = np.nonzero(c < self._misfit_cos.take(edge))[0]
        e = edge.take(idx)
        ci = np.clip(c.take(idx), -1.0, 1.0)
        return idx, np.where(self._directed.take(e), np.arccos(ci), self._flat_cost.take(e))

    def _orient_table(self, e: np.ndarray, phi: np.ndarray, cur: np.ndarray,
                      q_src: np.ndarray, q_dst: np.ndarray, far_src: np.ndarray,
                      far_dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_orient`'s choice on the flat from the branch table: the edge (cost `cur`), its
        reverse, the best out-edge of its source and of its end node (with the distance
        penalty 0.1·q² of reaching them; `q_src` and `q_dst` are overwritten). Returns
        (edge, which: 0..3)."""
        geo, tab = self.geo, self._branches
        assert tab is not None
        rev = geo.rev.take(e)
        b = tab.bin(phi)
        ks = geo.src.take(e) * tab.BINS + b
        kd = geo.dst.take(e) * tab.BINS + b
        # the reverse of a directed edge points the other way: its angle to the travel
        # direction is π minus the edge's (one-way edges: the sentinel's inf)
        c_rev = np.where(self._directed.take(e) & (rev >= 0), math.pi - cur,
                         self._flat_cost.take(rev))
        q_src *= q_src
        q_src *= 0.1
        q_src += tab.c1.take(ks)
        q_src[far_src] = np.inf
        q_dst *= q_dst
        q_dst *= 0.1
        q_dst += tab.c1.take(kd)
        q_dst[far_dst] = np.inf
        # the first cheapest of the four (argmin over rows of 4 is a loop per row)
        j = np.zeros(e.size, dtype=np.int64)
        low = cur
        for col, c in ((1, c_rev), (2, q_src), (3, q_dst)):
            better = c < low
            low = np.where(better, c, low)
            j[better] = col
        best = e.copy()
        i = np.flatnonzero(j == 1)
        best[i] = rev.take(i)
        i = np.flatnonzero(j == 2)
        best[i] = tab.e1.take(ks.take(i))
        i = np.flatnonzero(j == 3)
        best[i] = tab.e1.take(kd.take(i))
        return best, j

    @staticmethod
    def _turned(edge: np.ndarray, frac: np.ndarray, idx: np.ndarray, best: np.ndarray,
                j: np.ndarray, fr: np.ndarray, d_src: np.ndarray, d_dst: np.ndarray,
                sig: np.ndarray, fac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply `_orient`'s choice `j` (0 stay, 1 reverse, 2 a branch at the source, 3 at
        the end node) to the particles `idx` (in place; the cost of reaching the node into
        `fac`)."""
        edge[idx] = best
        frac[idx] = np.where(j == 0, fr, np.where(j == 1, 1.0 - fr, 0.0))
        sw = j >= 2
        dist = np.where(j == 2, d_src, d_dst)[sw]
        switched = idx[sw]
        fac[switched] *= np.exp(-0.5 * (dist / sig[sw]) ** 2)
        return edge, frac, idx[j == 1], switched

    def _turn_at_node(self, edge: np.ndarray, frac: np.ndarray, resid: np.ndarray,
                      fac: np.ndarray) -> None:
        """A robot that turns by more than ``switch_angle`` since it last moved is at a node
        (a junction, a sign's decision point): particles within reach of an end of their
        edge move to it, paying for the distance as in `_orient`; in place."""
        geo = self.geo
        idx = np.nonzero(np.abs(resid[:, 3]) >= self.switch_angle)[0]
        if idx.size == 0:
            return
        e, fr = edge[idx], frac[idx]
        d = np.minimum(fr, 1.0 - fr) * geo.reach_len.take(e)
        sig = self.branch_reach + self.trans_noise * resid[idx, 2]
        ok = (d > 0) & (d <= self.branch_reach + 3.0 * self.trans_noise * resid[idx, 2])
        i = idx[ok]
        frac[i] = np.round(fr[ok])
        fac[i] *= np.exp(-0.5 * (d[ok] / sig[ok]) ** 2)
        resid[i, 2] = 0.0

    def _walk(self, edge: np.ndarray, frac: np.ndarray, dist: np.ndarray, up: np.ndarray,
              phi: np.ndarray, moving: np.ndarray, resid: np.ndarray, fac: np.ndarray,
              lg_old: np.ndarray, trig: Trig | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Walk `dist` metres (and climb `up`) along the graph, in place on edge/frac/resid
        (`trig`: cos and sin of `phi`, when every particle walks on the flat).
        Returns (planar metres walked, bool: crossed a vertical edge)."""
        geo = self.geo
        n = edge.shape[0]
        walked = np.zeros(n)
        spread = np.zeros(n, dtype=bool)
        climb = np.abs(up) >= self.vertical_min
        active = (dist > _EPS) | climb
        if not climb.any():
            # most walks on the flat end on the edge they start on: advance those at once
            # (masked ufuncs: no gather and scatter of most particles)
            plen = geo.planar.take(edge)
            inside = active & (dist < (1.0 - frac) * plen) & ~geo.vertical.take(edge)
            with np.errstate(divide="ignore", invalid="ignore"):
                np.add(frac, dist / plen, out=frac, where=inside)
            np.copyto(walked, dist, where=inside)
            active &= ~inside
        act = np.nonzero(active)[0]
        for _ in range(self.max_edges):
            if act.size == 0:
                break
            e, fr, P, U = edge[act], frac[act], dist[act], up[act]
            vert = geo.vertical.take(e)
            plen = geo.planar.take(e)
            climbing = bool(np.any(np.abs(U) >= self.vertical_min))
            with np.errstate(divide="ignore", invalid="ignore"):
                need = np.where(plen > _EPS, P / plen, np.inf)  # zero-length: crossed at once
                if climbing:
                    dz = geo.dz.take(e)
                    need_v = np.where(np.sign(dz) == np.sign(U), np.abs(U) / np.abs(dz), 0.0)
                    need = np.where(vert, need_v, need)
                else:  # walking on the flat does not climb stairs
                    need[vert] = 0.0
            dfr = np.minimum(need, 1.0 - fr)
            fr = fr + dfr
            P = np.maximum(P - plen * dfr, 0.0)
            walked[act] += plen * dfr
            frac[act] = fr
            if climbing:
                U = U - dz * dfr
                left = (P > _EPS) | (np.abs(U) >= self.vertical_min)
            else:
                left = P > _EPS
            at_end = fr >= 1.0 - 1e-9
            spread[act[at_end & vert & (dfr > 0)]] = True
            # motion left mid-edge cannot be explained (walking flat on stairs, climbing on a corridor)
            stuck = left & ~at_end
            go = left & at_end
            nxt = np.full(act.size, -1, dtype=np.int64)
            if go.any():
                gi = np.nonzero(go)[0]
                ag = act[gi]
                best, c = self._next_edge(e[gi], phi[ag], U[gi], P[gi] > _EPS, climbing,
                                          None if trig is None else (trig[0][ag], trig[1][ag]))
                ok = c <= self.max_branch_turn
                nxt[gi[ok]] = best[ok]
                stuck[gi[~ok]] = True
            si = act[stuck]
            resid[si, 1] += P[stuck] + np.abs(U[stuck])
            moved = nxt >= 0
            mi = act[moved]
            if mi.size:
                fac[mi] *= _gain(self._log_g(resid[mi]) - lg_old[mi])
                lg_old[mi] = 0.0
                resid[mi, :2] = 0.0  # the distance since the last turn (index 2) goes on
                edge[mi] = nxt[moved]
                frac[mi] = 0.0
            dist[act] = np.where(moved, P, 0.0)
            up[act] = np.where(moved, U, 0.0)
            act = mi
        if act.size:  # more edges than max_edges in one increment: the rest is unexplained
            resid[act, 1] += dist[act] + np.abs(up[act])
        return walked, spread

    def _next_edge(self, e: np.ndarray, phi: np.ndarray, up: np.ndarray, moving: np.ndarray,
                   climbing: bool, trig: Trig | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The out-edge of each edge's end node that best continues a walk in direction
        `phi` (climbing `up`), never the way back, and its cost."""
        geo = self.geo
        rev = geo.rev.take(e)
        tab = self._branches
        if tab is not None and not climbing and moving.all():
            k = tab.key(geo.dst.take(e), phi)
            e1 = tab.e1.take(k)
            best = np.where(e1 == rev, tab.e2.take(k), e1)
            return best, self._flat_walk_cost(best, phi, trig)
        cand = np.take(geo.nbr, geo.dst.take(e), axis=0)
        cand = np.where(cand == rev[:, None], -1, cand)  # no U-turn mid-walk
        cost = self._cost(cand, phi[:, None], up[:, None], moving[:, None])
        j = np.argmin(cost, axis=1)
        rows = np.arange(e.size)
        return cand[rows, j], cost[rows, j]

    def _snap(self, heading: np.ndarray, phi: np.ndarray, edge: np.ndarray,
              walked: np.ndarray) -> np.ndarray:
        """Pull the heading toward the direction of the edge walked along."""
        if self.heading_snap <= 0:
            return heading
        geo = self.geo
        err = wrap_near(geo.angle.take(edge) - phi)  # phi is within 2π of 0
        if self.heading_snap >= 1.0:
            share = (walked > 0).astype(float)
        else:  # 1 - (1 - heading_snap)^(walked / snap_length)
            share = -np.expm1(walked * (math.log1p(-self.heading_snap) / self.snap_length))
        pull = geo.sets_heading.take(edge) & (np.abs(err) < self.snap_angle) & (walked > 0)
        return heading + np.where(pull, share * err, 0.0)


@hookimpl
def register_motion_models(register):
    register("odometry", OdometryMotion, params=OdometryParams)
