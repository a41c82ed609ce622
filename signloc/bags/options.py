"""The ``--bag`` options of ``signloc localize`` (kept here: localize_cmd stays small)."""

from __future__ import annotations

import argparse
from typing import Any


def add_bag_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ROS bags (with --bag)")
    g.add_argument("--image-topic", help="sensor_msgs/Image or CompressedImage topic")
    g.add_argument("--odom-topic", help="nav_msgs/Odometry topic")
    g.add_argument("--rate", type=float, default=1.0,
                   help="read at most this many frames per second after shortlisting (0: all; default 1)")
    g.add_argument("--gt", metavar="GT.jsonl", help="ground truth side file: JSON Lines of "
                   '{"t": seconds, "node": id, "heading": rad} (matched to frames within 0.5 s)')
    g.add_argument("--gt-topic", help="ground truth from a pose topic in the map frame "
                   "(PoseStamped, PoseWithCovarianceStamped or Odometry): nearest node, yaw")
    g.add_argument("--out-sequence", metavar="SEQ.jsonl", help="also write the events read "
                   "(odometry, frames, ground truth) as a sequence file, for `signloc eval`")
    g.add_argument("--out-bag", help="also write the poses (PoseWithCovarianceStamped, frame map) "
                   "to this new .bag, .mcap or ROS 2 bag folder")


#: the options above that mean something only with --bag (--rate has a default)
BAG_ONLY = ("image_topic", "odom_topic", "gt", "gt_topic", "out_sequence", "out_bag")


def bag_only_given(args: argparse.Namespace) -> str | None:
    """The first --bag option given without --bag (as the user spelt it), or None."""
    for dest in BAG_ONLY:
        if getattr(args, dest, None) is not None:
            return "--" + dest.replace("_", "-")
    return None


def localize_bag_args(args: argparse.Namespace, graph: Any, config: Any) -> int:
    from signloc.bags.replay import localize_bag
    from signloc.errors import SignlocError

    if not (args.image_topic or args.odom_topic):
        raise SignlocError("--bag needs --image-topic and/or --odom-topic")
    recs = localize_bag(graph, config, args.bag, args.out, args.image_topic, args.odom_topic,
                        rate=args.rate, out_bag=args.out_bag, particles=args.particles, seed=args.seed,
                        gt=args.gt, gt_topic=args.gt_topic, out_sequence=args.out_sequence)
    msg = f"wrote {len(recs)} estimates to {args.out}"
    if args.out_bag:
        msg += f" and {args.out_bag}"
    print(msg)
    return 0
