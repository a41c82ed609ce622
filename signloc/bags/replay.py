"""``signloc localize --bag RUN --image-topic T --odom-topic T [--rate R] [--out-bag OUT]``:
replay a bag through the localizer, one event at a time, as `signloc localize` does a file.

Frames are read at most `rate` per second *after shortlisting*: a frame within 1/rate s of
the last frame that showed a place's name is skipped unread; frames without such text do not
count. Each read frame gives a result line (as an image event of a sequence does).
"""

from __future__ import annotations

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


def localize_bag(graph: NavGraph, config: Config, bag: str | Path, out: str | Path,
                 image_topic: str | None, odom_topic: str | None, rate: float = 1.0,
                 out_bag: str | Path | None = None, particles: int | None = None,
                 seed: int = 0) -> list[dict[str, Any]]:
    """Localize a bag; writes the result lines to `out` (and the poses to `out_bag`)."""
    from signloc.signs.pipeline import SignPipeline

    bag = Path(bag)
    if rate < 0:
        raise SignlocError("--rate must be >= 0 (0: every frame)")
    loc = Localizer(graph, config, particles=particles, seed=seed)
    loc.start(_has_odometry(bag, odom_topic))
    pipe = SignPipeline(config, graph).prepare() if image_topic else None
    writer = None
    if out_bag is not None:
        from signloc.bags.write import PoseBagWriter

        writer = PoseBagWriter(out_bag).__enter__()
    records: list[dict[str, Any]] = []
    last_sign_t: float | None = None
    index = 0
    try:
        with ResultWriter(out) as w:
            for be in bag_events(bag, image_topic, odom_topic):
                if be.type == "image" and rate > 0 and last_sign_t is not None \
                        and be.t - last_sign_t < 1.0 / rate:
                    continue
                etype, data, gt, t, cues = parse_event(be.to_json())
                ev = Event(index=index, line=index + 1, type=etype, data=data, t=t)
                index += 1
                if be.type == "odometry":
                    loc.move(ev, bag)
                    continue
                res = parse_bytes(pipe, be.data or b"", be.name)
                if not str(res.skipped or "").startswith("shortlisted out"):
                    last_sign_t = be.t
                rec = pose_record(loc.filter, graph, loc.observe(ev, *frame_cues(res)))
                rec["t"] = round(be.t, 9)
                w.write(rec)
                records.append(rec)
                if writer is not None:
                    writer.write(be.t, rec)
    finally:
        if writer is not None:
            writer.__exit__(None, None, None)
    return records
