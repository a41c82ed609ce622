"""The bounded image-parsing pool: a few daemon threads shared by all sessions.

Each session has at most one frame being read and one waiting; a newer frame replaces the
waiting one (keep the newest, count the dropped), so nothing queues without bound however
fast frames arrive. Bookkeeping happens on the event loop; only `parse` runs in a thread.
Each thread makes its pipeline (loads the OCR models) when the pool starts, so the first
frame does not wait for it. Threads are daemons: a hung VLM never blocks shutdown.
"""

from __future__ import annotations

import asyncio
import logging
import queue
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from signloc.signs.image_bytes import parse_bytes

log = logging.getLogger(__name__)


class FramePool:
    """`workers` threads, each with its own sign pipeline (made by `make_pipeline`)."""

    def __init__(self, workers: int, make_pipeline: Callable[[], Any]) -> None:
        self.workers = int(workers)
        self.make_pipeline = make_pipeline
        self._jobs: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._ready: deque[Any] = deque()  # frame slots (`FrameSlot`) with a waiting frame, oldest first
        self._idle = self.workers
        self._loop: asyncio.AbstractEventLoop | None = None
        self._threads: list[threading.Thread] = []

    @property
    def busy(self) -> int:
        return self.workers - self._idle

    @property
    def waiting(self) -> int:
        return len(self._ready)

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        for k in range(self.workers):
            t = threading.Thread(target=self._work, name=f"signloc-frames-{k}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        """Stop the threads once they finish their frame (daemons: exit does not wait)."""
        for _ in self._threads:
            self._jobs.put(None)
        self._ready.clear()

    def offer(self, slot: Any) -> None:
        """`slot` (a session's `FrameSlot`) has a waiting frame: read it when a thread is free."""
        if slot not in self._ready:
            self._ready.append(slot)
        self._dispatch()

    def withdraw(self, slot: Any) -> None:
        if slot in self._ready:
            self._ready.remove(slot)

    def _dispatch(self) -> None:
        while self._idle > 0 and self._ready:
            slot = self._ready.popleft()
            item = slot.take_frame()
            if item is None:
                continue
            self._idle -= 1
            self._jobs.put((slot, item))

    def _work(self) -> None:
        pipeline = self._pipeline()  # models load at start, not on the first frame
        while True:
            job = self._jobs.get()
            if job is None:
                return
            slot, item = job
            try:
                if pipeline is None:
                    pipeline = self.make_pipeline()
                result: Any = parse_bytes(pipeline, item.data, item.name)
            except Exception as exc:
                log.warning("frame %s failed (%s: %s); the worker goes on with the next frame",
                            item.name, type(exc).__name__, exc)
                result = exc
            assert self._loop is not None
            try:
                self._loop.call_soon_threadsafe(self._done, slot, item, result)
            except RuntimeError:  # the loop is closed: shutting down
                return

    def _pipeline(self) -> Any:
        """A new sign pipeline, or None when it cannot be made now (each frame retries and
        reports why)."""
        try:
            return self.make_pipeline()
        except Exception as exc:
            log.warning("sign pipeline not ready at start (%s: %s); each frame tries again and "
                        "reports why", type(exc).__name__, exc)
            return None

    def _done(self, slot: Any, item: Any, result: Any) -> None:
        self._idle += 1
        slot.frame_done(item, result)
        self._dispatch()
