"""Drawing graphs with matplotlib (imported only here, only when plotting)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from signloc.graph.model import NavGraph

KIND_STYLE = {
    "intersection": dict(c="#1f77b4", s=6, marker="o", zorder=3),
    "terminal": dict(c="#17becf", s=10, marker="s", zorder=3),
    "place": dict(c="#2ca02c", s=14, marker="^", zorder=4),
    "portal": dict(c="#d62728", s=12, marker="D", zorder=4),
}


def floor_groups(graph: NavGraph) -> dict[str, list[Any]]:
    """Nodes grouped per floor; nodes without a floor go to 'outdoor' (by height if needed)."""
    groups: dict[str, list[Any]] = {}
    for n, d in graph.g.nodes(data=True):
        if d["kind"] in ("floor", "building", "world"):
            continue
        key = str(d.get("floor") or f"outdoor z={d['pos'][2]:g}")
        groups.setdefault(key, []).append(n)
    return dict(sorted(groups.items()))


def new_figure(n_panels: int, panel_size: float = 6.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(n_panels, 3)
    rows = int(np.ceil(n_panels / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(panel_size * cols, panel_size * rows), squeeze=False)
    for ax in axes.flat[n_panels:]:
        ax.axis("off")
    return fig, list(axes.flat[:n_panels])


def draw_graph(ax, graph: NavGraph, nodes: list[Any] | None = None, labels: bool = False,
               alpha: float = 1.0) -> None:
    """Draw polygons, walkable edges and nodes of `graph` (restricted to `nodes`) on `ax`."""
    from matplotlib.collections import LineCollection

    keep = set(graph.g.nodes if nodes is None else nodes)
    for n in keep:
        d = graph.g.nodes[n]
        if d.get("polygon") and d["kind"] == "place":
            try:
                from shapely import wkt

                geom = wkt.loads(d["polygon"])
                for poly in getattr(geom, "geoms", [geom]):
                    x, y = poly.exterior.xy
                    ax.fill(x, y, color="#dddddd", ec="#aaaaaa", lw=0.4, alpha=0.6 * alpha, zorder=1)
            except Exception:
                pass
    segs, vsegs = [], []
    for u, v, d in graph.g.edges(data=True):
        if u in keep and v in keep and graph.is_walkable_edge(u, v, d):
            seg = [graph.g.nodes[u]["pos"][:2], graph.g.nodes[v]["pos"][:2]]
            (vsegs if graph.is_vertical_edge(u, v) else segs).append(seg)
    ax.add_collection(LineCollection(segs, colors="#555555", linewidths=0.8, alpha=alpha, zorder=2))
    if vsegs:
        ax.add_collection(LineCollection(vsegs, colors="#9467bd", linewidths=2.0, alpha=alpha, zorder=2))
    for kind, style in KIND_STYLE.items():
        pts = np.array([graph.g.nodes[n]["pos"][:2] for n in keep if graph.g.nodes[n]["kind"] == kind])
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], label=kind, alpha=alpha, **style)
    if labels:
        for n in keep:
            d = graph.g.nodes[n]
            if d.get("label") and d["kind"] == "place":
                ax.annotate(d["label"][:20], d["pos"][:2], fontsize=5, alpha=0.8, zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()


#: image formats a figure may be written in (matplotlib's raster and vector backends)
FIGURE_FORMATS: tuple[str, ...] = ("png", "jpg", "jpeg", "pdf", "svg", "eps", "ps", "webp",
                                   "tif", "tiff")


def save_figure(fig: Any, out: str | Path, dpi: int = 130) -> Path:
    """Write a matplotlib figure atomically and close it; an unknown file extension or a
    path that cannot be written is a `SignlocError` (exit 2)."""
    import matplotlib.pyplot as plt

    from signloc.atomic import atomic_path
    from signloc.errors import SignlocError

    p = Path(out)
    fmt = p.suffix.lower().lstrip(".")
    try:
        if fmt not in FIGURE_FORMATS:
            raise SignlocError(f"cannot write a figure as {p.suffix or 'a file without extension'!r} "
                               f"(use one of .{', .'.join(FIGURE_FORMATS)})", path=p)
        with atomic_path(p, what="figure") as tmp:
            fig.savefig(tmp, dpi=dpi, format=fmt)
    finally:
        plt.close(fig)
    return p


def plot_graph(graph: NavGraph, out: str | Path, title: str = "") -> None:
    """Write a PNG with one panel per floor (and one for outdoor nodes)."""
    groups = floor_groups(graph)
    fig, axes = new_figure(max(len(groups), 1))
    for ax, (name, nodes) in zip(axes, groups.items(), strict=False):
        draw_graph(ax, graph, nodes, labels=True)
        ax.set_title(f"{name} ({len(nodes)} nodes)")
        ax.tick_params(labelsize=6)
    if axes:
        axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, out, dpi=130)
