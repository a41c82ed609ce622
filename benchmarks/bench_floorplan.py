"""Floor-plan extraction benchmark: quality on rendered plans, speed/memory on real plans.

``main(out_dir)`` prints the figures and returns them as a dict:
* rendered plans (both styles, several layouts): node recall/precision within 1.5 m, edge
  recall, dir8 agreement, label accuracy (needs the ``ppocr`` text spotter; reported as
  not measured when it is not installed) — medians over the plans;
* the 3220×2584 MI venue map end to end (OCR included when available) on one core
  (a child process pinned to one CPU, onnxruntime/BLAS threads 1): wall time (median of 3)
  and peak memory; the 64 Mpx MLSTRUCT plan once, for memory.
Targets (issue 5): recall ≥ 0.9, precision ≥ 0.9, label accuracy ≥ 0.9, ≤ 30 s, ≤ 2 GB.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "floorplans"
MI = SHARED / "navigatum_tum_mi" / "mi_overlay_EG.png"
ML = SHARED / "mlstruct_fp" / "f23ccf42b9c42bfe7c37a1fb7a1ea100e3d34596.png"

_CHILD = r"""
import json, os, resource, sys, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
from signloc.mapping.floorplan import extract_floor
path, params = sys.argv[1], json.loads(sys.argv[2])
t = time.perf_counter()
ex = extract_floor(path, params)
dt = time.perf_counter() - t
c = ex.graph.counts()["nodes"]
print(json.dumps({"seconds": dt, "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "timings": ex.timings, "nodes": dict(c), "texts": len(ex.texts)}))
"""


def _ocr_available() -> bool:
    from signloc.registry import get_registry

    return "ppocr" in get_registry().names("text_spotter")


def _child(path: Path, params: dict) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), json.dumps(params)],
                         capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_rendered(out_dir: Path, seeds=range(100, 108), ocr: bool = False) -> dict:
    from signloc.eval.extraction import evaluate, match_nodes
    from signloc.graph.load import load_graph
    from signloc.mapping.floorplan import extract_floor
    from signloc.sim.render_plan import write_plan

    rows = []
    for seed in seeds:
        for style in ("lines", "venue"):
            r = write_plan(out_dir / "plans", seed, style)
            params = json.loads(Path(r["params"]).read_text())
            if ocr:
                params["ocr"] = True
            t = time.perf_counter()
            ex = extract_floor(r["image"], params)
            dt = time.perf_counter() - t
            truth = load_graph(r["graph"])
            res = evaluate(ex.graph, truth, tol=1.5)
            inv = {t: e for e, t in match_nodes(ex.graph, truth, 1.5).items()}
            vert = {"stairs": [0, 0], "lift": [0, 0]}
            for n in truth.nodes("place"):
                cat = truth.node(n).get("category")
                if cat in vert:
                    e = inv.get(n)
                    vert[cat][1] += 1
                    vert[cat][0] += int(e is not None and ex.graph.node(e).get("category") == cat)
            rows.append({"seed": seed, "style": style, "layout": r["layout"], "seconds": dt,
                         **{k: res[k] for k in ("node_recall", "node_precision", "edge_recall",
                                                "dir8_agreement", "label_accuracy")},
                         "per_class": {k: res[k] for k in ("centreline", "place", "portal")},
                         "vertical": vert})
    def med(k):
        vals = [r[k] for r in rows if r[k] is not None]
        return statistics.median(vals) if vals else None

    out = {k: med(k) for k in ("node_recall", "node_precision", "edge_recall",
                               "dir8_agreement", "seconds")}
    out["min_node_recall"] = min(r["node_recall"] for r in rows)
    out["min_node_precision"] = min(r["node_precision"] for r in rows)
    out["label_accuracy"] = med("label_accuracy") if ocr else "not measured (no ppocr spotter)"
    out["plans"] = len(rows)
    for cat in ("stairs", "lift"):
        found = sum(r["vertical"][cat][0] for r in rows)
        total = sum(r["vertical"][cat][1] for r in rows)
        out[f"{cat}_recognised"] = f"{found}/{total}"
    (out_dir / "rendered.json").write_text(json.dumps(rows, indent=1))
    return out


def main(out_dir: str | Path = "bench-out/floorplan") -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ocr = _ocr_available()
    res: dict = {"ocr": ocr}
    res["rendered"] = bench_rendered(out_dir, ocr=ocr)
    r = res["rendered"]
    print(f"rendered plans ({r['plans']}): node recall {r['node_recall']:.3f} "
          f"(min {r['min_node_recall']:.3f}), precision {r['node_precision']:.3f} "
          f"(min {r['min_node_precision']:.3f}), edge recall {r['edge_recall']:.3f}, "
          f"dir8 {r['dir8_agreement']:.3f}, label accuracy {r['label_accuracy']}; stairs "
          f"{r['stairs_recognised']}, lifts {r['lift_recognised']} recognised by their symbols")
    if MI.exists():
        params = {"px_per_m": 12.0, "ocr": ocr}
        runs = [_child(MI, params) for _ in range(3)]
        res["mi"] = {"seconds_median": statistics.median(x["seconds"] for x in runs),
                     "max_rss_mb": max(x["max_rss_mb"] for x in runs),
                     "timings": runs[0]["timings"], "nodes": runs[0]["nodes"],
                     "ocr_texts": runs[0]["texts"]}
        m = res["mi"]
        print(f"MI 3220x2584 end to end (one core, ocr={ocr}): {m['seconds_median']:.1f} s median "
              f"of 3, peak {m['max_rss_mb']:.0f} MB; stages {json.dumps({k: round(v, 2) for k, v in m['timings'].items()})}")
    if ML.exists():
        x = _child(ML, {"px_per_m": 188.445, "wall_min_thickness_m": 0.1,
                        "wall_max_thickness_m": 0.4})
        res["mlstruct_64mpx"] = {"seconds": x["seconds"], "max_rss_mb": x["max_rss_mb"]}
        print(f"MLSTRUCT 9500x6714 (one core): {x['seconds']:.1f} s, peak {x['max_rss_mb']:.0f} MB")
    (out_dir / "summary.json").write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "bench-out/floorplan")
