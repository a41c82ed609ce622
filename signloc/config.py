"""Configuration: one TOML file, a table per plugin slot plus tables of settings.

```toml
[sign_parser]
plugin = "vlm-http"          # picked by name from the registry
base_url = "http://127.0.0.1:8000/v1"
api_key_env = "OPENAI_API_KEY"   # secrets come from the environment, never from the file

[filter]
sigma = 0.6
```
Defaults need nothing (offline sign parser, topological motion). Settings tables are checked
against `DEFAULTS`: an unknown key or a value of the wrong type is reported with the key
and the file. Slot tables pass their keys to the plugin, which reports unknown ones.
"""

from __future__ import annotations

import copy
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signloc.errors import SignlocError
from signloc.interfaces import SLOT_TABLE, SLOTS

if TYPE_CHECKING:
    from signloc.registry import Registry

#: The plugin each slot uses when the config does not name one (from `SLOT_TABLE`).
DEFAULT_PLUGINS: dict[str, str] = {s.name: s.default for s in SLOT_TABLE}

#: Settings tables with every key and its default (the type of a default is the type expected).
DEFAULTS: dict[str, dict[str, Any]] = {
    "graph": {"default": "campus"},
}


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


def register_section(name: str, defaults: dict[str, Any]) -> None:
    """Declare a settings table (used by modules that own settings)."""
    DEFAULTS.setdefault(name, {}).update(defaults)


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
                line = _key_line(self.source, exc.key) if exc.key else None
                raise SignlocError(exc.problem, path=self.source, line=line, key=exc.key) from exc
            raise


def _key_line(source: Path, dotted: str) -> int | None:
    """The line of ``table.key`` (or of ``[table]``) in a TOML file, where it is written there."""
    import re

    table, _, key = dotted.partition(".")
    key = key.split(".")[0]
    try:
        lines = source.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    header = re.compile(r"\s*\[\s*([^\]\s]+)\s*\]")
    assign = re.compile(rf"\s*[\"']?{re.escape(key)}[\"']?\s*=") if key else None
    current, table_line = None, None
    for i, text in enumerate(lines, 1):
        m = header.match(text)
        if m:
            current = m.group(1)
            if current == table and table_line is None:
                table_line = i
        elif current == table and assign is not None and assign.match(text):
            return i
    return table_line


def secret(env_name: str | None) -> str | None:
    """The value of the environment variable named in config (never logged)."""
    if not env_name:
        return None
    return os.environ.get(env_name)


def _check_value(table: str, key: str, value: Any, source: Path | None) -> None:
    if not _known_section(table):
        known = ", ".join(sorted(set(SLOTS) | set(DEFAULTS)))
        raise SignlocError(f"unknown table [{table}] (known: {known})", path=source, key=table)
    defaults = DEFAULTS[table]
    if key not in defaults:
        raise SignlocError(
            f"unknown key (known in [{table}]: {', '.join(sorted(defaults))})",
            path=source, key=f"{table}.{key}",
        )
    expected = defaults[key]
    if expected is None:
        return
    ok = isinstance(value, type(expected)) or (
        isinstance(expected, float) and isinstance(value, int) and not isinstance(value, bool)
    )
    if isinstance(expected, int) and not isinstance(expected, bool) and isinstance(value, bool):
        ok = False
    if not ok:
        raise SignlocError(
            f"expected {type(expected).__name__}, got {type(value).__name__} {value!r}",
            path=source, key=f"{table}.{key}",
        )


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
        data = tomllib.loads(raw.decode("utf-8"))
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
        for key, value in values.items():
            _check_value(table, key, value, p)
        cfg.sections[table] = dict(values)
    return cfg


def _toml_line(message: str) -> int | None:
    import re

    m = re.search(r"line (\d+)", message)
    return int(m.group(1)) if m else None
