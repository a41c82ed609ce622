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
   metres r, weight factor g(r) = max(exp(-(r/``graph_sigma``)²), ``offgraph_weight``),
   applied as g(r_new)/g(r_old) so that the product does not depend on how the motion was
   split into increments;
4. **pulls its heading** toward the direction of its edge, by a share 1 − (1 −
   ``heading_snap``)^(distance/``snap_length``) when within ``snap_angle``; after a vertical
   edge a share ``vertical_heading_spread`` of the particles gets a uniform heading
   (switchback stairs, lifts with doors on two sides), so the next moves and signs decide.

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

from signloc import hookimpl
from signloc.directions import wrap_angle
from signloc.graph.model import NavGraph
from signloc.localization.topometric import EdgeGeometry
from signloc.particles import Particles
from signloc.plugin_params import Field, PluginParams

log = logging.getLogger(__name__)

#: parameters of the former snap-to-nearest-edge model, accepted and ignored
LEGACY_KEYS = ("snap", "step", "z_scale", "grid_cell", "grid_max_cells")
_EPS = 1e-6


def _check(name: str, value: float, lo: float, hi: float = math.inf, lo_open: bool = False) -> float:
    v = float(value)
    if not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
        raise ValueError(f"motion_model.{name} must be in {'(' if lo_open else '['}{lo:g}, "
                         f"{hi:g}], got {value!r}")
    return v


class OdometryMotion:
    """Odometry increments walked along the walkable graph (see the module docstring)."""

    events = ("odometry",)

    def __init__(self, graph: NavGraph, trans_noise: float = 0.08, rot_noise: float = 0.08,
                 rot_per_m: float = 0.01, min_trans_noise: float = 0.02,
                 min_rot_noise: float = 0.01, graph_sigma: float = 1.5,
                 offgraph_weight: float = 0.05, heading_snap: float = 0.5,
                 snap_angle: float = 0.6, snap_length: float = 2.0, switch_angle: float = 0.6,
                 branch_reach: float = 3.0, max_branch_turn: float = 1.2,
                 vertical_min: float = 0.01, vertical_heading_spread: float = 0.5,
                 max_edges: int = 64, snap: Any = None, step: Any = None, z_scale: Any = None,
                 grid_cell: Any = None, grid_max_cells: Any = None) -> None:
        given = dict(snap=snap, step=step, z_scale=z_scale, grid_cell=grid_cell,
                     grid_max_cells=grid_max_cells)
        legacy = [k for k in LEGACY_KEYS if given[k] is not None]
        if legacy:
            log.info("odometry: ignoring parameters of the former model: %s", ", ".join(legacy))
        self.trans_noise = _check("trans_noise", trans_noise, 0, 10)
        self.rot_noise = _check("rot_noise", rot_noise, 0, 10)
        self.rot_per_m = _check("rot_per_m", rot_per_m, 0, 10)
        self.min_trans_noise = _check("min_trans_noise", min_trans_noise, 0, 10)
        self.min_rot_noise = _check("min_rot_noise", min_rot_noise, 0, 10)
        self.graph_sigma = _check("graph_sigma", graph_sigma, 0, 1e4, lo_open=True)
        self.offgraph_weight = _check("offgraph_weight", offgraph_weight, 0, 1, lo_open=True)
        self.heading_snap = _check("heading_snap", heading_snap, 0, 1)
        self.snap_angle = _check("snap_angle", snap_angle, 0, math.pi)
        self.snap_length = _check("snap_length", snap_length, 0, 1e4, lo_open=True)
        self.switch_angle = _check("switch_angle", switch_angle, 0, math.pi)
        self.branch_reach = _check("branch_reach", branch_reach, 0, 1e4)
        self.max_branch_turn = _check("max_branch_turn", max_branch_turn, 0, math.pi)
        self.vertical_min = _check("vertical_min", vertical_min, 0, 100, lo_open=True)
        self.vertical_heading_spread = _check("vertical_heading_spread", vertical_heading_spread, 0, 1)
        self.max_edges = int(_check("max_edges", max_edges, 1, 1e6))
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

    def _flat_walk_cost(self, e: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """`_cost` for the common case, walking without climbing: the angle between travel
        and edge direction, a constant for edges whose direction does not count."""
        # e = -1 takes the sentinel at the end of each per-edge array
        c = self._cos.take(e)
        c *= np.cos(phi)
        c += self._sin.take(e) * np.sin(phi)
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
        z = rng.standard_normal((4, n))
        # scale noise on the travelled distance plus a random walk; the sideways part of
        # the increment is the robot's own measurement (its noise would be rate-dependent
        # sideways drift)
        scale = 1.0 + self.trans_noise * z[0]
        dist = np.maximum(d0 * scale + self.min_trans_noise * math.sqrt(d0) * z[1], 0.0)
        un = u + self.trans_noise * abs(u) * z[2]
        sr = math.sqrt((self.rot_noise * r) ** 2 + self.rot_per_m ** 2 * d0
                       + self.min_rot_noise ** 2 * abs(r))
        phi = heading + math.atan2(s, f)
        moving = dist > _EPS
        fac = np.ones(n)
        g_old = self._g(resid)

        edge, frac, flipped, switched, snap_w = self._orient(edge, frac, phi, un, moving, resid)
        fac *= snap_w
        reset = switched
        fac[reset] *= self._g(resid[reset]) / g_old[reset]
        g_old[reset] = 1.0
        resid[reset] = 0.0
        resid[flipped, 0] *= -1.0
        # along / across the (possibly new) edge; vertical edges take the planar part as is
        off = wrap_angle(phi - geo.angle.take(edge))
        vert0 = geo.vertical.take(edge) | ~geo.sets_heading.take(edge)
        along = np.where(vert0, dist, dist * np.cos(off))
        resid[:, 0] += np.where(vert0 | ~moving, 0.0, self._drift(off, dist))
        resid[:, 2] += dist
        walked, spread = self._walk(edge, frac, np.maximum(along, 0.0), un.copy(), phi,
                                    moving, resid, fac, g_old)
        fac *= self._g(resid) / g_old
        heading = self._snap(heading, phi, edge, walked)
        if spread.any() and self.vertical_heading_spread > 0:
            pick = spread & (rng.random(n) < self.vertical_heading_spread)
            heading[pick] = rng.uniform(-math.pi, math.pi, int(pick.sum()))
        rn = r + sr * z[3]
        heading = wrap_angle(heading + rn)
        resid[:, 3] = np.where(moving, rn, resid[:, 3] + rn)
        if abs(r) > 0:
            self._turn_at_node(edge, frac, resid, fac)
        node = geo.nearer_node(edge, frac)
        xyz = geo.position(edge, frac)
        weight = particles.weight * fac
        return Particles(node.astype(np.int64), heading, weight, xyz, edge, frac, resid)

    def _drift(self, off: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Sideways drift over `dist` metres walked with heading error `off` that the heading
        pull shrinks by (1 − heading_snap) every snap_length metres: the integral, so that
        it is the same however the walk is split."""
        q = 1.0 - self.heading_snap
        pulled = np.abs(off) < self.snap_angle
        if 0.0 < q < 1.0:
            lam = self.snap_length / math.log(1.0 / q)
            eff = lam * (1.0 - q ** (dist / self.snap_length))
        elif q <= 0.0:
            eff = np.zeros_like(dist)
        else:
            eff = dist
        return np.sin(off) * np.where(pulled, eff, dist)

    def _g(self, resid: np.ndarray) -> np.ndarray:
        r2 = resid[..., 0] * resid[..., 0]
        r2 += resid[..., 1] * resid[..., 1]
        r2 *= -1.0 / self.graph_sigma ** 2
        return np.maximum(np.exp(r2), self.offgraph_weight)

    def _orient(self, edge: np.ndarray, frac: np.ndarray, phi: np.ndarray, up: np.ndarray,
                moving: np.ndarray, resid: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Turn particles whose edge does not fit the travel direction onto the reverse edge
        or onto an edge leaving one of its end nodes. A turn happens at a node: the node may
        be as far as the distance walked since the last turn is uncertain (``branch_reach``
        + 3 σ, σ = ``trans_noise`` × distance), and the particle pays exp(-(d/σ')²/2) for a
        node d metres away. Returns (edge, frac, flipped, switched, weight factor)."""
        geo = self.geo
        n = edge.shape[0]
        flipped = np.zeros(n, dtype=bool)
        switched = np.zeros(n, dtype=bool)
        wfac = np.ones(n)
        cur = self._cost(edge, phi, up, moving)
        idx = np.nonzero(cur > self.switch_angle)[0]
        if idx.size == 0:
            return edge, frac, flipped, switched, wfac
        e, fr, ph, uu, mv = edge[idx], frac[idx], phi[idx][:, None], up[idx][:, None], moving[idx][:, None]
        sig = self.branch_reach + self.trans_noise * resid[idx, 2]
        reach = self.branch_reach + 3.0 * self.trans_noise * resid[idx, 2]
        plen = geo.reach_len.take(e)
        d_src, d_dst = fr * plen, (1.0 - fr) * plen
        k = self._k
        cand = np.take(self._cand, e, axis=0)
        far_src, far_dst = ~(d_src <= reach), ~(d_dst <= reach)
        if not np.any(np.abs(uu) >= self.vertical_min) and np.all(mv):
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
        rows = np.arange(idx.size)
        best = cand[rows, j]
        edge = edge.copy()
        frac = frac.copy()
        edge[idx] = best
        frac[idx] = np.where(j == 0, fr, np.where(j == 1, 1.0 - fr, 0.0))
        dist = np.where(j < 2, 0.0, np.where(j < 2 + k, d_src, d_dst))
        flipped[idx] = j == 1
        switched[idx] = j >= 2
        wfac[idx] = np.exp(-0.5 * (dist / sig) ** 2)
        return edge, frac, flipped, switched, wfac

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
              g_old: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Walk `dist` metres (and climb `up`) along the graph, in place on edge/frac/resid.
        Returns (planar metres walked, bool: crossed a vertical edge)."""
        geo = self.geo
        n = edge.shape[0]
        walked = np.zeros(n)
        spread = np.zeros(n, dtype=bool)
        act = np.nonzero((dist > _EPS) | (np.abs(up) >= self.vertical_min))[0]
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
                cand = np.take(geo.nbr, geo.dst.take(e[gi]), axis=0)
                cand = np.where(cand == geo.rev.take(e[gi])[:, None], -1, cand)  # no U-turn mid-walk
                cost = self._cost(cand, phi[act[gi]][:, None], U[gi][:, None], (P[gi] > _EPS)[:, None])
                j = np.argmin(cost, axis=1)
                c = cost[np.arange(gi.size), j]
                ok = c <= self.max_branch_turn
                nxt[gi[ok]] = cand[np.arange(gi.size), j][ok]
                stuck[gi[~ok]] = True
            si = act[stuck]
            resid[si, 1] += P[stuck] + np.abs(U[stuck])
            moved = nxt >= 0
            mi = act[moved]
            if mi.size:
                fac[mi] *= self._g(resid[mi]) / g_old[mi]
                g_old[mi] = 1.0
                resid[mi, :2] = 0.0  # the distance since the last turn (index 2) goes on
                edge[mi] = nxt[moved]
                frac[mi] = 0.0
            dist[act] = np.where(moved, P, 0.0)
            up[act] = np.where(moved, U, 0.0)
            act = mi
        if act.size:  # more edges than max_edges in one increment: the rest is unexplained
            resid[act, 1] += dist[act] + np.abs(up[act])
        return walked, spread

    def _snap(self, heading: np.ndarray, phi: np.ndarray, edge: np.ndarray,
              walked: np.ndarray) -> np.ndarray:
        """Pull the heading toward the direction of the edge walked along."""
        if self.heading_snap <= 0:
            return heading
        geo = self.geo
        err = wrap_angle(geo.angle.take(edge) - phi)
        share = 1.0 - (1.0 - self.heading_snap) ** (walked / self.snap_length)
        pull = geo.sets_heading.take(edge) & (np.abs(err) < self.snap_angle) & (walked > 0)
        return heading + np.where(pull, share * err, 0.0)


class OdometryParams(PluginParams):
    trans_noise: float = Field(0.08, description="translation σ per metre travelled (and of the up component)")
    rot_noise: float = Field(0.08, description="rotation σ per radian turned")
    rot_per_m: float = Field(0.01, description="rotation σ per √metre travelled (radians)")
    min_trans_noise: float = Field(0.02, description="translation σ per √metre travelled")
    min_rot_noise: float = Field(0.01, description="rotation σ per √radian turned")
    graph_sigma: float = Field(1.5, description="metres of motion the graph cannot explain per e-fold of weight, "
                               "g(r) = exp(-(r/graph_sigma)²)")
    offgraph_weight: float = Field(0.05, description="floor of that weight factor")
    heading_snap: float = Field(0.5, description="share of the heading error pulled toward the edge "
                                "direction per snap_length metres")
    snap_angle: float = Field(0.6, description="radians within which the heading is pulled")
    snap_length: float = Field(2.0, description="metres over which heading_snap applies")
    switch_angle: float = Field(0.6, description="radians off its edge at which a particle may "
                                "turn onto another edge")
    branch_reach: float = Field(3.0, description="metres from a node within which any leaving "
                                "edge may be taken")
    max_branch_turn: float = Field(1.2, description="radians the out-edge taken at a node may be off the "
                                   "travel direction")
    vertical_min: float = Field(0.01, description="metres of 'up' below which an increment is planar")
    vertical_heading_spread: float = Field(0.5, description="share of particles given a uniform "
                                           "heading after a vertical move")
    max_edges: int = Field(64, ge=1, description="most edges a particle crosses in one increment")
    snap: Any = Field(None, description="ignored (a parameter of the former model)")
    step: Any = Field(None, description="ignored (a parameter of the former model)")
    z_scale: Any = Field(None, description="ignored (a parameter of the former model)")
    grid_cell: Any = Field(None, description="ignored (a parameter of the former model)")
    grid_max_cells: Any = Field(None, description="ignored (a parameter of the former model)")


@hookimpl
def register_motion_models(register):
    register("odometry", OdometryMotion, params=OdometryParams)
