"""``signloc simulate --graph GRAPH --out DIR [--n N] [--signs K] [--noise clean|realistic]
[--motion actions|odometry] [--seed S]``: simulated sign sequences (docs/architecture.md §5)."""

from __future__ import annotations

import argparse
from pathlib import Path

from signloc.cli.common import seed_arg
from signloc.errors import SignlocError

#: most sequences one run writes, and most signs in one sequence (also for `signloc demo`)
MAX_SEQUENCES = 100_000
MAX_SIGNS = 10_000


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="simulate sign sequences on a graph")
    p.add_argument("--graph", default="campus", help="a graph file or bundled name (default campus)")
    p.add_argument("--out", required=True, help="folder for seq_000.jsonl, ...")
    p.add_argument("--n", type=int, default=10, help="number of sequences (default 10)")
    p.add_argument("--signs", type=int, default=5, help="signs per sequence (default 5)")
    p.add_argument("--noise", choices=("clean", "realistic"), default="realistic")
    p.add_argument("--motion", choices=("actions", "odometry", "odometry-edge"), default="actions",
                   help="action events, odometry in <= 4 m increments, or one odometry "
                        "increment per graph edge (rotate in place, then forward)")
    p.add_argument("--kidnap", type=int, default=0, metavar="K",
                   help="carry the robot, unreported, at least 60 m away before sign K "
                        "(1-based count of signs seen before; 0: off)")
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--same-direction-cues", action="store_true",
                   help="draw a sign's places by distance only (default: one place per direction "
                        "first, as wayfinding signs list destinations per branch)")
    p.set_defaults(func=cmd_simulate)


def check_counts(args: argparse.Namespace) -> None:
    """--n and --signs within 1..MAX_SEQUENCES and 1..MAX_SIGNS."""
    from signloc.cli.common import check_range

    check_range("--n", args.n, 1, MAX_SEQUENCES)
    check_range("--signs", args.signs, 1, MAX_SIGNS)


def cmd_simulate(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph
    from signloc.sim.simulate import simulate_to_dir

    check_counts(args)
    if args.kidnap < 0 or (args.kidnap and args.kidnap >= args.signs):
        raise SignlocError(f"--kidnap must be 0 (off) or 1..{args.signs - 1} (a later sign)")
    graph = load_graph(args.graph)
    try:
        paths = simulate_to_dir(graph, args.out, n=args.n, signs=args.signs, noise=args.noise,
                                motion=args.motion, seed=args.seed,
                                spread_directions=not args.same_direction_cues,
                                kidnap=args.kidnap)
    except ValueError as exc:
        raise SignlocError(str(exc), path=args.graph) from None
    print(f"wrote {len(paths)} sequences of {args.signs} signs to {args.out} "
          f"(noise {args.noise}, motion {args.motion}, seed {args.seed})")
    if others := sorted(set(Path(args.out).glob("*.jsonl")) - set(paths)):
        print(f"note: {args.out} also holds {len(others)} other .jsonl file(s) not written now "
              f"(e.g. {others[0].name}), which `localize --sequences` and `eval` would take too")
    return 0
