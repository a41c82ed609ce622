"""Ways around walls: the free-space route that replaces a walkable edge through a wall.

`FloorGraph.drop_wall_crossings` tests every walkable edge against the plan's barriers. A
path edge that fails is not left as a straight line through the wall: `Rerouter.route`
finds the shortest way between its ends on the barrier raster (a minimum-cost path,
`skimage.graph.MCP_Geometric`: barriers impassable, strokes drawn on walkable space —
fire doors, door swings — crossable but costly to follow) and simplifies it into straight
pieces that each pass the same segment check (greedy: from each vertex, the farthest
point of the route it sees). None when the ends are not joined in free space within the
search window (the caller drops the edge and counts it).
Coordinates are working pixels as (x = column, y = row).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: a straight piece a → b (pixels) is fine: (a, b, first piece?, last piece?) → bool
Check = Callable[[np.ndarray, np.ndarray, bool, bool], bool]


class Rerouter:
    """Shortest free-space routes on one floor's barrier raster.

    `walls`: impassable pixels; `strokes`: pixels crossed at `stroke_cost` each (a thin
    stroke across a corridor is crossed, one followed is not). A route looks at most
    `margin_m` (or the edge's own length, whichever is larger) beyond its ends' box.
    """

    def __init__(self, walls: np.ndarray, strokes: np.ndarray | None, px_per_m: float,
                 stroke_cost: float = 50.0, margin_m: float = 6.0) -> None:
        cost = np.ones(walls.shape, np.float32)
        if strokes is not None:
            cost[strokes] = stroke_cost
        cost[walls] = np.inf
        self.cost: np.ndarray = cost
        self.margin_px = margin_m * px_per_m

    def route(self, a: np.ndarray, b: np.ndarray, check: Check, end_a_px: float = 1.5,
              end_b_px: float = 1.5) -> np.ndarray | None:
        """The vertices (k, 2) of a route a → b (pixels, a and b included) whose straight
        pieces all pass `check`, or None. The route may start anywhere within `end_a_px`
        of a (and end within `end_b_px` of b): a door's jambs are no barrier to its own
        portal."""
        pix = self._pixels(np.asarray(a, np.float64), np.asarray(b, np.float64),
                           end_a_px, end_b_px)
        if pix is None:
            return None
        pts = np.vstack([a, pix, b]).astype(np.float64)
        return _simplify(pts, check)

    def _pixels(self, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray | None:
        """The raster route's pixel centres (x, y) from near a to near b, or None."""
        from skimage.graph import MCP_Geometric

        h, w = self.cost.shape
        m = max(self.margin_px, float(np.hypot(*(b - a))))
        x0, y0 = (max(0, int(np.floor(min(a[i], b[i]) - m))) for i in (0, 1))
        x1 = min(w, int(np.ceil(max(a[0], b[0]) + m)) + 1)
        y1 = min(h, int(np.ceil(max(a[1], b[1]) + m)) + 1)
        win = self.cost[y0:y1, x0:x1]
        starts = _free_disk(win, a - (x0, y0), ra)
        ends = _free_disk(win, b - (x0, y0), rb)
        if not starts or not ends:
            return None
        mcp = MCP_Geometric(win, fully_connected=True)
        acc, _ = mcp.find_costs(starts, ends, find_all_ends=False)
        reached = [e for e in ends if np.isfinite(acc[e])]
        if not reached:
            return None
        end = min(reached, key=lambda e: acc[e])
        rc = np.asarray(mcp.traceback(end), np.float64)
        return np.c_[rc[:, 1] + x0, rc[:, 0] + y0]


def _free_disk(cost: np.ndarray, xy: np.ndarray, r: float) -> list[tuple[int, int]]:
    """Where a route may start or end at `xy` (x, y): the cell under it when passable, else
    the passable (row, col) cells of `cost` within `r` of it (in no particular order)."""
    h, w = cost.shape
    c0, r0 = int(round(xy[0])), int(round(xy[1]))
    if 0 <= r0 < h and 0 <= c0 < w and np.isfinite(cost[r0, c0]):
        return [(r0, c0)]
    k = int(np.ceil(r))
    rr, cc = np.mgrid[max(0, r0 - k):min(h, r0 + k + 1), max(0, c0 - k):min(w, c0 + k + 1)]
    rr, cc = rr.ravel(), cc.ravel()
    d = np.hypot(cc - xy[0], rr - xy[1])
    ok = (d <= r) & np.isfinite(cost[rr, cc])
    return [(int(y), int(x)) for x, y in zip(cc[ok], rr[ok], strict=True)]


def _simplify(pts: np.ndarray, check: Check, tries: int = 64) -> np.ndarray | None:
    """Greedy vertices of the polyline `pts` (raster steps) whose pieces each pass `check`:
    from each vertex, the farthest later point it sees among about `tries` evenly spaced
    ones, else the next point; None if a piece between neighbours fails."""
    last = len(pts) - 1
    out, i = [0], 0
    while i < last:
        step = max(1, (last - i) // tries)
        cands = [*range(last, i + 1, -step), i + 1]
        j = next((j for j in cands if check(pts[i], pts[j], i == 0, j == last)), None)
        if j is None:
            return None
        out.append(j)
        i = j
    return pts[out]
