"""The ``[service]`` settings table of `signloc serve`."""

from __future__ import annotations

from typing import Any

from signloc.config import Config, register_section
from signloc.errors import SignlocError

SERVICE_DEFAULTS: dict[str, Any] = {
    "workers": 2,  # image-parsing threads (OCR, VLM) shared by all sessions
    "frame_timeout": 20.0,  # s: a frame not read by then is dropped, later events go on
    "max_image_bytes": 20 * 1024 * 1024,  # an upload larger than this is refused (413)
    "max_event_bytes": 256 * 1024,  # a JSON event larger than this is refused (413)
    "max_sessions": 64,
    "max_pending": 1000,  # events of a session waiting to be applied (behind a frame); more: 503
    "state_dir": "",  # where sessions are saved ("" : not saved); relative to the config
    "snapshot_every": 500,  # applied events between two snapshots of a session
    "stream_queue": 64,  # estimates buffered per WebSocket client (oldest dropped)
    "warm_s": 10.0,  # s at most, at start, routing toward the graph's labels (0: none)
}
register_section("service", SERVICE_DEFAULTS)

_MIN = {"workers": 1, "frame_timeout": 0.01, "max_image_bytes": 1024, "max_event_bytes": 1024,
        "max_sessions": 1, "max_pending": 1, "snapshot_every": 1, "stream_queue": 1,
        "warm_s": 0}


#: most image-parsing threads: each holds its own sign pipeline (OCR engine); a typo such as
#: 100000000 ended in "can't start new thread" and a service that never exited
MAX_WORKERS = 64


def service_settings(config: Config) -> dict[str, Any]:
    """The ``[service]`` table, with every number checked against its bounds."""
    s = config.section("service")
    for key, low in _MIN.items():
        v = s[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not v >= low:
            raise SignlocError(f"must be a number >= {low}, got {v!r}", path=config.source,
                               key=f"service.{key}")
    if s["workers"] > MAX_WORKERS:
        raise SignlocError(f"must be at most {MAX_WORKERS}, got {s['workers']!r}",
                           path=config.source, key="service.workers")
    return s
