"""The filter caches the sessions of a service share, warmed before it serves.

Every session's filter shares the sign observation model and candidate state table of one
template filter on the service's graph (`ParticleFilter.share_caches`): a label matched,
a route computed or a cue scored for one robot is ready for the next. At start the
template routes toward the graph's labelled places (within ``[service] warm_s`` seconds and
the model's cache size) and runs one sign, action and odometry event through throwaway
filters, so the imports, tables and routes a first event would build are built already.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any

from signloc.errors import SignlocError
from signloc.localization.run import Localizer
from signloc.sequence import Event, parse_event

if TYPE_CHECKING:
    from signloc.config import Config
    from signloc.graph.model import NavGraph

log = logging.getLogger(__name__)
SOURCE = "<warm-up>"


def template(graph: NavGraph, config: Config, registry: Any = None) -> Localizer:
    """The localizer whose filter's caches the sessions share (and, through `registry`, a
    `signloc.service.shared.SharedMotion`, the motion models the warm-up builds)."""
    return Localizer(graph, config, seed=0, registry=registry)


def warm(tpl: Localizer, budget_s: float) -> dict[str, Any]:
    """Route toward the labelled places and run each event type once; returns counts."""
    t0 = time.perf_counter()
    obs = tpl.filter.obs
    texts = obs.group_texts[: obs.cache_size]
    routed = 0
    for text in texts:
        if time.perf_counter() - t0 > budget_s:
            break
        obs.target(text)
        routed += 1
    try:
        _exercise(tpl, texts[0] if texts else None)
    except (SignlocError, ValueError, KeyError) as exc:  # a session would report it itself
        log.warning("service warm-up stopped: %s", exc)
    return {"routed": routed, "labels": len(obs.group_texts),
            "seconds": round(time.perf_counter() - t0, 3)}


def _event(obj: dict[str, Any], graph: NavGraph) -> Event:
    etype, data, gt, t, cues = parse_event(obj, graph)
    return Event(index=0, line=1, type=etype, data=data, gt=gt, t=t, cues=cues)


def _exercise(tpl: Localizer, label: str | None) -> None:
    """One sign and action on a copy of the template, one sign and odometry increment on a
    topometric one (the template's own particles are never used by sessions)."""
    g = tpl.graph
    sign = _event({"type": "sign", "cues": [{"label": label, "directions": {"STRAIGHT": 1.0}}]}
                  if label else {"type": "sign", "cues": []}, g)
    moves: dict[str, dict[str, Any]] = {"action": {"type": "action", "moves": ["STRAIGHT"], "turn": 0.0},
             "odometry": {"type": "odometry", "delta": [0.5, 0.0, 0.0, 0.1]}}
    for etype, obj in moves.items():
        loc = Localizer(g, tpl.config, seed=0, registry=tpl.registry)
        loc.filter.share_caches(tpl.filter)
        loc.start(etype == "odometry")
        loc.observe(sign, sign.cues)
        loc.move(_event(obj, g), SOURCE)
