"""Routing speed and memory: campus graph and a generated 100k-node street grid."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.common import TracedPeak, median_ms, peak_rss_mb
from signloc.graph.load import load_graph
from signloc.sim.generate import street_grid


def _per_target(graph, targets) -> dict:
    router = graph.router()
    times = []
    for t in targets:
        router.clear()
        t0 = time.perf_counter()
        router.route_to(t)
        times.append((time.perf_counter() - t0) * 1e3)
    warm = median_ms(lambda: router.route_to(targets[0]), repeat=50)
    return {"targets": len(targets), "cold_ms_median": float(np.median(times)),
            "cold_ms_p90": float(np.percentile(times, 90)), "cached_ms_median": warm}


def main(out_dir: Path) -> dict:
    rng = np.random.default_rng(0)
    campus = load_graph("campus")
    places = [n for n in campus.labelled_nodes() if campus.access_nodes(n)]
    res = {"campus": {"nodes": len(campus), **_per_target(campus, list(rng.choice(places, 100)))}}
    print(f"campus: {res['campus']}")

    t0 = time.perf_counter()
    grid = street_grid(316, 317, places=100, seed=1)
    build_s = time.perf_counter() - t0
    with TracedPeak() as mem:
        t0 = time.perf_counter()
        grid.arrays()
        grid.router()
        compile_s = time.perf_counter() - t0
        targets = [n for n in grid.nodes("place")][:100]
        stats = _per_target(grid, targets)
    res["grid_100k"] = {"nodes": len(grid), "walkable_edges": int(grid.arrays().walk_dst.size),
                        "build_s": build_s, "compile_s": compile_s, **stats,
                        "routing_peak_traced_mb": mem.peak_mb, "process_peak_rss_mb": peak_rss_mb()}
    print(f"grid: {res['grid_100k']}")
    return res
