"""``signloc parse-sign IMAGE [--config C.toml] [--graph GRAPH | --no-graph]``: cues of one image as JSON.

Reading a sign needs no map: with no ``--graph`` (and no ``[graph] default`` in the
config) every cue is read with the label filters that need a map off. With a graph,
text that matches none of its places is shortlisted out and labels snap to places.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from signloc.cli.common import add_config_options


def add_graph_options(p: argparse.ArgumentParser) -> None:
    """``--graph`` / ``--no-graph`` (shared by parse-sign and eval-signs)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--graph", help="graph whose place labels shortlist and snap cues (default: the "
                   "config's [graph] default if it names one, else none)")
    g.add_argument("--no-graph", action="store_true",
                   help="read every cue without a map, even if the config names a graph")


def add_parser(sub) -> None:
    p = sub.add_parser("parse-sign", help="parse the signs in an image into cues (JSON)")
    p.add_argument("image", help="an image file (JPEG, PNG, ...)")
    add_config_options(p)
    add_graph_options(p)
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline')")
    p.add_argument("--indent", type=int, default=None, help="pretty-print the JSON")
    p.set_defaults(func=cmd_parse_sign)


def graph_name(args: argparse.Namespace, cfg: Any) -> str | None:
    """The graph a sign command uses: --graph, else the config's own [graph] default, else
    none (the built-in default graph is for localization, not for reading a sign)."""
    if getattr(args, "no_graph", False):
        return None
    if getattr(args, "graph", None):
        return str(args.graph)
    named = cfg.sections.get("graph", {}).get("default")
    return str(named) if named else None


def make_pipeline(args: argparse.Namespace) -> Any:
    """The sign pipeline for a command's --config/--graph/--no-graph/--parser (shared with eval-signs)."""
    from signloc.cli.common import config_from_args
    from signloc.graph.load import load_graph
    from signloc.signs.pipeline import SignPipeline

    cfg = config_from_args(args)
    if args.parser:
        cfg.set("sign_parser.plugin", args.parser)
    name = graph_name(args, cfg)
    graph = load_graph(name) if name else None
    return SignPipeline(cfg, graph).prepare()


def cmd_parse_sign(args: argparse.Namespace) -> int:
    pipe = make_pipeline(args)
    res = pipe.process(args.image)
    print(json.dumps(res.to_json(), indent=args.indent, ensure_ascii=False))
    if res.error:
        print(f"signloc: error: {res.error}", file=sys.stderr)
        return 2
    return 0
