"""What the service reports about a filter: place (floor, building) and the covariance
of (x, y, heading) over the particles."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph
    from signloc.localization.filter import ParticleFilter


def place_of(graph: NavGraph, node: Any) -> dict[str, Any]:
    """The ``floor`` and ``building`` attributes of a node (None where it has none)."""
    attrs = graph.node(node) if node in graph else {}
    return {"floor": attrs.get("floor"), "building": attrs.get("building")}


def covariance(pf: ParticleFilter) -> list[list[float]]:
    """Weighted 3×3 covariance of (x, y, heading) of the particles; heading deviations are
    taken around the circular mean, so a belief split across ±π is not inflated."""
    p = pf.particles
    if p is None:
        return [[0.0] * 3 for _ in range(3)]
    w = p.weight / p.weight.sum()
    h = p.heading
    if p.xyz is not None:
        x, y = p.xyz[:, 0], p.xyz[:, 1]
    else:  # one column at a time: a third of the cost of gathering (N, 3) rows
        x, y = pf.arrays.pos[:, 0].take(p.node), pf.arrays.pos[:, 1].take(p.node)
    mh = math.atan2(float(w @ np.sin(h)), float(w @ np.cos(h)))
    d = np.empty((3, h.shape[0]))
    np.subtract(x, float(w @ x), out=d[0])
    np.subtract(y, float(w @ y), out=d[1])
    np.subtract(h, mh - math.pi, out=d[2])  # wrap(h - mh) to [-pi, pi), in place
    np.remainder(d[2], 2 * math.pi, out=d[2])
    d[2] -= math.pi
    cov = (d * w) @ d.T
    return [[round(float(v), 6) for v in row] for row in cov]


def pose_record(pf: ParticleFilter, graph: NavGraph, rec: dict[str, Any]) -> dict[str, Any]:
    """A result record (docs/architecture.md §6) with the place and covariance added."""
    out = dict(rec)
    out.update(place_of(graph, rec["node"]))
    out["covariance"] = covariance(pf)
    out.setdefault("lost", bool(pf.lost))
    return out


def current_pose(pf: ParticleFilter, graph: NavGraph) -> dict[str, Any]:
    """The estimate of the filter as it is now (after motion too)."""
    est = pf.estimate().to_json()
    est["heading"] = round(est["heading"], 5)
    est["confidence"] = round(est["confidence"], 5)
    for k in ("x", "y", "z"):
        est[k] = round(est[k], 3)
    return pose_record(pf, graph, est)
