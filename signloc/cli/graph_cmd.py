"""``signloc graph info|convert|plot``."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("graph", help="inspect, convert and plot navigation graphs")
    gs = p.add_subparsers(dest="graph_command", metavar="SUBCOMMAND", parser_class=type(p))
    gs.required = True

    info = gs.add_parser("info", help="node and edge counts by kind")
    info.add_argument("graph", help="a graph file (.json, .graphml, .pickle, ...) or a bundled name")
    info.add_argument("--json", action="store_true", help="print the counts as JSON")
    info.set_defaults(func=cmd_info)

    conv = gs.add_parser("convert", help="convert between formats (by extension)")
    conv.add_argument("input")
    conv.add_argument("output", help="a .json, .json.gz, .graphml or .geojson file")
    conv.add_argument("--crs", help="CRS of the input coordinates, e.g. EPSG:32648 (stored in meta)")
    conv.add_argument("--px-per-m", type=float, metavar="P",
                      help="scale of a floor-plan image (pixels per metre)")
    conv.add_argument("--set", dest="source_params", action="append", default=[],
                      metavar="[map_source.]KEY=VALUE",
                      help="a map-source parameter, e.g. floor=\"EG\" or ocr=true (TOML value); "
                           "repeatable")
    conv.set_defaults(func=cmd_convert)

    plot = gs.add_parser("plot", help="draw the graph to a PNG, a panel per floor")
    plot.add_argument("graph")
    plot.add_argument("--out", required=True, help="PNG file to write")
    plot.set_defaults(func=cmd_plot)


def cmd_info(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph

    graph = load_graph(args.graph)
    c = graph.counts()
    if args.json:
        print(json.dumps({k: dict(v) for k, v in c.items()}, indent=2, sort_keys=True))
        return 0
    s = c["summary"]
    print(f"graph: {args.graph}")
    print(f"nodes: {s['nodes']}  edges: {s['edges']}  traversable: {s['traversable']}  "
          f"walkable edges: {s['walkable_edges']}  labelled: {s['labelled']}")
    print("nodes by kind: " + ", ".join(f"{k} {v}" for k, v in sorted(c["nodes"].items())))
    print("edges by kind: " + ", ".join(f"{k} {v}" for k, v in sorted(c["edges"].items())))
    floors = sorted({str(d.get("floor")) for _, d in graph.g.nodes(data=True) if d.get("floor")})
    if floors:
        print("floors: " + ", ".join(floors))
    for warning in graph.meta.get("warnings") or []:
        print(f"warning: {warning}", file=sys.stderr)
    src = graph.meta.get("source_counts")
    if src:
        print("source: " + ", ".join(f"{k} {v}" for k, v in src.items()))
    return 0


def source_params(args: argparse.Namespace) -> dict | None:
    """Map-source parameters from ``--px-per-m`` and ``--set [map_source.]KEY=VALUE``."""
    from signloc.cli.common import parse_override
    from signloc.errors import SignlocError

    params: dict = {}
    for text in getattr(args, "source_params", None) or []:
        key, sep, _ = text.partition("=")
        if not sep or not key.strip():
            raise SignlocError(f"--set {text!r}: expected KEY=VALUE")
        key, value = parse_override(text if "." in key else f"map_source.{text}")
        table, _, name = key.partition(".")
        if table != "map_source" or not name:
            raise SignlocError(f"--set {text!r}: graph convert takes map-source parameters "
                               f"(KEY=VALUE or map_source.KEY=VALUE)")
        params[name] = value
    if getattr(args, "px_per_m", None) is not None:
        params["px_per_m"] = args.px_per_m
    return params or None


def cmd_convert(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph, save_graph

    graph = load_graph(args.input, params=source_params(args))
    if args.crs:
        graph.meta["crs"] = args.crs
    save_graph(graph, args.output)
    s = graph.counts()["summary"]
    print(f"wrote {args.output}: {s['nodes']} nodes, {s['edges']} edges")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph
    from signloc.plot import plot_graph

    graph = load_graph(args.graph)
    plot_graph(graph, args.out, title=str(args.graph))
    print(f"wrote {args.out}")
    return 0
