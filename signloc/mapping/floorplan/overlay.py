"""Draw an extraction over its plan (for `build-map --plot` and for checking by eye)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_KIND_BGR = {"intersection": (200, 60, 0), "terminal": (0, 0, 0), "place": (0, 150, 0),
             "portal": (0, 140, 255)}


def draw_overlay(ex, out: str | Path | None = None, max_side: int = 2400) -> np.ndarray:
    """The working raster with walls (red), traversable space (tint), stairs outlines, path
    edges (magenta), access edges (green) and nodes by kind; stairs/lifts as big red dots.
    Writes a PNG when `out` is given; returns the BGR image."""
    import cv2

    img = np.ascontiguousarray(ex.raster.rgb[..., ::-1]).copy()
    tint = img.copy()
    tint[ex.traversable] = (tint[ex.traversable] * 0.5 + np.array([255, 200, 0]) * 0.5).astype(np.uint8)
    tint[ex.walls] = (0, 0, 220)
    img = cv2.addWeighted(img, 0.35, tint, 0.65, 0)
    g, fr = ex.graph, ex.frame

    def px(n):
        p = fr.px(np.asarray([g.node(n)["pos"][:2]]))[0]
        return int(round(p[0])), int(round(p[1]))

    for poly in ex.stairs:
        cv2.polylines(img, [np.asarray(poly.exterior.coords, np.int32)], True, (0, 0, 255), 1)
    for u, v, d in g.g.edges(data=True):
        if d["kind"] == "path":
            cv2.line(img, px(u), px(v), (200, 0, 200), 1, cv2.LINE_AA)
        elif d["kind"] == "access":
            cv2.line(img, px(u), px(v), (0, 160, 0), 1, cv2.LINE_AA)
    for n, d in g.g.nodes(data=True):
        if d["kind"] not in _KIND_BGR:
            continue
        vertical = d.get("category") in ("stairs", "lift", "escalator")
        cv2.circle(img, px(n), 4 if vertical else 2, (0, 0, 255) if vertical else _KIND_BGR[d["kind"]], -1)
    h, w = img.shape[:2]
    if max(h, w) > max_side:
        f = max_side / max(h, w)
        img = cv2.resize(img, (round(w * f), round(h * f)), interpolation=cv2.INTER_AREA)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out), img)
    return img
