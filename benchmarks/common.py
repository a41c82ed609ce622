"""Timing and memory helpers shared by the benchmarks."""

from __future__ import annotations

import resource
import statistics
import time
import tracemalloc
from collections.abc import Callable


def median_ms(fn: Callable[[], object], repeat: int = 20, setup: Callable[[], object] | None = None) -> float:
    """Median wall time of `fn` in milliseconds over `repeat` runs (`setup` before each)."""
    times = []
    for _ in range(repeat):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class TracedPeak:
    """Peak Python/numpy allocation (MB) inside a `with` block (tracemalloc)."""

    def __enter__(self) -> TracedPeak:
        tracemalloc.start()
        self.peak_mb = 0.0
        return self

    def __exit__(self, *exc) -> None:
        self.peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
