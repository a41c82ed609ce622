"""Typed plugin parameters: the model a plugin declares for its config table.

A plugin declares one `PluginParams` subclass (pydantic v2) and passes it to ``register``::

    class OsmParams(PluginParams):
        turn_tolerance: float = Field(1.0, ge=0, description="metres a way may bend ...")
        cache: ConfigPath | None = Field(None, description="a folder, relative to the config")

The registry validates the plugin's config table against it (an unknown key, a wrong type
or a value out of range names the config file, the line and the key), calls the factory
with the model's fields as keyword arguments, and ``signloc plugins --params NAME`` prints
the same fields with their types, defaults and descriptions. Values are checked strictly
(TOML's types are kept: ``3`` is not a bool, ``"3"`` is not an int; an int is a float).
"""

from __future__ import annotations

import inspect
import os
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo
from pydantic import create_model as _create_model
from pydantic.fields import FieldInfo

from signloc.errors import SignlocError
from signloc.interfaces import CONTEXT

__all__ = ["ConfigPath", "Field", "PluginParams", "derived_params", "describe", "validate_params"]


class PluginParams(BaseModel):
    """Base of every plugin's parameter model: unknown keys are errors, types are strict."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _config_path(value: Any, info: ValidationInfo) -> Path | None:
    """A path from the config: ``~`` expanded, a relative one taken relative to the config
    file's folder (`Config.resolve_path`); an empty string is no path."""
    if value is None or value == "":
        return None
    if not isinstance(value, str | os.PathLike):
        raise ValueError(f"expected a path (a string), got {type(value).__name__} {value!r}")
    config = (info.context or {}).get("config")
    if config is not None:
        return config.resolve_path(value)
    return Path(value).expanduser()


#: A file or folder named in the config; relative paths are relative to the config file.
#: An empty string means none, so use it as ``ConfigPath | None``.
ConfigPath = Annotated[Path, BeforeValidator(_config_path)]


class _Derived(BaseModel):
    """Parameters read off a factory that declares no model: names and defaults, no types."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, frozen=True)


def derived_params(factory: Callable[..., Any], context: tuple[str, ...] = CONTEXT
                   ) -> type[BaseModel] | None:
    """A model of `factory`'s keyword parameters (those not named in `context`), or None
    when it takes ``**kwargs`` (it then checks its keyword arguments itself)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    fields: dict[str, Any] = {}
    for name, p in sig.parameters.items():
        if name in context or p.kind in (p.VAR_POSITIONAL, p.POSITIONAL_ONLY):
            continue
        shown = p.annotation if isinstance(p.annotation, str) else _type_text(p.annotation)
        default = ... if p.default is p.empty else p.default
        fields[name] = (Any, Field(default, json_schema_extra={"type_text": shown}))
    return _create_model(f"{getattr(factory, '__name__', 'Factory')}Params", __base__=_Derived,
                         **fields)


def validate_params(model: type[BaseModel], params: dict[str, Any], *, slot: str, name: str,
                    config: Any = None) -> BaseModel:
    """`params` checked against `model`; SignlocError with the key (``slot.param``) of the
    first problem, unknown keys listed with the parameters the plugin accepts. A model with
    a ``from_dict(params)`` classmethod (one that also serves outside the registry, such as
    `FloorplanParams`) validates the table itself and names the key the same way."""
    own = getattr(model, "from_dict", None)
    if callable(own):  # a model that also serves outside the registry validates itself
        return own(params)
    try:
        return model.model_validate(params, context={"config": config})
    except ValidationError as exc:
        raise _error(exc, model, slot, name) from None


def _error(exc: ValidationError, model: type[BaseModel], slot: str, name: str) -> SignlocError:
    title = f"{slot.replace('_', ' ')} plugin {name!r}"
    errors = exc.errors(include_url=False)
    unknown = [str(e["loc"][0]) for e in errors if e["type"] == "extra_forbidden"]
    if unknown:
        accepted = ", ".join(model.model_fields) or "none"
        return SignlocError(f"{title} has no parameter {', '.join(map(repr, unknown))}; "
                            f"it accepts: {accepted}", key=f"{slot}.{unknown[0]}")
    first = errors[0]
    key = ".".join([slot, *(str(p) for p in first["loc"])])
    if first["type"] == "missing":
        return SignlocError(f"{title}: missing (a required parameter)", key=key)
    msg = first["msg"].removeprefix("Value error, ")
    if "got " not in msg:
        got = first.get("input")
        msg += f", got {type(got).__name__} {got!r}"
    return SignlocError(f"{title}: {msg}", key=key)


# ----- description (``signloc plugins --params``) ----------------------------------------
def describe(model: type[BaseModel] | None) -> list[dict[str, Any]]:
    """One row per parameter: name, type, default (or "required"), description."""
    if model is None:
        return []
    return [_row(name, f) for name, f in model.model_fields.items()]


def _row(name: str, f: FieldInfo) -> dict[str, Any]:
    extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
    kind = extra.get("type_text") or _type_text(f.annotation)
    if f.is_required():
        default: Any = "required"
    elif f.default_factory is not None:
        default = f.default_factory()  # type: ignore[call-arg]
    else:
        default = f.default
    if isinstance(default, Path):
        default = str(default)
    return {"name": name, "type": kind, "range": _range(f), "default": default,
            "description": f.description or ""}


_BOUNDS = (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<"))


def _range(f: FieldInfo) -> str:
    """The numeric bounds of a field, e.g. "≥ 0, ≤ 1" ("" when unbounded)."""
    out = []
    for m in f.metadata:
        for attr, sign in _BOUNDS:
            v = getattr(m, attr, None)
            if v is not None:
                out.append(f"{sign} {v:g}")
    return ", ".join(out)


def _type_text(annotation: Any) -> str:
    if annotation is inspect.Parameter.empty or annotation is Any:
        return "any"
    if annotation is Path:
        return "path"
    if isinstance(annotation, type) and not typing.get_args(annotation):
        return annotation.__name__
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return " | ".join("none" if a is type(None) else _type_text(a) for a in args)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in args)
    if origin is Annotated:
        return _type_text(args[0])
    if origin is not None:
        inner = ", ".join(_type_text(a) for a in args)
        return f"{getattr(origin, '__name__', str(origin))}[{inner}]"
    return str(annotation).replace("typing.", "")
