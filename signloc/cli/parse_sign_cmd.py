"""``signloc parse-sign IMAGE [--config C.toml] [--graph GRAPH]``: cues of one image as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from signloc.cli.common import add_config_options


def add_parser(sub) -> None:
    p = sub.add_parser("parse-sign", help="parse the signs in an image into cues (JSON)")
    p.add_argument("image", help="an image file (JPEG, PNG, ...)")
    add_config_options(p)
    p.add_argument("--graph", help="graph whose place labels shortlist and snap (default: [graph] default)")
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline' "
                   "when the config names none)")
    p.add_argument("--indent", type=int, default=None, help="pretty-print the JSON")
    p.set_defaults(func=cmd_parse_sign)


def make_pipeline(args: argparse.Namespace) -> Any:
    """The sign pipeline for a command's --config/--graph/--parser (shared with eval-signs)."""
    from signloc.cli.common import config_from_args
    from signloc.graph.load import load_graph
    from signloc.signs.pipeline import SignPipeline

    cfg = config_from_args(args)
    if args.parser:
        cfg.set("sign_parser.plugin", args.parser)
    elif "plugin" not in cfg.slots.get("sign_parser", {}):
        # the mock parser (the global default) needs an annotation file: read the sign instead
        cfg.set("sign_parser.plugin", "offline")
    graph = load_graph(args.graph or cfg.section("graph")["default"])
    return SignPipeline(cfg, graph).prepare()


def cmd_parse_sign(args: argparse.Namespace) -> int:
    pipe = make_pipeline(args)
    res = pipe.process(args.image)
    print(json.dumps(res.to_json(), indent=args.indent, ensure_ascii=False))
    if res.error:
        print(f"signloc: error: {res.error}", file=sys.stderr)
        return 2
    return 0
