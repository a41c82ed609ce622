"""Overlay plots of a map build (matplotlib through signloc.plot; imported only when plotting).

* ``floor_<building>_<floor>.png``: the floor graph (local metres) drawn on its floor-plan
  image when the floor-plan source recorded ``px_per_m``/``north_deg`` in the graph's
  meta, else on the floor's exterior polygon;
* ``stitched.png``: the stitched graph on the OSM building footprints, zoomed to the
  venue's buildings, with the registered floor exteriors outlined.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import numpy as np

from signloc.graph.model import NavGraph

log = logging.getLogger(__name__)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "x"


def _to_pixels(graph: NavGraph) -> NavGraph | None:
    """A copy of a floor graph in image pixel coordinates (None without the frame meta)."""
    import shapely
    from shapely import wkt

    from signloc.mapping.floorplan.graph_build import Frame

    ppm = graph.meta.get("px_per_m")
    if not ppm:
        return None
    ox, oy = graph.meta.get("origin") or (0.0, 0.0)
    frame = Frame(float(ppm), float(graph.meta.get("north_deg") or 0.0), (float(ox), float(oy)))
    from shapely.errors import GEOSException

    out = NavGraph(graph.g.copy(), meta={})
    for n, d in list(out.g.nodes(data=True)):
        X, Y = frame.px(np.asarray([d["pos"][:2]]))[0]
        attrs: dict[str, Any] = {"pos": [float(X), float(Y), d["pos"][2]]}
        if d.get("polygon"):
            try:
                attrs["polygon"] = shapely.transform(wkt.loads(d["polygon"]), frame.px).wkt
            except (GEOSException, ValueError, TypeError) as exc:
                log.warning("node %r: polygon not drawn, cannot read it (%s)", n, exc)
                attrs["polygon"] = None
        out.update_node(n, **attrs)
    return out


def _plan_image(image: Path) -> np.ndarray | None:
    """The plan as 8-bit BGR for drawing under its graph, or None when OpenCV cannot read it."""
    import cv2

    try:
        img = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
        if img is not None and img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        elif img is not None and img.shape[2] == 4:  # transparent plan: on white
            a = img[:, :, 3:4].astype(np.float32) / 255.0
            img = (img[:, :, :3] * a + 255.0 * (1 - a)).astype(np.uint8)
        if img is not None and img.dtype != np.uint8:
            img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    except cv2.error as exc:
        log.warning("%s: plan not drawn under its graph, OpenCV cannot convert it (%s)", image, exc)
        return None
    if img is None:
        log.warning("%s: plan not drawn under its graph, OpenCV cannot read it", image)
    return img


def _draw_exterior(ax, wkt_text: str | None, **style: Any) -> None:
    if not wkt_text:
        return
    from shapely import wkt
    from shapely.errors import GEOSException

    try:
        geom = wkt.loads(wkt_text)
    except (GEOSException, TypeError) as exc:
        log.warning("floor outline not drawn, not valid WKT (%s)", exc)
        return
    for poly in getattr(geom, "geoms", [geom]):
        if poly.geom_type != "Polygon":
            continue
        x, y = poly.exterior.xy
        ax.plot(x, y, **style)


def plot_build(result, out_dir: Path) -> list[Path]:
    """Write the overlay PNGs of a `BuildResult` into `out_dir`; returns the files."""
    from matplotlib.lines import Line2D

    from signloc.atomic import ensure_dir
    from signloc.plot import draw_graph, finish_figure, legend_handles, new_figure, style_axes

    ensure_dir(out_dir, what="plot folder")
    written: list[Path] = []

    for fr in result.floors:
        if fr.graph is None:
            continue
        fig, (ax,) = new_figure(1, panel_size=8.0)
        img = None
        image = fr.graph.meta.get("image") or (fr.file if not str(fr.file).endswith(
            (".json", ".json.gz", ".graphml")) else None)
        pix = _to_pixels(fr.graph) if image else None
        if pix is not None and image:
            img = _plan_image(Path(image))
        legend = legend_handles(vertical=False)
        if img is not None and pix is not None:
            ax.imshow(img[:, :, ::-1], zorder=0)
            draw_graph(ax, pix, labels=True)
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlim(0, img.shape[1])
            ax.set_ylim(img.shape[0], 0)
            style_axes(ax, unit="px", m_per_unit=1.0 / float(fr.graph.meta["px_per_m"]))
        else:
            draw_graph(ax, fr.graph, labels=True)
            for n in fr.graph.nodes("floor"):
                _draw_exterior(ax, fr.graph.node(n).get("polygon"), color="k", lw=1.0)
            style_axes(ax, unit="m, floor frame")
            legend.append(Line2D([], [], color="k", lw=1, label="floor exterior"))
        iou = f", IoU {fr.iou:.3f}" if fr.iou is not None else ""
        ax.set_title(f"{fr.building}/{fr.floor}{iou}", fontsize=9)
        if not fr.ok:
            ax.text(0.5, 0.5, _wrap(f"FAILED: {fr.problem}"), transform=ax.transAxes, ha="center",
                    va="center", fontsize=8, color="#b00020", zorder=20,
                    bbox=dict(fc="white", ec="#b00020", alpha=0.9))
        path = out_dir / f"floor_{_safe(fr.building)}_{_safe(fr.floor)}.png"
        finish_figure(fig, path, dpi=110, legend=legend)
        written.append(path)

    g = result.graph
    if g is not None:
        fig, (ax,) = new_figure(1, panel_size=10.0)
        # footprints of all OSM buildings (light), venue buildings (dark)
        for n in g.nodes("building"):
            d = g.node(n)
            _draw_exterior(ax, d.get("polygon"), color="#8c564b", lw=0.6, alpha=0.7)
        draw_graph(ax, g, [n for n, d in g.g.nodes(data=True) if not d.get("floor")], alpha=0.5)
        floors = [n for n in g.nodes("floor")]
        for n in floors:
            _draw_exterior(ax, g.node(n).get("polygon"), color="#d62728", lw=1.4)
        indoor = [n for n, d in g.g.nodes(data=True) if d.get("floor")]
        if indoor:
            draw_graph(ax, g, indoor, labels=False)
            pts = np.array([g.node(n)["pos"][:2] for n in indoor])
            lo, hi = pts.min(0), pts.max(0)
            pad = max(60.0, 0.5 * float(np.max(hi - lo)))
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_title(f"stitched graph: {len(g)} nodes, {len(floors)} floors", fontsize=9)
        style_axes(ax, crs=g.meta.get("crs"))
        legend = legend_handles() + [
            Line2D([], [], color="#8c564b", lw=1, label="OSM building outline"),
            Line2D([], [], color="#d62728", lw=1.4, label="registered floor exterior")]
        path = out_dir / "stitched.png"
        finish_figure(fig, path, dpi=110, legend=legend)
        written.append(path)
    return written


def _wrap(text: str, width: int = 60) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)[:6])
