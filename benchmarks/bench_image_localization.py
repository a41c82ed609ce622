"""End to end: rendered sign images along simulated campus trajectories, localized with
``image`` events through the real pipeline (PP-OCR, text-cluster, offline parser).

Target (issue 4): ≥ 80% of sequences localized by sign 2. The same sequences are also
localized from their parsed-by-hand ``sign`` events, to separate parsing from the filter.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any


def run(out_dir: Path, n: int = 20, signs: int = 5, noise: str = "realistic", seed: int = 7) -> dict[str, Any]:
    from signloc.config import load_config
    from signloc.eval.localization import score_sequence, summarize
    from signloc.graph.load import load_graph
    from signloc.localization.run import Localizer
    from signloc.sequence import read_sequence, write_sequence
    from signloc.sim.render_signs import render_sequence_images
    from signloc.sim.simulate import simulate

    graph = load_graph("campus")
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    out_dir.mkdir(parents=True, exist_ok=True)
    seqs = simulate(graph, n=n, signs=signs, noise=noise, seed=seed)
    img_scores, sign_scores, frame_s = [], [], []
    failed_frames = 0
    for i, seq in enumerate(seqs):
        sign_path = out_dir / f"seq_{i:03d}_signs.jsonl"
        write_sequence(sign_path, seq)
        img_events = render_sequence_images(seq, graph, out_dir / f"frames_{i:03d}", seed=seed + i)
        img_path = out_dir / f"seq_{i:03d}.jsonl"
        write_sequence(img_path, [{k: v for k, v in e.items() if k != "truth"} for e in img_events])

        events = read_sequence(sign_path, graph)
        gts = [(e.gt.node, e.gt.heading) for e in events if e.type == "sign"]
        sign_scores.append(score_sequence(sign_path.stem, gts,
                                          list(Localizer(graph, cfg, seed=0).run(events, sign_path))))
        events = read_sequence(img_path, graph)
        t0 = time.perf_counter()
        recs = list(Localizer(graph, cfg, seed=0).run(events, img_path))
        frame_s.append((time.perf_counter() - t0) / max(len(gts), 1))
        failed_frames += sum(1 for r in recs if r and (r.get("error") or r.get("ignored")))
        img_scores.append(score_sequence(img_path.stem, gts, recs))
    si, ss = summarize(img_scores), summarize(sign_scores)
    res = {
        "sequences": n, "signs": signs, "noise": noise, "parser": "offline",
        "images": {"by_sign_1": si["localized_by_sign_1"], "by_sign_2": si["localized_by_sign_2"],
                   "success": si["success_rate"], "i_over_n": si["per_sequence"]},
        "parsed_by_hand": {"by_sign_1": ss["localized_by_sign_1"],
                           "by_sign_2": ss["localized_by_sign_2"], "success": ss["success_rate"]},
        "frames_ignored_or_failed": failed_frames,
        "seconds_per_frame_median": statistics.median(frame_s),
    }
    (out_dir / "summary.json").write_text(json.dumps(res, indent=1))
    return res


def main(out_dir: str | os.PathLike[str] = "bench-out") -> dict[str, Any]:
    res = run(Path(out_dir) / "image_localization")
    print(f"image events: by sign 2 {res['images']['by_sign_2']:.0%}, success "
          f"{res['images']['success']:.0%}  (hand-parsed signs: by sign 2 "
          f"{res['parsed_by_hand']['by_sign_2']:.0%}); {res['seconds_per_frame_median']:.2f} s/frame")
    return res


if __name__ == "__main__":
    main()
