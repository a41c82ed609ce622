"""Per-event particle summaries for replaying a run (``localize --particles-out``).

One JSON line per sign/image event: the particle mass on each node that holds any
(the heaviest `MAX_NODES` nodes), the mass-weighted mean heading there and its
concentration (mean resultant length, 1 = all particles at that node face one way).
For an image event the line also records the cues the sign pipeline read from the image
(``cues``: label, raw text, snapped place, directions), which the result file does not.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Nodes kept per event (the heaviest); the rest of the mass is reported as ``rest``.
MAX_NODES = 2000
#: Mass below which a node is left out.
MIN_MASS = 1e-6


def cue_json(cue: Any) -> dict[str, Any]:
    """A cue as recorded in a summary: `Cue.to_json` with rounded probabilities."""
    out = cue.to_json()
    out["directions"] = {d: round(float(p), 4) for d, p in out["directions"].items()}
    if isinstance(out.get("place"), np.integer):
        out["place"] = int(out["place"])
    return out


def particle_summary(pf, event: int, cues: list[Any] | None = None) -> dict[str, Any]:
    """The summary of the filter `pf`'s particles after event `event`; `cues` (an image
    event's, as read from its image) are recorded with it when given."""
    p = pf.particles
    arr = pf.arrays
    w = p.weight.astype(np.float64)
    node = p.node.astype(np.int64)
    mass = np.bincount(node, weights=w, minlength=arr.n)
    c = np.bincount(node, weights=w * np.cos(p.heading), minlength=arr.n)
    s = np.bincount(node, weights=w * np.sin(p.heading), minlength=arr.n)
    keep = np.nonzero(mass > MIN_MASS)[0]
    keep = keep[np.argsort(-mass[keep], kind="stable")[:MAX_NODES]]
    m = mass[keep]
    heading = np.arctan2(s[keep], c[keep])
    spread = np.hypot(c[keep], s[keep]) / np.maximum(m, 1e-300)
    out = {"event": int(event), "particles": len(p),
            "nodes": [arr.ids[i] for i in keep],
            "mass": np.round(m, 6).tolist(),
            "heading": np.round(heading, 4).tolist(),
            "concentration": np.round(np.clip(spread, 0, 1), 4).tolist(),
            "rest": round(float(max(0.0, 1.0 - m.sum())), 6)}
    if cues is not None:
        out["cues"] = [cue_json(c) for c in cues]
    return out
