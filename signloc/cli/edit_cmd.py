"""``signloc edit`` and ``signloc view``: NavGraphApp, the graph editor and run viewer in the
browser (docs/navgraphapp.md). The web stack is imported only when one of them runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from signloc.cli.common import add_config_options, particles_arg, port_arg, seed_arg
from signloc.errors import SignlocError


def _server_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=port_arg, default=0, help="port (default: a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--open", action="store_true", help="open the page in a browser")


def _plan_options(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--venue", metavar="VENUE.toml",
                     help="show the venue's floor plans where its map build registers them")
    src.add_argument("--plan", metavar="IMAGE", help="a floor-plan image under the graph")
    p.add_argument("--px-per-m", type=float, help="scale of --plan (pixels per metre)")
    p.add_argument("--floor", help="floor (layer) --plan belongs to, e.g. L1 (default: all layers)")


def add_parser(sub) -> None:
    e = sub.add_parser("edit", help="edit a navigation graph in the browser (NavGraphApp)")
    e.add_argument("graph", help="graph to edit (a .json file, any readable graph with --out, or "
                   "a new .json file to draw from scratch over --plan)")
    _plan_options(e)
    e.add_argument("--out", metavar="OUT.json", help="save here instead of over GRAPH")
    _server_options(e)
    e.set_defaults(func=cmd_edit)

    v = sub.add_parser("view", help="replay a localization run in the browser (read-only)")
    v.add_argument("--graph", default="campus", help="a graph file or bundled name (default campus)")
    v.add_argument("--sequence", required=True, help="the run's sequence file (JSON Lines)")
    v.add_argument("--results", required=True, help="the run's result file (JSON Lines)")
    v.add_argument("--particle-summaries", metavar="FILE.jsonl",
                   help="particle summaries written by `localize --particles-out` (else the "
                   "filter is re-run with --config/--seed/--particles)")
    _plan_options(v)
    add_config_options(v)
    v.add_argument("--particles", type=particles_arg, help="particles of the re-run (as for localize)")
    v.add_argument("--seed", type=seed_arg, default=0, help="seed of the re-run (default 0)")
    _server_options(v)
    v.set_defaults(func=cmd_view)


def _is_json(path: Path) -> bool:
    return path.name.lower().endswith((".json", ".json.gz"))


def _check_plan_args(args) -> None:
    if args.plan and not args.px_per_m:
        raise SignlocError("--plan needs --px-per-m (the plan's pixels per metre)")
    if args.px_per_m and not args.plan:
        raise SignlocError("--px-per-m goes with --plan")


def open_plans(args: argparse.Namespace) -> tuple[list, list[str]]:
    """The plans of ``--plan IMAGE --px-per-m P [--floor F]`` or ``--venue VENUE.toml``, and
    notes (the venue's floors that could not be placed)."""
    from signloc.webapp.plans import lone_plan, venue_plans

    _check_plan_args(args)
    if args.plan:
        return [lone_plan(Path(args.plan), args.px_per_m, args.floor)], []
    if args.venue:
        return venue_plans(Path(args.venue))
    return [], []


def open_for_edit(args: argparse.Namespace):
    """The `AppState` for `signloc edit` (graph, save target, plans)."""
    from signloc.graph.load import BUNDLED, load_graph
    from signloc.graph.model import NavGraph
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    path = Path(args.graph)
    if args.out and not _is_json(Path(args.out)):
        raise SignlocError("--out must be a .json or .json.gz file", path=Path(args.out))
    _check_plan_args(args)
    notes: list[str] = []
    if path.exists() or (args.graph in BUNDLED):
        graph = load_graph(args.graph)
        source = path if path.exists() else None
    elif args.plan or args.venue:
        if not _is_json(path):
            raise SignlocError("a new graph must be a .json or .json.gz file", path=path)
        if not path.parent.is_dir():
            raise SignlocError("folder not found for the new graph", path=path.parent)
        graph, source = NavGraph(meta={"name": path.name.split(".")[0]}), None
        notes.append(f"new graph: {path.name} (saved on first save)")
    else:
        raise SignlocError("file not found (to draw a new graph, give --plan IMAGE --px-per-m P "
                           "or --venue)", path=path)
    plans, notes_p = open_plans(args)
    notes.extend(notes_p)
    if args.plan:
        graph.meta.setdefault("plan", {"image": Path(args.plan).name, "px_per_m": args.px_per_m})
    if args.out:
        target = Path(args.out)
    elif _is_json(path) and (path.exists() or source is None) and not (
            args.graph in BUNDLED and not path.exists()):
        target = path
    else:
        target = None
    if target is None:
        notes.append(f"{args.graph} is not a signloc .json file: start with --out FILE.json "
                     "to save")
    session = EditSession(graph, target.resolve() if target else None, source=source)
    return AppState(session, plans, title=f"NavGraphApp — {path.name}", notes=notes)


def cmd_edit(args: argparse.Namespace) -> int:
    return _launch(args, open_for_edit)


def _launch(args, open_state) -> int:
    """Open the graph (and run), print its notes, serve until interrupted."""
    from signloc.webapp.server import serve

    state = open_state(args)
    for note in state.notes:
        print(f"note: {note}")
    serve(state, host=args.host, port=args.port, open_browser=args.open)  # bad --host/--port: exit 2
    return 0


def open_for_view(args: argparse.Namespace):
    """The `AppState` for `signloc view` (read-only graph and the run)."""
    from signloc.cli.common import config_from_args
    from signloc.graph.load import load_graph
    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    plans, notes = open_plans(args)  # a bad plan fails before the (slow) replay
    graph = load_graph(args.graph)
    config = config_from_args(args)  # the re-run's, or the sign pipeline's for image cues
    replay = load_replay(graph, args.sequence, args.results, args.particle_summaries,
                         config=config, seed=args.seed, n_particles=args.particles)
    session = EditSession(graph, None, readonly=True)
    return AppState(session, plans, replay=replay,
                    title=f"NavGraphApp — {Path(args.results).name}",
                    notes=list(replay.warnings) + notes)


def cmd_view(args: argparse.Namespace) -> int:
    return _launch(args, open_for_view)
