"""``signloc localize --graph GRAPH --sequence SEQ.jsonl --out RESULT.jsonl [--config C.toml]
[--particles N] [--seed S]``: run the particle filter over a sequence (docs/architecture.md §5, §6)."""

from __future__ import annotations

import argparse
import sys

from signloc.cli.common import add_config_options, config_from_args, particles_arg, seed_arg
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    p = sub.add_parser("localize", help="localize a sign sequence")
    p.add_argument("--graph", default="campus", help="a graph file or bundled name (default campus)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sequence", help="sequence file (JSON Lines)")
    src.add_argument("--bag", help="a ROS bag instead: .bag, a ROS 2 folder (.db3/.mcap) or .mcap")
    src.add_argument("--sequences", metavar="DIR", help="every *.jsonl sequence of a folder, "
                     "one result file each in the --out folder (docs/batch.md)")
    p.add_argument("--out", required=True, help="result file to write (JSON Lines); with "
                   "--sequences a folder (resumed: sequences with a result there are skipped)")
    add_config_options(p)
    p.add_argument("--particles", type=particles_arg, help="number of particles (default: one per state)")
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--particles-out", metavar="FILE.jsonl",
                   help="also write per-event particle summaries (for `signloc view`)")
    from signloc.bags.options import add_bag_options
    from signloc.batch.options import add_batch_options, add_restart_option

    add_bag_options(p)
    add_batch_options(p)
    add_restart_option(p, "--out (with --sequences)")
    p.set_defaults(func=cmd_localize)


def localize_file(graph, config, sequence, out, particles=None, seed=0, registry=None,
                  particles_out=None):
    """Localize one sequence file into a result file; returns the result records.
    With `particles_out`, per-event particle summaries go there (JSON Lines)."""
    from contextlib import ExitStack

    from signloc.atomic import check_not_input
    from signloc.localization.run import Localizer
    from signloc.sequence import ResultWriter, read_sequence

    check_not_input(out, "results", {"--sequence": sequence})
    check_not_input(particles_out, "particle summaries", {"--sequence": sequence, "--out": out})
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


def localize_sequences_args(args: argparse.Namespace, graph, config) -> int:
    """``--sequences DIR --out DIR``: one unit per sequence (serial or on Dask)."""
    from signloc.batch.options import batch_from_args, report_failures
    from signloc.batch.sequences import localize_folder

    if args.particles_out:
        raise SignlocError("--particles-out is for one --sequence, not --sequences")
    with batch_from_args(args) as batch:
        res = localize_folder(batch, graph, config, args.sequences, args.out,
                              particles=args.particles, seed=args.seed, restart=args.restart)
    print(f"wrote {len(res.localized)} result files to {args.out}"
          + (f"; {len(res.skipped)} sequences already had one" if res.skipped else ""))
    return report_failures(res.failed, len(res.files), "sequences")


def cmd_localize(args: argparse.Namespace) -> int:
    from signloc.graph.load import load_graph

    if args.restart and not args.sequences:
        raise SignlocError("--restart is for --sequences (one --sequence is always written afresh)")
    if not args.bag:
        from signloc.bags.options import bag_only_given

        if (opt := bag_only_given(args)) is not None:
            raise SignlocError(f"{opt} is for --bag (it would be ignored here)")
    config = config_from_args(args)
    graph = load_graph(args.graph)
    if args.bag:
        from signloc.bags.options import localize_bag_args

        return localize_bag_args(args, graph, config)
    if args.sequences:
        return localize_sequences_args(args, graph, config)
    recs = localize_file(graph, config, args.sequence, args.out, args.particles, args.seed,
                         particles_out=args.particles_out)
    last = recs[-1] if recs else None
    msg = f"wrote {len(recs)} estimates to {args.out}"
    if last is not None:
        msg += (f"; last: node {last['node']} heading {last['heading']:.2f} "
                f"confidence {last['confidence']:.2f}{' (converged)' if last['converged'] else ''}")
    print(msg, file=sys.stderr)
    from collections import Counter

    why = Counter(str(r.get("error") or r.get("skipped") or "no cue matched a place")
                  for r in recs if r.get("ignored"))
    if why:
        print(f"{sum(why.values())} of {len(recs)} signs/frames gave no usable cue:", file=sys.stderr)
        for reason, k in why.most_common():
            print(f"  {k} × {reason}", file=sys.stderr)
    return 0
