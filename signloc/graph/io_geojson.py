"""GeoJSON export for GIS tools (QGIS): nodes as Points, place polygons as Polygons,
walkable and access edges as LineStrings, each with its attributes as properties.

Graphs with a known projected CRS (``meta["crs"]``, e.g. UTM) are written in WGS84
longitude/latitude as RFC 7946 asks; others keep their coordinates and carry no CRS.
Nodes without a place in the world (the ``world`` root and hierarchy nodes at the origin)
carry no geometry (a null-geometry Feature, which RFC 7946 allows), self-loops are left
out of the lines, and polygon rings are oriented as RFC 7946 asks (exteriors
counter-clockwise, holes clockwise).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from signloc.errors import SignlocError
from signloc.graph.io_json import _jsonable
from signloc.graph.model import NavGraph

log = logging.getLogger(__name__)


def _transformer(crs: str | None):
    if not crs or str(crs).upper() in ("EPSG:4326", "WGS84"):
        return None
    from pyproj import Transformer
    from pyproj.exceptions import CRSError

    try:
        t = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    except CRSError as exc:
        raise SignlocError(f"cannot convert the graph's CRS {crs!r} to WGS84: {exc}",
                           key="meta.crs") from None
    return lambda xy: np.column_stack(t.transform(np.asarray(xy)[:, 0], np.asarray(xy)[:, 1]))


def _placeless(graph: NavGraph) -> set[Any]:
    """Hierarchy nodes (world, building, floor) that stand at the origin only because they
    have no position of their own."""
    return {n for n, d in graph.g.nodes(data=True)
            if d["kind"] in ("world", "building", "floor") and not any(d["pos"][:2])}


def to_geojson(graph: NavGraph) -> dict[str, Any]:
    import shapely
    from shapely import wkt
    from shapely.errors import GEOSException
    from shapely.geometry import mapping

    tf = _transformer(graph.meta.get("crs"))
    arr = graph.arrays()
    xy = arr.pos[:, :2] if tf is None else tf(arr.pos[:, :2])
    feats: list[dict[str, Any]] = []
    placeless = _placeless(graph)
    for i, n in enumerate(arr.ids):
        d = graph.g.nodes[n]
        props = {"feature": "node", "node_id": n, "z": float(d["pos"][2])}
        props.update({k: _jsonable(v) for k, v in d.items() if k not in ("pos", "polygon")})
        point = None if n in placeless else {
            "type": "Point", "coordinates": [float(xy[i, 0]), float(xy[i, 1])]}
        feats.append({"type": "Feature", "id": f"n{n}", "geometry": point, "properties": props})
        if d.get("polygon"):
            try:
                geom = wkt.loads(d["polygon"])
            except (GEOSException, TypeError) as exc:
                log.warning("node %r: polygon left out of the GeoJSON, not valid WKT (%s)", n, exc)
                continue
            if tf is not None:
                geom = shapely.transform(geom, tf)
            geom = shapely.orient_polygons(geom, exterior_cw=False)
            feats.append({"type": "Feature", "id": f"p{n}", "geometry": mapping(geom),
                          "properties": {"feature": "polygon", "node_id": n, "kind": d["kind"],
                                         "label": d.get("label"), "category": d.get("category"),
                                         "floor": d.get("floor")}})
    for u, v, d in graph.g.edges(data=True):
        if d["kind"] == "contains" or u == v:  # a self-loop is no line
            continue
        a, b = arr.index[u], arr.index[v]
        props = {"feature": "edge", "source": u, "target": v,
                 "walkable": graph.is_walkable_edge(u, v, d)}
        props.update({k: _jsonable(x) for k, x in d.items()})
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
            [float(xy[a, 0]), float(xy[a, 1])], [float(xy[b, 0]), float(xy[b, 1])]]},
            "properties": props})
    return {"type": "FeatureCollection", "name": graph.meta.get("name", "signloc graph"),
            "features": feats}


def write_geojson(graph: NavGraph, path: str | Path) -> None:
    from signloc.atomic import write_text

    write_text(path, json.dumps(to_geojson(graph)), what="graph")
