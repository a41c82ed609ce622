"""Drawing graphs with matplotlib (imported only here, only when plotting).

Every figure gets axis labels with units, plain tick labels (no "+1.431e5" offsets), a
scale bar per panel, a legend (also naming the faded other-floor layers) and place
labels that neither overlap nor leave their panel: draw with `draw_graph`, then write
with `finish_figure`, which places the pending labels once the layout is final.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from signloc.graph.model import NavGraph

log = logging.getLogger(__name__)

KIND_STYLE: dict[str, dict[str, Any]] = {
    "intersection": dict(c="#1f77b4", s=6, marker="o", zorder=3),
    "terminal": dict(c="#17becf", s=10, marker="s", zorder=3),
    "place": dict(c="#2ca02c", s=14, marker="^", zorder=4),
    "portal": dict(c="#d62728", s=12, marker="D", zorder=4),
}
EDGE_COLOR, VERTICAL_COLOR, POLYGON_COLOR = "#555555", "#9467bd", "#dddddd"
#: Alpha at or below which a layer counts as "faded" (another floor) in the legend.
FADED_ALPHA = 0.3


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
    """Draw polygons, walkable edges and nodes of `graph` (restricted to `nodes`) on `ax`.

    With `labels`, place labels are queued and placed by `finish_figure`.
    """
    from matplotlib.collections import LineCollection

    keep = set(graph.g.nodes if nodes is None else nodes)
    _draw_polygons(ax, graph, keep, alpha)
    segs: list[list[tuple[float, float]]] = []
    vsegs: list[list[tuple[float, float]]] = []
    for u, v, d in graph.g.edges(data=True):
        if u in keep and v in keep and graph.is_walkable_edge(u, v, d):
            seg = [graph.g.nodes[u]["pos"][:2], graph.g.nodes[v]["pos"][:2]]
            (vsegs if graph.is_vertical_edge(u, v) else segs).append(seg)
    ax.add_collection(LineCollection(segs, colors=EDGE_COLOR, linewidths=0.8, alpha=alpha, zorder=2))
    if vsegs:
        ax.add_collection(LineCollection(vsegs, colors=VERTICAL_COLOR, linewidths=2.0, alpha=alpha, zorder=2))
    for kind, style in KIND_STYLE.items():
        pts = np.array([graph.g.nodes[n]["pos"][:2] for n in keep if graph.g.nodes[n]["kind"] == kind])
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], alpha=alpha, **style)
    _note(ax, "faded" if alpha <= FADED_ALPHA else "front")
    if vsegs:
        _note(ax, "vertical")
    if labels:
        _queue_labels(ax, graph, keep)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()


def _draw_polygons(ax, graph: NavGraph, keep: set[Any], alpha: float) -> None:
    """Fill the polygons of the places in `keep` (unreadable ones are logged and skipped)."""
    for n in keep:
        d = graph.g.nodes[n]
        if d.get("polygon") and d["kind"] == "place":
            from shapely import wkt
            from shapely.errors import GEOSException

            try:
                geom = wkt.loads(d["polygon"])
                for poly in getattr(geom, "geoms", [geom]):
                    x, y = poly.exterior.xy
                    ax.fill(x, y, color=POLYGON_COLOR, ec="#aaaaaa", lw=0.4, alpha=0.6 * alpha, zorder=1)
            except (GEOSException, TypeError, AttributeError) as exc:
                log.warning("node %r: polygon not drawn, not a valid WKT area (%s)", n, exc)


def _queue_labels(ax, graph: NavGraph, keep: set[Any]) -> None:
    """Queue the labels of the places in `keep` for `finish_figure` to place."""
    pending = ax.__dict__.setdefault("_signloc_labels", [])
    for n in keep:
        d = graph.g.nodes[n]
        if d.get("label") and d["kind"] == "place":
            pending.append((d["label"], tuple(d["pos"][:2])))


def _note(ax, what: str) -> None:
    ax.__dict__.setdefault("_signloc_drawn", set()).add(what)


def legend_handles(faded: bool = False, vertical: bool = True) -> list[Any]:
    """Legend entries of `draw_graph`'s symbols (and of the faded other floors)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    h: list[Any] = [Line2D([], [], ls="", marker=s["marker"], color=s["c"], markersize=5, label=k)
         for k, s in KIND_STYLE.items()]
    h.append(Line2D([], [], color=EDGE_COLOR, lw=1, label="walkable edge"))
    if vertical:
        h.append(Line2D([], [], color=VERTICAL_COLOR, lw=2, label="edge between floors"))
    h.append(Patch(facecolor=POLYGON_COLOR, edgecolor="#aaaaaa", label="place area"))
    if faded:
        h.append(Patch(facecolor="#bbbbbb", alpha=0.35, label="other floors (faded)"))
    return h


def style_axes(ax, unit: str = "m", m_per_unit: float = 1.0, crs: str | None = None,
               fontsize: float = 6) -> None:
    """Axis labels with units, plain tick labels; a scale bar is added by `finish_figure`."""
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    where = f", {crs}" if crs else ""
    ax.set_xlabel(f"x ({unit}{where})" if unit != "px" else "image column (px)", fontsize=fontsize + 1)
    ax.set_ylabel(f"y ({unit}{where})" if unit != "px" else "image row (px)", fontsize=fontsize + 1)
    for axis in (ax.xaxis, ax.yaxis):
        fmt = ScalarFormatter(useOffset=False)
        fmt.set_scientific(False)
        axis.set_major_formatter(fmt)
        axis.set_major_locator(MaxNLocator(nbins=5))  # six-digit UTM ticks must not touch
    ax.tick_params(labelsize=fontsize)
    ax.__dict__["_signloc_scale"] = m_per_unit


def _nice_length(span_m: float) -> float:
    target = span_m / 5
    p = 10 ** math.floor(math.log10(target))
    return max(k * p for k in (1, 2, 5) if k * p <= target)


def add_scale_bar(ax, m_per_unit: float = 1.0, fontsize: float = 6) -> None:
    """A scale bar of a round length (≈ 1/5 of the panel width) in the lower right."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    x0, x1 = ax.get_xlim()
    span_m = abs(x1 - x0) * m_per_unit
    if not (span_m > 0 and math.isfinite(span_m)):
        return
    length = _nice_length(span_m)
    text = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, length / m_per_unit, text, "lower right",
                                  pad=0.4, borderpad=0.5, sep=3, frameon=True, size_vertical=0,
                                  fontproperties={"size": fontsize}))


def place_labels(ax, items: list[tuple[str, tuple[float, float]]], fontsize: float = 5,
                 max_chars: int = 24) -> int:
    """Annotate points without overlaps and inside the panel (greedy, in order of the
    items); returns how many labels were placed. The layout must be final."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    box = ax.get_window_extent(renderer)
    taken: list[Any] = []
    placed = 0
    for text, xy in items:
        label = text if len(text) <= max_chars else text[: max_chars - 1] + "…"
        t = ax.annotate(label, xy, xytext=(3, 2), textcoords="offset points", fontsize=fontsize,
                        zorder=6, bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none",
                                            alpha=0.7))
        bb = t.get_window_extent(renderer)
        inside = (bb.x0 >= box.x0 and bb.x1 <= box.x1 and bb.y0 >= box.y0 and bb.y1 <= box.y1)
        if not inside or any(bb.overlaps(o) for o in taken):
            t.remove()
            continue
        taken.append(bb.expanded(1.05, 1.1))
        placed += 1
    return placed


def finish_figure(fig, out: str | Path, title: str = "", dpi: int = 130,
                  legend: list | None = None, close: bool = True) -> None:
    """Title, legend, final layout, then pending labels and scale bars; writes `out`."""

    top = 1.0
    if title:
        import textwrap

        width_in = fig.get_size_inches()[0]
        size = min(12.0, max(7.0, 1.6 * 72 * width_in / max(len(title), 1) / 1.2))
        lines = textwrap.wrap(title, max(20, int(0.9 * 72 * width_in / (0.6 * size))))[:3]
        fig.suptitle("\n".join(lines), fontsize=size)
        top = 1 - (size / 72 * (1.9 + 1.2 * (len(lines) - 1))) / fig.get_size_inches()[1]
    bottom = 0.0
    if legend:
        ncol = min(len(legend), 6)
        fig.legend(handles=legend, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
        rows = math.ceil(len(legend) / ncol)
        bottom = (0.22 * rows + 0.1) / fig.get_size_inches()[1]
    fig.tight_layout(rect=(0, bottom, 1, top))
    fig.canvas.draw()  # fixes the data limits (equal aspect) before labels are measured
    for ax in fig.axes:
        items = ax.__dict__.get("_signloc_labels")
        if items:
            place_labels(ax, items)
        if "_signloc_scale" in ax.__dict__:
            add_scale_bar(ax, ax.__dict__["_signloc_scale"])
    save_figure(fig, out, dpi=dpi, close=close)


#: image formats a figure may be written in (matplotlib's raster and vector backends)
FIGURE_FORMATS: tuple[str, ...] = ("png", "jpg", "jpeg", "pdf", "svg", "eps", "ps", "webp",
                                   "tif", "tiff")


def save_figure(fig: Any, out: str | Path, dpi: int = 130, close: bool = True) -> Path:
    """Write a matplotlib figure atomically (and close it unless `close` is false); an
    unknown file extension or a path that cannot be written is a `SignlocError` (exit 2)."""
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
        if close:
            plt.close(fig)
    return p


def plot_graph(graph: NavGraph, out: str | Path, title: str = "") -> None:
    """Write a PNG with one panel per floor (and one for outdoor nodes)."""
    groups = floor_groups(graph)
    fig, axes = new_figure(max(len(groups), 1))
    crs = graph.meta.get("crs")
    vertical = False
    for ax, (name, nodes) in zip(axes, groups.items(), strict=False):
        draw_graph(ax, graph, nodes, labels=True)
        vertical |= "vertical" in ax.__dict__.get("_signloc_drawn", ())
        ax.set_title(f"{name} ({len(nodes)} nodes)", fontsize=9)
        style_axes(ax, crs=crs)
    finish_figure(fig, out, title=title, legend=legend_handles(vertical=vertical))
