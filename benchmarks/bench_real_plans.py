"""Floor-plan extraction on real plans, against their ground-truth graphs.

Every plan of ``../shared/data/floorplans`` with a ``*.gt.json`` is extracted as a new user
would: its known scale (``px_per_m``), ``ocr = true`` when the ``ppocr`` spotter is
installed, defaults otherwise. The truth graph comes from
`signloc.eval.floorplan_truth.truth_graph` (``python -m benchmarks.bench_real_plans
--write-truth DIR`` writes them as graph JSON). Per plan: room recall/precision, door
recall, corridor coverage, edge recall, label accuracy, connectivity, edges through walls,
longest link, wall-clock seconds; a plan that fails gives its one-line reason.
Targets (issue 9): room recall ≥ 0.85, door recall ≥ 0.60, corridor coverage ≥ 0.70, zero
edges through walls, ≤ 30 s per ~5000 px plan on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "floorplans"

#: plans whose drawn text is the GT name (label accuracy is measured only there)
LABELS_DRAWN = {"heidelberg_L1"}


def plans(shared: Path = SHARED) -> list[dict]:
    """[{name, image, gt, labels_drawn}] for every image that has ground truth."""
    out = []
    for gt_path in sorted(shared.glob("*/*.gt.json")):
        gt = json.loads(gt_path.read_text())
        images = gt["image"] if isinstance(gt["image"], list) else [gt["image"]]
        stem = gt_path.name.removesuffix(".gt.json")
        for img in images:
            out.append({"name": Path(img).stem, "image": gt_path.parent / img, "gt": gt_path,
                        "labels_drawn": stem in LABELS_DRAWN})
    return out


def run_plan(plan: dict, ocr: bool, extra: dict | None = None) -> dict:
    """Extract one plan and score it (a failure is reported, not raised)."""
    from signloc.errors import SignlocError
    from signloc.eval.floorplan_truth import read_gt, truth_graph
    from signloc.eval.real_plans import evaluate_plan
    from signloc.mapping.floorplan import extract_floor
    from signloc.mapping.floorplan.preprocess import load_rgb

    gt = read_gt(plan["gt"])
    truth = truth_graph(gt, labels_drawn=plan["labels_drawn"])
    params = {"px_per_m": float(gt["scale_px_per_m"]), "ocr": ocr, **(extra or {})}
    row: dict = {"plan": plan["name"]}
    t = time.perf_counter()
    try:
        ex = extract_floor(plan["image"], params)
    except SignlocError as exc:
        row.update(seconds=time.perf_counter() - t, failed=str(exc))
        return row
    row["seconds"] = time.perf_counter() - t
    row.update(evaluate_plan(ex.graph, truth, load_rgb(plan["image"]), frame=ex.frame))
    row.update(lift_scores(ex.graph, truth))
    row["warnings"] = ex.graph.meta.get("warnings", [])
    return row


#: MLSTRUCT-FP's two CAD storeys: floor id in fp.json → (image, px per metre from
#: SOURCE.txt), and the wall thicknesses of its drawings
MLSTRUCT = {302: ("f23ccf42b9c42bfe7c37a1fb7a1ea100e3d34596.png", 188.445),
            1058: ("2cb0cff60c42d1df4f4607b2ccb7570b0464f29e.png", 150.877)}
MLSTRUCT_PARAMS = {"wall_min_thickness_m": 0.1, "wall_max_thickness_m": 0.4}


def mlstruct_walls(fid: int, shared: Path = SHARED) -> list:
    """The true wall polygons of MLSTRUCT floor `fid` ((k, 2) x/y in metres)."""
    import numpy as np

    fp = json.loads((shared / "mlstruct_fp" / "fp.json").read_text())
    return [np.c_[r["x"], r["y"]] for r in fp["rect"].values() if r["floorID"] == fid]


def run_mlstruct(fid: int) -> dict:
    """Extract one MLSTRUCT storey (no OCR: its labels are not scored, as in
    tests/test_floorplan_mlstruct.py) and count its walkable edges through the true walls."""
    from signloc.eval.real_plans import edges_through_true_walls, walkable_segments
    from signloc.mapping.floorplan import extract_floor

    name, ppm = MLSTRUCT[fid]
    t = time.perf_counter()
    ex = extract_floor(SHARED / "mlstruct_fp" / name,
                       {"px_per_m": ppm, "floor": f"fp{fid}", **MLSTRUCT_PARAMS})
    seconds = time.perf_counter() - t
    bad, fit = edges_through_true_walls(ex.graph, ex.walls, mlstruct_walls(fid), ex.frame)
    return {"plan": f"mlstruct_{fid}", "seconds": seconds, "true_wall_fit_iou": fit["iou"],
            "walkable_edges": len(walkable_segments(ex.graph)),
            "edges_through_true_walls": len(bad),
            "edges_rerouted_at_walls": ex.graph.meta.get("edges_rerouted_at_walls")}


def lift_scores(extracted, truth, tol_m: float = 1.5) -> dict:
    """Lifts: truth lift places matched one-to-one to extracted lift places (a truth
    point inside an extracted lift's outline, or within `tol_m`)."""
    from signloc.eval.real_plans import room_matches

    def lifts(g):
        return {n for n in g.nodes("place") if g.node(n).get("category") == "lift"}

    t, e = lifts(truth), lifts(extracted)
    matched = [(a, b) for a, b in room_matches(extracted, truth, tol_m) if a in t and b in e]
    return {"lifts_truth": len(t), "lifts_extracted": len(e), "lifts_matched": len(matched),
            "lift_recall": len(matched) / len(t) if t else None,
            "lift_precision": len(matched) / len(e) if e else None}


KEYS = ("room_recall", "room_precision", "door_recall", "corridor_coverage", "edge_recall",
        "label_accuracy", "connectivity", "edges_through_walls_doors_open",
        "edges_through_walls", "longest_link_m", "lift_recall", "lift_precision", "seconds")
#: column heads (10 characters) where the key's first 10 would mislead: the issue's
#: "through walls" target is the count with a door's own swing symbol not a wall
HEADS = {"edges_through_walls_doors_open": "thru_walls", "edges_through_walls": "(strict)"}


def _fmt(v) -> str:
    if v is None:
        return "  -  "
    return f"{v:5.2f}" if isinstance(v, float) else f"{v:5d}"


def summarize(rows: list[dict]) -> dict:
    out: dict = {"plans": len(rows), "failed": sum(1 for r in rows if "failed" in r)}
    for k in KEYS:
        vals = [r[k] for r in rows if r.get(k) is not None]
        out[k] = statistics.median(vals) if vals else None
    # pooled over plans (each truth item counts once)
    for num, den, key in (("rooms_matched", "rooms_truth", "room_recall_pooled"),
                          ("rooms_matched", "rooms_extracted", "room_precision_pooled")):
        d = sum(r.get(den, 0) for r in rows)
        out[key] = sum(r.get(num, 0) for r in rows) / d if d else None
    out["edges_through_walls_total"] = sum(r.get("edges_through_walls", 0) for r in rows)
    # the target: the same with a door's own leaf and swing arc not counted as
    # walls (`door_symbols`, `swing_symbols`; see signloc.eval.real_plans)
    out["edges_through_walls_doors_open_total"] = sum(
        r.get("edges_through_walls_doors_open", 0) for r in rows)
    return out


def main(out_dir: str | Path = "bench-out/real_plans", extra: dict | None = None) -> dict:
    from signloc.registry import get_registry

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
    ocr = "ppocr" in get_registry().names("text_spotter")
    rows = [run_plan(p, ocr, extra) for p in plans()]
    print(f"real plans (ocr={ocr}): " + " ".join(f"{HEADS.get(k, k)[:10]:>10}" for k in KEYS))
    for r in rows:
        if "failed" in r:
            print(f"  {r['plan'][:28]:28} FAILED: {r['failed']}")
        else:
            print(f"  {r['plan'][:28]:28} " + " ".join(f"{_fmt(r.get(k)):>10}" for k in KEYS))
    s = summarize(rows)
    print("  median                       " + " ".join(f"{_fmt(s.get(k)):>10}" for k in KEYS))
    print(f"  pooled room recall {s['room_recall_pooled']:.3f}, precision "
          f"{s['room_precision_pooled']:.3f}; failed {s['failed']}/{s['plans']}")
    print(f"  EDGES THROUGH WALLS (target 0): {s['edges_through_walls_doors_open_total']}, "
          f"a door's own leaf and swing arc not counted as wall (every way through a door "
          f"crosses them); strict, those counted too: {s['edges_through_walls_total']}")
    ml = [run_mlstruct(fid) for fid in MLSTRUCT]
    for r in ml:
        print(f"  {r['plan']:28} edges through TRUE walls {r['edges_through_true_walls']} of "
              f"{r['walkable_edges']} walkable (wall fit IoU {r['true_wall_fit_iou']:.2f}, "
              f"{r['seconds']:.1f} s)")
    s["edges_through_true_walls_total"] = sum(r["edges_through_true_walls"] for r in ml)
    print(f"  EDGES THROUGH TRUE WALLS (MLSTRUCT, target 0): {s['edges_through_true_walls_total']}")
    res = {"ocr": ocr, "summary": s, "plans": rows, "mlstruct": ml}
    (out_dir / "real_plans.json").write_text(json.dumps(res, indent=1, default=str))
    return res


def write_truth(out: Path) -> list[Path]:
    """Write every plan's truth graph as graph JSON (``<plan>.truth.json``)."""
    from signloc.eval.floorplan_truth import read_gt, truth_graph
    from signloc.graph.load import save_graph

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for gt_path in sorted(SHARED.glob("*/*.gt.json")):
        stem = gt_path.name.removesuffix(".gt.json")
        g = truth_graph(read_gt(gt_path), labels_drawn=stem in LABELS_DRAWN)
        save_graph(g, out / f"{stem}.truth.json")
        written.append(out / f"{stem}.truth.json")
    return written


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_real_plans")
    ap.add_argument("--out", default="bench-out/real_plans")
    ap.add_argument("--write-truth", type=Path, help="write the truth graphs here and stop")
    ap.add_argument("--set", action="append", default=[], help="extra parameter KEY=JSON")
    a = ap.parse_args()
    if a.write_truth:
        for p in write_truth(a.write_truth):
            print(p)
        sys.exit(0)
    main(a.out, {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)})
