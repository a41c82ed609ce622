"""The measure that matters for map building: localize on a graph extracted from a plan.

Sign sequences are simulated on the ground-truth graph of a rendered plan and localized
twice with the same filter settings: on the ground-truth graph, and on the graph the
floor-plan extraction produced from the plan's image. Estimates on the extracted graph are
carried back to ground-truth nodes with `match_nodes` (one-to-one within a tolerance), so
both runs are scored against the same ground truth (docs/architecture.md §7).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from signloc.graph.model import NavGraph


def localize_sequences(graph: NavGraph, paths: list[Path], truth: NavGraph,
                       to_truth: dict[Any, Any] | None = None, seed: int = 0):
    """Localize each sequence on `graph`; score against the ground truth in the files
    (node ids of `truth`). `to_truth` maps estimate nodes of `graph` to `truth` ids."""
    from signloc.config import load_config
    from signloc.eval.localization import score_sequence
    from signloc.localization.run import Localizer
    from signloc.sequence import read_sequence

    cfg = load_config(None)
    scores = []
    for p in paths:
        events = read_sequence(p, truth)
        # a sign without ground truth counts as not localized
        gts = [(e.gt.node, e.gt.heading) if e.gt is not None else (None, None)
               for e in events if e.type == "sign"]
        recs = list(Localizer(graph, cfg, seed=seed).run(events, p))
        if to_truth is not None:
            recs = [None if r is None else {**r, "node": to_truth.get(r.get("node"))} for r in recs]
        scores.append(score_sequence(p.stem, gts, recs))
    return scores


def compare(truth: NavGraph, extracted: NavGraph, n: int = 20, signs: int = 5,
            noise: str = "realistic", motion: str = "actions", seed: int = 0,
            tol: float = 1.5) -> dict[str, Any]:
    """Localization on the truth graph vs on the extracted graph for the same sequences."""
    from signloc.eval.extraction import match_nodes
    from signloc.eval.localization import summarize
    from signloc.sim.simulate import simulate_to_dir

    to_truth = match_nodes(extracted, truth, tol)
    with tempfile.TemporaryDirectory() as tmp:
        paths = simulate_to_dir(truth, tmp, n=n, signs=signs, noise=noise, motion=motion, seed=seed)
        on_truth = summarize(localize_sequences(truth, paths, truth))
        on_extracted = summarize(localize_sequences(extracted, paths, truth, to_truth))
    keys = ("localized_by_sign_1", "localized_by_sign_2", "success_rate")
    return {"sequences": n, "matched_nodes": len(to_truth),
            "truth": {k: on_truth[k] for k in keys},
            "extracted": {k: on_extracted[k] for k in keys}}
