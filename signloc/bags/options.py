"""The ``--bag`` options of ``signloc localize`` (kept here: localize_cmd stays small)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

#: the --bag options: (flag, argparse keywords)
BAG_OPTIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("--image-topic", {"help": "sensor_msgs/Image or CompressedImage topic"}),
    ("--odom-topic", {"help": "nav_msgs/Odometry topic"}),
    ("--rate", {"type": float, "help": "read at most this many frames per second after "
                "shortlisting (0: all; default 1)"}),
    ("--gt", {"metavar": "GT.jsonl", "help": "ground truth side file: JSON Lines of "
              '{"t": seconds, "node": id, "heading": rad} (matched to frames within 0.5 s)'}),
    ("--gt-topic", {"help": "ground truth from a pose topic in the map frame (PoseStamped, "
                    "PoseWithCovarianceStamped or Odometry): nearest node, yaw"}),
    ("--out-sequence", {"metavar": "SEQ.jsonl", "help": "also write the events read "
                        "(odometry, frames, ground truth) as a sequence file, for `signloc eval`"}),
    ("--out-bag", {"help": "also write the poses (PoseWithCovarianceStamped, frame map) to this "
                   "new .bag, .mcap or ROS 2 bag folder"}),
)

#: the options above that mean something only with --bag (all: none has a default, so that
#: giving one without --bag is noticed)
BAG_ONLY = tuple(flag for flag, kw in BAG_OPTIONS if kw.get("default") is None)


def add_bag_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ROS bags (with --bag)")
    for flag, kw in BAG_OPTIONS:
        g.add_argument(flag, **kw)


def bag_only_given(args: argparse.Namespace) -> str | None:
    """The first --bag option given without --bag (as the user spelt it), or None."""
    for flag in BAG_ONLY:
        if getattr(args, flag[2:].replace("-", "_"), None) is not None:
            return flag
    return None


def localize_bag_args(args: argparse.Namespace, graph: Any, config: Any) -> int:
    from signloc.atomic import check_not_input
    from signloc.bags.replay import localize_bag
    from signloc.errors import SignlocError

    if not (args.image_topic or args.odom_topic):
        raise SignlocError("--bag needs --image-topic and/or --odom-topic")
    inputs = {"--bag": args.bag, "--gt": args.gt}
    check_not_input(args.out, "results", inputs)
    check_not_input(args.out_sequence, "sequence", {**inputs, "--out": args.out})
    recs = localize_bag(graph, config, args.bag, args.out, args.image_topic, args.odom_topic,
                        rate=1.0 if args.rate is None else args.rate, out_bag=args.out_bag, particles=args.particles, seed=args.seed,
                        gt=args.gt, gt_topic=args.gt_topic, out_sequence=args.out_sequence)
    msg = f"wrote {len(recs)} estimates to {args.out}"
    if args.out_bag:
        msg += f" and {args.out_bag}"
    print(msg, file=sys.stderr)
    return 0
