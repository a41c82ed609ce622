"""Map source for OpenStreetMap XML files (``.osm``, ``.osm.bz2``, ``.osm.gz``, ``.osm.xml``), offline.

The file is read with osmnx (``graph_from_xml`` for the ways, ``features_from_xml`` for
building footprints and entrances) and turned into a signloc `NavGraph` in UTM metres:

* the **walking network**: only ways whose ``highway`` tag is walkable (rule in
  `is_walkable_way`, documented in docs/mapping.md), every edge both ways; chains of
  degree-2 OSM nodes are contracted, keeping the vertices where the path turns
  (Douglas-Peucker by ``shapely.simplify``, ``turn_tolerance`` metres) and where the way type changes, so edge
  directions stay faithful to the drawn path. Nodes of degree 1 are ``terminal``, the
  others ``intersection``. Edges along ``highway=steps`` carry ``steps: true``;
* **buildings** (``building=*``): nodes of kind ``building`` with ``label`` (the name),
  ``aliases`` (short/alt/official names, ref), ``polygon`` (WKT, UTM), as in the bundled
  campus graph, contained in one ``world`` node;
* **entrances** (``entrance=*`` nodes): ``portal`` nodes (category ``entrance``) with
  ``access`` edges to the building whose outline they lie on, and a path edge to the
  nearest walkable node (or on the network when the entrance is a node of a footway).
  A building without a mapped entrance gets an ``access`` edge (``inferred: true``) to
  the nearest walkable node within ``inferred_entrance_radius`` metres.

Node ids are namespaced strings: ``osm:node/<id>``, ``osm:way/<id>``,
``osm:relation/<id>``, ``osm:world``.
"""

from __future__ import annotations

import bz2
import logging
import math
import xml.sax
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import ParseError

from signloc import hookimpl
from signloc.errors import SignlocError
from signloc.graph import NavGraph
from signloc.plugin_params import Field, PluginParams

log = logging.getLogger(__name__)

#: ``highway`` values that are walkable as such (foot access unless tagged otherwise).
WALKABLE_HIGHWAYS: frozenset[str] = frozenset({
    "footway", "pedestrian", "path", "steps", "living_street", "residential", "service",
    "track", "crossing", "corridor", "elevator", "platform", "unclassified", "road",
    "primary", "primary_link", "secondary", "secondary_link", "tertiary", "tertiary_link",
})
#: ``highway`` values walkable only with explicit foot access (foot=yes/designated/permissive).
FOOT_ACCESS_HIGHWAYS: frozenset[str] = frozenset({
    "cycleway", "bridleway", "trunk", "trunk_link", "busway",
})
#: Never walkable, whatever the tags say.
NEVER_WALKABLE: frozenset[str] = frozenset({
    "motorway", "motorway_link", "construction", "proposed", "abandoned", "raceway",
    "bus_guideway", "escape", "razed", "planned", "disused",
})
FOOT_YES: frozenset[str] = frozenset({"yes", "designated", "permissive", "official"})
FOOT_NO: frozenset[str] = frozenset({"no", "private", "use_sidepath", "discouraged"})
ACCESS_NO: frozenset[str] = frozenset({"no", "private"})

_WAY_TAGS = ("highway", "foot", "access", "footway", "indoor", "level", "name", "service",
             "area", "tunnel", "bridge", "oneway", "sidewalk")
_NODE_TAGS = ("highway", "entrance", "name", "door", "level", "ref")
_NAME_KEYS = ("name", "name:en", "short_name", "alt_name", "official_name", "loc_name", "ref",
              "addr:housename")


def _tag(value: Any) -> str | None:
    """One tag value as a lower-case string (osmnx may give lists after merges, or NaN)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, list):
        value = value[0] if value else None
        return _tag(value)
    return str(value).strip().lower()


def drop_reason(tags: Mapping[str, Any], highways: Iterable[str] | None = None) -> str | None:
    """Why a way is not walkable (None when it is), for the build summary."""
    hw = _tag(tags.get("highway"))
    if hw is None:
        return "not a highway (building, barrier, landuse, ...)"
    if is_walkable_way(tags, highways):
        return None
    if hw in NEVER_WALKABLE:
        return f"highway={hw}"
    if _tag(tags.get("foot")) in FOOT_NO:
        return "foot access forbidden"
    if hw in FOOT_ACCESS_HIGHWAYS:
        return f"highway={hw} without foot access"
    if _tag(tags.get("access")) in ACCESS_NO:
        return "access=no/private"
    return f"highway={hw} not in the walkable list"


def is_walkable_way(tags: Mapping[str, Any], highways: Iterable[str] | None = None) -> bool:
    """Whether a way with these tags belongs to the walking network.

    Walkable: ``highway`` in `WALKABLE_HIGHWAYS` (or `highways` when given) unless
    ``foot`` (or, without a ``foot`` tag, ``access``) forbids it; ``highway`` in
    `FOOT_ACCESS_HIGHWAYS` (cycleways, bridleways, trunk roads) only with ``foot=yes``,
    ``designated`` or ``permissive``. Motorways and ways under construction never.
    """
    hw = _tag(tags.get("highway"))
    if hw is None or hw in NEVER_WALKABLE:
        return False
    foot = _tag(tags.get("foot"))
    access = _tag(tags.get("access"))
    if foot in FOOT_NO:
        return False
    allowed = frozenset(highways) if highways is not None else WALKABLE_HIGHWAYS
    if hw in allowed:
        return foot in FOOT_YES or access not in ACCESS_NO
    if hw in FOOT_ACCESS_HIGHWAYS:
        return foot in FOOT_YES
    return False


def _rdp_keep(xy: list[tuple[float, float]], tol: float) -> list[int]:
    """Indices of the vertices Douglas-Peucker (`shapely.simplify`) keeps; first and last always."""
    import shapely

    n = len(xy)
    if n <= 2:
        return list(range(n))
    kept = shapely.get_coordinates(shapely.simplify(shapely.linestrings(xy), tol,
                                                    preserve_topology=False))
    # the simplified line is a subsequence of the input vertices: walk both in step
    out, j = [], 0
    for i, p in enumerate(xy):
        if j < len(kept) and p[0] == kept[j][0] and p[1] == kept[j][1]:
            out.append(i)
            j += 1
    if not out or out[-1] != n - 1:  # a ring collapsed onto its start: keep both ends
        out = (out or [0]) + [n - 1]
    return out


def _open_check(path: Path) -> None:
    """Read the whole file once so that truncation and bad compression fail clearly."""
    import gzip
    import zlib

    try:
        opener = _opener(path)
        with opener(path, "rb") as f:
            if opener is open:
                f.read(1)
            else:
                while f.read(1 << 20):
                    pass
    except EOFError:
        raise SignlocError("truncated compressed file (the stream ended early)", path=path) from None
    except (gzip.BadGzipFile, zlib.error) as exc:
        raise SignlocError(f"corrupt gzip file: {exc}", path=path) from None
    except OSError as exc:
        raise SignlocError(f"cannot read OSM file: {exc}", path=path) from None


def _opener(path: Path):
    """open / bz2.open / gzip.open by suffix, as osmnx reads them."""
    import gzip

    name = path.name.lower()
    return bz2.open if name.endswith(".bz2") else gzip.open if name.endswith(".gz") else open


def _missing_ref_message(path: Path) -> str:
    """Name the first way that references a node absent from the file (error path only)."""
    from xml.etree.ElementTree import iterparse

    opener = _opener(path)
    nodes: set[str] = set()
    missing: list[tuple[str, str]] = []
    try:
        with opener(path, "rb") as f:
            for _, el in iterparse(f, events=("end",)):
                if el.tag == "node":
                    nodes.add(el.get("id", ""))
                elif el.tag == "way":
                    for nd in el.iter("nd"):
                        if nd.get("ref") not in nodes:
                            missing.append((el.get("id", "?"), nd.get("ref", "?")))
                    el.clear()
    except (ParseError, OSError, EOFError):
        pass
    missing = [(w, r) for w, r in missing if r not in nodes]  # nodes may come after ways
    if not missing:
        return "ways reference OSM nodes that are not in the file (incomplete extract)"
    w, r = missing[0]
    return (f"{len(missing)} node reference(s) of ways point to nodes missing from the file, "
            f"e.g. way {w} references node {r} (incomplete extract: export complete ways)")


@dataclass
class WalkNetwork:
    """The walking network with its degree-2 chains contracted (OSM node ids, UTM metres)."""

    xy: dict[Any, tuple[float, float]]  # every node of the projected OSM graph
    entrances: dict[Any, dict]  # OSM nodes tagged entrance=*: their tags
    kept: list[Any]  # OSM nodes that stay graph nodes (chain ends and turns), in order
    edges: list[tuple[Any, Any, float, dict]]  # (u, v, length along the chain, way attrs)
    components: int  # connected components of the walkable ways


def _undirected_ways(G):
    """The walkable ways as an undirected simple graph with the attributes that split chains."""
    import networkx as nx

    U: nx.Graph = nx.Graph()
    for u, v, d in G.edges(data=True):
        if U.has_edge(u, v):
            continue
        hw = _tag(d.get("highway"))
        U.add_edge(u, v, highway=hw, name=d.get("name"), steps=hw == "steps")
    return U


def _chain_breaks(U, entrances) -> tuple[set, list]:
    """Nodes where chains end: degree != 2, entrances, way-type changes; one node per ring."""
    import networkx as nx

    def key(n, m) -> tuple:
        e = U.edges[n, m]
        return (e["highway"], e["steps"])

    def is_break(n) -> bool:
        if U.degree(n) != 2 or n in entrances:
            return True
        a, b = list(U.neighbors(n))
        return key(n, a) != key(n, b)

    breaks = {n for n in U.nodes if is_break(n)}
    starts = list(breaks)
    for comp in nx.connected_components(U):  # a closed loop without any break point
        if not comp & breaks:
            n0 = min(comp)
            breaks.add(n0)
            starts.append(n0)
    return breaks, starts


def _chains(U, breaks: set, starts: list) -> Iterator[list]:
    """Every chain of the network once, as the list of its nodes from break to break."""
    visited: set[frozenset] = set()
    for s in starts:
        for m in U.neighbors(s):
            if frozenset((s, m)) in visited:
                continue
            chain = [s, m]
            while chain[-1] not in breaks and chain[-1] != s:
                a, b = list(U.neighbors(chain[-1]))
                chain.append(b if a == chain[-2] else a)
            visited.update(frozenset(e) for e in zip(chain, chain[1:], strict=False))
            yield chain


def contract_network(G, turn_tolerance: float) -> WalkNetwork:
    """Contract chains of degree-2 nodes, keeping the turns (Douglas-Peucker, `turn_tolerance`)."""
    import networkx as nx

    xy = {n: (float(d["x"]), float(d["y"])) for n, d in G.nodes(data=True)}
    entrances = {n: d for n, d in G.nodes(data=True) if _tag(d.get("entrance"))}
    U = _undirected_ways(G)
    breaks, starts = _chain_breaks(U, entrances)
    kept: dict[Any, None] = {}
    edges: list[tuple[Any, Any, float, dict]] = []
    for chain in _chains(U, breaks, starts):
        idx = _rdp_keep([xy[n] for n in chain], turn_tolerance)
        attrs = U.edges[chain[0], chain[1]]
        for i, j in zip(idx, idx[1:], strict=False):
            seg = chain[i:j + 1]
            length = float(sum(math.dist(xy[p], xy[q]) for p, q in zip(seg, seg[1:], strict=False)))
            edges.append((chain[i], chain[j], length, attrs))
        kept.update((chain[i], None) for i in idx)
    comps = nx.number_connected_components(U) if U.number_of_nodes() else 0
    return WalkNetwork(xy, entrances, list(kept), edges, comps)


def _add_network(graph: NavGraph, G, net: WalkNetwork) -> list[str]:
    """The contracted network as nodes and path edges; the walkable (non-entrance) node ids."""
    nid = {n: f"osm:node/{n}" for n in net.kept}
    for n in net.kept:
        attrs: dict[str, Any] = {"osm_id": int(n)}
        kind = "intersection"  # terminal or not: set later from the final degree
        if n in net.entrances:
            kind = "portal"
            attrs.update(category="entrance", entrance=_tag(G.nodes[n].get("entrance")))
            if G.nodes[n].get("name"):
                attrs["label"] = str(G.nodes[n]["name"])
        graph.add_node(nid[n], kind, (*net.xy[n], 0.0), **attrs)
    for u, v, length, attrs in net.edges:
        if u == v:
            continue
        extra: dict[str, Any] = {"highway": attrs["highway"]}
        if attrs["steps"]:
            extra["steps"] = True
        if attrs.get("name") and isinstance(attrs["name"], str):
            extra["name"] = attrs["name"]
        a, b = nid[u], nid[v]
        if graph.g.has_edge(a, b) and graph.g.edges[a, b]["length"] <= length:
            continue  # parallel ways between the same nodes: keep the shorter
        graph.add_path(a, b, length, **extra)
    return [nid[n] for n in net.kept if n not in net.entrances]


def _kinds_by_degree(graph: NavGraph, walk_ids: list[str]) -> None:
    """``terminal`` where a walkable node has one path neighbour (entrance links included)."""
    for n in walk_ids:
        nbrs = {v for _, v, d in graph.g.out_edges(n, data=True) if d["kind"] == "path"}
        graph.update_node(n, kind="terminal" if len(nbrs) == 1 else "intersection")


class OsmSource:
    """OpenStreetMap XML (offline, osmnx): walking network, buildings, entrances in UTM."""

    suffixes: tuple[str, ...] = (".osm", ".osm.bz2", ".osm.gz", ".osm.xml")

    def __init__(
        self,
        highways: list[str] | None = None,
        turn_tolerance: float = 1.0,
        buildings: bool = True,
        entrance_radius: float = 25.0,
        inferred_entrance_radius: float = 30.0,
        retain_all: bool = True,
        crs: str | None = None,
    ) -> None:
        if turn_tolerance < 0:
            raise ValueError("turn_tolerance must be >= 0 metres")
        self.highways = None if highways is None else [str(h).lower() for h in highways]
        self.turn_tolerance = float(turn_tolerance)
        self.buildings = bool(buildings)
        self.entrance_radius = float(entrance_radius)
        self.inferred_entrance_radius = float(inferred_entrance_radius)
        self.retain_all = bool(retain_all)
        self.crs = crs

    def sniff(self, path: Path) -> bool:
        """An OSM XML file starts with an ``<osm`` root element."""
        try:
            with _opener(path)(path, "rb") as f:
                head = f.read(2048)
        except (OSError, EOFError):
            return True  # let load() report the problem with the file
        return b"<osm" in head

    # ----- loading ------------------------------------------------------------------
    def load(self, path: Path) -> NavGraph:
        """Read the OSM file into a graph (see the module docstring)."""
        path = Path(path)
        if not path.exists():
            raise SignlocError("file not found", path=path)
        _open_check(path)
        G = self._read_network(path)
        feats = self._read_features(path) if self.buildings else None
        return self._build(path, G, feats)

    def _osmnx(self, path: Path, fn, *args, **kwargs):
        """Call an osmnx reader with our tags, turning parse failures into SignlocError."""
        import osmnx as ox

        saved = (ox.settings.useful_tags_way, ox.settings.useful_tags_node,
                 ox.settings.log_console)
        ox.settings.useful_tags_way = sorted(set(saved[0]) | set(_WAY_TAGS))
        ox.settings.useful_tags_node = sorted(set(saved[1]) | set(_NODE_TAGS))
        try:
            return fn(path, *args, **kwargs)
        except xml.sax.SAXParseException as exc:
            raise SignlocError(f"invalid or truncated OSM XML: {exc.getMessage()}",
                               path=path, line=exc.getLineNumber()) from None
        except ParseError as exc:
            line = exc.position[0] if getattr(exc, "position", None) else None
            raise SignlocError(f"invalid or truncated OSM XML: {exc}", path=path,
                               line=line) from None
        except EOFError:
            raise SignlocError("truncated compressed file", path=path) from None
        except UnicodeDecodeError as exc:
            raise SignlocError(f"not UTF-8 text: {exc.reason}", path=path) from None
        except ox._errors.InsufficientResponseError:
            raise SignlocError("no OSM nodes or ways in the file", path=path) from None
        except (KeyError, ValueError) as exc:  # ways referencing nodes absent from the file
            if isinstance(exc, ValueError) and "missing nodes" not in str(exc):
                raise
            raise SignlocError(_missing_ref_message(path), path=path) from None
        finally:
            (ox.settings.useful_tags_way, ox.settings.useful_tags_node,
             ox.settings.log_console) = saved

    def _read_network(self, path: Path):
        import osmnx as ox

        G = self._osmnx(path, ox.graph_from_xml, simplify=False, retain_all=True,
                        bidirectional=True)
        missing = [n for n, d in G.nodes(data=True) if "x" not in d or "y" not in d]
        if missing:
            ways = sorted({d.get("osmid") for u, v, d in G.edges(missing, data=True)} |
                          {d.get("osmid") for u, v, d in G.in_edges(missing, data=True)},
                          key=str)
            raise SignlocError(
                f"{len(missing)} OSM node(s) referenced by ways are missing from the file "
                f"(e.g. node {missing[0]} in way {ways[0] if ways else '?'}); "
                "export complete ways", path=path)
        # keep the walkable ways only
        drop = []
        reasons: dict[str, set] = {}
        for u, v, k, d in G.edges(keys=True, data=True):
            why = drop_reason(d, self.highways)
            if why is not None:
                drop.append((u, v, k))
                reasons.setdefault(why, set()).add(d.get("osmid"))
            elif u == v:
                drop.append((u, v, k))
        G.remove_edges_from(drop)
        G.graph["signloc_dropped_ways"] = {k: len(v) for k, v in sorted(reasons.items())}
        entrances = {n for n, d in G.nodes(data=True) if _tag(d.get("entrance"))}
        G.remove_nodes_from([n for n in list(G.nodes) if G.degree(n) == 0 and n not in entrances])
        return G

    def _read_features(self, path: Path):
        import osmnx as ox

        try:
            return self._osmnx(path, ox.features_from_xml,
                               tags={"building": True, "entrance": True})
        except SignlocError as exc:
            if "no OSM nodes" in exc.problem:
                return None
            raise
        except ValueError as exc:  # e.g. nothing matched the tags
            log.info("%s: no building/entrance features (%s)", path, exc)
            return None

    # ----- graph construction: project → walking network → world → buildings → kinds -----
    def _build(self, path: Path, G, feats) -> NavGraph:
        dropped_ways = dict(G.graph.get("signloc_dropped_ways", {}))
        G, feats, crs_name = self._project(path, G, feats)
        graph = NavGraph(meta={"crs": crs_name, "source": path.name, "source_format": "osm"})
        net = contract_network(G, self.turn_tolerance)
        walk_ids = _add_network(graph, G, net)
        graph.add_node("osm:world", "world", (*self._centre(net.xy, feats), 0.0), label=None)
        for n in walk_ids:
            graph.add_contains("osm:world", n)
        stats = {"buildings": 0, "entrances": 0, "inferred_entrances": 0}
        if feats is not None and len(feats) and "building" in feats.columns:
            stats = self._add_buildings(graph, feats, walk_ids)
        _kinds_by_degree(graph, walk_ids)
        graph.meta["osm"] = {
            "walkable_ways_rule": "docs/mapping.md#walkable-ways", **stats,
            "components": net.components, "dropped_ways": dropped_ways,
            "nodes": dict(graph.counts()["nodes"]),
        }
        if not self.retain_all and net.components:
            self._largest_component(graph)
        return graph

    def _project(self, path: Path, G, feats):
        """The network and features in UTM (or `crs`), and the CRS's name."""
        import osmnx as ox
        import pyproj

        if G.number_of_edges() > 0:
            G = ox.project_graph(G, to_crs=self.crs)
            crs = pyproj.CRS(G.graph["crs"])
        elif feats is not None and len(feats):
            crs = pyproj.CRS(self.crs) if self.crs else feats.estimate_utm_crs()
        else:
            raise SignlocError("no walkable ways and no buildings in the file", path=path)
        if feats is not None and len(feats):
            feats = feats.to_crs(crs)
        epsg = crs.to_epsg()
        return G, feats, f"EPSG:{epsg}" if epsg else crs.to_string()

    def _add_buildings(self, graph: NavGraph, feats, walk_ids: list[str]) -> dict[str, int]:
        """Building nodes, entrance portals and (where none is mapped) inferred entrances."""
        import numpy as np
        import shapely
        from shapely.strtree import STRtree

        bids, polys, n_buildings = self._add_footprints(graph, feats)
        tree = STRtree(polys) if polys else None
        walk_pts = np.array([graph.node(n)["pos"][:2] for n in walk_ids]).reshape(-1, 2)
        walk_tree = STRtree(np.asarray(shapely.points(walk_pts))) if len(walk_pts) else None
        ent = feats[feats["entrance"].notna()] if "entrance" in feats.columns else feats.iloc[:0]
        has_entrance: set[str] = set()
        n_entrances = 0
        for (etype, oid), row in ent.iterrows():
            if etype != "node" or row.geometry is None or row.geometry.geom_type != "Point":
                continue
            self._add_entrance(graph, oid, row, walk_tree, walk_ids)
            if tree is not None:
                bid = self._attach_entrance(graph, f"osm:node/{oid}", row.geometry, tree, bids)
                if bid is not None:
                    has_entrance.add(bid)
            n_entrances += 1
        n_inferred = 0
        if walk_tree is not None:
            n_inferred = self._infer_entrances(graph, bids, polys, has_entrance, walk_tree, walk_ids)
        return {"buildings": n_buildings, "entrances": n_entrances,
                "inferred_entrances": n_inferred}

    def _add_footprints(self, graph: NavGraph, feats) -> tuple[list[str], list, int]:
        """A ``building`` node per footprint (polygon) or point: the polygons' ids and shapes,
        and how many building nodes were added."""
        import shapely

        bmask = feats["building"].notna() & (feats["building"].astype(str).str.lower() != "no")
        bids: list[str] = []
        polys = []
        n = 0
        for (etype, oid), row in feats[bmask].iterrows():
            geom = row.geometry
            if geom is None or geom.is_empty:
                continue
            bid = f"osm:{etype}/{oid}"
            label, aliases = self._names(row)
            attrs = {"osm_id": int(oid), "osm_type": etype, "label": label,
                     "aliases": aliases or None, "building_type": _tag(row.get("building"))}
            if geom.geom_type in ("Polygon", "MultiPolygon"):
                geom = shapely.make_valid(geom) if not geom.is_valid else geom
                attrs["polygon"] = geom.wkt
                attrs["area"] = round(float(geom.area), 2)
                p = geom.representative_point()
                polys.append(geom)
                bids.append(bid)
            else:
                p = geom.centroid
            graph.add_node(bid, "building", (p.x, p.y, 0.0), **attrs)
            graph.add_contains("osm:world", bid)
            n += 1
        return bids, polys, n

    def _add_entrance(self, graph: NavGraph, oid, row, walk_tree, walk_ids: list[str]) -> None:
        """An entrance beside the network: a portal with a path to the nearest walkable node."""
        pid = f"osm:node/{oid}"
        if pid in graph:
            return  # a node of a footway: already on the network
        pt = row.geometry
        label, _ = self._names(row)
        graph.add_node(pid, "portal", (pt.x, pt.y, 0.0), osm_id=int(oid),
                       category="entrance", entrance=_tag(row.get("entrance")), label=label)
        if walk_tree is not None:
            j = walk_tree.query_nearest(pt, max_distance=self.entrance_radius)
            if len(j):
                graph.add_path(pid, walk_ids[int(j[0])], link="entrance")

    @staticmethod
    def _attach_entrance(graph: NavGraph, pid: str, pt, tree, bids: list[str]) -> str | None:
        """Access edges between an entrance and the building whose outline it lies on."""
        j = tree.query_nearest(pt, max_distance=1.0)
        if not len(j):
            return None
        bid = bids[int(j[0])]
        graph.add_edge(bid, pid, "access")
        graph.add_edge(pid, bid, "access")
        bname = graph.node(bid).get("label")
        if bname and not graph.node(pid).get("label"):
            graph.update_node(pid, building=bname)
        return bid

    def _infer_entrances(self, graph: NavGraph, bids, polys, has_entrance: set[str], walk_tree,
                         walk_ids: list[str]) -> int:
        """Buildings without a mapped entrance: access to the nearest walkable node."""
        n = 0
        for bid, poly in zip(bids, polys, strict=True):
            if bid in has_entrance:
                continue
            j = walk_tree.query_nearest(poly, max_distance=self.inferred_entrance_radius)
            if len(j):
                w = walk_ids[int(j[0])]
                graph.add_edge(bid, w, "access", inferred=True)
                graph.add_edge(w, bid, "access", inferred=True)
                n += 1
        return n

    @staticmethod
    def _names(row) -> tuple[str | None, list[str]]:
        names: list[str] = []
        for k in _NAME_KEYS:
            v = row.get(k) if hasattr(row, "get") else None
            if v is None or (isinstance(v, float) and math.isnan(v)):
                continue
            for part in str(v).split(";"):
                part = part.strip()
                if part and part not in names:
                    names.append(part)
        return (names[0] if names else None), names[1:]

    @staticmethod
    def _centre(xy: dict, feats) -> tuple[float, float]:
        if xy:
            xs = [p[0] for p in xy.values()]
            ys = [p[1] for p in xy.values()]
            return (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
        b = feats.total_bounds
        return (b[0] + b[2]) / 2, (b[1] + b[3]) / 2

    @staticmethod
    def _largest_component(graph: NavGraph) -> None:
        import networkx as nx

        walk = graph.walkable_subgraph().to_undirected(as_view=True)
        comps = sorted(nx.connected_components(walk), key=len, reverse=True)
        drop = [n for comp in comps[1:] for n in comp
                if graph.node(n)["kind"] in ("intersection", "terminal")]
        graph.remove_nodes(drop)


class OsmParams(PluginParams):
    highways: list[str] | None = Field(
        None, description="highway=* values that are walkable (default: the rule of docs/mapping.md)")
    turn_tolerance: float = Field(1.0, ge=0, description="metres a contracted way may deviate "
                                  "from its kept vertices (Douglas-Peucker)")
    buildings: bool = Field(True, description="read building footprints and entrances")
    entrance_radius: float = Field(25.0, ge=0, description="metres from a mapped entrance to the "
                                   "walking network it is linked to")
    inferred_entrance_radius: float = Field(30.0, ge=0, description="metres to the nearest walkable "
                                            "node for a building without a mapped entrance")
    retain_all: bool = Field(True, description="keep every connected component (false: the largest)")
    crs: str | None = Field(None, description="projected CRS of the graph (default: the UTM zone)")


@hookimpl
def register_map_sources(register):
    register("osm", OsmSource, params=OsmParams)
