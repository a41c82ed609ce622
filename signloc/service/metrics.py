"""Prometheus metrics of the service (its own registry, exposed at ``/metrics``)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)


class _Quantiles:
    """p50/p90/p99 of the latest update latencies per event type (computed when scraped)."""

    def __init__(self, window: int = 2048) -> None:
        self.window = window
        self.samples: dict[str, deque[float]] = {}

    def add(self, etype: str, seconds: float) -> None:
        self.samples.setdefault(etype, deque(maxlen=self.window)).append(seconds)

    def collect(self):
        g = GaugeMetricFamily("signloc_update_latency_seconds",
                              "Latency from receiving an event to applying it, over the latest "
                              f"{self.window} events of each type", labels=["type", "quantile"])
        for etype, vals in sorted(self.samples.items()):
            if vals:
                arr = np.fromiter(vals, dtype=float)
                for q in (0.5, 0.9, 0.99):
                    g.add_metric([etype, str(q)], float(np.quantile(arr, q)))
        yield g


class Metrics:
    """Counters and gauges of one service."""

    def __init__(self, sessions: Callable[[], int], frames_busy: Callable[[], int],
                 frames_waiting: Callable[[], int]) -> None:
        r = self.registry = CollectorRegistry()
        self.events = Counter("signloc_events", "Events received, by type and outcome "
                              "(applied, refused, dropped)", ["type", "outcome"], registry=r)
        self.frames = Counter("signloc_frames", "Image frames by outcome (read, dropped, "
                              "timed_out, failed)", ["outcome"], registry=r)
        self.latency = Histogram("signloc_update_seconds", "Latency from receiving an event to "
                                 "applying it", ["type"], buckets=BUCKETS, registry=r)
        Gauge("signloc_sessions", "Open sessions", registry=r).set_function(sessions)
        Gauge("signloc_frame_workers_busy", "Parsing threads busy", registry=r).set_function(frames_busy)
        Gauge("signloc_frames_waiting", "Sessions with a frame waiting for a thread",
              registry=r).set_function(frames_waiting)
        self.requests = Histogram("signloc_request_seconds", "The service's time on an HTTP "
                                  "request (received to answered), by route", ["route"],
                                  buckets=BUCKETS, registry=r)
        self.quantiles = _Quantiles()
        r.register(self.quantiles)

    def observe(self, etype: str, seconds: float) -> None:
        self.latency.labels(etype).observe(seconds)
        self.quantiles.add(etype, seconds)

    def request(self, route: str, seconds: float) -> None:
        self.requests.labels(route).observe(seconds)

    def render(self) -> bytes:
        return generate_latest(self.registry)
