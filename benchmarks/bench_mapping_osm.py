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


def bench_stitch(n_buildings: int = 10, floors: int = 3, seed: int = 1) -> dict:
    """Register and stitch `floors` synthetic floors into each of `n_buildings` NU buildings."""
    import numpy as np
    from shapely import wkt

    sys.path.insert(0, str(ROOT / "tests"))
    from mapping_helpers import make_floor  # the floor graphs the tests use

    from signloc.graph.load import load_graph
    from signloc.mapping.registration import Similarity, register_polygons
    from signloc.mapping.stitch import FloorPiece, stitch

    osm = load_graph(FILES["campus_nu"])
    named = sorted((n for n in osm.nodes("building") if osm.node(n).get("label")
                    and osm.node(n).get("area", 0) > 500), key=str)
    rng = np.random.default_rng(seed)
    chosen = [named[i] for i in rng.choice(len(named), n_buildings, replace=False)]
    pieces, ids, ious = [], {}, []
    t0 = time.perf_counter()
    for b in chosen:
        Q = wkt.loads(osm.node(b)["polygon"])
        c = Q.centroid
        local = Similarity(float(rng.uniform(-3, 3)), 1.0, 0, 0).compose(
            Similarity(0, 1, -c.x, -c.y)).apply_geom(Q)
        name = osm.node(b)["label"].replace("/", " ").replace(":", " ")
        ids[name] = b
        for lv in range(floors):
            r = register_polygons(local, Q, prior_rotation=None)
            ious.append(r.iou)
            pieces.append(FloorPiece(make_floor(local, entrance=lv == 0), name, f"L{lv}", lv,
                                     4.0 * lv, r.transform))
    t_reg = time.perf_counter() - t0
    t1 = time.perf_counter()
    graph, report = stitch(pieces, osm, ids)
    t_stitch = time.perf_counter() - t1
    t2 = time.perf_counter()
    graph.router().route_to_places([n for n in graph.nodes("place")][:1])
    t_route = time.perf_counter() - t2
    return {"buildings": n_buildings, "floors": len(pieces), "nodes": len(graph),
            "registration_s_per_floor": round(t_reg / len(pieces), 3),
            "iou_min": round(min(ious), 4), "stitch_s": round(t_stitch, 3),
            "vertical_links": len(report.vertical),
            "entrance_links": sum(len(e["links"]) for e in report.entrances),
            "first_route_s": round(t_route, 3)}


def main(out_dir: str | Path = "bench-out") -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = {"loads": bench_loads(), "registration": bench_registration(), "stitch": bench_stitch()}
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
    st = res["stitch"]
    print(f"stitch: {st['floors']} floors in {st['buildings']} buildings registered "
          f"({st['registration_s_per_floor']} s/floor, IoU min {st['iou_min']}) and stitched in "
          f"{st['stitch_s']} s: {st['nodes']} nodes, {st['vertical_links']} vertical links, "
          f"{st['entrance_links']} entrance links")
    print(f"targets: {res['targets']}")
    (out / "mapping_osm.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "bench-out")
