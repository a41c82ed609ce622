"""``signloc render-plan``: synthetic floor plans with their ground-truth graphs."""

from __future__ import annotations

import argparse
import json

from signloc.cli.common import seed_arg
from signloc.errors import SignlocError

#: finest drawing scale (pixels per metre): 200 px/m is 5 mm per pixel
MAX_PX_PER_M = 200.0
#: most plans one run draws
MAX_PLANS = 10_000


def add_parser(sub) -> None:
    from signloc.sim.render_plan import LAYOUTS, STYLES

    p = sub.add_parser("render-plan", help="draw synthetic floor plans with ground-truth graphs")
    p.add_argument("--out", required=True, help="folder to write plan_<seed>_<style>.png/.graph.json")
    p.add_argument("--seed", type=seed_arg, default=0, help="random seed of the first plan")
    p.add_argument("--n", type=int, default=1, help="number of plans (seeds seed..seed+n-1)")
    p.add_argument("--style", default="lines", help=f"drawing style: {', '.join(STYLES)} or all")
    p.add_argument("--layout", default=None, help=f"corridor layout: {', '.join(LAYOUTS)} (random)")
    p.add_argument("--px-per-m", type=float, default=20.0, help="image scale (pixels per metre)")
    p.add_argument("--floor", default="F0", help="floor name of the graph")
    p.add_argument("--scale-bar", action="store_true", help="draw a 10 m scale bar")
    p.set_defaults(func=cmd_render_plan)


def cmd_render_plan(args: argparse.Namespace) -> int:
    from signloc.cli.common import check_range
    from signloc.sim.render_plan import LAYOUTS, STYLES, write_plan

    styles = list(STYLES) if args.style == "all" else [args.style]
    for s in styles:
        if s not in STYLES:
            raise SignlocError(f"unknown style {s!r} (styles: {', '.join(STYLES)}, all)",
                               key="--style")
    if args.layout is not None and args.layout not in LAYOUTS:
        raise SignlocError(f"unknown layout {args.layout!r} (layouts: {', '.join(LAYOUTS)})",
                           key="--layout")
    if not args.px_per_m > 0:
        raise SignlocError(f"--px-per-m must be > 0, got {args.px_per_m:g}")
    check_range("--px-per-m", args.px_per_m, hi=MAX_PX_PER_M)
    check_range("--n", args.n, 1, MAX_PLANS)
    for seed in range(args.seed, args.seed + args.n):
        for s in styles:
            try:
                r = write_plan(args.out, seed, s, args.layout, args.px_per_m, args.floor,
                               scale_bar=args.scale_bar)
            except ValueError as exc:  # a plan too large to draw
                raise SignlocError(str(exc), key="--px-per-m") from None
            print(json.dumps(r))
    return 0
