"""Configuration: one TOML file, a table per plugin slot plus tables of settings.

```toml
[sign_parser]
plugin = "vlm-http"          # picked by name from the registry
base_url = "http://127.0.0.1:8000/v1"
api_key_env = "OPENAI_API_KEY"   # secrets come from the environment, never from the file

[filter]
sigma = 0.6
```
Defaults need nothing (offline sign parser, topological motion). Every settings table is a
pydantic model (`register_section` takes one, or a dict of defaults whose types are the
types expected): an unknown key, a value of the wrong type or out of its range is reported
with the key and the file (`signloc.validation`). Slot tables pass their keys to the plugin,
which reports unknown ones.
"""

from __future__ import annotations

import copy
import functools
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from signloc.errors import SignlocError
from signloc.interfaces import SLOT_TABLE, SLOTS
from signloc.validation import toml_key_line

if TYPE_CHECKING:  # pydantic is imported only when a table is validated (fast `import signloc`)
    from pydantic import BaseModel

    from signloc.registry import Registry

#: The plugin each slot uses when the config does not name one (from `SLOT_TABLE`).
DEFAULT_PLUGINS: dict[str, str] = {s.name: s.default for s in SLOT_TABLE}

#: Settings tables with every key and its default (the type of a default is the type expected).
DEFAULTS: dict[str, dict[str, Any]] = {
    "graph": {"default": "campus"},
}
#: Settings tables declared by a pydantic model (the others get one built from DEFAULTS).
_MODELS: dict[str, type[BaseModel]] = {}
_BUILT: set[str] = set()  # tables whose model was built from DEFAULTS


#: Settings tables declared by modules of their own: table → module that registers it.
#: Imported on first use, so that `load_config` knows every table without importing
#: the whole library up front.
SECTION_MODULES: dict[str, str] = {
    "filter": "signloc.localization.config",
    "signs": "signloc.signs.shortlist",
    "service": "signloc.service.settings",
}


def _known_section(name: str) -> bool:
    if name not in DEFAULTS and name in SECTION_MODULES:
        import importlib

        try:
            importlib.import_module(SECTION_MODULES[name])
        except ModuleNotFoundError:
            return False
    return name in DEFAULTS


def register_section(name: str, defaults: dict[str, Any] | type[BaseModel]) -> None:
    """Declare a settings table (used by modules that own settings): a pydantic model, or a
    dict of defaults (merged into the table's; their types are the types expected)."""
    if isinstance(defaults, dict):
        DEFAULTS.setdefault(name, {}).update(defaults)
        if name in _BUILT:
            _BUILT.discard(name)
            del _MODELS[name]  # rebuilt from the new defaults on next use
        return
    _MODELS[name] = defaults
    DEFAULTS[name] = {k: f.get_default(call_default_factory=True)
                      for k, f in defaults.model_fields.items()}


def section_model(name: str) -> type[BaseModel]:
    """The pydantic model of a settings table (built from its defaults when it has none)."""
    if name not in _MODELS:
        from pydantic import ConfigDict, create_model

        fields: dict[str, Any] = {k: (Any if v is None else type(v), v)
                                  for k, v in DEFAULTS[name].items()}
        model = create_model(f"{name}_settings", __config__=ConfigDict(extra="forbid"), **fields)
        _MODELS[name] = model
        _BUILT.add(name)
    return _MODELS[name]


@dataclass
class Config:
    """A loaded configuration. ``source`` is the file it came from (None for defaults)."""

    slots: dict[str, dict[str, Any]] = field(default_factory=dict)
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: Path | None = None

    @property
    def base_dir(self) -> Path:
        return self.source.parent if self.source is not None else Path.cwd()

    def plugin(self, slot: str) -> tuple[str, dict[str, Any]]:
        """(plugin name, parameters) for a slot."""
        table = dict(self.slots.get(slot, {}))
        name = table.pop("plugin", DEFAULT_PLUGINS[slot])
        return name, table

    def section(self, name: str) -> dict[str, Any]:
        """A settings table with defaults filled in."""
        _known_section(name)
        out = copy.deepcopy(DEFAULTS.get(name, {}))
        out.update(self.sections.get(name, {}))
        return out

    def settings(self, name: str) -> BaseModel:
        """A settings table as its validated model (defaults filled in)."""
        return _validate_table(name, self.sections.get(name, {}), self.source)

    def resolve_path(self, value: str | os.PathLike[str]) -> Path:
        """A path from the config, relative to the config file's folder."""
        p = Path(value).expanduser()
        return p if p.is_absolute() else self.base_dir / p

    def set(self, dotted: str, value: Any) -> None:
        """Override one value, e.g. from a CLI flag: ``set("sign_parser.plugin", "offline")``."""
        table, _, key = dotted.partition(".")
        if not key:
            raise SignlocError(f"override {dotted!r} must be TABLE.KEY")
        if table in SLOTS:
            self.slots.setdefault(table, {})[key] = value
        else:
            _check_value(table, key, value, self.source)
            self.sections.setdefault(table, {})[key] = value

    def create(self, slot: str, registry: Registry | None = None, **context: Any) -> Any:
        """Instantiate the plugin configured for `slot`; a bad parameter names this file,
        the line of the key in it and the key (``slot.param``)."""
        from signloc.registry import get_registry

        name, params = self.plugin(slot)
        reg = registry or get_registry()
        context.setdefault("base_dir", self.base_dir)  # for paths relative to the config file
        context.setdefault("config", self)  # ConfigPath parameters resolve through resolve_path
        try:
            return reg.create(slot, name, params, **context)
        except SignlocError as exc:
            if exc.path is None and self.source is not None:
                raise SignlocError(exc.problem, path=self.source,
                                   line=toml_key_line(self.source, exc.key), key=exc.key) from exc
            raise


def secret(env_name: str | None) -> str | None:
    """The value of the environment variable named in config (never logged)."""
    if not env_name:
        return None
    return os.environ.get(env_name)


def _check_table_name(table: str, source: Path | None) -> None:
    if not _known_section(table):
        known = ", ".join(sorted(set(SLOTS) | set(DEFAULTS) | set(SECTION_MODULES)))
        raise SignlocError(f"unknown table [{table}] (known: {known})", path=source,
                           line=toml_key_line(source, table), key=table)


def _validate_table(table: str, values: dict[str, Any], source: Path | None,
                    strict: bool = True) -> BaseModel:
    """`values` of a settings table validated by its model; SignlocError naming the key."""
    from pydantic import ValidationError

    _check_table_name(table, source)
    model = section_model(table)
    try:
        return model.model_validate(values, strict=strict)
    except ValidationError as exc:
        raise _table_error(table, model, exc, source) from None


def _table_error(table: str, model: type[BaseModel], exc: Any, source: Path | None) -> SignlocError:
    from signloc.validation import first_error, where

    loc, problem = first_error(exc)
    if problem == "unknown key":
        problem = _unknown_key(table, model)
    key = f"{table}.{where(loc)}" if loc else table
    return SignlocError(problem, path=source, line=toml_key_line(source, key), key=key)


def _unknown_key(table: str, model: type[BaseModel]) -> str:
    return f"unknown key (known in [{table}]: {', '.join(sorted(model.model_fields))})"


def _check_value(table: str, key: str, value: Any, source: Path | None) -> None:
    """One value of a settings table (a `Config.set` override) against its field's type and
    range; checks across fields run when the whole table is validated."""
    from pydantic import ValidationError

    from signloc.validation import first_error

    _check_table_name(table, source)
    model = section_model(table)
    if key not in model.model_fields:
        raise SignlocError(_unknown_key(table, model), path=source, key=f"{table}.{key}")
    try:
        _field_adapter(model, key).validate_python(value, strict=True)
    except ValidationError as exc:
        loc, problem = first_error(exc)
        raise SignlocError(problem, path=source, key=f"{table}.{key}") from None


@functools.cache
def _field_adapter(model: type[BaseModel], key: str) -> Any:
    """A validator of one field of `model` alone (its type, constraints and validators)."""
    from pydantic import TypeAdapter

    info = model.model_fields[key]
    allow = model.model_config.get("allow_inf_nan", True)
    kind: Any = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
    return TypeAdapter(kind, config={"allow_inf_nan": allow})


def load_config(path: str | os.PathLike[str] | None = None) -> Config:
    """Load a TOML config (or the defaults when `path` is None)."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SignlocError("config file not found", path=p) from None
    except OSError as exc:
        raise SignlocError(f"cannot read config: {exc.strerror}", path=p) from None
    try:
        data = tomllib.loads(raw.decode("utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        line = _toml_line(str(exc))
        raise SignlocError(f"invalid TOML: {exc}", path=p, line=line) from None
    cfg = Config(source=p)
    for table, values in data.items():
        if not isinstance(values, dict):
            raise SignlocError("top-level keys must be tables like [filter]", path=p, key=table)
        if table in SLOTS:
            plugin = values.get("plugin")
            if plugin is not None and not isinstance(plugin, str):
                raise SignlocError("plugin must be a string", path=p, key=f"{table}.plugin")
            cfg.slots[table] = dict(values)
            continue
        _validate_table(table, values, p)
        cfg.sections[table] = dict(values)
    return cfg


def _toml_line(message: str) -> int | None:
    import re

    m = re.search(r"line (\d+)", message)
    return int(m.group(1)) if m else None
