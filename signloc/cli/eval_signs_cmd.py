"""``signloc eval-signs --images DIR --annotations FILE [--json OUT] [--details]``: the paper's Table I,
plus the errors counted by kind (label not read, direction wrong, label wrong, split,
merged, spurious) and, with ``--details``, per image."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from signloc.cli.common import add_config_options
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    from signloc.cli.parse_sign_cmd import add_graph_options

    p = sub.add_parser("eval-signs", help="evaluate sign parsing against annotations (cue precision/recall, "
                       "sign accuracy, errors by kind)")
    p.add_argument("--images", required=True, help="folder with the annotated images")
    p.add_argument("--annotations", required=True, help="annotation JSON Lines (docs/signs.md)")
    p.add_argument("--json", dest="json_out", help="write the metrics as JSON to this file")
    add_config_options(p)
    add_graph_options(p)
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline')")
    p.add_argument("--label-threshold", type=float, default=0.8,
                   help="fuzzy score for a parsed label to count as the annotated one (default 0.8)")
    p.add_argument("--name", default=None, help="method name in the table (default: the parser)")
    p.add_argument("--details", action="store_true", help="list the errors of every imperfect image")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it goes to stderr, "
                   "and only when stderr is a terminal)")
    p.set_defaults(func=cmd_eval_signs)


def cmd_eval_signs(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from signloc.atomic import check_writable, write_text
    from signloc.cli.parse_sign_cmd import make_pipeline
    from signloc.eval.signs import evaluate, read_annotations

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
    quiet = args.no_progress or not sys.stderr.isatty()
    for name in tqdm(truth, desc="eval-signs", unit="image", disable=quiet, file=sys.stderr):
        r = pipe.process(images / name)
        results[name] = (r.cues, r.skipped, r.error)
    ev = evaluate(results, truth, label_threshold=args.label_threshold)
    print(ev.table(args.name or pipe.config.plugin("sign_parser")[0]))
    if args.details:
        for line in ev.details():
            print(line)
    if args.json_out:
        summary = ev.summary()
        if args.details:
            summary["per_image"] = {s.image: {"correct": s.correct, "parsed": s.parsed, "annotated": s.annotated,
                                              "errors": s.errors} for s in ev.scores}
        write_text(args.json_out, json.dumps(summary, indent=2, ensure_ascii=False) + "\n", what="metrics")
        print(f"wrote {args.json_out}")
    return 0
