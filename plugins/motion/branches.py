"""Best out-edges of each node for walking on the flat in a given direction, tabulated.

`BranchTable` holds, per (node, travel-direction bin), the two out-edges that explain a
flat walk in that direction best and their costs (the angle between travel and edge
direction; a constant for edges whose direction does not count: lift shafts π,
zero-length edges ``max_branch_turn``). The odometry model's turn and walk steps then
look up a handful of values per particle instead of scoring every candidate edge. The
table is built only while nodes × bins stays under `MAX_ENTRIES` (else `build` returns
None and the caller scores candidates directly).
"""

from __future__ import annotations

import math

import numpy as np

from signloc.localization.topometric import EdgeGeometry


class BranchTable:
    """Per (node, direction bin): best and second-best out-edge for a flat walk."""

    BINS = 512
    MAX_ENTRIES = 8_000_000
    BLOCK = 2_000_000  # nodes × bins × degree entries scored at once while building

    def __init__(self, e1: np.ndarray, c1: np.ndarray, e2: np.ndarray, c2: np.ndarray) -> None:
        self.e1, self.c1, self.e2, self.c2 = e1, c1, e2, c2

    @classmethod
    def build(cls, geo: EdgeGeometry, directed: np.ndarray, flat_cost: np.ndarray) -> BranchTable | None:
        """The table for `geo`; `directed` and `flat_cost` are per-edge arrays with a
        sentinel entry at the end (index -1: no edge, cost inf)."""
        n, deg = geo.nbr.shape
        bins = cls.BINS
        if n * bins > cls.MAX_ENTRIES or n == 0:
            return None
        want = (np.arange(bins) + 0.5) * (2 * math.pi / bins)
        angle = np.append(geo.angle, 0.0)
        step = max(1, cls.BLOCK // (bins * deg))
        parts = [cls._rows(geo.nbr[lo:lo + step], want, angle, directed, flat_cost)
                 for lo in range(0, n, step)]
        return cls(*(np.concatenate([p[i] for p in parts]) for i in range(4)))

    @staticmethod
    def _rows(e: np.ndarray, want: np.ndarray, angle: np.ndarray, directed: np.ndarray,
              flat_cost: np.ndarray) -> tuple[np.ndarray, ...]:
        ang = np.abs((angle.take(e)[:, None, :] - want[None, :, None] + math.pi)
                     % (2 * math.pi) - math.pi)  # (nodes, bins, deg)
        cost = np.where(directed.take(e)[:, None, :], ang, flat_cost.take(e)[:, None, :])
        if cost.shape[2] > 1:
            order = np.argsort(cost, axis=2, kind="stable")[:, :, :2]
        else:
            order = np.zeros(cost.shape[:2] + (2,), dtype=np.int64)
            cost = np.concatenate([cost, np.full(cost.shape, np.inf)], axis=2)
            e = np.concatenate([e, np.full(e.shape, -1)], axis=1)
        ee = np.broadcast_to(e[:, None, :], cost.shape)
        c = np.take_along_axis(cost, order, axis=2)
        k = np.take_along_axis(ee, order, axis=2)
        return (k[:, :, 0].reshape(-1).astype(np.int64), c[:, :, 0].reshape(-1),
                k[:, :, 1].reshape(-1).astype(np.int64), c[:, :, 1].reshape(-1))

    def bin(self, phi: np.ndarray) -> np.ndarray:
        """Direction bin 0..BINS-1 of travel directions `phi` (radians)."""
        b = np.floor(phi * (self.BINS / (2 * math.pi))).astype(np.int64)
        b %= self.BINS
        return b

    def key(self, node: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Row index of (node, direction bin of `phi`) for `e1`, `c1`, `e2`, `c2`."""
        b = self.bin(phi)
        b += node * self.BINS
        return b
