"""Benchmark of the OSM map source, registration and stitching (issue 5 targets).

Targets: the campus OSM file (Northwestern, 4.2 MB) loads in ≤ 30 s with ≤ 2 GB peak
memory; registration recovers real footprints under random similarity + noise with
IoU ≥ 0.95. Each load runs in a fresh subprocess so that its peak RSS is its own.
Run: ``python -m benchmarks.bench_mapping_osm [OUT_DIR]`` or ``main(out_dir)``.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "osm"
FILES = {
    "campus_nu": SHARED / "northwestern_campus" / "nu.osm",
    "monaco": SHARED / "monaco" / "monaco.osm.bz2",
}

_CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from signloc.graph.load import load_graph
g = load_graph(sys.argv[1])
dt = time.perf_counter() - t0
c = g.counts()
print(json.dumps({"seconds": dt, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "nodes": dict(c["nodes"]), "walkable_edges": c["summary"]["walkable_edges"]}))
"""


def _load_in_subprocess(path: Path) -> dict:
    r = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True,
                       cwd=ROOT, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def bench_loads(repeats: int = 3) -> dict:
    out = {}
    for name, path in FILES.items():
        runs = [_load_in_subprocess(path) for _ in range(repeats)]
        out[name] = {
            "median_s": round(statistics.median(r["seconds"] for r in runs), 3),
            "runs_s": [round(r["seconds"], 3) for r in runs],
            "peak_rss_mb": round(max(r["peak_rss_mb"] for r in runs), 1),
            "nodes": runs[0]["nodes"],
            "walkable_edges": runs[0]["walkable_edges"],
        }
    return out


def bench_registration(n: int = 30, noise: float = 0.005, seed: int = 7) -> dict:
    import numpy as np
    import shapely
    from shapely import wkt

    from signloc.graph.load import load_graph
    from signloc.mapping.registration import Similarity, iou, register_polygons

    g = load_graph(FILES["campus_nu"])
    polys = [wkt.loads(g.node(b)["polygon"]) for b in sorted(g.nodes("building"))
             if g.node(b).get("area", 0) > 300]
    polys = [p for p in polys if p.geom_type == "Polygon"]
    rng = np.random.default_rng(seed)
    ious, secs = [], []
    for i in rng.choice(len(polys), min(n, len(polys)), replace=False):
        Q = polys[i]
        T = Similarity(float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.05, 4.0)),
                       float(rng.uniform(-5e4, 5e4)), float(rng.uniform(-5e4, 5e4)))
        P = T.apply_geom(Q)
        c = np.asarray(P.exterior.coords)
        c = c + rng.normal(0, noise * math.sqrt(P.area), c.shape)
        c[-1] = c[0]
        Pn = shapely.make_valid(shapely.Polygon(c))
        t = time.perf_counter()
        r = register_polygons(Pn, Q, prior_rotation=None)
        secs.append(time.perf_counter() - t)
        ious.append(iou(r.transform.apply_geom(P), Q))
    return {"footprints": len(ious), "noise_rel_sd": noise,
            "iou_median": round(statistics.median(ious), 4), "iou_min": round(min(ious), 4),
            "share_ge_0.95": round(sum(x >= 0.95 for x in ious) / len(ious), 3),
            "seconds_median": round(statistics.median(secs), 3),
            "seconds_max": round(max(secs), 3)}


def main(out_dir: str | Path = "bench-out") -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = {"loads": bench_loads(), "registration": bench_registration()}
    nu = res["loads"]["campus_nu"]
    res["targets"] = {"campus_osm_le_30s": nu["median_s"] <= 30.0,
                      "memory_le_2GB": nu["peak_rss_mb"] <= 2048,
                      "registration_iou_ge_0.95": res["registration"]["iou_min"] >= 0.95}
    for name, r in res["loads"].items():
        print(f"{name}: load median {r['median_s']} s (runs {r['runs_s']}), peak RSS "
              f"{r['peak_rss_mb']} MB, nodes {r['nodes']}")
    rg = res["registration"]
    print(f"registration: {rg['footprints']} NU footprints, IoU median {rg['iou_median']} min "
          f"{rg['iou_min']}, {rg['seconds_median']} s median per footprint")
    print(f"targets: {res['targets']}")
    (out / "mapping_osm.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "bench-out")
