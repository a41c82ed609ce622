"""Centre lines of traversable space: skeleton → pixel graph → pruned, simplified graph.

The skeleton (scikit-image) is traced into a graph whose nodes are junction clusters and
end pixels and whose edges carry their pixel polylines. Short spurs (shorter than the local
half-width plus `spur_m`, the typical corner branches of a skeleton) are pruned, nearby
junctions merged, and every edge is simplified (Douglas–Peucker); vertices where the path
turns by more than `turn_deg` become nodes of their own.
Coordinates are working pixels as (x = column, y = row).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
from scipy import ndimage as ndi

_NB8 = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def skeletonize_mask(mask: np.ndarray) -> np.ndarray:
    from skimage.morphology import skeletonize

    return skeletonize(mask)


Pixel = tuple[int, int]


def _walk_chain(pix: set[Pixel]) -> tuple[list[Pixel], bool]:
    """The pixels of one chain in walking order from an end (any pixel of a loop), and
    whether the chain is a loop."""
    def chain_nbs(p: Pixel) -> list[Pixel]:
        return [(p[0] + dr, p[1] + dc) for dr, dc in _NB8 if (p[0] + dr, p[1] + dc) in pix]

    # an end of the chain has one chain neighbour (or none: a single pixel)
    end = next((p for p in pix if len(chain_nbs(p)) <= 1), None)
    loop = end is None
    start = next(iter(pix)) if end is None else end
    order = [start]
    seen = {start}
    cur = start
    while True:
        nxt = [q for q in chain_nbs(cur) if q not in seen]
        if not nxt:
            break
        # prefer 4-neighbours to keep the walk on the chain
        nxt.sort(key=lambda q: abs(q[0] - cur[0]) + abs(q[1] - cur[1]))
        cur = nxt[0]
        seen.add(cur)
        order.append(cur)
    return order, loop


def _chain_ends(order: list[Pixel], nlab: np.ndarray) -> list[int | None]:
    """The node clusters (labels in `nlab`) touching the chain's two ends (None: none)."""
    h, w = nlab.shape

    def node_at(p: Pixel) -> list[int]:
        found = []
        for dr, dc in _NB8:
            y, x = p[0] + dr, p[1] + dc
            if 0 <= y < h and 0 <= x < w and nlab[y, x]:
                found.append(int(nlab[y, x]))
        return found

    ends: list[int | None] = []
    for p in (order[0], order[-1]):
        cand = node_at(p)
        ends.append(cand[0] if cand else None)
    if len(order) == 1:
        cand = sorted(set(node_at(order[0])))
        ends = [cand[0] if cand else None, cand[1] if len(cand) > 1 else (cand[0] if cand else None)]
    return ends


def trace(skel: np.ndarray, dt: np.ndarray) -> nx.MultiGraph:
    """Trace a one-pixel skeleton into nodes (junction clusters, ends) and polyline edges."""
    sk = skel.astype(bool)
    nb = ndi.convolve(sk.astype(np.uint8), np.ones((3, 3), np.uint8), mode="constant") - 1
    nb = np.where(sk, nb, 0)
    is_node = sk & (nb != 2)
    nlab, n_nodes = ndi.label(is_node, structure=np.ones((3, 3)))
    g: nx.MultiGraph = nx.MultiGraph()
    if n_nodes:
        coms = ndi.center_of_mass(is_node, nlab, range(1, n_nodes + 1))
        for i, (r, c) in enumerate(coms, start=1):
            ir, ic = int(round(r)), int(round(c))
            g.add_node(i, xy=(float(c), float(r)), r=float(dt[min(max(ir, 0), dt.shape[0] - 1),
                                                                  min(max(ic, 0), dt.shape[1] - 1)]))
    # chains: skeleton pixels of degree 2, traced between node clusters
    chain = sk & ~is_node
    clab, n_chains = ndi.label(chain, structure=np.ones((3, 3)))
    objs = ndi.find_objects(clab)
    next_node = n_nodes + 1
    for ci, sl in enumerate(objs, start=1):
        if sl is None:
            continue
        rr, cc = np.nonzero(clab[sl] == ci)
        pix = set(zip((rr + sl[0].start).tolist(), (cc + sl[1].start).tolist(), strict=True))
        order, loop = _walk_chain(pix)
        ends = _chain_ends(order, nlab)
        pts = [(float(c), float(r)) for r, c in order]
        u, v = ends
        if u is None:
            u = next_node
            next_node += 1
            g.add_node(u, xy=pts[0], r=float(dt[order[0]]))
        if v is None:
            if loop:
                v = u
            else:
                v = next_node
                next_node += 1
                g.add_node(v, xy=pts[-1], r=float(dt[order[-1]]))
        line = np.array([g.nodes[u]["xy"], *pts, g.nodes[v]["xy"]], np.float64)
        _add(g, u, v, line)
    return g


def _add(g: nx.MultiGraph, u, v, line: np.ndarray) -> None:
    seg = np.diff(line, axis=0)
    length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    g.add_edge(u, v, line=line, length=length)


def _oriented(g: nx.MultiGraph, u, v, k) -> np.ndarray:
    line = g.edges[u, v, k]["line"]
    a = np.asarray(g.nodes[u]["xy"])
    return line if np.hypot(*(line[0] - a)) <= np.hypot(*(line[-1] - a)) else line[::-1]


def _merge_degree2(g: nx.MultiGraph, n) -> bool:
    """Replace node n of degree 2 (two distinct edges) by one edge joining its neighbours."""
    edges = list(g.edges(n, keys=True))
    if len(edges) != 2:
        return False
    (_, a, ka), (_, b, kb) = edges
    if a == n or b == n:  # self loop
        return False
    la = _oriented(g, a, n, ka)
    lb = _oriented(g, n, b, kb)
    g.remove_node(n)
    _add(g, a, b, np.vstack([la, lb[1:]]))
    return True


def prune(g: nx.MultiGraph, spur_px: float, spur_factor: float = 1.8,
          min_component_px: float = 0.0) -> None:
    """Remove terminal spurs shorter than spur_px + spur_factor·(half-width at the junction)."""
    changed = True
    while changed:
        changed = False
        for n in [n for n in g.nodes if g.degree(n) == 1]:
            if n not in g or g.degree(n) != 1:
                continue
            (_, m, k) = next(iter(g.edges(n, keys=True)))
            if g.degree(m) < 3:
                continue
            length = g.edges[n, m, k]["length"]
            if length < spur_px + spur_factor * g.nodes[m]["r"]:
                g.remove_node(n)
                changed = True
                if g.degree(m) == 2:
                    _merge_degree2(g, m)
        for n in [n for n in g.nodes if g.degree(n) == 2]:
            if n in g and g.degree(n) == 2 and len(set(g.neighbors(n))) == 2:
                changed |= _merge_degree2(g, n)
    # tiny isolated pieces
    for comp in list(nx.connected_components(g)):
        total = sum(d["length"] for _, _, d in g.subgraph(comp).edges(data=True))
        if total < min_component_px:
            g.remove_nodes_from(comp)


def merge_junctions(g: nx.MultiGraph, factor: float = 1.0, min_px: float = 0.0,
                    max_px: float = float("inf")) -> None:
    """Contract edges between junctions that are shorter than factor·max(half-widths)
    (but at most `max_px`: in a hall the half-width is metres, and junctions that far apart
    are the ends of separate corridors, not one crossing drawn twice)."""
    changed = True
    while changed:
        changed = False
        for u, v, k, d in list(g.edges(keys=True, data=True)):
            if u == v or u not in g or v not in g or not g.has_edge(u, v, k):
                continue
            if g.degree(u) < 3 or g.degree(v) < 3:
                continue
            if d["length"] <= min(max(factor * max(g.nodes[u]["r"], g.nodes[v]["r"]), min_px),
                                  max_px):
                _contract(g, u, v, k)  # edges gone from the list are skipped above
                changed = True


def _contract(g: nx.MultiGraph, u, v, k) -> None:
    pu, pv = np.asarray(g.nodes[u]["xy"]), np.asarray(g.nodes[v]["xy"])
    mid = tuple(((pu + pv) / 2).tolist())
    g.remove_edge(u, v, k)
    for _, w, kk, d in list(g.edges(v, keys=True, data=True)):
        line = _oriented(g, v, w, kk).copy() if w != v else d["line"].copy()
        g.remove_edge(v, w, kk)
        line[0] = mid
        if w == v:
            line[-1] = mid
            _add(g, u, u, line)
        else:
            _add(g, u, w, line)
    for _, w, kk in list(g.edges(u, keys=True)):
        line = _oriented(g, u, w, kk).copy()
        line[0] = mid
        if w == u:
            line[-1] = mid
        g.edges[u, w, kk]["line"] = line
        seg = np.diff(line, axis=0)
        g.edges[u, w, kk]["length"] = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    g.nodes[u]["xy"] = mid
    g.nodes[u]["r"] = max(g.nodes[u]["r"], g.nodes[v]["r"])
    g.remove_node(v)


def _deviation_cuts(line: np.ndarray, cuts: list[int], max_dev_px: float) -> list[int]:
    """Add cuts (vertex indices) until every piece's chord stays within `max_dev_px` of its
    polyline: a curved corridor gets a node every few metres, never a chord across the
    inside of the bend (junctions and turn nodes are kept)."""
    if not np.isfinite(max_dev_px):
        return cuts
    out = [cuts[0]]
    for a, b in zip(cuts, cuts[1:], strict=False):
        stack, piece = [(a, b)], []
        while stack:
            i, j = stack.pop()
            if j - i < 2:
                piece.append(j)
                continue
            d = line[j] - line[i]
            rel = line[i + 1:j] - line[i]
            nrm = float(np.hypot(*d))
            dev = (np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / nrm if nrm > 1e-9
                   else np.hypot(rel[:, 0], rel[:, 1]))
            k = int(np.argmax(dev))
            if dev[k] <= max_dev_px:
                piece.append(j)
                continue
            stack += [(i + 1 + k, j), (i, i + 1 + k)]
        out += sorted(piece)
    return out


def _turn_cuts(simp: np.ndarray, cos_t: float) -> list[int]:
    """Indices of the polyline's ends and of the vertices where it turns by more than the
    angle whose cosine is `cos_t`."""
    cuts = [0]
    for i in range(1, len(simp) - 1):
        a = simp[i] - simp[i - 1]
        b = simp[i + 1] - simp[i]
        na, nb = np.hypot(*a), np.hypot(*b)
        if na < 1e-9 or nb < 1e-9:
            continue
        if float(a @ b) / (na * nb) < cos_t:
            cuts.append(i)
    cuts.append(len(simp) - 1)
    return cuts


def _vertex_index(line: np.ndarray, simp: np.ndarray) -> list[int]:
    """For each vertex of `simp` (a Douglas–Peucker simplification of `line`, whose
    vertices are some of the line's, in order), its index in `line`."""
    out, i = [], 0
    for p in simp:
        d = np.hypot(*(line[i:] - p).T)
        j = i + int(np.argmax(d < 1e-6)) if (d < 1e-6).any() else i + int(np.argmin(d))
        out.append(j)
        i = j
    out[-1] = len(line) - 1
    out[0] = 0
    return out


def simplify_and_split(g: nx.MultiGraph, tol_px: float, turn_deg: float,
                       max_dev_px: float = float("inf"), traced: bool = False) -> nx.Graph:
    """Simplify polylines; turning vertices become nodes, and so do the vertices needed to
    keep each edge's chord within `max_dev_px` of its polyline (curves). Returns a simple
    nx.Graph whose nodes have ``xy`` and ``turn`` (bool) and edges ``line`` (with
    `traced`, the traced pixel line between them, else its simplification) and
    ``length``."""
    from shapely.geometry import LineString

    out: nx.Graph = nx.Graph()
    for n, d in g.nodes(data=True):
        out.add_node(n, xy=tuple(d["xy"]), r=d["r"], turn=False)
    nid = max([n for n in g.nodes if isinstance(n, int)], default=0) + 1
    cos_t = math.cos(math.radians(turn_deg))
    for u, v, k in g.edges(keys=True):
        line = _oriented(g, u, v, k)
        if u == v and len(line) < 4:
            continue
        simp = np.asarray(LineString(line).simplify(tol_px).coords)
        if len(simp) < 2:
            continue
        cuts = _deviation_cuts(simp, _turn_cuts(simp, cos_t), max_dev_px)
        at = _vertex_index(line, simp)
        ids = [u]
        for i in cuts[1:-1]:
            out.add_node(nid, xy=tuple(simp[i].tolist()), r=0.0, turn=True)
            ids.append(nid)
            nid += 1
        ids.append(v)
        for j in range(len(ids) - 1):
            a, b = ids[j], ids[j + 1]
            # the traced line, not its simplification: a wall check that splits the edge
            # follows the skeleton (through the door opening, not across its jamb)
            piece = (line[at[cuts[j]]:at[cuts[j + 1]] + 1] if traced
                     else simp[cuts[j]:cuts[j + 1] + 1])
            length = float(np.hypot(*np.diff(piece, axis=0).T).sum())
            if a == b:
                continue
            if out.has_edge(a, b):  # parallel edges: keep the shorter
                if out.edges[a, b]["length"] <= length:
                    continue
            out.add_edge(a, b, line=piece, length=length)
    out.remove_nodes_from([n for n in list(out.nodes) if out.degree(n) == 0])
    return out


def centreline_graph(mask: np.ndarray, px_per_m: float, spur_m: float, simplify_m: float,
                     turn_deg: float, min_component_m: float = 3.0,
                     skeleton_px_per_m: float = 8.0, max_dev_m: float = 1.0,
                     obstacles: np.ndarray | None = None, max_merge_m: float = float("inf"),
                     traced_lines: bool = False) -> nx.Graph:
    """The pruned, simplified centre-line graph of a traversable mask (working pixels).

    The skeleton is computed at `skeleton_px_per_m` (thinning costs pixels × half-width);
    coordinates are scaled back to working pixels. Edges are straight to within
    `max_dev_m` of the traced centre line (curves get nodes, straight runs none).
    `obstacles` (walls inside `mask`, `wall_obstacles`) are taken out of it. Junctions
    closer than their half-width, but at most `max_merge_m`, are merged. With
    `traced_lines` an edge's ``line`` is the traced skeleton, else its simplification.
    """
    import cv2

    f = min(1.0, skeleton_px_per_m / px_per_m)
    free = mask if obstacles is None else mask & ~obstacles
    if f < 0.99:
        h, w = mask.shape
        size = (max(4, round(w * f)), max(4, round(h * f)))
        small = cv2.resize(free.astype(np.uint8) * 255, size, interpolation=cv2.INTER_AREA) >= 128
        fx, fy = size[0] / w, size[1] / h
    else:
        small, fx, fy = free, 1.0, 1.0
    dt = cv2.distanceTransform(small.astype(np.uint8), cv2.DIST_L2, 5)
    skel = skeletonize_mask(small)
    mg = trace(skel, dt)
    if fx != 1.0 or fy != 1.0:
        inv = np.array([1.0 / fx, 1.0 / fy])
        for _, d in mg.nodes(data=True):
            d["xy"] = (d["xy"][0] * inv[0], d["xy"][1] * inv[1])
            d["r"] = d["r"] * inv[0]
        for _, _, d in mg.edges(data=True):
            d["line"] = d["line"] * inv
            seg = np.diff(d["line"], axis=0)
            d["length"] = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    prune(mg, spur_m * px_per_m, min_component_px=min_component_m * px_per_m)
    merge_junctions(mg, factor=1.0, min_px=0.5 * px_per_m, max_px=max_merge_m * px_per_m)
    prune(mg, spur_m * px_per_m, min_component_px=min_component_m * px_per_m)
    return simplify_and_split(mg, simplify_m * px_per_m, turn_deg, max_dev_m * px_per_m,
                              traced_lines)


def wall_obstacles(trav: np.ndarray, walls: np.ndarray, lines: np.ndarray, px_per_m: float,
                   min_extent_m: float = 1.0, min_piece_m2: float = 2.0,
                   max_cross_m: float = 3.0) -> np.ndarray:
    """The drawn ink inside traversable space that is a wall to the centre lines.

    `trav` has its small holes filled (stair cores, islands of furniture), so it holds ink.
    Wall-thick ink there (`walls`: a wall stub, a stair core's or a lift's walls) is always
    a wall. A thin stroke (`lines`) is one when it is at least `min_extent_m` across (a long
    handrail, a counter, a thin wall; not furniture symbols, treads, columns, text) unless
    it cuts the space apart and spans at most `max_cross_m`: a stroke drawn across a
    corridor (a fire door, a segment line) is crossed.
    The skeleton of ``trav & ~wall_obstacles(...)`` goes around these, through the rest.
    """
    from signloc.mapping.floorplan.preprocess import remove_small_components

    thick = remove_small_components(walls & trav, min_extent_m * px_per_m)
    thin = remove_small_components(lines & trav & ~thick, min_extent_m * px_per_m)
    if thin.any():
        lab_free, _ = ndi.label(trav & ~thick & ~thin)
        sizes = np.bincount(lab_free.ravel())
        big = sizes >= min_piece_m2 * px_per_m ** 2
        big[0] = False
        lab_ink, n_ink = ndi.label(thin, structure=np.ones((3, 3)))
        # the large free pieces each stroke touches (its 1-pixel ring): two or more, and
        # the stroke separates them
        grown = ndi.grey_dilation(lab_ink, size=(3, 3))
        ring = (grown > 0) & big[lab_free]
        pairs = np.unique(np.stack([grown[ring], lab_free[ring]], axis=1), axis=0)
        n_touch = np.bincount(pairs[:, 0], minlength=n_ink + 1)
        # ... and is no longer than a corridor is wide (a long one is a thin wall)
        span = np.zeros(n_ink + 1)
        for i, sl in enumerate(ndi.find_objects(lab_ink), start=1):
            span[i] = math.hypot(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start)
        keep = (n_touch <= 1) | (span > max_cross_m * px_per_m)
        keep[0] = False
        thin = keep[lab_ink]
    return thick | thin
