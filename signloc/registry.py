"""The plugin registry: loads the ``signloc`` entry points with pluggy and picks plugins by name.

Built-in plugins (under ``plugins/``) are entry points of the ``signloc`` distribution
and load exactly like third-party ones, first, so that a third-party plugin cannot take a
built-in's name. Each module is registered with the pluggy `PluginManager` (which checks
its ``@hookimpl`` functions against `signloc.hookspecs`) and its registration hooks are
called through pluggy's hook callers; only ``@hookimpl``-marked functions are hooks.

A plugin that fails to import, to register or in its hook is skipped and reported in
`Registry.load_errors` (``signloc plugins`` prints them): one bad third-party plugin never
stops signloc. ``SIGNLOC_LOAD_PLUGINS`` (comma-separated distribution names) restricts
which third-party distributions load, as ``LLM_LOAD_PLUGINS`` does for llm; set it to an
empty string to load the built-ins only.
"""

from __future__ import annotations

import importlib.metadata as md
import inspect
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import pluggy

from signloc import hookspecs
from signloc.errors import PluginNotFound, SignlocError
from signloc.interfaces import CONTEXT, SLOT_BY_NAME, SLOT_TABLE, SLOTS, Slot, missing_members

if TYPE_CHECKING:
    from pydantic import BaseModel

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "signloc"
LOAD_ENV = "SIGNLOC_LOAD_PLUGINS"
BUILTIN_DIST = "signloc"


@dataclass(frozen=True)
class PluginInfo:
    """One registered implementation of a slot.

    ``params`` is the plugin's parameter model (declared, or read off the factory's
    signature); None when the factory takes ``**kwargs`` and checks them itself.
    """

    slot: str
    name: str
    factory: Callable[..., Any]
    description: str
    module: str
    dist: str
    version: str
    params: type[BaseModel] | None = None

    @property
    def origin(self) -> str:
        """Where it comes from: ``dist version (module)``."""
        return f"{self.dist} {self.version}".strip() + f" ({self.module})"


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
        """Load every module of the ``signloc`` entry-point group that the env allows,
        the built-in distribution's first."""
        allowed = os.environ.get(LOAD_ENV)
        allow = None if allowed is None else {a.strip().lower() for a in allowed.split(",") if a.strip()}
        eps = sorted(md.entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: _dist(ep)[0] != BUILTIN_DIST)
        for ep in eps:
            dist, version = _dist(ep)
            if allow is not None and dist.lower() != BUILTIN_DIST and dist.lower() not in allow:
                continue
            name = f"{dist}:{ep.name}"
            if self.pm.has_plugin(name):
                continue
            try:
                module = ep.load()
            except Exception as exc:  # any import-time error of a third-party module: skip it
                self._fail(f"plugin {ep.name!r} from {dist} failed to load: {exc}")
                continue
            self.register_module(module, dist=dist, version=version, name=name)

    def register_module(
        self, module: ModuleType | object, dist: str = "local", version: str = "",
        name: str | None = None,
    ) -> bool:
        """Register a module (or object) with ``@hookimpl`` functions, e.g. from a test.

        Returns False, with the reason in `load_errors`, when pluggy refuses it or one of
        its hooks fails; what it registered before failing is dropped.
        """
        name = name or f"{dist}:{getattr(module, '__name__', id(module))}"
        try:
            self.pm.register(module, name=name)
            self.pm.check_pending()  # a hook name that is no hookspec (a typo) is an error
        except (pluggy.PluginValidationError, ValueError) as exc:
            if self.pm.is_registered(module):
                self.pm.unregister(module)
            self._fail(f"plugin {name!r} from {dist} cannot be registered: {exc}")
            return False
        staged: list[PluginInfo] = []
        others = [p for p in self.pm.get_plugins() if p is not module]
        try:
            for slot in SLOT_TABLE:
                hook = self.pm.subset_hook_caller(slot.hook, remove_plugins=others)
                hook(register=self._registrar(slot, module, dist, version, staged))
        except Exception as exc:  # any error in a third-party hook: skip the plugin
            self.pm.unregister(module)
            self._fail(f"plugin {name!r} from {dist} failed to register: {exc}")
            return False
        for info in staged:
            refused = self._add(info)
            if refused:
                self._fail(refused)
        return True

    def _registrar(self, slot: Slot, module: Any, dist: str, version: str,
                   out: list[PluginInfo]) -> hookspecs.Register:
        def register(name: str, factory: Callable[..., Any], description: str = "",
                     params: type[BaseModel] | None = None) -> None:
            out.append(_info(slot, name, factory, description, params,
                             getattr(module, "__name__", str(module)), dist, version))

        return register

    def register(self, slot: str, name: str, factory: Callable[..., Any], description: str = "",
                 dist: str = "local", params: type[BaseModel] | None = None) -> None:
        """Register one factory directly (programmatic use); a taken name is an error."""
        self._check_slot(slot)
        module = getattr(factory, "__module__", "") or ""
        refused = self._add(_info(SLOT_BY_NAME[slot], name, factory, description, params,
                                  module, dist, ""))
        if refused:
            raise SignlocError(refused)

    def _add(self, info: PluginInfo) -> str | None:
        """Add `info`; the reason it is refused (its name is taken by another plugin)."""
        taken = self._plugins[info.slot].get(info.name)
        if taken is not None and taken.factory is not info.factory:
            return (f"{info.slot.replace('_', ' ')} plugin {info.name!r} from {info.origin} "
                    f"refused: the name is taken by {taken.origin}")
        self._plugins[info.slot][info.name] = info
        return None

    def _fail(self, msg: str) -> None:
        self.load_errors.append(msg)
        log.warning(msg)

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

    def find(self, name: str) -> list[PluginInfo]:
        """The plugins called `name`, in any slot."""
        return [p for p in self.all() if p.name == name]

    def all(self) -> list[PluginInfo]:
        return [p for slot in SLOTS for p in sorted(self._plugins[slot].values(), key=lambda p: p.name)]

    # ----- creation -----------------------------------------------------------------
    def create(self, slot: str, name: str, params: dict[str, Any] | None = None, **context: Any) -> Any:
        """Instantiate plugin `name` of `slot` with config `params` and keyword context.

        `params` is validated against the plugin's parameter model (SignlocError with key
        ``slot.param``); context (``graph=``, ``base_dir=``, ``config=``) goes to the
        factory where its signature names it. The object is checked against the slot's
        protocol.
        """
        info = self.info(slot, name)
        values = self._values(info, dict(params or {}), context)
        title = f"{slot.replace('_', ' ')} plugin {name!r}"
        try:
            obj = info.factory(**values, **_context_for(info.factory, context))
        except (TypeError, ValueError) as exc:
            raise SignlocError(f"{title}: {exc}", key=slot) from exc
        missing = missing_members(obj, SLOT_BY_NAME[slot].protocol)
        if missing:
            raise SignlocError(
                f"{title} from {info.origin} made a {type(obj).__name__}, not a "
                f"{SLOT_BY_NAME[slot].protocol.__name__}: it lacks {', '.join(missing)}", key=slot)
        return obj

    def _values(self, info: PluginInfo, params: dict[str, Any], context: dict[str, Any]) -> dict[str, Any]:
        """The factory's keyword arguments from the config table `params`."""
        if info.params is None:
            return params
        from signloc.plugin_params import PluginParams, validate_params

        checked = validate_params(info.params, params, slot=info.slot, name=info.name,
                                  config=context.get("config"))
        # a declared model is the plugin's defaults; a derived one leaves them to the factory
        fields = info.params.model_fields if issubclass(info.params, PluginParams) else checked.model_fields_set
        return {k: getattr(checked, k) for k in fields if k not in context}

def _dist(ep: md.EntryPoint) -> tuple[str, str]:
    d = ep.dist
    return (d.name, d.version) if d is not None else ("unknown", "")


def _info(slot: Slot, name: str, factory: Callable[..., Any], description: str,
          params: type[BaseModel] | None, module: str, dist: str, version: str) -> PluginInfo:
    """A checked PluginInfo; SignlocError when the registration is malformed."""
    from pydantic import BaseModel

    from signloc.plugin_params import derived_params

    where = f"{slot.title} plugin {name!r} from {dist} ({module})"
    if not isinstance(name, str) or not name:
        raise SignlocError(f"{slot.title} plugin from {dist} ({module}): name must be a non-empty string")
    if not callable(factory):
        raise SignlocError(f"{where}: factory {factory!r} is not callable")
    if params is None:
        params = derived_params(factory)
    elif not (isinstance(params, type) and issubclass(params, BaseModel)):
        raise SignlocError(f"{where}: params must be a PluginParams model, got {params!r}")
    else:
        _check_factory_takes(factory, params, where)
    doc = description or (inspect.getdoc(factory) or "").split("\n")[0]
    return PluginInfo(slot.name, name, factory, doc, module, dist, version, params)


def _check_factory_takes(factory: Callable[..., Any], params: type[BaseModel], where: str) -> None:
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    extra = [f for f in params.model_fields if f not in sig.parameters]
    if extra:
        raise SignlocError(f"{where}: its parameter model declares {', '.join(extra)}, "
                           "which the factory does not take")


def _context_for(factory: Callable[..., Any], context: dict[str, Any]) -> dict[str, Any]:
    """The context keywords `factory` takes (all of them if it takes ``**kwargs``)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return {k: v for k, v in context.items() if k in CONTEXT}
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return context
    return {k: v for k, v in context.items() if k in sig.parameters}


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
