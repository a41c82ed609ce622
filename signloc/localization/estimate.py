"""The pose estimate of a particle set: the most probable (node, heading) and its mass.

Headings are binned in 16 sectors; the mass of a (node, sector) cell is summed with its
two neighbouring sectors (a 67.5° window, so a cluster on a sector boundary is not split),
and the cell with the largest windowed mass is the estimate. Its heading is the weighted
circular mean of the particles in the window, its confidence the window's mass, and the
filter counts as converged when that mass reaches ``converged_mass`` (default 0.5: more
than half of the belief agrees on one node and heading within ±34°).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from signloc.directions import wrap_angle
from signloc.graph.model import GraphArrays
from signloc.particles import Particles

SECTORS = 16


@dataclass
class Estimate:
    """The estimate: node id (and array index), heading, position, confidence, converged."""

    node: Any
    index: int
    heading: float
    x: float
    y: float
    z: float
    confidence: float
    converged: bool

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("index")
        return d


def sector_of(heading: np.ndarray) -> np.ndarray:
    """Sector 0..15 of headings in [-pi, pi)."""
    return (np.floor((heading + math.pi) * (SECTORS / (2 * math.pi))).astype(np.int64)) % SECTORS


def estimate(particles: Particles, arrays: GraphArrays, converged_mass: float = 0.5) -> Estimate:
    """The most probable (node, heading window) of `particles` (see the module docstring)."""
    w = particles.weight
    node = particles.node.astype(np.int64)
    sec = sector_of(particles.heading)
    mass = np.bincount(node * SECTORS + sec, weights=w, minlength=arrays.n * SECTORS)
    mass = mass.reshape(arrays.n, SECTORS)
    win = mass + np.roll(mass, 1, axis=1) + np.roll(mass, -1, axis=1)
    flat = int(np.argmax(win))
    u, s = divmod(flat, SECTORS)
    idx = int(u)
    dsec = (sec - s + SECTORS // 2) % SECTORS - SECTORS // 2
    sel = (node == idx) & (np.abs(dsec) <= 1)
    ws = w[sel]
    tot = float(ws.sum())
    if tot > 0:
        h = particles.heading[sel]
        heading = math.atan2(float((ws * np.sin(h)).sum()), float((ws * np.cos(h)).sum()))
        if particles.xyz is not None:
            xyz = (particles.xyz[sel] * ws[:, None]).sum(axis=0) / tot
        else:
            xyz = arrays.pos[idx]
    else:
        heading = (s + 0.5) * (2 * math.pi / SECTORS) - math.pi
        xyz = arrays.pos[idx]
    if tot > 0 and particles.edge is not None and particles.xyz is not None:
        idx, xyz = _metric_node(particles, arrays, idx, np.abs(dsec) <= 1)
    conf = float(win.flat[flat])
    heading = wrap_angle(heading)
    return Estimate(node=arrays.ids[idx], index=idx, heading=float(heading), x=float(xyz[0]),
                    y=float(xyz[1]), z=float(xyz[2]), confidence=min(conf, 1.0),
                    converged=bool(conf >= converged_mass))


def _metric_node(particles: Particles, arrays: GraphArrays, idx: int,
                 window: np.ndarray) -> tuple[int, np.ndarray]:
    """For topometric particles: the weighted mean position of the particles (in the
    heading window) on the edges at node `idx`, and the node among `idx` and its
    neighbours nearest to it. A node's share of particles grows with the length of its
    edges (a particle counts for the nearer end), so the most massive node can be a
    metre or two off the belief's centre where nodes are close together."""
    assert particles.edge is not None and particles.xyz is not None
    e = particles.edge
    sel = window & ((arrays.walk_src[e] == idx) | (arrays.walk_dst[e] == idx))
    ws = particles.weight[sel]
    tot = float(ws.sum())
    if tot <= 0:
        return idx, arrays.pos[idx]
    centre = (particles.xyz[sel] * ws[:, None]).sum(axis=0) / tot
    lo, hi = arrays.walk_ptr[idx], arrays.walk_ptr[idx + 1]
    cand = np.concatenate(([idx], arrays.walk_dst[lo:hi])).astype(np.int64)
    d = arrays.pos[cand] - centre
    d[:, 2] *= 5.0  # another floor is never "near"
    best = int(cand[int(np.argmin((d * d).sum(axis=1)))])
    return best, centre
