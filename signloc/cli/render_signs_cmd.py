"""``signloc render-signs --out DIR [--n N] [--seed S] [--graph GRAPH]``: synthetic signs."""

from __future__ import annotations

import argparse

from signloc.cli.common import seed_arg
from signloc.errors import SignlocError

#: largest sign image side (pixels): an 8K camera frame
MAX_SIDE = 8192
#: most images of each kind (--n, --no-sign) one run writes
MAX_IMAGES = 100_000


def add_parser(sub) -> None:
    p = sub.add_parser("render-signs", help="render synthetic wayfinding signs with exact annotations")
    p.add_argument("--out", required=True, help="folder for the images and annotations.jsonl")
    p.add_argument("--n", type=int, default=30, help="number of sign images (default 30)")
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--graph", default="campus", help="graph whose place labels are drawn (default campus)")
    p.add_argument("--size", default="640x480", help="image size WxH (default 640x480)")
    p.add_argument("--no-sign", type=int, default=0, help="also write this many frames without a sign")
    p.add_argument("--quality", type=int, default=85, help="JPEG quality (default 85)")
    p.set_defaults(func=cmd_render_signs)


def cmd_render_signs(args: argparse.Namespace) -> int:
    from signloc.cli.common import check_range
    from signloc.graph.load import load_graph
    from signloc.sim.render_signs import render_dataset

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise SignlocError(f"--size must be WxH like 640x480, got {args.size!r}") from None
    if w < 160 or h < 120:
        raise SignlocError(f"--size must be at least 160x120, got {w}x{h}")
    if w > MAX_SIDE or h > MAX_SIDE:
        raise SignlocError(f"--size must be at most {MAX_SIDE}x{MAX_SIDE}, got {w}x{h}")
    check_range("--n", args.n, 0, MAX_IMAGES)
    check_range("--no-sign", args.no_sign, 0, MAX_IMAGES)
    check_range("--quality", args.quality, 1, 100)
    graph = load_graph(args.graph)
    try:
        ann = render_dataset(args.out, args.n, seed=args.seed, graph=graph, size=(w, h),
                             quality=args.quality, no_sign=args.no_sign,
                             width_frac=(0.55, 0.9) if w <= 800 else (0.3, 0.55))
    except ValueError as exc:
        raise SignlocError(str(exc)) from None
    print(f"wrote {args.n + args.no_sign} images and {ann}")
    return 0
