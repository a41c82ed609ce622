"""Stitching floor graphs and the OSM walking network into one navigation graph.

* Each floor graph (local metres, from a floor-plan map source) is moved into the world
  frame by its registration transform, lifted to its floor's height, and its node ids are
  namespaced ``"<building>/<floor>:<id>"`` so that ids from different sources never
  collide (OSM ids are ``"osm:..."``; see plugins/maps/osm.py).
* Floors of one building are joined through their vertical connectors: stairs, lifts,
  escalators, ramps on consecutive floors matched by category and position (greedy
  nearest pairs within ``connector_radius``), with walkable ``path`` edges whose length
  is the height difference (``vertical: <category>``).
* Buildings are joined to the OSM walking network at their entrances: ground-floor
  portals with category/label entrance (else terminal nodes on the floor's exterior)
  get a path edge to the building's OSM entrance or the nearest walkable OSM node within
  ``entrance_radius``.
* Floors of different buildings can be joined explicitly (bridges, connected buildings):
  the closest pair of walkable nodes of the two floors gets a path edge (``link: bridge``).
* The hierarchy world → building → floor → place is made of ``contains`` edges.

The result is a plain `NavGraph`; the localizer and the router use it unchanged.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from signloc.graph.model import TRAVERSABLE_KINDS, VERTICAL_CATEGORIES, NavGraph
from signloc.mapping.registration import Similarity

#: A mapped OSM entrance is preferred over a walkable node up to this much farther (m).
log = logging.getLogger(__name__)

ENTRANCE_PREFERENCE_M = 5.0
#: Labels that mark a floor-plan portal as a way out of the building.
ENTRANCE_RE = re.compile(r"\b(entrance|entry|exit|main door|lobby door|eingang|ausgang|haupteingang)\b",
                         re.IGNORECASE)


@dataclass
class FloorPiece:
    """One floor graph to place: its building, name, level, height and transform."""

    graph: NavGraph
    building: str
    name: str
    level: int = 0
    z: float = 0.0
    transform: Similarity | None = None  # local → world; None = already in world metres
    ground: bool | None = None  # has the entrances; None = the level-0 (or lowest) floor

    @property
    def key(self) -> str:
        return f"{self.building}/{self.name}"


@dataclass
class StitchReport:
    """What stitching did: per floor counts, vertical links, entrances, what was dropped."""

    floors: dict[str, dict[str, Any]] = field(default_factory=dict)
    vertical: list[dict[str, Any]] = field(default_factory=list)
    entrances: list[dict[str, Any]] = field(default_factory=list)
    links: list[dict[str, Any]] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"floors": self.floors, "vertical": self.vertical, "entrances": self.entrances,
                "links": self.links, "dropped": self.dropped, "warnings": self.warnings}


def _floor_node(graph: NavGraph) -> Any | None:
    floors = list(graph.nodes("floor"))
    return floors[0] if floors else None


def floor_polygon(graph: NavGraph):
    """The floor's exterior polygon (shapely) from its ``floor`` node, else None."""
    return floor_polygon_of(graph, _floor_node(graph))


def namespaced(prefix: str, node_id: Any) -> str:
    """``prefix:id``, unless the id already carries that namespace (the floor-plan source
    names its nodes ``building/floor:…`` itself, or ``floor:…``): never ``P:P:id``."""
    s = str(node_id)
    if s == prefix or s.startswith(f"{prefix}:"):
        return s
    name = prefix.rsplit("/", 1)[-1]
    if s == name or s.startswith(f"{name}:"):
        return f"{prefix.rsplit('/', 1)[0]}/{s}" if "/" in prefix else s
    return f"{prefix}:{s}"


def place_floor(piece: FloorPiece) -> NavGraph:
    """The floor graph in world coordinates with namespaced ids and floor attributes."""
    src = piece.graph
    T = piece.transform or Similarity()
    prefix = piece.key
    out = NavGraph(meta={})
    ids = {n: namespaced(prefix, n) for n in src.g.nodes}
    pos = np.array([src.node(n)["pos"] for n in src.g.nodes], dtype=float).reshape(-1, 3)
    world = T.apply(pos) if len(pos) else pos
    for (n, d), p in zip(src.g.nodes(data=True), world, strict=True):
        attrs = {k: v for k, v in d.items() if k not in ("kind", "pos")}
        if attrs.get("polygon"):
            attrs["polygon"] = _placed_polygon(attrs["polygon"], T, piece.key, n)
        attrs.update(floor=prefix, building=piece.building, source_id=n)
        if d["kind"] == "floor":
            attrs.setdefault("label", prefix)
            attrs["level"] = piece.level
        out.add_node(ids[n], d["kind"], (float(p[0]), float(p[1]), float(p[2] + piece.z)), **attrs)
    for u, v, d in src.g.edges(data=True):
        attrs = {k: x for k, x in d.items() if k not in ("kind", "length", "dir8")}
        length = d.get("length")
        if length is not None:
            length = float(length) * T.scale
        out.add_edge(ids[u], ids[v], d["kind"], length, **attrs)
    # floor → place containment where the floor graph has none
    f = _floor_node(out)
    if f is not None:
        for n, d in list(out.g.nodes(data=True)):
            if d["kind"] in ("place", "portal") and not any(
                    out.g.edges[p, n]["kind"] == "contains" for p in out.g.predecessors(n)):
                out.add_contains(f, n)
    return out


def _placed_polygon(text: str, T: Similarity, key: str, node: Any) -> str | None:
    """A node's WKT polygon moved into the world frame; None (with a warning) if unreadable."""
    from shapely import wkt
    from shapely.errors import GEOSException

    try:
        return T.apply_geom(wkt.loads(text)).wkt
    except (GEOSException, ValueError, TypeError, AttributeError) as exc:
        log.warning("%s: node %r: polygon dropped, cannot read or move it (%s: %s)",
                    key, node, type(exc).__name__, exc)
        return None


def _connectors(graph: NavGraph, nodes: list[Any]) -> list[Any]:
    """Vertical connectors among `nodes`: places and portals of a vertical category."""
    return [n for n in nodes if graph.node(n)["kind"] in ("place", "portal")
            and graph.node(n).get("category") in VERTICAL_CATEGORIES]


def _is_walk_node(graph: NavGraph, n: Any) -> bool:
    return any(graph.is_walkable_edge(n, v, d) for _, v, d in graph.g.out_edges(n, data=True))


def _reach(graph: NavGraph, n: Any, nodes: list[Any], radius: float, report: StitchReport) -> None:
    """Make a connector place reachable: access edges to the nearest walkable node of its floor."""
    if _is_walk_node(graph, n):
        return
    cands = _walk_nodes(graph, [m for m in nodes if m != n])
    if not cands:
        return
    d, j = _planar_tree(graph, cands).query(np.asarray(graph.node(n)["pos"][:2], dtype=float))
    if d <= radius:
        m = cands[int(j)]
        kind = "access" if graph.node(n)["kind"] == "place" else "path"
        graph.add_edge(n, m, kind, inferred=True)
        graph.add_edge(m, n, kind, inferred=True)
        report.warnings.append(f"{graph.node(n).get('floor')}: connector {n} had no door; "
                               f"linked to nearest walkable node {m} ({d:.1f} m)")


def join_floors(graph: NavGraph, floors: list[tuple[FloorPiece, list[Any]]],
                connector_radius: float, report: StitchReport) -> None:
    """Join consecutive floors of each building through matching vertical connectors."""
    by_building: dict[str, list[tuple[FloorPiece, list[Any]]]] = {}
    for piece, nodes in floors:
        by_building.setdefault(piece.building, []).append((piece, nodes))
    for _, items in by_building.items():
        items.sort(key=lambda it: (it[0].z, it[0].level))
        for (pa, na), (pb, nb) in zip(items, items[1:], strict=False):
            ca, cb = _connectors(graph, na), _connectors(graph, nb)
            for cs, ns in ((ca, na), (cb, nb)):
                for c in cs:
                    _reach(graph, c, ns, connector_radius * 2, report)
            used_a, used_b = _join_connectors(graph, ca, cb, connector_radius, report)
            for p, cs, used, other in ((pa, ca, used_a, pb), (pb, cb, used_b, pa)):
                for u in cs:
                    if u not in used:
                        report.warnings.append(f"{p.key}: {graph.node(u).get('category')} {u} has no "
                                               f"counterpart on {other.key} within {connector_radius} m")
            if not used_a:
                report.warnings.append(f"{pa.key} and {pb.key} are not connected (no matching "
                                       "stairs/lift/escalator)")


def _join_connectors(graph: NavGraph, ca: list[Any], cb: list[Any], radius: float,
                     report: StitchReport) -> tuple[set[Any], set[Any]]:
    """Vertical paths between connectors of two floors: same category, greedy nearest pairs."""
    pairs = []
    for u in ca:
        for v in cb:
            du, dv = graph.node(u), graph.node(v)
            if du.get("category") != dv.get("category"):
                continue
            d = math.hypot(du["pos"][0] - dv["pos"][0], du["pos"][1] - dv["pos"][1])
            if d <= radius:
                pairs.append((d, u, v))
    pairs.sort(key=lambda t: t[0])
    used_a: set[Any] = set()
    used_b: set[Any] = set()
    for d, u, v in pairs:
        if u in used_a or v in used_b:
            continue
        used_a.add(u)
        used_b.add(v)
        dz = abs(graph.node(u)["pos"][2] - graph.node(v)["pos"][2])
        cat = graph.node(u).get("category")
        graph.add_path(u, v, max(dz, 1e-3), vertical=cat)
        report.vertical.append({"from": u, "to": v, "category": cat,
                                "offset_m": round(d, 2), "dz": round(dz, 2)})
    return used_a, used_b


def join_links(graph: NavGraph, floors: dict[str, list[Any]],
               links: list[tuple[str, str, float]], report: StitchReport) -> None:
    """Join floors of different buildings (bridges, connected buildings): for each
    (floor key A, floor key B, max distance) the closest pair of walkable nodes."""
    from scipy.spatial import cKDTree

    for a, b, max_d in links:
        if a not in floors or b not in floors:
            missing = a if a not in floors else b
            report.warnings.append(f"link {a} - {b}: floor {missing} was not built")
            continue
        na, nb = _walk_nodes(graph, floors[a]), _walk_nodes(graph, floors[b])
        if not na or not nb:
            report.warnings.append(f"link {a} - {b}: a floor has no walkable nodes")
            continue
        pa = np.array([graph.node(n)["pos"] for n in na], dtype=float)
        pb = np.array([graph.node(n)["pos"] for n in nb], dtype=float)
        dd, jj = cKDTree(pb).query(pa)  # 3D: a bridge joins nodes at the same height
        i = int(np.argmin(dd))
        d, j = float(np.asarray(dd)[i]), int(np.asarray(jj)[i])
        if d > max_d:
            report.warnings.append(f"link {a} - {b}: the closest walkable nodes are "
                                   f"{d:.1f} m apart (max_distance {max_d} m); not linked")
            continue
        graph.add_path(na[i], nb[j], link="bridge")
        report.links.append({"from": na[i], "to": nb[j], "distance_m": round(d, 2)})


def floor_entrances(graph: NavGraph, nodes: list[Any], exterior=None,
                    edge_tol: float = 2.0) -> tuple[list[Any], str]:
    """Entrance nodes of a placed floor and how they were found.

    Portals whose category is ``entrance`` or whose label says entrance/exit (and the
    doors of places so named or categorized); else the
    terminal nodes within `edge_tol` metres of the floor's exterior (`exterior`, world).
    """
    ent: list[Any] = []
    for n in nodes:
        d = graph.node(n)
        if d["kind"] not in ("portal", "terminal", "intersection", "place"):
            continue
        cat = str(d.get("category") or "").lower()
        if cat == "entrance" or (d.get("label") and ENTRANCE_RE.search(str(d["label"]))):
            if d["kind"] == "place":  # an entrance hall or lobby: its doors
                ent.extend(v for _, v, e in graph.g.out_edges(n, data=True)
                           if e["kind"] == "access" and v not in ent)
            elif n not in ent:
                ent.append(n)
    if ent:
        return ent, "entrance portals"
    if exterior is not None:
        from shapely import Point

        ring = exterior.boundary
        ent = [n for n in nodes if graph.node(n)["kind"] == "terminal"
               and ring.distance(Point(graph.node(n)["pos"][:2])) <= edge_tol]
        if ent:
            return ent, "terminals on the exterior"
    return [], "none"


Placed = list[tuple[FloorPiece, list[Any]]]


def stitch(
    pieces: list[FloorPiece],
    osm: NavGraph | None = None,
    osm_buildings: dict[str, Any] | None = None,
    *,
    connector_radius: float = 8.0,
    entrance_radius: float = 30.0,
    exterior_tolerance: float = 2.0,
    links: list[tuple[str, str, float]] | None = None,
) -> tuple[NavGraph, StitchReport]:
    """Join floor pieces and an optional OSM graph into one navigation graph.

    `osm_buildings` maps a building name (FloorPiece.building) to the id of its OSM
    building node in `osm`; buildings not in it get a building node of their own.
    `links` lists (floor key, floor key, max distance) pairs of floors of different
    buildings to join at their closest walkable nodes (bridges, connected buildings).
    Stages: places (`add_floors`), hierarchy (`add_hierarchy`), floors (`join_floors`),
    links (`join_links`), entrances (`join_entrances`).
    """
    report = StitchReport()
    out = osm.copy() if osm is not None else NavGraph(meta={})
    out.meta.setdefault("crs", None)
    placed = add_floors(out, pieces, report)
    buildings = add_hierarchy(out, placed, dict(osm_buildings or {}))
    join_floors(out, placed, connector_radius, report)
    if links:
        join_links(out, {p.key: ns for p, ns in placed}, links, report)
    join_entrances(out, osm, placed, buildings, entrance_radius, exterior_tolerance, report)
    for piece, _ in placed:
        report.floors[piece.key]["vertical_links"] = sum(
            1 for r in report.vertical if str(r["from"]).startswith(piece.key + ":")
            or str(r["to"]).startswith(piece.key + ":"))
    out.meta["stitch"] = {"floors": [p.key for p, _ in placed],
                          "vertical_links": len(report.vertical),
                          "bridges": len(report.links),
                          "entrance_links": sum(len(e["links"]) for e in report.entrances)}
    return out, report


def add_floors(out: NavGraph, pieces: list[FloorPiece], report: StitchReport) -> Placed:
    """Place each floor into `out` (world frame, namespaced ids); a clashing floor is dropped."""
    placed: Placed = []
    for piece in pieces:
        fg = place_floor(piece)
        clash = [n for n in fg.g.nodes if n in out.g]
        if clash:
            report.dropped.append(f"{piece.key}: node ids collide with the graph ({clash[0]!r}); "
                                  "floor names must be unique within a building")
            continue
        out.merge(fg)
        placed.append((piece, list(fg.g.nodes)))
        c = fg.counts()
        report.floors[piece.key] = {"nodes": dict(c["nodes"]), "edges": dict(c["edges"]),
                                    "z": piece.z, "level": piece.level}
    return placed


def add_hierarchy(out: NavGraph, placed: Placed, osm_buildings: dict[str, Any]) -> dict[str, Any]:
    """world → building → floor ``contains`` edges; the building node id of each building."""
    world = next(iter(out.nodes("world")), None)
    if world is None and placed:
        allp = np.array([out.node(n)["pos"] for _, ns in placed for n in ns])
        world = "world"
        out.add_node(world, "world", (*allp[:, :2].mean(0), 0.0))
    buildings: dict[str, Any] = {}
    for piece, nodes in placed:
        if piece.building in buildings:
            continue
        bid = osm_buildings.get(piece.building)
        if bid is None or bid not in out.g:
            bid = _new_building(out, piece.building, placed, nodes)
            out.add_contains(world, bid)
        else:
            _name_osm_building(out, bid, piece.building)
        buildings[piece.building] = bid
    for piece, nodes in placed:
        for n in nodes:
            if out.node(n)["kind"] == "floor":
                out.add_contains(buildings[piece.building], n)
    return buildings


def _new_building(out: NavGraph, name: str, placed: Placed, nodes: list[Any]) -> str:
    """A building node for floors without an OSM footprint: the union of its floors' exteriors."""
    from shapely import union_all

    bid = f"building:{name}"
    polys = [floor_polygon_of(out, n) for p2, ns in placed if p2.building == name
             for n in ns if out.node(n)["kind"] == "floor"]
    polys = [p for p in polys if p is not None]
    poly = union_all(polys) if polys else None
    if poly is not None and not poly.is_empty:
        c = poly.representative_point()
        xy = (c.x, c.y)
    else:
        xy = tuple(np.mean([out.node(n)["pos"][:2] for n in nodes], axis=0))
    out.add_node(bid, "building", (*xy, 0.0), label=name,
                 polygon=poly.wkt if poly is not None and not poly.is_empty else None)
    return bid


def _name_osm_building(out: NavGraph, bid: Any, name: str) -> None:
    """The manifest's building name as the OSM building's label (or an alias of it)."""
    d = out.node(bid)
    if not d.get("label"):
        out.update_node(bid, label=name)
    elif d["label"] != name:
        aliases = list(d.get("aliases") or [])
        if name not in aliases:
            out.update_node(bid, aliases=aliases + [name])


def _walk_nodes(graph: NavGraph, nodes: list[Any], portals: bool = True) -> list[Any]:
    """The nodes among `nodes` a robot walks on (traversable, and portals unless not wanted)."""
    kinds = TRAVERSABLE_KINDS | {"portal"} if portals else TRAVERSABLE_KINDS
    return [n for n in nodes if graph.node(n)["kind"] in kinds and _is_walk_node(graph, n)]


def _planar_tree(graph: NavGraph, nodes: list[Any]):
    """A `cKDTree` over the nodes' x/y (None for no nodes)."""
    from scipy.spatial import cKDTree

    if not nodes:
        return None
    return cKDTree(np.array([graph.node(n)["pos"][:2] for n in nodes], dtype=float))


@dataclass
class _Outdoor:
    """The OSM side of entrance linking: walkable OSM nodes and their planar index."""

    nodes: list[Any]
    tree: Any  # cKDTree or None

    def nearest(self, xy) -> tuple[Any, float]:
        d, j = self.tree.query(np.asarray(xy[:2], dtype=float))
        return self.nodes[int(j)], float(d)


def join_entrances(out: NavGraph, osm: NavGraph | None, placed: Placed, buildings: dict[str, Any],
                   entrance_radius: float, exterior_tolerance: float, report: StitchReport) -> None:
    """Join each building's ground floors to the OSM walking network at their entrances."""
    walk = _walk_nodes(osm, [n for n in osm.g.nodes if osm.node(n)["kind"] in TRAVERSABLE_KINDS]) \
        if osm is not None else []
    outdoor = _Outdoor(walk, _planar_tree(out, walk))
    by_b: dict[str, Placed] = {}
    for piece, nodes in placed:
        by_b.setdefault(piece.building, []).append((piece, nodes))
    for bname, items in by_b.items():
        bid = buildings[bname]
        osm_ent = [v for _, v, d in out.g.out_edges(bid, data=True)
                   if d["kind"] == "access" and out.node(v)["kind"] == "portal"
                   and not str(v).startswith(f"{bname}/")]
        # inferred OSM entrances are replaced by the real doors of the floor plans
        inferred = [(u, v) for u, v, d in list(out.g.out_edges(bid, data=True)) + list(out.g.in_edges(bid, data=True))
                    if d["kind"] == "access" and d.get("inferred")]
        linked_any = False
        for piece, nodes in _ground_floors(items):
            linked = _link_floor(out, osm is not None, piece, nodes, bid, osm_ent, outdoor,
                                 entrance_radius, exterior_tolerance, report)
            linked_any = linked_any or bool(linked)
        if linked_any:
            out.remove_edges(inferred)


def _ground_floors(items: Placed) -> Placed:
    """The floors with the entrances: marked ground, else level 0, else the lowest."""
    ground = [it for it in items if it[0].ground]
    if not ground:
        lv0 = [it for it in items if it[0].ground is None and it[0].level == 0]
        ground = lv0 or [min(items, key=lambda it: (it[0].z, it[0].level))]
    return ground


def _link_floor(out: NavGraph, has_osm: bool, piece: FloorPiece, nodes: list[Any], bid: Any,
                osm_ent: list[Any], outdoor: _Outdoor, radius: float, tol: float,
                report: StitchReport) -> list[dict[str, Any]]:
    """Link one ground floor: its entrances, then unlinked OSM entrances, then nearest nodes."""
    ext = floor_polygon_of(out, next((n for n in nodes if out.node(n)["kind"] == "floor"), None))
    ents, how = floor_entrances(out, nodes, ext, tol)
    linked = []
    for e in ents:
        target, dist = _entrance_target(out, e, osm_ent, outdoor)
        if target is not None and dist <= radius:
            out.add_path(e, target)  # length from the 3D positions
            linked.append({"floor_node": e, "osm_node": target, "distance_m": round(dist, 2)})
        elif has_osm:
            report.warnings.append(f"{piece.key}: entrance {e} has no walkable OSM node "
                                   f"within {radius} m")
        out.add_edge(bid, e, "access")
        out.add_edge(e, bid, "access")
    linked += _link_osm_entrances(out, nodes, osm_ent, linked, radius)
    if not linked and has_osm and outdoor.nodes:
        link, d = _link_nearest(out, nodes, bid, outdoor, radius)
        if link is not None:
            linked.append(link)
            how = ("nearest nodes (no entrance known)" if not ents else
                   "nearest nodes (no entrance within reach)")
            report.warnings.append(f"{piece.key}: {how[15:-1]}; joined at the "
                                   f"nearest indoor/outdoor nodes ({d:.1f} m)")
    report.entrances.append({"floor": piece.key, "found_by": how,
                             "candidates": len(ents), "links": linked})
    if has_osm and not linked:
        report.warnings.append(f"{piece.key}: not connected to the OSM walking network")
    return linked


def _entrance_target(out: NavGraph, e: Any, osm_ent: list[Any], outdoor: _Outdoor) -> tuple[Any, float]:
    """The nearest mapped OSM entrance of the building, unless a walkable OSM node is clearly nearer."""
    pe = out.node(e)["pos"]
    target, dist = None, math.inf
    for v in osm_ent:
        dv = math.dist(pe[:2], out.node(v)["pos"][:2])
        if dv < dist:
            target, dist = v, dv
    if outdoor.tree is not None:
        w, dw = outdoor.nearest(pe)
        if dw + ENTRANCE_PREFERENCE_M < dist:
            target, dist = w, dw
    return target, dist


def _link_osm_entrances(out: NavGraph, nodes: list[Any], osm_ent: list[Any],
                        linked: list[dict[str, Any]], radius: float) -> list[dict[str, Any]]:
    """Mapped OSM entrances not linked yet: a path to the nearest walkable node inside."""
    todo = [v for v in osm_ent if not any(lk["osm_node"] == v for lk in linked)]
    inside = _walk_nodes(out, nodes) if todo else []
    if not inside:
        return []
    tree = _planar_tree(out, inside)
    new = []
    for v in todo:
        d, j = tree.query(np.asarray(out.node(v)["pos"][:2], dtype=float))
        if d <= radius:
            out.add_path(v, inside[int(j)])
            new.append({"floor_node": inside[int(j)], "osm_node": v,
                        "distance_m": round(float(d), 2), "via": "osm entrance"})
    return new


def _link_nearest(out: NavGraph, nodes: list[Any], bid: Any, outdoor: _Outdoor,
                  radius: float) -> tuple[dict[str, Any] | None, float]:
    """Last resort: a path between the closest pair of floor and outdoor walkable nodes
    (the link and its length; None when none is within `radius`)."""
    inside = _walk_nodes(out, nodes, portals=False)
    if not inside:
        return None, math.inf
    q = np.array([out.node(n)["pos"][:2] for n in inside], dtype=float)
    dd, jj = outdoor.tree.query(q)
    i = int(np.argmin(dd))
    if dd[i] > radius:
        return None, float(dd[i])
    w = outdoor.nodes[int(jj[i])]
    out.add_path(inside[i], w)
    out.add_edge(bid, inside[i], "access")
    out.add_edge(inside[i], bid, "access")
    return {"floor_node": inside[i], "osm_node": w, "distance_m": round(float(dd[i]), 2),
            "via": "nearest"}, float(dd[i])


def floor_polygon_of(graph: NavGraph, floor_node: Any):
    """The shapely exterior of a floor node in `graph` (None if absent or bad)."""
    from shapely import wkt

    if floor_node is None or not graph.node(floor_node).get("polygon"):
        return None
    from shapely.errors import GEOSException

    try:
        g = wkt.loads(graph.node(floor_node)["polygon"])
    except (GEOSException, ValueError, TypeError) as exc:
        log.warning("floor %r: unreadable polygon, no exterior (%s)", floor_node, exc)
        return None
    return None if g.is_empty else g
