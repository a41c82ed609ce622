"""One localization session: a filter on the service's graph, fed events in timestamp order.

Events are validated as sequence lines are (`signloc.sequence.parse_event`), then queued in
timestamp order (`ordering`); an image holds the events after it until it has been read,
dropped or timed out (`frameslot`). An event older than one already applied is refused
(409). Every applied event is journaled before it is acknowledged (`persist`, `store`);
every ``snapshot_every`` events a snapshot is written in a thread (`Service.save_later`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from typing import TYPE_CHECKING, Any

from signloc.errors import SignlocError
from signloc.localization.run import Localizer
from signloc.sequence import Event, parse_event
from signloc.service.frameslot import FrameSlot
from signloc.service.ordering import EventQueue, Item
from signloc.service.persist import journal_entry
from signloc.service.pose import current_pose, pose_record
from signloc.service.refused import Refused
from signloc.service.spec import start_filter
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.service.core import Service

SOURCE = "<session>"
log = logging.getLogger(__name__)


class Session:
    """A filter, its queue of events and the clients streaming its estimates."""

    def __init__(self, service: Service, spec: dict[str, Any]) -> None:
        self.service = service
        self.spec = spec
        self.id: str = spec["id"]
        self.loc = Localizer(service.graph, service.config, particles=spec.get("particles"),
                             seed=spec.get("seed", 0), registry=service.plugins)
        self.loc.filter.share_caches(service.template().filter)
        self.queue = EventQueue()
        self.frames = FrameSlot(self)
        self.next_index = 0
        self.applied = 0
        self.applied_t = -math.inf
        self.last_t: float | None = None
        self.last: dict[str, Any] | None = None
        self.counts = {"frames_received": 0, "frames_read": 0, "frames_dropped": 0,
                       "frames_timed_out": 0, "refused": 0}
        self.subscribers: set[asyncio.Queue] = set()
        self.closed = False

    def initialize(self) -> None:
        """Spread the particles: from the prior, else as `signloc localize` would."""
        start_filter(self.loc, self.spec, self.service.graph)

    # ----- accepting events ------------------------------------------------------------
    def parse(self, obj: dict[str, Any], index: int) -> Event:
        """The event of a sequence line, validated (Refused(400) when it is bad)."""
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
        if len(self.queue) >= int(self.service.settings["max_pending"]):
            raise Refused(503, f"session {self.id!r} has {len(self.queue)} events waiting (max_pending)")
        ev = self.parse(obj, self.next_index)
        if ev.type == "image" and data is None:
            raise Refused(400, "post image bytes to /images (an image path is not read by the service)")
        t = self._time_of(ev)
        self.next_index += 1
        if ev.t is not None:
            self.last_t = t if self.last_t is None else max(self.last_t, t)
        loop = asyncio.get_running_loop()
        item = Item(ev=ev, obj=obj, t=t, received=received, future=loop.create_future(),
                    data=data, name=name)
        self.queue.add(item)
        if ev.type == "image":
            self.frames.queue(item, loop)
        self.pump()
        return item

    def _time_of(self, ev: Event) -> float:
        """The event's place in time (untimed: after the latest); Refused(409) when older
        than an event already applied."""
        t = ev.t if ev.t is not None else (self.last_t if self.last_t is not None else self.applied_t)
        if t < self.applied_t:
            raise Refused(409, f"event at t={t} is older than the last applied event "
                               f"(t={self.applied_t}): events must come in timestamp order")
        return t

    # ----- applying --------------------------------------------------------------------
    def pump(self) -> None:
        """Apply the events at the head of the queue that can be applied now."""
        while not self.closed and (head := self.queue.pop_ready()) is not None:
            self._settle(head)

    def _settle(self, head: Item) -> None:
        """Apply one item and answer its request (500 on a bug: the session keeps serving)."""
        m = self.service.metrics
        try:
            result = self.apply(head.ev, head.obj, head.cues, head.extra)
        except Refused as exc:
            self.counts["refused"] += 1
            m.events.labels(head.ev.type, "refused").inc()
            _answer(head, exc=exc)
            return
        except Exception as exc:
            log.exception("session %s: event %d failed", self.id, head.ev.index)
            m.events.labels(head.ev.type, "failed").inc()
            _answer(head, exc=Refused(500, f"internal error: {type(exc).__name__}: {exc}"))
            return
        self.applied_t = max(self.applied_t, head.t)
        m.observe(head.ev.type, time.perf_counter() - head.received)
        m.events.labels(head.ev.type, "applied").inc()
        _answer(head, result if head.read_ms is None else {**result, "read_ms": head.read_ms})
        if head.ev.type in ("sign", "image"):
            self._push(result)

    def apply(self, ev: Event, obj: dict[str, Any], cues: list[Cue], extra: dict[str, Any],
              journal: bool = True) -> dict[str, Any]:
        """Update the filter with one event (journaled unless replaying); its result."""
        if ev.type in ("action", "odometry"):
            try:
                self.loc.move(ev, SOURCE)
            except SignlocError as exc:
                raise Refused(400, exc.problem) from None
            result: dict[str, Any] = {"event": ev.index, "type": ev.type, "applied": True}
        else:
            result = self._observe(ev, ev.cues if ev.type == "sign" else cues, extra)
        self.applied += 1
        if journal and self.service.store is not None:
            self.service.store.append(self.id, journal_entry(self.applied - 1, ev, obj, cues, extra))
            if self.applied % int(self.service.settings["snapshot_every"]) == 0:
                # after the answer (its task runs first); written off the loop
                asyncio.get_running_loop().call_soon(self._snapshot)
        return result

    def _snapshot(self) -> None:
        if not self.closed:
            self.service.save_later(self)

    def _observe(self, ev: Event, cues: list[Cue], extra: dict[str, Any]) -> dict[str, Any]:
        rec = self.loc.observe(ev, cues, extra)
        result = pose_record(self.loc.filter, self.service.graph, rec)
        if ev.t is not None:
            result["t"] = ev.t
        result["session"] = self.id
        self.last = result
        return result

    # ----- reading ---------------------------------------------------------------------
    def _push(self, result: dict[str, Any] | None) -> None:
        """Hand an estimate (None: the end) to every stream; a slow client gets the newest."""
        for q in self.subscribers:
            if q.full():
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
                "pending": len(self.queue), **self.counts, "last": self.last}

    def close(self) -> None:
        """Stop: pending events are answered 410, pending frames forgotten, streams ended."""
        self.closed = True
        self._push(None)
        self.frames.close()
        for item in self.queue.clear():
            if item.timer is not None:
                item.timer.cancel()
            _answer(item, exc=Refused(410, f"session {self.id!r} closed"))


def _answer(item: Item, result: dict[str, Any] | None = None, exc: Exception | None = None) -> None:
    """Resolve the request waiting on `item` (once)."""
    if item.future.done():
        return
    if exc is not None:
        item.future.set_exception(exc)
    else:
        item.future.set_result(result)
