"""``signloc localize --bag RUN --image-topic T --odom-topic T [--rate R] [--out-bag OUT]``:
replay a bag through the localizer, one event at a time, as `signloc localize` does a file.

Frames are read at most `rate` per second *after shortlisting*: a frame within 1/rate s of
the last frame that showed a place's name is skipped unread; frames without such text do not
count. Each read frame gives a result line (as an image event of a sequence does).
"""

from __future__ import annotations

import bisect
import contextlib
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signloc.bags.read import bag_events
from signloc.errors import SignlocError
from signloc.localization.run import Localizer, frame_cues
from signloc.sequence import Event, ResultWriter, parse_event
from signloc.service.pose import pose_record
from signloc.signs.image_bytes import parse_bytes

if TYPE_CHECKING:
    from signloc.config import Config
    from signloc.graph.model import NavGraph


def _has_odometry(bag: Path, odom_topic: str | None) -> bool:
    if not odom_topic:
        return False
    from signloc.bags.read import open_bag

    with open_bag(bag) as reader:
        return any(c.topic == odom_topic and c.msgcount for c in reader.connections)


#: a ground-truth line applies to a frame at most this far from it in time (s)
GT_TOLERANCE = 0.5


def read_ground_truth(path: str | Path, graph: NavGraph) -> list[tuple[float, dict[str, Any]]]:
    """A ground-truth side file: JSON Lines ``{"t": s, "node": id, "heading": rad?}``,
    sorted by time; bad lines name file and line."""
    from signloc.sequence import _resolve_node, iter_json_lines

    out = []
    for i, obj in iter_json_lines(path, "ground-truth"):
        try:
            if not isinstance(obj, dict) or "t" not in obj or "node" not in obj:
                raise ValueError("a ground-truth line needs t and node")
            t, h = obj["t"], obj.get("heading")
            for v, what in ((t, "t"), (h, "heading")):
                if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)
                                      or not math.isfinite(v)):
                    raise ValueError(f"{what} must be a finite number, got {v!r}")
            node = _resolve_node(obj["node"], graph)
        except ValueError as exc:
            raise SignlocError(str(exc), path=path, line=i + 1) from None
        out.append((float(t), {"node": node, "heading": None if h is None else float(h)}))
    return sorted(out, key=lambda x: x[0])


def _gt_at(gts: list[tuple[float, dict[str, Any]]], t: float) -> dict[str, Any] | None:
    k = bisect.bisect_left(gts, t, key=lambda x: x[0])
    near = [gts[j] for j in (k - 1, k) if 0 <= j < len(gts)]
    best = min(near, key=lambda x: abs(x[0] - t), default=None)
    return best[1] if best is not None and abs(best[0] - t) <= GT_TOLERANCE else None


def localize_bag(graph: NavGraph, config: Config, bag: str | Path, out: str | Path,
                 image_topic: str | None, odom_topic: str | None, rate: float = 1.0,
                 out_bag: str | Path | None = None, particles: int | None = None,
                 seed: int = 0, gt: str | Path | None = None, gt_topic: str | None = None,
                 out_sequence: str | Path | None = None) -> list[dict[str, Any]]:
    """Localize a bag; writes the result lines to `out` (and the poses to `out_bag`; the
    events read, with ground truth from the side file `gt` or the pose topic `gt_topic`,
    to `out_sequence`)."""
    from signloc.atomic import check_writable
    from signloc.signs.pipeline import SignPipeline

    bag = Path(bag)
    if not rate >= 0:  # NaN too
        raise SignlocError("--rate must be >= 0 (0: every frame)")
    if out_sequence is not None:  # before the run, not after it
        check_writable(out_sequence, what="sequence")
    gts = _ground_truth(bag, graph, gt, gt_topic)
    loc = Localizer(graph, config, particles=particles, seed=seed)
    loc.start(_has_odometry(bag, odom_topic))
    pipe = SignPipeline(config, graph).prepare() if image_topic else None
    records: list[dict[str, Any]] = []
    derived: list[dict[str, Any]] = []
    with contextlib.ExitStack() as stack:
        writer = None
        if out_bag is not None:
            from signloc.bags.write import PoseBagWriter

            writer = stack.enter_context(PoseBagWriter(out_bag))
        with ResultWriter(out) as w:
            for t, rec in _replay(loc, pipe, bag, image_topic, odom_topic, rate, gts, derived):
                w.write(rec)
                records.append(rec)
                if writer is not None:
                    writer.write(t, rec)
    if out_sequence is not None:
        from signloc.sequence import write_sequence

        write_sequence(out_sequence, derived)
    return records


def _ground_truth(bag: Path, graph: NavGraph, gt: str | Path | None,
                  gt_topic: str | None) -> list[tuple[float, dict[str, Any]]]:
    """The ground truth of the side file `gt` or of the pose topic `gt_topic` (or none)."""
    if gt is not None and gt_topic:
        raise SignlocError("give --gt or --gt-topic, not both")
    if gt_topic:
        from signloc.bags.read import topic_ground_truth

        return topic_ground_truth(bag, gt_topic, graph)
    return read_ground_truth(gt, graph) if gt is not None else []


def _replay(loc: Localizer, pipe: Any, bag: Path, image_topic: str | None,
            odom_topic: str | None, rate: float, gts: list[tuple[float, dict[str, Any]]],
            derived: list[dict[str, Any]]) -> Iterator[tuple[float, dict[str, Any]]]:
    """(time, result line) of every frame read; odometry moves the filter. Each event read
    (with its ground truth) is appended to `derived`."""
    last_sign_t: float | None = None
    for be in bag_events(bag, image_topic, odom_topic):
        if be.type == "image" and rate > 0 and last_sign_t is not None \
                and be.t - last_sign_t < 1.0 / rate:
            continue
        obj = be.to_json()
        if be.type == "image" and (g := _gt_at(gts, be.t)) is not None:
            obj["gt"] = g
        derived.append(obj)
        etype, data, _, t, _cues = parse_event(obj)
        ev = Event(index=len(derived) - 1, line=len(derived), type=etype, data=data, t=t)
        if be.type == "odometry":
            loc.move(ev, bag)
            continue
        res = parse_bytes(pipe, be.data or b"", be.name)
        if not str(res.skipped or "").startswith("shortlisted out"):
            last_sign_t = be.t
        rec = pose_record(loc.filter, loc.graph, loc.observe(ev, *frame_cues(res)))
        rec["t"] = round(be.t, 9)
        yield be.t, rec
