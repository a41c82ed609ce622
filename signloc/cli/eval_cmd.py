"""``signloc eval --sequences DIR --results DIR [--json OUT]``: the table of docs/architecture.md §7."""

from __future__ import annotations

import argparse
import json


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate localization results against ground truth")
    p.add_argument("--sequences", required=True, help="folder of sequence .jsonl files (with gt)")
    p.add_argument("--results", required=True, help="folder of result .jsonl files (same names)")
    p.add_argument("--json", help="also write the metrics as JSON to this file")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    from signloc.atomic import check_writable, write_text
    from signloc.eval.localization import evaluate_dirs, format_table, scores_json

    if args.json:
        check_writable(args.json, what="metrics")
    scores = evaluate_dirs(args.sequences, args.results)
    print(format_table(scores))
    if args.json:
        write_text(args.json, json.dumps(scores_json(scores), indent=2), what="metrics")
    return 0
