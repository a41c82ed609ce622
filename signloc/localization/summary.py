"""Per-event particle summaries for replaying a run (``localize --particles-out``).

One JSON line per sign/image event: the particle mass on each node that holds any
(the heaviest `MAX_NODES` nodes), the mass-weighted mean heading there and its
concentration (mean resultant length, 1 = all particles at that node face one way).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Nodes kept per event (the heaviest); the rest of the mass is reported as ``rest``.
MAX_NODES = 2000
#: Mass below which a node is left out.
MIN_MASS = 1e-6


def particle_summary(pf, event: int) -> dict[str, Any]:
    """The summary of the filter `pf`'s particles after event `event`."""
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
    return {"event": int(event), "particles": len(p),
            "nodes": [arr.ids[i] for i in keep],
            "mass": np.round(m, 6).tolist(),
            "heading": np.round(heading, 4).tolist(),
            "concentration": np.round(np.clip(spread, 0, 1), 4).tolist(),
            "rest": round(float(max(0.0, 1.0 - m.sum())), 6)}
