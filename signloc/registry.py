"""The plugin registry: loads the ``signloc`` entry points and picks plugins by name.

Built-in plugins (under ``plugins/``) are entry points of the ``signloc`` distribution
and load exactly like third-party ones. ``SIGNLOC_LOAD_PLUGINS`` (comma-separated
distribution names) restricts which third-party distributions load, as ``LLM_LOAD_PLUGINS``
does for llm; set it to an empty string to load the built-ins only.
"""

from __future__ import annotations

import importlib.metadata as md
import inspect
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy

from signloc import hookspecs
from signloc.errors import PluginNotFound, SignlocError
from signloc.interfaces import SLOTS

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "signloc"
LOAD_ENV = "SIGNLOC_LOAD_PLUGINS"
BUILTIN_DIST = "signloc"


@dataclass(frozen=True)
class PluginInfo:
    """One registered implementation of a slot."""

    slot: str
    name: str
    factory: Callable[..., Any]
    description: str
    module: str
    dist: str
    version: str


class Registry:
    """Holds the implementations of every slot, by name."""

    def __init__(self, load_entry_points: bool = True) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._plugins: dict[str, dict[str, PluginInfo]] = {s: {} for s in SLOTS}
        self.load_errors: list[str] = []
        if load_entry_points:
            self.load_entry_points()

    # ----- loading ------------------------------------------------------------------
    def load_entry_points(self) -> None:
        """Load every module of the ``signloc`` entry-point group that the env allows."""
        allowed = os.environ.get(LOAD_ENV)
        allow = None if allowed is None else {a.strip().lower() for a in allowed.split(",") if a.strip()}
        for ep in md.entry_points(group=ENTRY_POINT_GROUP):
            dist = ep.dist.name if ep.dist is not None else "unknown"
            version = ep.dist.version if ep.dist is not None else ""
            if allow is not None and dist.lower() != BUILTIN_DIST and dist.lower() not in allow:
                continue
            if self.pm.get_plugin(f"{dist}:{ep.name}") is not None:
                continue
            try:
                module = ep.load()
            except Exception as exc:  # a broken third-party plugin must not take signloc down
                msg = f"plugin {ep.name!r} from {dist} failed to load: {exc}"
                self.load_errors.append(msg)
                log.warning(msg)
                continue
            self.register_module(module, dist=dist, version=version, name=f"{dist}:{ep.name}")

    def register_module(
        self, module: ModuleType | object, dist: str = "local", version: str = "",
        name: str | None = None,
    ) -> None:
        """Register a module (or object) with hook implementations, e.g. from a test."""
        name = name or f"{dist}:{getattr(module, '__name__', id(module))}"
        self.pm.register(module, name=name)
        for slot, hook_name in hookspecs.SLOT_HOOKS.items():
            impl = getattr(module, hook_name, None)
            if impl is None:
                continue
            impl(register=self._registrar(slot, module, dist, version))

    def _registrar(self, slot: str, module: Any, dist: str, version: str) -> Callable[..., None]:
        def register(name: str, factory: Callable[..., Any], description: str = "") -> None:
            doc = description or (inspect.getdoc(factory) or "").split("\n")[0]
            self._plugins[slot][name] = PluginInfo(
                slot, name, factory, doc, getattr(module, "__name__", str(module)), dist, version
            )

        return register

    def register(self, slot: str, name: str, factory: Callable[..., Any], description: str = "",
                 dist: str = "local") -> None:
        """Register one factory directly (programmatic use)."""
        self._check_slot(slot)
        self._registrar(slot, None, dist, "")(name, factory, description)

    # ----- lookup -------------------------------------------------------------------
    def _check_slot(self, slot: str) -> None:
        if slot not in self._plugins:
            raise SignlocError(f"unknown plugin slot {slot!r} (slots: {', '.join(SLOTS)})")

    def names(self, slot: str) -> list[str]:
        self._check_slot(slot)
        return sorted(self._plugins[slot])

    def info(self, slot: str, name: str) -> PluginInfo:
        self._check_slot(slot)
        try:
            return self._plugins[slot][name]
        except KeyError:
            available = ", ".join(self.names(slot)) or "none installed"
            raise PluginNotFound(
                f"no {slot.replace('_', ' ')} plugin named {name!r}; available: {available}"
            ) from None

    def all(self) -> list[PluginInfo]:
        return [p for slot in SLOTS for p in sorted(self._plugins[slot].values(), key=lambda p: p.name)]

    def create(self, slot: str, name: str, params: dict[str, Any] | None = None, **context: Any) -> Any:
        """Instantiate plugin `name` of `slot` with config `params` and keyword context.

        Unknown parameters are reported with the plugin's accepted ones, not as a TypeError.
        """
        info = self.info(slot, name)
        params = dict(params or {})
        try:
            sig = inspect.signature(info.factory)
        except (TypeError, ValueError):
            sig = None
        if sig is not None and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            # Keyword-only parameters are context (graph=, base_dir=), not config keys.
            accepted = [p for p, v in sig.parameters.items()
                        if p not in context and v.kind is not v.KEYWORD_ONLY]
            unknown = [k for k in params if k not in sig.parameters
                       or sig.parameters[k].kind is sig.parameters[k].KEYWORD_ONLY]
            if unknown:
                raise SignlocError(
                    f"{slot.replace('_', ' ')} plugin {name!r} has no parameter "
                    f"{', '.join(map(repr, unknown))}; it accepts: {', '.join(accepted) or 'none'}",
                    key=f"{slot}.{unknown[0]}",
                )
            context = {k: v for k, v in context.items() if k in sig.parameters}
        try:
            return info.factory(**params, **context)
        except (TypeError, ValueError) as exc:
            raise SignlocError(f"{slot.replace('_', ' ')} plugin {name!r}: {exc}", key=slot) from exc


_default: Registry | None = None


def get_registry() -> Registry:
    """The process-wide registry, loaded from entry points on first use."""
    global _default
    if _default is None:
        _default = Registry()
    return _default


def reset_registry() -> None:
    """Forget the process-wide registry (tests that install plugins call this)."""
    global _default
    _default = None
