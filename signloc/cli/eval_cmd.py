"""``signloc eval --sequences DIR --results DIR [--json OUT]``: the table of docs/architecture.md §7.

With ``--localize`` the sequences are first localized into the results folder, one unit
per sequence (in this process or on Dask, docs/batch.md; resumed: sequences with a result
file there are not localized again), then scored.
"""

from __future__ import annotations

import argparse
import json

from signloc.cli.common import add_config_options, particles_arg, seed_arg


def add_parser(sub) -> None:
    from signloc.batch.options import add_batch_options, add_restart_option

    p = sub.add_parser("eval", help="evaluate localization results against ground truth")
    p.add_argument("--sequences", required=True, help="folder of sequence .jsonl files (with gt)")
    p.add_argument("--results", required=True, help="folder of result .jsonl files (same names)")
    p.add_argument("--json", help="also write the metrics as JSON to this file")
    g = p.add_argument_group("localizing first (--localize)")
    g.add_argument("--localize", action="store_true",
                   help="localize the sequences that have no result file in --results first")
    g.add_argument("--graph", default="campus", help="graph for --localize (default campus)")
    g.add_argument("--particles", type=particles_arg, help="number of particles for --localize")
    g.add_argument("--seed", type=seed_arg, default=0, help="seed of every sequence's filter")
    add_config_options(g)
    add_restart_option(g, "--results")
    add_batch_options(p)
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    from signloc.atomic import check_writable, write_text
    from signloc.batch.options import report_failures
    from signloc.eval.localization import (
        evaluate_dirs,
        format_table,
        scores_json,
        unmatched_results,
    )

    if args.restart and not args.localize:
        from signloc.errors import SignlocError

        raise SignlocError("--restart is for --localize (it discards the results it made)")
    if args.json:
        check_writable(args.json, what="metrics")
    failed: list[tuple[str, str]] = []
    total = 0
    if args.localize:
        res = _localize(args)
        failed, total = res.failed, len(res.files)
        if len(failed) == total:
            return report_failures(failed, total, "sequences")
    scores = evaluate_dirs(args.sequences, args.results, skip={k for k, _ in failed})
    print(format_table(scores))
    orphans = unmatched_results(args.sequences, args.results)
    if orphans:
        shown = ", ".join(orphans[:5]) + (", ..." if len(orphans) > 5 else "")
        print(f"result file(s) with no sequence (not rated): {shown}")
    if args.json:
        metrics = {**scores_json(scores), "unmatched_results": orphans}
        write_text(args.json, json.dumps(metrics, indent=2), what="metrics")
    return report_failures(failed, total, "sequences")


def _localize(args: argparse.Namespace):
    from signloc.batch.options import batch_from_args
    from signloc.batch.sequences import localize_folder
    from signloc.cli.common import config_from_args
    from signloc.graph.load import load_graph

    config = config_from_args(args)
    graph = load_graph(args.graph)
    with batch_from_args(args) as batch:
        return localize_folder(batch, graph, config, args.sequences, args.results,
                               particles=args.particles, seed=args.seed, restart=args.restart)
