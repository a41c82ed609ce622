"""The service's own time on each HTTP request: from the moment uvicorn hands it over
(headers parsed) to the moment the answer's headers go out. Sent back as a standard
``Server-Timing: app;dur=MS, cpu;dur=MS`` header (so a client can tell its own and the
network's time from the service's) and observed in the metrics by route. ``cpu`` is the
event loop thread's CPU time over the same interval: on a busy machine, where the process
waits for a core, it stays what the request costs while ``app`` grows."""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable[[], Awaitable[Message]], Callable[[Message], Awaitable[None]]],
                   Awaitable[None]]

#: Route names of the metrics, by the last part of a path (few values: bounded cardinality).
ROUTES = frozenset({"events", "images", "pose", "health", "metrics", "sessions"})


def route_of(path: str) -> str:
    """The metrics' route name of a request path (``session`` for /v1/sessions/ID)."""
    last = path.rstrip("/").rpartition("/")[2]
    if last in ROUTES:
        return last
    return "session" if path.startswith("/v1/sessions/") else "other"


class Timing:
    """Pure ASGI middleware (no per-request objects beyond one closure)."""

    def __init__(self, app: ASGIApp, observe: Callable[[str, float], None]) -> None:
        self.app = app
        self.observe = observe

    async def __call__(self, scope: Scope, receive: Callable[[], Awaitable[Message]],
                       send: Callable[[Message], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0, c0 = time.perf_counter(), time.thread_time()

        async def timed(message: Message) -> None:
            if message["type"] == "http.response.start":
                dt, cpu = time.perf_counter() - t0, time.thread_time() - c0
                message["headers"] = [*message.get("headers", ()), (
                    b"server-timing", b"app;dur=%.3f, cpu;dur=%.3f" % (dt * 1e3, cpu * 1e3))]
                self.observe(route_of(scope["path"]), dt)
            await send(message)

        await self.app(scope, receive, timed)
