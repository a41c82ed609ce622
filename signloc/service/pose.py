"""What the service reports about a filter: place (floor, building) and the covariance
of (x, y, heading) over the particles."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.directions import wrap_angle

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
    xy = (p.xyz if p.xyz is not None else pf.arrays.pos[p.node])[:, :2]
    w = p.weight / p.weight.sum()
    mean = w @ xy
    mh = math.atan2(float(w @ np.sin(p.heading)), float(w @ np.cos(p.heading)))
    d = np.column_stack([xy - mean, wrap_angle(p.heading - mh)])
    cov = (d * w[:, None]).T @ d
    return [[round(float(v), 6) for v in row] for row in cov]


def pose_record(pf: ParticleFilter, graph: NavGraph, rec: dict[str, Any]) -> dict[str, Any]:
    """A result record (DESIGN.md §6) with the place and covariance added."""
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
