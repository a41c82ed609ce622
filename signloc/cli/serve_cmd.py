"""``signloc serve --graph GRAPH [--config C.toml] [--host 127.0.0.1] [--port N]
[--state-dir DIR] [--workers N]``: the live localization service (docs/robot-integration.md)."""

from __future__ import annotations

import argparse

from signloc.cli.common import add_config_options, config_from_args, port_arg


def add_parser(sub) -> None:
    p = sub.add_parser("serve", help="run the live localization service (HTTP + WebSocket)")
    p.add_argument("--graph", default="campus", help="a graph file or bundled name (default campus)")
    add_config_options(p)
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=port_arg, default=8765, help="port (default 8765; 0 picks a free one)")
    p.add_argument("--state-dir", help="save sessions here and restore them at start "
                   "(default: [service] state_dir; none: sessions are not saved)")
    p.add_argument("--workers", type=workers_arg,
                   help="image-parsing threads (default [service] workers)")
    p.set_defaults(func=cmd_serve)


def workers_arg(text: str) -> int:
    """argparse type of ``--workers``: 1..`MAX_WORKERS` threads."""
    from signloc.cli.common import check_range, whole
    from signloc.service.settings import MAX_WORKERS

    value = whole("--workers", text)
    check_range("--workers", value, 1, MAX_WORKERS)
    return value


def cmd_serve(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph
    from signloc.service.core import Service
    from signloc.service.server import serve

    config = config_from_args(args)
    graph = load_graph(args.graph)
    service = Service(graph, config, state_dir=args.state_dir, workers=args.workers)
    serve(service, args.host, args.port)
    return 0
