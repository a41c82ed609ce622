"""Motion models built once per service: every session gets a shallow copy.

A motion model's construction derives tables from the graph (the odometry model's branch
table, the topological one's action graph): 0.1–0.3 s on the campus graph, paid by every
new session at its first action or odometry event, with the event loop (every session)
stalled meanwhile. `SharedMotion` is the registry the service's `Localizer`s use: the first
request for a motion model (name, parameters) builds it, later ones get ``copy.copy`` of it,
which shares those read-only tables while each session's attributes stay its own (a model
that rebinds an attribute in ``move`` does so on its copy only). Every other slot goes to the
real registry unchanged.
"""

from __future__ import annotations

import copy
import json
from typing import Any

SHARED_SLOTS = ("motion_model",)


class SharedMotion:
    """A registry that builds each motion model once and hands out copies."""

    def __init__(self, registry: Any) -> None:
        self._registry = registry
        self._built: dict[tuple[str, str, str, int], Any] = {}

    def create(self, slot: str, name: str, params: dict[str, Any] | None = None, **context: Any) -> Any:
        if slot not in SHARED_SLOTS:
            return self._registry.create(slot, name, params, **context)
        key = (slot, name, json.dumps(params or {}, sort_keys=True, default=repr),
               id(context.get("graph")))
        model = self._built.get(key)
        if model is None:
            model = self._built[key] = self._registry.create(slot, name, params, **context)
        return copy.copy(model)

    def __getattr__(self, attr: str) -> Any:  # names, info, ...: the real registry's
        return getattr(self._registry, attr)
