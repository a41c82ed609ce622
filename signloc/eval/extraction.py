"""Quality of an extracted graph against a ground-truth graph (e.g. a rendered plan's).

Nodes are matched one-to-one within a tolerance (metres, planar distance) by the Hungarian
method (`scipy.optimize.linear_sum_assignment`), separately per class: centre-line nodes
(intersection and terminal count as one class: a turn and a junction are both "where
paths meet or turn"), places and portals. From the matching: node precision and recall,
edge recall (a truth edge is recalled when its matched end nodes are joined in the
extracted graph through nodes that match no other truth node), the agreement of the
recalled edges' 8-way directions, and label accuracy of the labelled truth places.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from signloc.graph.model import NavGraph
from signloc.labels import normalize, similarity

#: The node classes that are matched separately.
CLASSES: dict[str, frozenset[str]] = {
    "centreline": frozenset({"intersection", "terminal"}),
    "place": frozenset({"place"}),
    "portal": frozenset({"portal"}),
}


def _class_nodes(graph: NavGraph, kinds: frozenset[str]) -> tuple[list[Any], np.ndarray]:
    ids = [n for n in graph.nodes(kinds)]
    pos = np.array([graph.node(n)["pos"][:2] for n in ids], np.float64).reshape(-1, 2)
    return ids, pos


def match_nodes(extracted: NavGraph, truth: NavGraph, tol: float = 1.5,
                classes: dict[str, frozenset[str]] | None = None) -> dict[Any, Any]:
    """One-to-one matching extracted id → truth id within `tol` metres, per node class.

    Minimizes the summed distance of the matched pairs (Hungarian); pairs farther than
    `tol` are never matched. Use it to carry ground truth (e.g. of localization sequences)
    from a truth graph onto an extracted one.
    """
    out: dict[Any, Any] = {}
    for kinds in (classes or CLASSES).values():
        e_ids, e_pos = _class_nodes(extracted, kinds)
        t_ids, t_pos = _class_nodes(truth, kinds)
        if not e_ids or not t_ids:
            continue
        d = np.hypot(e_pos[:, None, 0] - t_pos[None, :, 0], e_pos[:, None, 1] - t_pos[None, :, 1])
        big = 1e6
        cost = np.where(d <= tol, d, big)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            if cost[r, c] < big:
                out[e_ids[r]] = t_ids[c]
    return out


def _walk_neighbours(graph: NavGraph, n: Any) -> list[tuple[Any, dict]]:
    return [(v, d) for _, v, d in graph.g.out_edges(n, data=True) if d["kind"] in ("path", "access")]


def _find_link(graph: NavGraph, a: Any, b: Any, blocked: set[Any], max_hops: int) -> int | None:
    """dir8 of the first edge of a shortest-hop link a → b through unblocked nodes."""
    if a == b:
        return None
    prev: dict[Any, tuple[Any, int]] = {a: (None, -1)}
    q = deque([(a, 0)])
    while q:
        x, h = q.popleft()
        if h >= max_hops:
            continue
        for v, d in _walk_neighbours(graph, x):
            if v in prev:
                continue
            prev[v] = (x, int(d.get("dir8", -1)))
            if v == b:
                # walk back to the first edge
                cur = v
                while prev[cur][0] != a:
                    cur = prev[cur][0]
                return prev[cur][1]
            if v in blocked:
                continue
            q.append((v, h + 1))
    return -999


def evaluate(extracted: NavGraph, truth: NavGraph, tol: float = 1.5,
             max_hops: int = 4, label_threshold: float = 0.8) -> dict[str, Any]:
    """Node precision/recall (overall and per class), edge recall, dir8 agreement and
    label accuracy of `extracted` against `truth`."""
    m = match_nodes(extracted, truth, tol)
    inv = {t: e for e, t in m.items()}
    res: dict[str, Any] = {"tol_m": tol}
    tot_e = tot_t = tot_m = 0
    for name, kinds in CLASSES.items():
        ne = sum(1 for _ in extracted.nodes(kinds))
        nt = sum(1 for _ in truth.nodes(kinds))
        nm = sum(1 for e in m if extracted.node(e)["kind"] in kinds)
        res[name] = {"extracted": ne, "truth": nt, "matched": nm,
                     "precision": nm / ne if ne else None, "recall": nm / nt if nt else None}
        tot_e, tot_t, tot_m = tot_e + ne, tot_t + nt, tot_m + nm
    res["node_precision"] = tot_m / tot_e if tot_e else 0.0
    res["node_recall"] = tot_m / tot_t if tot_t else 0.0
    # edges: each undirected truth path/access edge once
    seen: set[frozenset] = set()
    n_edges = recalled = agree = 0
    blocked = set(m)
    for u, v, d in truth.g.edges(data=True):
        if d["kind"] not in ("path", "access"):
            continue
        key = frozenset((u, v))
        if key in seen:
            continue
        seen.add(key)
        n_edges += 1
        if u not in inv or v not in inv:
            continue
        r = _find_link(extracted, inv[u], inv[v], blocked - {inv[u], inv[v]}, max_hops)
        if r is None or r == -999:
            continue
        recalled += 1
        agree += int(r == int(d.get("dir8", -2)))
    res["edges"] = n_edges
    res["edge_recall"] = recalled / n_edges if n_edges else 0.0
    res["dir8_agreement"] = agree / recalled if recalled else 0.0
    # labels of truth places
    labelled = [t for t in truth.nodes("place") if truth.node(t).get("label")]
    ok = 0
    for t in labelled:
        e = inv.get(t)
        if e is None:
            continue
        got = extracted.node(e).get("label") or ""
        want = truth.node(t)["label"]
        if normalize(got) == normalize(want) or similarity(got, want) >= label_threshold:
            ok += 1
    res["labelled_places"] = len(labelled)
    res["label_accuracy"] = ok / len(labelled) if labelled else None
    return res


def wall_iou(pred: np.ndarray, walls_m: list[np.ndarray], px_per_m: float,
             flips: tuple[bool, ...] = (True, False)) -> dict[str, Any]:
    """IoU of an extracted wall mask with true wall polygons given in metres.

    The true polygons ((k, 2) arrays of x/y in metres, e.g. MLSTRUCT's wall rectangles) are
    rasterized at `px_per_m`; the offset between the plan image and the polygons' frame is
    unknown, so it is found by FFT cross-correlation (with and without flipping y, as the
    source's y may point up). Returns iou, the shift (pixels), whether y was flipped and
    the polygons' pixel origin (a true point (x, y) m lies at pixel ``(x, ∓y) · px_per_m −
    origin_px + shift_px``).
    """
    import cv2
    from scipy.signal import fftconvolve

    best: dict[str, Any] | None = None
    for flip in flips:
        pts = [np.c_[w[:, 0], -w[:, 1] if flip else w[:, 1]] * px_per_m for w in walls_m]
        allp = np.vstack(pts)
        x0, y0 = allp.min(axis=0)
        x1, y1 = allp.max(axis=0)
        truth = np.zeros((int(np.ceil(y1 - y0)) + 2, int(np.ceil(x1 - x0)) + 2), np.uint8)
        for p in pts:
            cv2.fillPoly(truth, [np.round(p - (x0, y0)).astype(np.int32)], 1)
        corr = fftconvolve(pred.astype(np.float32), truth[::-1, ::-1].astype(np.float32),
                           mode="full")
        r, c = np.unravel_index(int(np.argmax(corr)), corr.shape)
        dy, dx = int(r) - truth.shape[0] + 1, int(c) - truth.shape[1] + 1
        placed = np.zeros(pred.shape, bool)
        ys, xs = max(0, dy), max(0, dx)
        ye, xe = min(pred.shape[0], dy + truth.shape[0]), min(pred.shape[1], dx + truth.shape[1])
        if ye > ys and xe > xs:
            placed[ys:ye, xs:xe] = truth[ys - dy:ye - dy, xs - dx:xe - dx].astype(bool)
        inter = float((placed & pred).sum())
        union = float((placed | pred).sum())
        iou = inter / union if union else 0.0
        res = {"iou": iou, "shift_px": [int(dx), int(dy)], "flip_y": flip,
               "origin_px": [float(x0), float(y0)],
               "truth_px": int(truth.sum()), "pred_px": int(pred.sum()),
               "precision": inter / max(1.0, float(pred.sum())),
               "recall": inter / max(1.0, float(truth.sum()))}
        if best is None or iou > best["iou"]:
            best = res
    return best or {"iou": 0.0}
