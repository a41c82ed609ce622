"""Placeholders for stable commands (DESIGN.md §9) whose module is not installed.

They parse the documented arguments and exit with status 1 and a clear message, so the
command line keeps its documented shape.
"""

from __future__ import annotations

import argparse
import sys

_HELP = {
    "localize_cmd": ("localize", "localize a sign sequence"),
    "eval_cmd": ("eval", "evaluate localization results"),
    "simulate_cmd": ("simulate", "simulate sign sequences on a graph"),
    "build_map_cmd": ("build-map", "build a graph from floor plans and OSM"),
    "parse_sign_cmd": ("parse-sign", "parse the signs in an image into cues"),
    "eval_signs_cmd": ("eval-signs", "evaluate sign parsing against annotations"),
    "demo_cmd": ("demo", "the main job on the bundled campus graph"),
}


def add_stub(sub, module_name: str) -> None:
    command, help_text = _HELP[module_name]
    p = sub.add_parser(command, help=f"{help_text} (not available in this build)")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=lambda args: _unavailable(command))


def _unavailable(command: str) -> int:
    print(f"signloc {command}: not available in this build of signloc", file=sys.stderr)
    return 1
