"""``signloc plugins``: every installed plugin per slot, with distribution and version."""

from __future__ import annotations

import argparse
import json

from signloc.interfaces import SLOTS
from signloc.registry import get_registry


def add_parser(sub) -> None:
    p = sub.add_parser("plugins", help="list installed plugins per slot")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=cmd_plugins)


def cmd_plugins(args: argparse.Namespace) -> int:
    reg = get_registry()
    if args.json:
        print(json.dumps([{"slot": p.slot, "name": p.name, "dist": p.dist, "version": p.version,
                           "module": p.module, "description": p.description} for p in reg.all()],
                         indent=2))
        return 0
    for slot in SLOTS:
        print(f"{slot.replace('_', ' ')}:")
        names = reg.names(slot)
        if not names:
            print("  (none installed)")
        for name in names:
            info = reg.info(slot, name)
            print(f"  {name:<18} {info.dist} {info.version}  {info.description}")
    for err in reg.load_errors:
        print(f"warning: {err}")
    return 0
