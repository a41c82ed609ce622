"""``signloc eval-signs --images DIR --annotations FILE [--json OUT] [--details]``: the paper's Table I,
plus the errors counted by kind (label not read, direction wrong, label wrong, split,
merged, spurious) and, with ``--details``, per image."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from signloc.batch.options import report_failures
from signloc.batch.runner import Unit
from signloc.cli.common import add_config_options
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    from signloc.cli.parse_sign_cmd import add_graph_options

    p = sub.add_parser("eval-signs", help="evaluate sign parsing against annotations (cue precision/recall, "
                       "sign accuracy, errors by kind)")
    p.add_argument("--images", required=True, help="folder with the annotated images")
    p.add_argument("--annotations", required=True, help="annotation JSON Lines (docs/signs.md)")
    p.add_argument("--json", dest="json_out", help="write the metrics as JSON to this file")
    p.add_argument("--out", help="also keep every image's parse-sign object in this JSON Lines file; "
                   "a rerun with the same --out reads only the images not there yet (resume)")
    add_config_options(p)
    add_graph_options(p)
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline')")
    p.add_argument("--label-threshold", type=float, default=0.8,
                   help="fuzzy score for a parsed label to count as the annotated one (default 0.8)")
    p.add_argument("--name", default=None, help="method name in the table (default: the parser)")
    p.add_argument("--details", action="store_true", help="list the errors of every imperfect image")
    from signloc.batch.options import add_batch_options, add_restart_option

    add_restart_option(p)
    add_batch_options(p)
    p.set_defaults(func=cmd_eval_signs)


def cmd_eval_signs(args: argparse.Namespace) -> int:
    from signloc.atomic import check_not_input, check_writable, write_text
    from signloc.cli.parse_sign_cmd import make_pipeline
    from signloc.eval.signs import evaluate, read_annotations

    if not 0.0 <= args.label_threshold <= 1.0:
        raise SignlocError(f"--label-threshold must be in [0, 1], got {args.label_threshold}")
    inputs = {"--annotations": args.annotations}
    if args.json_out:
        check_not_input(args.json_out, "metrics", {**inputs, "--out": args.out})
        check_writable(args.json_out, what="metrics")
    if args.out:
        check_not_input(args.out, "output", inputs)
        check_writable(args.out, what="output")
    images = Path(args.images)
    if not images.is_dir():
        raise SignlocError("not a folder", path=images)
    truth = read_annotations(args.annotations)
    if not truth:
        raise SignlocError("no annotated images", path=args.annotations)
    pipe = make_pipeline(args)
    results = read_all(args, pipe, [Unit(name, str(images / name)) for name in truth], images)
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
    failed = [(name, r[2]) for name, r in results.items() if r[2]]
    return report_failures(failed, len(results), "images")


def read_all(args: argparse.Namespace, pipe, units: list, images: Path) -> dict:
    """(cues, skipped, error) of every image unit, in the units' order (with ``--out``: as
    read back from that file, so a resumed run scores what an uninterrupted one does)."""
    from signloc.batch.options import batch_from_args
    from signloc.batch.runner import run_units
    from signloc.batch.signs import cues_of, made_by, parse_to_jsonl
    from signloc.batch.tasks import read_cues, share_signs

    results = {}
    with batch_from_args(args) as batch:
        if args.out:
            res = parse_to_jsonl(batch, pipe, units, args.out, restart=args.restart,
                                 made_by=made_by("eval-signs", pipe, images), desc="eval-signs")
            print(f"wrote {args.out}: {len(units)} images ({res.parsed} read now, "
                  f"{len(units) - res.parsed} already there)")
            return {r["image"]: cues_of(r) for r in res.records}
        shared = share_signs(batch, pipe)
        for o in run_units(units, read_cues, batch=batch, shared=shared, desc="eval-signs"):
            results[o.key] = o.value if o.ok else ([], o.error, o.error)
    return results
