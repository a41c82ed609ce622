"""Sign parsing benchmark: accuracy of the offline parser and speed of the whole pipeline.

- accuracy on the real photos of ../shared/data/signs (real_dev + easyocr_examples) with no
  map: the parser's main measure (issue 8 targets: precision and recall ≥ 0.70, sign
  accuracy ≥ 0.35), with the errors by kind and per image;
- accuracy on the committed rendered set (tests/data/signs; targets: cue precision ≥ 0.85,
  cue recall ≥ 0.85, sign accuracy ≥ 0.7) and on a fresh, larger rendered set;
- speed of spot + shortlist + detect + offline parse per 1280×720 frame on one core
  (target ≤ 1.5 s) and of frames shortlisted out (target ≤ 0.8 s); medians.

Run: ``python -m benchmarks.bench_signs OUT_DIR [--fresh N] [--frames N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "tests" / "data" / "signs"


def _pipeline(graph: Any) -> Any:
    from signloc.config import load_config
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    cfg.set("text_spotter.threads", 1)
    return SignPipeline(cfg, graph)


def _accuracy(pipe: Any, folder: Path) -> dict[str, Any]:
    from signloc.eval.signs import evaluate, read_annotations

    truth = read_annotations(folder / "annotations.jsonl")
    results = {}
    for name in truth:
        r = pipe.process(folder / name)
        results[name] = (r.cues, r.skipped, r.error)
    ev = evaluate(results, truth)
    print(ev.table(f"offline ({folder.name})"))
    return ev.summary()


def _real_photos() -> dict[str, Any] | None:
    """The parser's main measure: the offline pipeline with no map (every cue read, no
    label filter) on the real photos of ../shared/data/signs (real_dev + easyocr_examples,
    22 photos). Targets (issue 8): cue precision ≥ 0.70, recall ≥ 0.70, sign accuracy ≥ 0.35."""
    from signloc.config import load_config
    from signloc.eval.signs import evaluate_folders
    from signloc.signs.pipeline import SignPipeline

    signs = ROOT.parent / "shared" / "data" / "signs"
    sets = [(signs / "real_dev", signs / "real_dev" / "annotations.jsonl"),
            (signs / "easyocr_examples", signs / "easyocr_examples" / "annotations.json")]
    sets = [(f, a) for f, a in sets if a.is_file()]
    if not sets:
        return None
    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    ev, runs = evaluate_folders(pipe, sets)
    print(ev.table("offline, no map (real photos)"))
    out = ev.summary()
    out["per_image"] = {s.image: f"{s.correct}/{s.annotated} ({s.parsed} parsed)" for s in ev.scores}
    out["frame_s_median"] = round(float(np.median([r.timings["total"] for r in runs.values()
                                                   if "total" in r.timings])), 3)
    out["targets_met"] = bool(ev.cue_precision >= 0.7 and ev.cue_recall >= 0.7 and ev.sign_accuracy >= 0.35)
    return out


def _sequence_images(pipe: Any, graph: Any, out: Path, n: int = 12) -> dict[str, Any]:
    """Round trip of `render_sequence_images`: sign events with cues on any campus label
    (as a simulator emits them) → 1280×720 images → the pipeline → the same cues?"""
    from signloc.directions import ALL
    from signloc.eval.signs import evaluate
    from signloc.sim.render_signs import pick_labels, random_direction, render_sequence_images

    rng = np.random.default_rng(99)
    labels = sorted({str(graph.node(v)["label"]) for v in graph.labelled_nodes()})
    events = []
    for _ in range(n):
        k = int(rng.integers(1, 5))
        cues = [{"label": lab, "directions": {random_direction(rng): 0.8, ALL[int(rng.integers(8))]: 0.2}}
                for lab in pick_labels(labels, k, rng)]
        events.append({"type": "sign", "cues": cues})
    frames = out / "sequence" / "frames"
    rendered = render_sequence_images(events, graph, frames, seed=5)
    truth, results = {}, {}
    for ev in rendered:
        name = Path(ev["path"]).name
        truth[name] = [(c["label"], c["direction"]) for c in ev["truth"]]
        r = pipe.process(frames.parent / ev["path"])
        results[name] = (r.cues, r.skipped, r.error)
    ev = evaluate(results, truth)
    print(ev.table("offline (sequence images)"))
    return ev.summary()


def _one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to cpu {cpus[-1]}"
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return "not pinned"


def main(out_dir: str | os.PathLike[str], fresh: int = 60, frames: int = 12) -> dict[str, Any]:
    """Run the benchmark, print the figures, return them (also written to signs.json)."""
    import cv2

    from signloc.graph.load import load_graph
    from signloc.sim.render_signs import render_dataset

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pinned = _one_core()
    graph = load_graph("campus")
    pipe = _pipeline(graph)
    _ = pipe.plugin("text_spotter").engine  # load the models outside the timings
    result: dict[str, Any] = {"cpu": pinned}
    result["committed"] = _accuracy(pipe, COMMITTED)
    if fresh:
        fresh_dir = out / "fresh"
        render_dataset(fresh_dir, fresh, seed=777, graph=graph)
        result["fresh"] = _accuracy(pipe, fresh_dir)
    result["sequence_images"] = _sequence_images(pipe, graph, out)
    real = _real_photos()
    if real is not None:
        result["real_photos"] = real
    # speed on 1280×720 frames: signs, and frames without any place text
    speed_dir = out / "frames_1280x720"
    render_dataset(speed_dir, frames, seed=4242, graph=graph, size=(1280, 720), no_sign=frames // 2,
                   width_frac=(0.3, 0.55))
    truth = [json.loads(x) for x in (speed_dir / "annotations.jsonl").read_text().splitlines()]
    kept, out_t, stages = [], [], []
    for rec in truth:
        path = speed_dir / rec["image"]
        assert cv2.imread(str(path)).shape[:2] == (720, 1280)
        t = time.perf_counter()
        r = pipe.process(path)
        dt = time.perf_counter() - t
        if r.skipped and r.skipped.startswith("shortlisted out"):
            out_t.append(dt)
        else:
            kept.append(dt)
            stages.append(r.timings)
    result["frame_s_median"] = round(float(np.median(kept)), 3) if kept else None
    result["frame_s_max"] = round(float(np.max(kept)), 3) if kept else None
    result["shortlisted_out_s_median"] = round(float(np.median(out_t)), 3) if out_t else None
    result["frames"] = len(kept)
    result["shortlisted_out_frames"] = len(out_t)
    for key in ("read", "spot", "detect", "parse"):
        vals = [s[key] for s in stages if key in s]
        if vals:
            result[f"{key}_s_median"] = round(float(np.median(vals)), 3)
    c = result["committed"]
    result["targets_met"] = bool(
        c["cue_precision"] >= 0.85 and c["cue_recall"] >= 0.85 and c["sign_accuracy"] >= 0.7
        and (result["frame_s_median"] or 0) <= 1.5 and (result["shortlisted_out_s_median"] or 0) <= 0.8)
    print(f"1280x720 frames ({pinned}): {result['frame_s_median']} s median per frame with a sign "
          f"(n={len(kept)}, target 1.5), {result['shortlisted_out_s_median']} s shortlisted out "
          f"(n={len(out_t)}, target 0.8); stages: "
          + ", ".join(f"{k} {result.get(k + '_s_median')}" for k in ("read", "spot", "detect", "parse")))
    (out / "signs.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default="bench-out/signs")
    ap.add_argument("--fresh", type=int, default=60)
    ap.add_argument("--frames", type=int, default=12)
    a = ap.parse_args()
    res = main(a.out_dir, fresh=a.fresh, frames=a.frames)
    sys.exit(0 if res["targets_met"] else 1)
