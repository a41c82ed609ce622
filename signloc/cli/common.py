"""Options shared by commands: ``--config`` and ``--set TABLE.KEY=VALUE`` overrides."""

from __future__ import annotations

import argparse
import tomllib

from signloc.config import Config, load_config
from signloc.errors import SignlocError


def add_config_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="C.toml", help="configuration file (TOML)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   help="override one config value (TOML syntax: 0.5, true, \"text\"); repeatable")


def check_range(option: str, value: float, lo: float | None = None,
                hi: float | None = None) -> None:
    """Refuse an option's value below `lo` or above `hi` (NaN too) with one line, exit 2:
    the caps that keep a typo from running for days or ending in MemoryError."""
    if lo is not None and not value >= lo:
        raise SignlocError(f"{option} must be at least {_num(lo)}, got {_num(value)}")
    if hi is not None and not value <= hi:
        raise SignlocError(f"{option} must be at most {_num(hi)}, got {_num(value)}")


def _num(v: float) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def whole(option: str, text: str) -> int:
    """`text` as an int; SignlocError naming `option` when it is not a whole number."""
    try:
        return int(text)
    except ValueError:
        raise SignlocError(f"{option} must be a whole number, got {text!r}") from None


def seed_arg(text: str) -> int:
    """argparse type of ``--seed``: a whole number >= 0 (numpy refuses a negative seed far
    from the option). Raises SignlocError: one line, exit 2 (`signloc.cli.main`)."""
    value = whole("--seed", text)
    check_range("--seed", value, 0)
    return value


def port_arg(text: str) -> int:
    """argparse type of ``--port``: 0..65535 (a larger number was taken modulo 65536)."""
    value = whole("--port", text)
    check_range("--port", value, 0, 65535)
    return value


def particles_arg(text: str) -> int:
    """argparse type of ``--particles``: 1 up to the bound of ``[filter] particles``."""
    from signloc.localization.config import FilterParams

    value = whole("--particles", text)
    # the model's bound (None, no cap here, should it ever be dropped from the model)
    most = next((m.le for m in FilterParams.model_fields["particles"].metadata
                 if hasattr(m, "le")), None)
    check_range("--particles", value, 1, most)
    return value


def parse_override(text: str) -> tuple[str, object]:
    """``filter.sigma=0.5`` → ("filter.sigma", 0.5); bare words are strings."""
    key, sep, raw = text.partition("=")
    if not sep or "." not in key:
        raise SignlocError(f"--set {text!r}: expected TABLE.KEY=VALUE")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


def config_from_args(args: argparse.Namespace) -> Config:
    """The config named by ``--config`` (or the defaults) with ``--set`` overrides applied."""
    cfg = load_config(getattr(args, "config", None))
    for text in getattr(args, "overrides", None) or []:
        cfg.set(*parse_override(text))
    return cfg
