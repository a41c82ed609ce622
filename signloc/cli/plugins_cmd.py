"""``signloc plugins``: every installed plugin per slot, with distribution and version;
``--params NAME``: a plugin's parameters (type, default, description) from its model."""

from __future__ import annotations

import argparse
import json
from typing import Any

from signloc.errors import PluginNotFound
from signloc.interfaces import SLOT_TABLE
from signloc.registry import PluginInfo, Registry, get_registry


def add_parser(sub) -> None:
    p = sub.add_parser("plugins", help="list installed plugins per slot, or one plugin's parameters")
    p.add_argument("--params", metavar="NAME", help="print the parameters of plugin NAME")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=cmd_plugins)


def cmd_plugins(args: argparse.Namespace) -> int:
    reg = get_registry()
    if args.params:
        return _params(reg, args.params, args.json)
    if args.json:
        print(json.dumps([_as_json(p) for p in reg.all()], indent=2, default=str))
        return 0
    for slot in SLOT_TABLE:
        print(f"{slot.title}:")
        names = reg.names(slot.name)
        if not names:
            print("  (none installed)")
        for name in names:
            info = reg.info(slot.name, name)
            print(f"  {name:<18} {info.dist} {info.version}  {info.description}")
    for err in reg.load_errors:
        print(f"warning: {err}")
    return 0


def _as_json(p: PluginInfo) -> dict[str, Any]:
    from signloc.plugin_params import describe

    return {"slot": p.slot, "name": p.name, "dist": p.dist, "version": p.version,
            "module": p.module, "description": p.description, "params": describe(p.params)}


def _params(reg: Registry, name: str, as_json: bool) -> int:
    from signloc.plugin_params import describe

    found = reg.find(name)
    if not found:
        names = sorted({p.name for p in reg.all()})
        raise PluginNotFound(f"no plugin named {name!r}; available: {', '.join(names)}")
    if as_json:
        print(json.dumps([_as_json(p) for p in found], indent=2, default=str))
        return 0
    for info in found:
        print(f"{info.slot.replace('_', ' ')} plugin {info.name!r} from {info.origin}: {info.description}")
        rows = describe(info.params)
        if info.params is None:
            print("  parameters are checked by the plugin itself; see its documentation")
        elif not rows:
            print("  (no parameters)")
        cells = [(r["name"], r["type"] + (f" ({r['range']})" if r["range"] else ""),
                  _shown(r["default"]), r["description"]) for r in rows]
        widths = [max((len(c[i]) for c in cells), default=0) for i in range(3)]
        for c in cells:
            print("  " + "  ".join(v.ljust(w) for v, w in zip(c[:3], widths, strict=True)) + "  " + c[3])
    return 0


def _shown(default: Any) -> str:
    """A default as it would be written in TOML ("unset" for none, "required")."""
    if default is None:
        return "unset"
    if default == "required":
        return "required"
    return json.dumps(default, default=str, ensure_ascii=False)
