"""A session's creation parameters (id, prior, odometry, particles, seed), validated, and
the filter's start from them."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from signloc.service.refused import Refused

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph
    from signloc.localization.run import Localizer

PRIOR_FIELDS = {"floor", "building", "node", "x", "y", "sigma", "heading", "heading_sigma"}
SPEC_FIELDS = {"id", "prior", "odometry", "particles", "seed"}


def _number(raw: dict[str, Any], k: str) -> float | None:
    v = raw.get(k)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise Refused(400, f"prior {k} must be a finite number, got {v!r}")
    if k in ("sigma", "heading_sigma") and v <= 0:
        raise Refused(400, f"prior {k} must be positive")
    return float(v)


def parse_prior(raw: Any) -> dict[str, Any] | None:
    """A session's prior: floor, building, node or x/y with sigma (m), heading with
    heading_sigma (rad). Raises Refused(400) on a bad one."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise Refused(400, "prior must be an object")
    if bad := sorted(set(raw) - PRIOR_FIELDS):
        raise Refused(400, f"unknown prior field(s) {', '.join(bad)} (expected {', '.join(sorted(PRIOR_FIELDS))})")
    out: dict[str, Any] = {}
    for k in ("floor", "building"):
        if raw.get(k) is not None:
            if not isinstance(raw[k], str | int) or isinstance(raw[k], bool):
                raise Refused(400, f"prior {k} must be a name")
            out[k] = str(raw[k])
    if raw.get("node") is not None:
        out["node"] = raw["node"]
    if ("x" in raw) != ("y" in raw):
        raise Refused(400, "prior x and y come together")
    for k in ("x", "y", "sigma", "heading", "heading_sigma"):
        if (v := _number(raw, k)) is not None:
            out[k] = v
    return out


def new_spec(body: dict[str, Any], sid: str) -> dict[str, Any]:
    """The creation parameters of a session, validated."""
    if bad := sorted(set(body) - SPEC_FIELDS):
        raise Refused(400, f"unknown field(s) {', '.join(bad)} (expected {', '.join(sorted(SPEC_FIELDS))})")
    spec: dict[str, Any] = {"id": sid, "created": datetime.now(UTC).isoformat(timespec="seconds"),
                            "prior": parse_prior(body.get("prior")),
                            "odometry": body.get("odometry", False)}
    if not isinstance(spec["odometry"], bool):
        raise Refused(400, "odometry must be true or false")
    for k, low in (("particles", 1), ("seed", 0)):
        v = body.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < low):
            raise Refused(400, f"{k} must be an integer >= {low}")
        spec[k] = v
    if spec["seed"] is None:
        spec["seed"] = 0
    return spec


def start_filter(loc: Localizer, spec: dict[str, Any], graph: NavGraph) -> None:
    """Spread the particles: from the session's prior, else as `signloc localize` would."""
    pf, prior, topo = loc.filter, spec.get("prior"), bool(spec.get("odometry"))
    if not prior:
        loc.start(topo)
        return
    pf.topometric = topo
    node = prior.get("node")
    if node is not None:
        from signloc.sequence import _resolve_node

        try:
            node = _resolve_node(node, graph)
        except ValueError:
            raise Refused(400, f"prior node {node!r} is not in the graph") from None
    xy = (prior["x"], prior["y"]) if "x" in prior else None
    try:
        pf.init_prior(floor=prior.get("floor"), building=prior.get("building"), node=node,
                      xy=xy, sigma=prior.get("sigma", 5.0), heading=prior.get("heading"),
                      heading_sigma=prior.get("heading_sigma", 0.3), n=loc.particles)
    except ValueError as exc:
        raise Refused(400, str(exc)) from None
