"""A session's frames between upload and filter: at most one waiting for a parsing thread
(a newer frame replaces it; the older is dropped and counted), each dropped unless read
within ``frame_timeout``. The threads themselves are `signloc.service.frames.FramePool`'s."""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any

from signloc.localization.run import frame_cues
from signloc.service.ordering import Item

if TYPE_CHECKING:
    from signloc.service.session import Session


class FrameSlot:
    """The frame bookkeeping of one session (all on the event loop)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.waiting: Item | None = None

    def queue(self, item: Item, loop: asyncio.AbstractEventLoop) -> None:
        """`item` (an image) waits for a thread; it replaces a frame still waiting."""
        s = self.session
        s.counts["frames_received"] += 1
        if self.waiting is not None:
            self.drop(self.waiting, "superseded by a newer frame")
        item.state = "waiting"
        self.waiting = item
        item.timer = loop.call_later(float(s.service.settings["frame_timeout"]), self._timeout, item)
        s.service.pool.offer(self)

    def take_frame(self) -> Item | None:
        """The waiting frame, for a parsing thread (None when it went meanwhile)."""
        item, self.waiting = self.waiting, None
        if item is None or item.state != "waiting":
            return None
        item.state = "reading"
        return item

    def frame_done(self, item: Item, result: Any) -> None:
        """A thread read `item` (`result`: a SignResult, or the exception it raised)."""
        if item.state != "reading":  # timed out or dropped meanwhile: too late
            return
        if item.timer is not None:
            item.timer.cancel()
        frames = self.session.service.metrics.frames
        if isinstance(result, BaseException):
            item.cues, item.extra = [], {"error": f"sign pipeline failed: {type(result).__name__}: {result}"}
            frames.labels("failed").inc()
        else:
            item.cues, item.extra = frame_cues(result)
            frames.labels("read").inc()
            total = getattr(result, "timings", {}).get("total")
            item.read_ms = None if total is None else round(total * 1e3, 2)
        self.session.counts["frames_read"] += 1
        item.state, item.data = "ready", None
        self.session.pump()

    def _timeout(self, item: Item) -> None:
        if item.state in ("waiting", "reading"):
            limit = self.session.service.settings["frame_timeout"]
            self.drop(item, f"not read within frame_timeout ({limit} s)", outcome="timed_out")

    def drop(self, item: Item, reason: str, outcome: str = "dropped") -> None:
        """Forget a frame (answered ``dropped``); the events behind it go on."""
        s = self.session
        if item is self.waiting:
            self.waiting = None
        if item.timer is not None:
            item.timer.cancel()
        item.state, item.data = "dropped", None
        s.queue.discard(item)
        s.counts["frames_dropped" if outcome == "dropped" else "frames_timed_out"] += 1
        s.service.metrics.frames.labels(outcome).inc()
        s.service.metrics.events.labels("image", outcome).inc()
        if not item.future.done():
            item.future.set_result({"event": item.ev.index, "dropped": True, "reason": reason,
                                    "session": s.id})
        s.pump()

    def close(self) -> None:
        """No more frames: the pool forgets this slot."""
        self.session.service.pool.withdraw(self)
        self.waiting = None
