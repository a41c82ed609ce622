"""The ``signloc`` command line (docs/architecture.md §9).

Exit status: 0 success, 2 bad input (one line naming file, line and problem),
1 internal error. Set ``SIGNLOC_DEBUG=1`` to see tracebacks of internal errors.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from signloc import __version__
from signloc.errors import SignlocError

#: Modules under signloc.cli that each add one or more subcommands via `add_parser`.
COMMAND_MODULES: tuple[str, ...] = (
    "graph_cmd",
    "plugins_cmd",
    "localize_cmd",
    "eval_cmd",
    "simulate_cmd",
    "build_map_cmd",
    "parse_sign_cmd",
    "parse_signs_cmd",
    "eval_signs_cmd",
    "render_signs_cmd",
    "demo_cmd",
    "render_plan_cmd",
    "serve_cmd",
    "edit_cmd",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's usage errors are bad input: exit 2
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="signloc", description="Global localization with navigation signs and public maps.")
    parser.add_argument("--version", action="version", version=f"signloc {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"signloc.cli.{name}").add_parser(sub)
    return parser


def _bad_input(exc: SignlocError) -> int:
    print(f"signloc: error: {exc}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SignlocError as exc:  # an option's value refused by its type (signloc.cli.common)
        return _bad_input(exc)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2),
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except SignlocError as exc:
        return _bad_input(exc)
    except KeyboardInterrupt:
        print("signloc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:
        if os.environ.get("SIGNLOC_DEBUG"):
            raise
        print(f"signloc: internal error: {type(exc).__name__}: {exc} "
              "(set SIGNLOC_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
