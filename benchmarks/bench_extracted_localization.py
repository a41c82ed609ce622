"""Localization on graphs extracted from rendered plans vs on their ground-truth graphs.

Issue 5's measure that matters: the extracted graph must localize within 5 points of the
ground-truth graph (same sequences, scored against the same ground truth).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any


def main(out_dir: str | os.PathLike[str] = "bench-out", seeds=range(100, 106), n: int = 20) -> dict[str, Any]:
    from signloc.eval.extracted_localization import compare
    from signloc.graph.load import load_graph
    from signloc.mapping.floorplan import extract_floor
    from signloc.sim.render_plan import write_plan

    out = Path(out_dir) / "extracted_localization"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in seeds:
        for style in ("lines", "venue"):
            r = write_plan(out / "plans", seed, style)
            params = json.loads(Path(r["params"]).read_text())
            params["ocr"] = True
            t0 = time.perf_counter()
            ex = extract_floor(r["image"], params)
            row = {"seed": seed, "style": style, "extract_s": round(time.perf_counter() - t0, 2),
                   **compare(load_graph(r["graph"]), ex.graph, n=n, seed=seed)}
            rows.append(row)
            print(f"  plan {seed} {style}: truth by sign 2 {row['truth']['localized_by_sign_2']:.0%}, "
                  f"extracted {row['extracted']['localized_by_sign_2']:.0%}", flush=True)
    total = len(rows) * n

    def share(which: str, key: str) -> float:
        return sum(r[which][key] * r["sequences"] for r in rows) / total

    res: dict[str, Any] = {"plans": len(rows), "sequences": total}
    for which in ("truth", "extracted"):
        res[which] = {k: round(share(which, k), 3) for k in
                      ("localized_by_sign_1", "localized_by_sign_2", "success_rate")}
    res["by_sign_2_gap_points"] = round(
        100 * (res["truth"]["localized_by_sign_2"] - res["extracted"]["localized_by_sign_2"]), 1)
    res["success_gap_points"] = round(
        100 * (res["truth"]["success_rate"] - res["extracted"]["success_rate"]), 1)
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    print(f"truth {res['truth']}  extracted {res['extracted']}  gap by sign 2 "
          f"{res['by_sign_2_gap_points']} points")
    return res


if __name__ == "__main__":
    main()
