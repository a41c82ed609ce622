"""``signloc demo``: the main job on the bundled campus graph."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the main job on the bundled campus graph")
    p.add_argument("--out", default="out/demo", help="folder for the figures")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from signloc.cli.graph_cmd import cmd_info
    from signloc.graph.load import load_graph
    from signloc.plot import plot_graph

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd_info(argparse.Namespace(graph="campus", json=False))
    plot_graph(load_graph("campus"), out / "campus.png", title="campus")
    print(f"wrote {out / 'campus.png'}")
    return 0
