"""``signloc localize --graph GRAPH --sequence SEQ.jsonl --out RESULT.jsonl [--config C.toml]
[--particles N] [--seed S]``: run the particle filter over a sequence (docs/architecture.md §5, §6)."""

from __future__ import annotations

import argparse

from signloc.cli.common import add_config_options, config_from_args
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    p = sub.add_parser("localize", help="localize a sign sequence")
    p.add_argument("--graph", default="campus", help="a graph file or bundled name (default campus)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sequence", help="sequence file (JSON Lines)")
    src.add_argument("--bag", help="a ROS bag instead: .bag, a ROS 2 folder (.db3/.mcap) or .mcap")
    p.add_argument("--out", required=True, help="result file to write (JSON Lines)")
    add_config_options(p)
    p.add_argument("--particles", type=int, help="number of particles (default: one per state)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--particles-out", metavar="FILE.jsonl",
                   help="also write per-event particle summaries (for `signloc view`)")
    from signloc.bags.options import add_bag_options

    add_bag_options(p)
    p.set_defaults(func=cmd_localize)


def localize_file(graph, config, sequence, out, particles=None, seed=0, registry=None,
                  particles_out=None):
    """Localize one sequence file into a result file; returns the result records.
    With `particles_out`, per-event particle summaries go there (JSON Lines)."""
    from contextlib import ExitStack

    from signloc.localization.run import Localizer
    from signloc.sequence import ResultWriter, read_sequence

    events = read_sequence(sequence, graph)
    with ExitStack() as stack:
        on_sign = None
        if particles_out:
            from signloc.localization.summary import particle_summary

            pw = stack.enter_context(ResultWriter(particles_out))

            def on_sign(ev, rec, pf):  # an image event's cues too: the results lack them
                pw.write(particle_summary(pf, ev.index,
                                          loc.last_cues if ev.type == "image" else None))

        loc = Localizer(graph, config, particles=particles, seed=seed, registry=registry,
                        on_sign=on_sign)
        loc.prepare(events, sequence)  # every plugin the sequence needs, before any output
        records = []
        w = stack.enter_context(ResultWriter(out))
        for rec in loc.run(events, sequence):
            w.write(rec)
            records.append(rec)
    return records


def cmd_localize(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph

    if args.particles is not None and args.particles < 1:
        raise SignlocError("--particles must be at least 1")
    config = config_from_args(args)
    graph = load_graph(args.graph)
    if args.bag:
        from signloc.bags.options import localize_bag_args

        return localize_bag_args(args, graph, config)
    recs = localize_file(graph, config, args.sequence, args.out, args.particles, args.seed,
                         particles_out=args.particles_out)
    last = recs[-1] if recs else None
    msg = f"wrote {len(recs)} estimates to {args.out}"
    if last is not None:
        msg += (f"; last: node {last['node']} heading {last['heading']:.2f} "
                f"confidence {last['confidence']:.2f}{' (converged)' if last['converged'] else ''}")
    print(msg)
    from collections import Counter

    why = Counter(str(r.get("error") or r.get("skipped") or "no cue matched a place")
                  for r in recs if r.get("ignored"))
    if why:
        print(f"{sum(why.values())} of {len(recs)} signs/frames gave no usable cue:")
        for reason, k in why.most_common():
            print(f"  {k} × {reason}")
    return 0
