"""One localization session: a filter on the service's graph, fed events in timestamp order.

Events are validated as sequence lines are (`signloc.sequence.parse_event`), then queued in
timestamp order; an image holds the events after it until it has been read (or dropped,
or timed out). An event older than one already applied is refused (409). Every applied
event is journaled before it is acknowledged (see `signloc.service.store`).
"""

from __future__ import annotations

import asyncio
import bisect
import logging
import math
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.errors import SignlocError
from signloc.localization.run import Localizer, frame_cues
from signloc.sequence import Event, parse_event
from signloc.service.pose import current_pose, pose_record
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.service.core import Service

SOURCE = "<session>"
log = logging.getLogger(__name__)


class Refused(Exception):
    """A request the service turns down: HTTP status and a one-line reason."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


@dataclass(eq=False)
class Item:
    """An accepted event waiting to be applied."""

    ev: Event
    obj: dict[str, Any]
    t: float
    received: float
    future: asyncio.Future
    data: bytes | None = None  # image bytes
    name: str = ""
    state: str = "queued"  # images: waiting → reading → ready (or dropped)
    cues: list[Cue] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    timer: asyncio.TimerHandle | None = None
    read_ms: float | None = None  # the sign pipeline's time on this frame


def parse_prior(raw: Any) -> dict[str, Any] | None:
    """A session's prior: floor, building, node or x/y with sigma (m), heading with
    heading_sigma (rad). Raises Refused(400) on a bad one."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise Refused(400, "prior must be an object")
    known = {"floor", "building", "node", "x", "y", "sigma", "heading", "heading_sigma"}
    if bad := sorted(set(raw) - known):
        raise Refused(400, f"unknown prior field(s) {', '.join(bad)} (expected {', '.join(sorted(known))})")
    out: dict[str, Any] = {}
    for k in ("floor", "building"):
        if raw.get(k) is not None:
            if not isinstance(raw[k], str | int) or isinstance(raw[k], bool):
                raise Refused(400, f"prior {k} must be a name")
            out[k] = str(raw[k])
    if raw.get("node") is not None:
        out["node"] = raw["node"]
    if ("x" in raw) != ("y" in raw):
        raise Refused(400, "prior x and y come together")
    for k in ("x", "y", "sigma", "heading", "heading_sigma"):
        v = raw.get(k)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise Refused(400, f"prior {k} must be a finite number, got {v!r}")
        if k in ("sigma", "heading_sigma") and v <= 0:
            raise Refused(400, f"prior {k} must be positive")
        out[k] = float(v)
    return out


class Session:
    """A filter and its queue of events."""

    def __init__(self, service: Service, spec: dict[str, Any]) -> None:
        self.service = service
        self.spec = spec
        self.id: str = spec["id"]
        self.loc = Localizer(service.graph, service.config, particles=spec.get("particles"),
                             seed=spec.get("seed", 0))
        self.items: list[Item] = []
        self.next_index = 0
        self.applied = 0
        self.applied_t = -math.inf
        self.last_t: float | None = None
        self.last: dict[str, Any] | None = None
        self.waiting: Item | None = None
        self.counts = {"frames_received": 0, "frames_read": 0, "frames_dropped": 0,
                       "frames_timed_out": 0, "refused": 0}
        self.subscribers: set[asyncio.Queue] = set()
        self.closed = False

    # ----- creation and restore ---------------------------------------------------------
    def initialize(self) -> None:
        """Spread the particles: from the prior, else as `signloc localize` would."""
        pf, prior, topo = self.loc.filter, self.spec.get("prior"), bool(self.spec.get("odometry"))
        if not prior:
            self.loc.start(topo)
            return
        pf.topometric = topo
        node = prior.get("node")
        if node is not None:
            from signloc.sequence import _resolve_node

            try:
                node = _resolve_node(node, self.service.graph)
            except ValueError:
                raise Refused(400, f"prior node {node!r} is not in the graph") from None
        xy = (prior["x"], prior["y"]) if "x" in prior else None
        try:
            pf.init_prior(floor=prior.get("floor"), building=prior.get("building"), node=node,
                          xy=xy, sigma=prior.get("sigma", 5.0), heading=prior.get("heading"),
                          heading_sigma=prior.get("heading_sigma", 0.3), n=self.loc.particles)
        except ValueError as exc:
            raise Refused(400, str(exc)) from None

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(meta, arrays) of a snapshot."""
        pf = self.loc.filter
        fmeta, arrays = pf.get_state()
        meta = {"format": 1, "spec": self.spec, "next_index": self.next_index,
                "applied": self.applied, "applied_t": None if self.applied_t == -math.inf else self.applied_t,
                "last_t": self.last_t, "last": self.last, "counts": self.counts,
                "filter": fmeta}
        return meta, arrays

    def restore(self, meta: dict[str, Any], arrays: dict[str, np.ndarray],
                journal: list[dict[str, Any]]) -> int:
        """Load a snapshot and re-apply its journal; returns the number of events replayed."""
        self.loc.filter.set_state(meta["filter"], arrays)
        self.next_index, self.applied = int(meta["next_index"]), int(meta["applied"])
        self.applied_t = -math.inf if meta["applied_t"] is None else float(meta["applied_t"])
        self.last_t, self.last = meta["last_t"], meta["last"]
        self.counts.update(meta.get("counts", {}))
        n = 0
        for entry in sorted(journal, key=lambda e: e["seq"]):
            if entry["seq"] < self.applied:
                continue
            ev = self._event(entry["obj"], entry["i"])
            cues = [Cue(**c) for c in entry.get("cues", [])]
            self._apply(ev, entry["obj"], cues, entry.get("extra", {}), journal=False)
            self.next_index = max(self.next_index, entry["i"] + 1)
            if ev.t is not None:
                self.applied_t = max(self.applied_t, ev.t)
                self.last_t = ev.t if self.last_t is None else max(self.last_t, ev.t)
            n += 1
        return n

    # ----- accepting events ------------------------------------------------------------
    def _event(self, obj: dict[str, Any], index: int) -> Event:
        try:
            etype, data, gt, t, cues = parse_event(obj, self.service.graph)
        except ValueError as exc:
            raise Refused(400, str(exc)) from None
        return Event(index=index, line=index + 1, type=etype, data=data, gt=gt, t=t, cues=cues)

    def accept(self, obj: Any, data: bytes | None = None, name: str = "") -> Item:
        """Validate and queue one event (an image when `data` is given); never blocks."""
        if self.closed:
            raise Refused(404, f"session {self.id!r} was deleted")
        received = time.perf_counter()
        if len(self.items) >= int(self.service.settings["max_pending"]):
            raise Refused(503, f"session {self.id!r} has {len(self.items)} events waiting (max_pending)")
        ev = self._event(obj, self.next_index)
        if ev.type == "image" and data is None:
            raise Refused(400, "post image bytes to /images (an image path is not read by the service)")
        t = ev.t if ev.t is not None else (self.last_t if self.last_t is not None else self.applied_t)
        if t < self.applied_t:
            raise Refused(409, f"event at t={t} is older than the last applied event "
                               f"(t={self.applied_t}): events must come in timestamp order")
        self.next_index += 1
        if ev.t is not None:
            self.last_t = t if self.last_t is None else max(self.last_t, t)
        loop = asyncio.get_running_loop()
        item = Item(ev=ev, obj=obj, t=t, received=received, future=loop.create_future(),
                    data=data, name=name)
        bisect.insort_right(self.items, item, key=lambda it: it.t)
        if ev.type == "image":
            self._queue_frame(item, loop)
        self._pump()
        return item

    def _queue_frame(self, item: Item, loop: asyncio.AbstractEventLoop) -> None:
        self.counts["frames_received"] += 1
        if self.waiting is not None:
            self._drop(self.waiting, "superseded by a newer frame")
        item.state = "waiting"
        self.waiting = item
        item.timer = loop.call_later(float(self.service.settings["frame_timeout"]), self._timeout, item)
        self.service.pool.offer(self)

    def take_frame(self) -> Item | None:
        """The waiting frame, for a parsing thread (None when it went meanwhile)."""
        item, self.waiting = self.waiting, None
        if item is None or item.state != "waiting":
            return None
        item.state = "reading"
        return item

    def frame_done(self, item: Item, result: Any) -> None:
        if item.state != "reading":  # timed out or dropped meanwhile: too late
            return
        if item.timer is not None:
            item.timer.cancel()
        if isinstance(result, BaseException):
            item.cues, item.extra = [], {"error": f"sign pipeline failed: {type(result).__name__}: {result}"}
            self.service.metrics.frames.labels("failed").inc()
        else:
            item.cues, item.extra = frame_cues(result)
            self.service.metrics.frames.labels("read").inc()
            total = getattr(result, "timings", {}).get("total")
            item.read_ms = None if total is None else round(total * 1e3, 2)
        self.counts["frames_read"] += 1
        item.state, item.data = "ready", None
        self._pump()

    def _timeout(self, item: Item) -> None:
        if item.state in ("waiting", "reading"):
            limit = self.service.settings["frame_timeout"]
            self._drop(item, f"not read within frame_timeout ({limit} s)", outcome="timed_out")

    def _drop(self, item: Item, reason: str, outcome: str = "dropped") -> None:
        if item is self.waiting:
            self.waiting = None
        if item.timer is not None:
            item.timer.cancel()
        item.state, item.data = "dropped", None
        if item in self.items:
            self.items.remove(item)
        self.counts["frames_dropped" if outcome == "dropped" else "frames_timed_out"] += 1
        self.service.metrics.frames.labels(outcome).inc()
        self.service.metrics.events.labels("image", outcome).inc()
        if not item.future.done():
            item.future.set_result({"event": item.ev.index, "dropped": True, "reason": reason,
                                    "session": self.id})
        self._pump()

    # ----- applying --------------------------------------------------------------------
    def _pump(self) -> None:
        while self.items and not self.closed:
            head = self.items[0]
            if head.ev.type == "image" and head.state != "ready":
                return
            self.items.pop(0)
            try:
                result = self._apply(head.ev, head.obj, head.cues, head.extra)
            except Refused as exc:
                self.counts["refused"] += 1
                self.service.metrics.events.labels(head.ev.type, "refused").inc()
                if not head.future.done():
                    head.future.set_exception(exc)
                continue
            except Exception as exc:  # a bug: answer 500, keep the session serving
                log.exception("session %s: event %d failed", self.id, head.ev.index)
                self.service.metrics.events.labels(head.ev.type, "failed").inc()
                if not head.future.done():
                    head.future.set_exception(Refused(500, f"internal error: {type(exc).__name__}: {exc}"))
                continue
            self.applied_t = max(self.applied_t, head.t)
            m = self.service.metrics
            m.observe(head.ev.type, time.perf_counter() - head.received)
            m.events.labels(head.ev.type, "applied").inc()
            if head.read_ms is not None:
                result = {**result, "read_ms": head.read_ms}
            if not head.future.done():
                head.future.set_result(result)

    def _apply(self, ev: Event, obj: dict[str, Any], cues: list[Cue], extra: dict[str, Any],
               journal: bool = True) -> dict[str, Any]:
        loc = self.loc
        if ev.type in ("action", "odometry"):
            try:
                loc.move(ev, SOURCE)
            except SignlocError as exc:
                raise Refused(400, exc.problem) from None
            result: dict[str, Any] = {"event": ev.index, "type": ev.type, "applied": True}
        else:
            rec = loc.observe(ev, ev.cues if ev.type == "sign" else cues, extra)
            result = pose_record(loc.filter, self.service.graph, rec)
            if ev.t is not None:
                result["t"] = ev.t
            result["session"] = self.id
            self.last = result
        self.applied += 1
        if journal and self.service.store is not None:
            entry: dict[str, Any] = {"seq": self.applied - 1, "i": ev.index, "obj": obj}
            if ev.type == "image":
                entry["cues"] = [c.to_json() for c in cues]
                entry["extra"] = extra
            self.service.store.append(self.id, entry)
            if self.applied % int(self.service.settings["snapshot_every"]) == 0:
                self.service.save(self)
        if ev.type in ("sign", "image"):
            self._push(result)
        return result

    # ----- reading ---------------------------------------------------------------------
    def _push(self, result: dict[str, Any]) -> None:
        for q in self.subscribers:
            if q.full():  # a slow client gets the newest estimates
                q.get_nowait()
            q.put_nowait(result)

    def pose(self) -> dict[str, Any]:
        """The estimate now (after the latest motion too) and the event it follows."""
        out = current_pose(self.loc.filter, self.service.graph)
        out["event"] = self.last["event"] if self.last else None
        out["applied"] = self.applied
        out["session"] = self.id
        if self.last_t is not None:
            out["t"] = self.last_t
        return out

    def info(self) -> dict[str, Any]:
        return {"id": self.id, "created": self.spec.get("created"), "odometry": bool(self.spec.get("odometry")),
                "prior": self.spec.get("prior"), "events": self.next_index, "applied": self.applied,
                "pending": len(self.items), **self.counts, "last": self.last}

    def close(self) -> None:
        """Stop: pending events are answered 410, pending frames forgotten, streams ended."""
        self.closed = True
        for q in self.subscribers:
            if q.full():
                q.get_nowait()
            q.put_nowait(None)
        self.service.pool.withdraw(self)
        for item in self.items:
            if item.timer is not None:
                item.timer.cancel()
            if not item.future.done():
                item.future.set_exception(Refused(410, f"session {self.id!r} closed"))
        self.items.clear()
        self.waiting = None


def new_spec(body: dict[str, Any], sid: str) -> dict[str, Any]:
    """The creation parameters of a session, validated."""
    known = {"id", "prior", "odometry", "particles", "seed"}
    if bad := sorted(set(body) - known):
        raise Refused(400, f"unknown field(s) {', '.join(bad)} (expected {', '.join(sorted(known))})")
    spec: dict[str, Any] = {"id": sid, "created": datetime.now(UTC).isoformat(timespec="seconds"),
                            "prior": parse_prior(body.get("prior")),
                            "odometry": body.get("odometry", False)}
    if not isinstance(spec["odometry"], bool):
        raise Refused(400, "odometry must be true or false")
    for k, low in (("particles", 1), ("seed", 0)):
        v = body.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < low):
            raise Refused(400, f"{k} must be an integer >= {low}")
        spec[k] = v
    if spec["seed"] is None:
        spec["seed"] = 0
    return spec
