"""Stitching floors and OSM into one graph; routing across floors and outdoors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mapping_helpers import NU_OSM, make_floor, nu_graph
from shapely import wkt

from signloc.graph.load import load_graph, save_graph
from signloc.mapping.registration import Similarity, register_polygons
from signloc.mapping.stitch import FloorPiece, stitch

pytestmark = pytest.mark.skipif(not NU_OSM.exists(), reason="shared OSM data not present")

NAME = "Norris University Center"  # a named NU building with a mapped OSM entrance


def _building(name: str):
    osm = nu_graph()
    bid = next(n for n in osm.nodes("building") if osm.node(n).get("label") == name)
    return osm, bid, wkt.loads(osm.node(bid)["polygon"])


def _local(poly, theta=0.7):
    """The footprint as a floor plan would give it: own origin, rotated frame."""
    c = poly.centroid
    return Similarity(theta, 1.0, 0, 0).compose(Similarity(0, 1, -c.x, -c.y)).apply_geom(poly)


def _walk(graph, route, start, target, limit=2000):
    arr = graph.arrays()
    i = arr.index[start]
    out = [start]
    while arr.ids[i] != target and len(out) < limit:
        i = int(route.next_hop[i])
        assert i >= 0, f"no next hop from {out[-1]}"
        out.append(arr.ids[i])
    return out


@pytest.fixture(scope="module")
def stitched():
    osm, bid, Q = _building(NAME)
    P = _local(Q)
    pieces = []
    for level in (0, 1, 2):
        fg = make_floor(P, entrance=level == 0, name=f"L{level}",
                        lift=level != 2)  # no lift on the top floor
        r = register_polygons(wkt.loads(fg.node(0)["polygon"]), Q, prior_rotation=None)
        assert r.iou > 0.95
        pieces.append(FloorPiece(fg, NAME, f"L{level}", level, 4.0 * level, r.transform))
    graph, report = stitch(pieces, osm, {NAME: bid})
    return osm, bid, graph, report


@pytest.mark.slow
def test_ids_namespaced_and_sources_kept(stitched):
    osm, bid, graph, report = stitched
    assert set(osm.g.nodes) <= set(graph.g.nodes)  # OSM ids kept as they were
    floor_ids = [n for n in graph.g.nodes if not str(n).startswith("osm:")]
    assert floor_ids and all(str(n).startswith(f"{NAME}/L") for n in floor_ids)
    assert len(floor_ids) == sum(sum(f["nodes"].values()) for f in report.floors.values())
    # every floor node is in the world frame, inside (or on) the footprint, at its height
    Q = wkt.loads(osm.node(bid)["polygon"]).buffer(0.5)
    from shapely import Point

    for n in floor_ids:
        d = graph.node(n)
        level = int(d["floor"].rsplit("L", 1)[1])
        assert d["pos"][2] == pytest.approx(4.0 * level)
        if d["kind"] in ("intersection", "terminal", "portal"):
            assert Q.contains(Point(d["pos"][:2])), n
    assert not any(str(n).startswith(NAME) for n in osm.g.nodes)  # the input is not mutated


def test_hierarchy(stitched):
    _, bid, graph, _ = stitched
    floors = [n for n in graph.nodes("floor")]
    assert len(floors) == 3
    for f in floors:
        assert graph.g.edges[bid, f]["kind"] == "contains"
        places = [v for v in graph.g.successors(f) if graph.node(v)["kind"] == "place"]
        assert len(places) >= 3
    assert graph.g.edges["osm:world", bid]["kind"] == "contains"
    # the building keeps its OSM name and gets entrances of its floor plan as access nodes
    assert graph.node(bid)["label"] == NAME
    acc = graph.access_nodes(bid)
    assert any(str(a).startswith(f"{NAME}/L0:") for a in acc)


def test_vertical_connectors(stitched):
    _, _, graph, report = stitched
    cats = sorted((r["category"], r["from"].split(":")[0], r["to"].split(":")[0])
                  for r in report.vertical)
    assert cats == [("lift", f"{NAME}/L0", f"{NAME}/L1"),
                    ("stairs", f"{NAME}/L0", f"{NAME}/L1"),
                    ("stairs", f"{NAME}/L1", f"{NAME}/L2")]
    for r in report.vertical:
        e = graph.g.edges[r["from"], r["to"]]
        assert e["kind"] == "path" and e["length"] == pytest.approx(4.0)
        assert graph.is_vertical_edge(r["from"], r["to"])
    # the lift of L1 has no counterpart on L2: reported
    assert any("lift" in w and "L2" in w for w in report.warnings)


def test_entrances_join_the_osm_network(stitched):
    osm, bid, graph, report = stitched
    (ent,) = report.entrances
    assert ent["floor"] == f"{NAME}/L0" and ent["found_by"] == "entrance portals"
    assert ent["links"]
    for link in ent["links"]:
        assert str(link["osm_node"]).startswith("osm:")
        assert link["distance_m"] <= 30.0
        assert graph.g.edges[link["floor_node"], link["osm_node"]]["kind"] == "path"
    # the inferred OSM access of the building is replaced by the real doors
    assert not any(d.get("inferred") for _, _, d in graph.g.out_edges(bid, data=True))


def test_routing_from_outdoors_to_an_upper_floor_room(stitched):
    osm, bid, graph, _ = stitched
    room = next(n for n in graph.nodes("place") if graph.node(n).get("label") == "Room 102"
                and graph.node(n)["floor"].endswith("L2"))
    route = graph.router().route_to_places([room])
    # a footway node far across campus
    far = max(osm.nodes("intersection"),
              key=lambda n: math.dist(osm.node(n)["pos"], graph.node(bid)["pos"]))
    arr = graph.arrays()
    assert math.isfinite(route.dist[arr.index[far]])
    path = _walk(graph, route, far, graph.access_nodes(room)[0])
    floors = [graph.node(n).get("floor") for n in path]
    assert floors[0] is None  # starts outdoors
    seen = [f for i, f in enumerate(floors) if f and (i == 0 or floors[i - 1] != f)]
    assert seen == [f"{NAME}/L0", f"{NAME}/L1", f"{NAME}/L2"]  # up floor by floor
    dz = np.diff([graph.node(n)["pos"][2] for n in path])
    assert (dz >= -1e-9).all() and dz.max() == pytest.approx(4.0)


@pytest.mark.slow
def test_round_trip_and_plain_localizer_arrays(stitched, tmp_path):
    _, _, graph, _ = stitched
    out = tmp_path / "venue.json"
    save_graph(graph, out)
    h = load_graph(out)
    assert set(h.g.nodes) == set(graph.g.nodes)
    arr = h.arrays()
    assert arr.traversable.sum() == sum(1 for _ in h.nodes(("intersection", "terminal")))
    assert (arr.walk_dz != 0).sum() >= 6  # the three vertical links, both ways


@pytest.mark.slow
def test_floor_without_entrance_uses_exterior_terminals_and_no_osm():
    _, _, Q = _building("Fisk Hall")
    P = _local(Q, theta=-0.4)
    fg = make_floor(P, entrance=False, lift=False)
    r = register_polygons(P, Q, prior_rotation=None)
    # without OSM: own building and world nodes
    graph, report = stitch([FloorPiece(fg, "Fisk", "L0", 0, 0.0, r.transform)])
    assert "building:Fisk" in graph and graph.node("building:Fisk")["kind"] == "building"
    assert next(graph.nodes("world")) == "world"
    # with OSM: joined at the terminal on the exterior
    osm, bid, _ = _building("Fisk Hall")
    graph, report = stitch([FloorPiece(fg, "Fisk", "L0", 0, 0.0, r.transform)], osm,
                           {"Fisk": bid})
    (ent,) = report.entrances
    assert ent["found_by"] == "terminals on the exterior" and ent["links"]
    fisk_room = next(n for n in graph.nodes("place") if graph.node(n).get("label") == "Room 101")
    route = graph.router().route_to_places([fisk_room])
    tech = next(n for n in osm.nodes("building") if osm.node(n).get("label")
                == "Northwestern University Technological Institute")
    start = graph.arrays().index[graph.access_nodes(tech)[0]]
    assert math.isfinite(route.dist[start])


def test_unmatched_connectors_when_floors_do_not_line_up():
    osm, bid, Q = _building(NAME)
    P = _local(Q)
    r = register_polygons(P, Q, prior_rotation=None)
    a = FloorPiece(make_floor(P, name="L0"), NAME, "L0", 0, 0.0, r.transform)
    # the upper floor shifted by 30 m: no stairs within 8 m of each other
    shifted = Similarity(0, 1, 30.0, 0).compose(r.transform)
    b = FloorPiece(make_floor(P, name="L1"), NAME, "L1", 1, 4.0, shifted)
    graph, report = stitch([a, b], osm, {NAME: bid})
    assert report.vertical == []
    assert any("not connected" in w for w in report.warnings)


def test_labels_of_the_stitched_graph(stitched):
    from signloc.labels import LabelIndex

    _, bid, graph, _ = stitched
    idx = LabelIndex.from_graph(graph)
    hit = idx.match(NAME, k=1)[0]
    assert hit.node == bid
    stairs = idx.match("Stairs A", k=5)
    assert {graph.node(m.node)["floor"] for m in stairs} >= {f"{NAME}/L0", f"{NAME}/L1"}


def _floor_subgraph(campus, floor: str, T: Similarity):
    """One floor of the reference campus graph, moved into a local frame by T (z = 0)."""
    from signloc.graph import NavGraph

    keep = [n for n, d in campus.g.nodes(data=True) if d.get("floor") == floor]
    g = NavGraph(meta={})
    for n in keep:
        d = dict(campus.node(n))
        x, y = T.apply(np.array([d.pop("pos")[:2]]))[0]
        if d.get("polygon"):
            geom = wkt.loads(d["polygon"])
            d["polygon"] = None if geom.is_empty else T.apply_geom(geom).wkt
        kind = d.pop("kind")
        g.add_node(n, kind, (x, y, 0.0), **{k: v for k, v in d.items() if k not in ("floor", "building")})
    for u, v, d in campus.g.edges(data=True):
        if u in g.g and v in g.g:
            g.add_edge(u, v, d["kind"], **{k: x for k, x in d.items() if k not in ("kind", "length", "dir8")})
    return g


@pytest.mark.slow
def test_reference_campus_floors_restitched(campus):
    """COM3's two floors, scrambled into local frames, registered back onto their own
    exteriors and stitched: the stairs matched are the reference graph's own vertical links."""
    rng = np.random.default_rng(4)
    pieces, truth = [], {}
    for floor, level, z in (("COM3_L1", 1, 3.0), ("COM3_B1", 0, 0.0)):
        fnode = next(n for n in campus.nodes("floor") if campus.node(n)["label"] == floor)
        exterior = wkt.loads(campus.node(fnode)["polygon"])
        T = Similarity(float(rng.uniform(-math.pi, math.pi)), 1.0, *rng.uniform(-500, 500, 2))
        local = _floor_subgraph(campus, floor, T)
        r = register_polygons(wkt.loads(local.node(fnode)["polygon"]), exterior,
                              prior_rotation=None, allow_scale=False)
        assert r.iou > 0.98
        pieces.append(FloorPiece(local, "COM 3", floor.split("_")[1], level, z, r.transform))
        truth.update({f"COM 3/{floor.split('_')[1]}:{n}": campus.node(n)["pos"]
                      for n in local.g.nodes})
    graph, report = stitch(pieces, None, connector_radius=5.0)
    # every node back where the reference has it (registration recovers the frame)
    err = [math.dist(graph.node(n)["pos"][:2], p[:2]) for n, p in truth.items()]
    assert max(err) < 1.0
    links = {frozenset((graph.node(r["from"])["source_id"], graph.node(r["to"])["source_id"]))
             for r in report.vertical}
    ref = {frozenset((u, v)) for u, v, d in campus.g.edges(data=True) if d["kind"] == "path"
           and campus.node(u).get("floor") in ("COM3_L1", "COM3_B1")
           and campus.node(v).get("floor") in ("COM3_L1", "COM3_B1")
           and campus.node(u)["floor"] != campus.node(v)["floor"]}
    assert links == ref == {frozenset((42, 317)), frozenset((58, 353))}
    # and the two floors route into each other through them
    room_b1 = next(n for n in graph.nodes("place") if graph.node(n)["floor"] == "COM 3/B1"
                   and graph.node(n).get("label") and not graph.is_vertical_place(n)
                   and graph.access_nodes(n))
    route = graph.router().route_to_places([room_b1])
    l1 = [graph.arrays().index[n] for n in graph.nodes("intersection")
          if graph.node(n)["floor"] == "COM 3/L1"]
    assert np.isfinite(route.dist[l1]).mean() > 0.9


@pytest.mark.slow
def test_connected_buildings_joined_by_an_explicit_link(campus):
    """COM2 and COM3 (separate floor plans, one level) are joined as in the reference."""
    rng = np.random.default_rng(8)
    pieces = []
    for floor, building in (("COM3_L1", "COM 3"), ("COM2_L1", "COM 2")):
        fnode = next(n for n in campus.nodes("floor") if campus.node(n)["label"] == floor)
        T = Similarity(float(rng.uniform(-math.pi, math.pi)), 1.0, *rng.uniform(-500, 500, 2))
        local = _floor_subgraph(campus, floor, T)
        r = register_polygons(wkt.loads(local.node(fnode)["polygon"]),
                              wkt.loads(campus.node(fnode)["polygon"]), prior_rotation=None,
                              allow_scale=False)
        pieces.append(FloorPiece(local, building, "L1", 1, 3.0, r.transform))
    graph, report = stitch(pieces, None, links=[("COM 3/L1", "COM 2/L1", 20.0)])
    (link,) = report.links
    ends = {graph.node(link["from"])["source_id"], graph.node(link["to"])["source_id"]}
    assert 105 in ends  # the reference's bridge leaves COM3 at node 105
    assert link["distance_m"] <= 15.0
    e = graph.g.edges[link["from"], link["to"]]
    assert e["kind"] == "path" and e["link"] == "bridge"
    lift = next(n for n in graph.nodes("place") if graph.node(n).get("label") == "Lift"
                and graph.node(n)["floor"] == "COM 2/L1")
    route = graph.router().route_to_places([lift])
    com3 = [graph.arrays().index[n] for n in graph.nodes("intersection")
            if graph.node(n)["floor"] == "COM 3/L1"]
    assert np.isfinite(route.dist[com3]).mean() > 0.9
    # without the link the buildings are apart
    apart, _ = stitch(pieces, None)
    route = apart.router().route_to_places([lift])
    assert not np.isfinite(route.dist[[apart.arrays().index[graph.arrays().ids[i]] for i in com3]]).any()


def test_prefixed_ids_not_prefixed_twice_and_bad_polygons_logged(caplog):
    """A floor source that names its nodes "<building>/<floor>:<id>" itself keeps those ids
    (never "B/F:B/F:id"); a polygon that cannot be read is dropped with a warning, not silently."""
    osm, bid, Q = _building(NAME)
    fg = make_floor(_local(Q), name="L0")
    r = register_polygons(wkt.loads(fg.node(0)["polygon"]), Q, prior_rotation=None)
    fg.relabel({n: f"{NAME}/L0:n{n}" for n in fg.g.nodes})
    place = next(n for n in fg.nodes("place"))
    fg.update_node(place, polygon="POLYGON ((0 0, 1")
    with caplog.at_level("WARNING", logger="signloc.mapping.stitch"):
        graph, _ = stitch([FloorPiece(fg, NAME, "L0", 0, 0.0, r.transform)], osm, {NAME: bid})
    floor_ids = [str(n) for n in graph.g.nodes if not str(n).startswith("osm:")]
    assert f"{NAME}/L0:n0" in floor_ids
    assert not any(n.count(f"{NAME}/L0:") > 1 for n in floor_ids)
    assert "polygon" not in graph.node(f"{place}")
    assert any("polygon dropped" in m and str(place) in m for m in caplog.messages)
