"""``signloc eval-signs --images DIR --annotations FILE [--json OUT]``: the paper's Table I."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from signloc.cli.common import add_config_options
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    p = sub.add_parser("eval-signs", help="evaluate sign parsing against annotations (cue precision/recall, sign accuracy)")
    p.add_argument("--images", required=True, help="folder with the annotated images")
    p.add_argument("--annotations", required=True, help="annotation JSON Lines (docs/signs.md)")
    p.add_argument("--json", dest="json_out", help="write the metrics as JSON to this file")
    add_config_options(p)
    p.add_argument("--graph", help="graph whose place labels shortlist and snap (default: [graph] default)")
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline' "
                   "when the config names none)")
    p.add_argument("--label-threshold", type=float, default=0.8,
                   help="fuzzy score for a parsed label to count as the annotated one (default 0.8)")
    p.add_argument("--name", default=None, help="method name in the table (default: the parser)")
    p.add_argument("--details", action="store_true", help="list the errors of every imperfect image")
    p.set_defaults(func=cmd_eval_signs)


def cmd_eval_signs(args: argparse.Namespace) -> int:
    from signloc.atomic import check_writable, write_text
    from signloc.cli.parse_sign_cmd import make_pipeline
    from signloc.signs.evaluation import evaluate, read_annotations

    if not 0.0 <= args.label_threshold <= 1.0:
        raise SignlocError(f"--label-threshold must be in [0, 1], got {args.label_threshold}")
    if args.json_out:
        check_writable(args.json_out, what="metrics")
    images = Path(args.images)
    if not images.is_dir():
        raise SignlocError("not a folder", path=images)
    truth = read_annotations(args.annotations)
    if not truth:
        raise SignlocError("no annotated images", path=args.annotations)
    pipe = make_pipeline(args)
    results = {}
    for name in truth:
        r = pipe.process(images / name)
        results[name] = (r.cues, r.skipped, r.error)
    ev = evaluate(results, truth, label_threshold=args.label_threshold)
    print(ev.table(args.name or pipe.config.plugin("sign_parser")[0]))
    if args.details:
        for s in ev.scores:
            if not s.exact and s.annotated:
                print(f"{s.image}: " + "; ".join(s.errors))
    if args.json_out:
        write_text(args.json_out, json.dumps(ev.summary(), indent=2) + "\n", what="metrics")
        print(f"wrote {args.json_out}")
    return 0
