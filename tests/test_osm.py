"""The OpenStreetMap map source on real OSM extracts (../shared/data/osm)."""

from __future__ import annotations

import bz2
import math
import subprocess
import sys

import pytest
from mapping_helpers import MONACO, NU_OSM, OAKLAND, PLANET, nu_graph
from shapely import wkt

from signloc.errors import SignlocError
from signloc.graph.load import load_graph, save_graph
from signloc.registry import get_registry

pytestmark = pytest.mark.skipif(not NU_OSM.exists(), reason="shared OSM data not present")


def test_walkable_rule():
    from signloc_plugins.maps.osm import is_walkable_way

    assert is_walkable_way({"highway": "footway"})
    assert is_walkable_way({"highway": "steps"})
    assert is_walkable_way({"highway": "residential"})
    assert is_walkable_way({"highway": "service", "access": "private", "foot": "yes"})
    assert not is_walkable_way({"highway": "service", "access": "private"})
    assert not is_walkable_way({"highway": "motorway"})
    assert not is_walkable_way({"highway": "motorway", "foot": "yes"})
    assert not is_walkable_way({"highway": "footway", "foot": "no"})
    assert not is_walkable_way({"highway": "cycleway"})
    assert is_walkable_way({"highway": "cycleway", "foot": "designated"})
    assert not is_walkable_way({"highway": "trunk"})
    assert is_walkable_way({"highway": "trunk", "foot": "yes"})
    assert not is_walkable_way({"building": "yes"})
    assert not is_walkable_way({"highway": "construction"})
    assert is_walkable_way({"highway": ["footway", "steps"]})  # merged ways give lists


def test_registered_and_picked_by_suffix():
    reg = get_registry()
    assert "osm" in reg.names("map_source")
    assert {".osm", ".osm.bz2", ".osm.gz", ".osm.xml"} <= set(reg.info("map_source", "osm").factory.suffixes)


@pytest.mark.slow
def test_campus_walking_graph_and_buildings():
    g = nu_graph()
    assert g.meta["crs"] == "EPSG:32616"  # UTM 16N: Evanston, IL
    c = g.counts()
    # 475 building features in the file, two of them tagged building=no
    assert c["nodes"]["building"] == 473
    assert c["nodes"]["world"] == 1
    assert c["nodes"]["portal"] == 46  # entrance=* nodes
    assert c["nodes"]["intersection"] > 1500 and c["nodes"]["terminal"] > 100
    labelled = [n for n in g.nodes("building") if g.node(n).get("label")]
    assert len(labelled) >= 170
    labels = {g.node(n)["label"] for n in labelled}
    assert "Northwestern University Technological Institute" in labels
    assert "Fisk Hall" in labels
    dropped = g.meta["osm"]["dropped_ways"]  # reported for the build summary
    assert dropped["highway=cycleway without foot access"] >= 1
    assert dropped["not a highway (building, barrier, landuse, ...)"] >= 475
    for n in g.nodes():
        x, y, z = g.node(n)["pos"]
        assert 440_000 < x < 447_000 and 4_652_000 < y < 4_660_000 and z == 0.0
        assert isinstance(n, str) and n.startswith("osm:")


@pytest.mark.slow


def test_paths_bidirectional_walkable_and_kinds_by_degree():
    g = nu_graph()
    from signloc_plugins.maps.osm import NEVER_WALKABLE

    path_edges = [(u, v, d) for u, v, d in g.g.edges(data=True) if d["kind"] == "path"]
    assert len(path_edges) > 5000
    for u, v, d in path_edges:
        assert g.g.has_edge(v, u) and g.g.edges[v, u]["kind"] == "path"
        if d.get("link") == "entrance":  # an entrance beside the network, joined to it
            assert g.node(u)["kind"] == "portal" or g.node(v)["kind"] == "portal"
            continue
        assert d["highway"] not in NEVER_WALKABLE and d["highway"] != "trunk"
        chord = math.dist(g.node(u)["pos"], g.node(v)["pos"])
        assert d["length"] >= chord - 1e-6  # a path is never shorter than its chord
    for n in g.nodes(("intersection", "terminal")):
        nbrs = {v for _, v, d in g.g.out_edges(n, data=True) if d["kind"] == "path"}
        assert (len(nbrs) == 1) == (g.node(n)["kind"] == "terminal"), n
    steps = [d for _, _, d in path_edges if d.get("steps")]
    assert len(steps) >= 40
    assert all(d["highway"] == "steps" for d in steps)
    assert all(not d.get("steps") for _, _, d in path_edges if d.get("highway") != "steps")


def test_buildings_entrances_and_routing():
    g = nu_graph()
    tech = next(n for n in g.nodes("building")
                if g.node(n).get("label") == "Northwestern University Technological Institute")
    poly = wkt.loads(g.node(tech)["polygon"])
    assert poly.is_valid and poly.area > 10_000  # the big Tech building, m²
    # entrance portals: access edges both ways to the building they lie on
    with_building = 0
    for p in g.nodes("portal"):
        assert g.node(p)["category"] == "entrance"
        bs = [v for v in g.g.successors(p) if g.node(v)["kind"] == "building"]
        if bs:
            with_building += 1
            assert g.g.has_edge(bs[0], p) and g.g.edges[bs[0], p]["kind"] == "access"
            assert wkt.loads(g.node(bs[0])["polygon"]).exterior.distance(
                __import__("shapely").Point(g.node(p)["pos"][:2])) < 1.0
    assert with_building >= 40
    # every building near a path can be routed to (mapped or inferred entrance)
    router = g.router()
    arr = g.arrays()
    fisk = next(n for n in g.nodes("building") if g.node(n).get("label") == "Fisk Hall")
    route = router.route_to_places([fisk])
    start = arr.index[g.access_nodes(tech)[0]]
    assert math.isfinite(route.dist[start]) and 50 < route.dist[start] < 3000
    # hierarchy: the world contains the buildings
    assert g.g.has_edge("osm:world", fisk) and g.g.edges["osm:world", fisk]["kind"] == "contains"


def test_json_round_trip(tmp_path):
    g = nu_graph()
    out = tmp_path / "nu.json.gz"
    save_graph(g, out)
    h = load_graph(out)
    assert set(h.g.nodes) == set(g.g.nodes)
    assert h.g.number_of_edges() == g.g.number_of_edges()
    assert h.meta["crs"] == "EPSG:32616"


@pytest.mark.slow
def test_monaco_downtown():
    g = load_graph(MONACO)
    assert g.meta["crs"] == "EPSG:32632"
    c = g.counts()
    assert c["nodes"]["building"] == 970  # 966 polygons + 4 points
    assert c["nodes"]["intersection"] + c["nodes"]["terminal"] > 2000
    assert sum(1 for *_, d in g.g.edges(data=True) if d.get("steps")) > 100  # Monaco's stairs
    big = max(g.nodes("building"), key=lambda n: g.node(n).get("area", 0))
    assert g.node(big)["area"] > 1000


@pytest.mark.parametrize("path,crs", [(OAKLAND, "EPSG:32610"), (PLANET, "EPSG:32632")])
def test_osmnx_fixtures(path, crs):
    g = load_graph(path)
    assert g.meta["crs"] == crs
    c = g.counts()
    assert c["nodes"]["building"] >= 23
    assert c["summary"]["walkable_edges"] > 0


# ----- bad input ------------------------------------------------------------------------------
def test_truncated_xml(tmp_path):
    bad = tmp_path / "cut.osm"
    bad.write_bytes(NU_OSM.read_bytes()[:1_500_000])
    with pytest.raises(SignlocError) as e:
        load_graph(bad)
    assert str(bad) in str(e.value) and "truncated" in e.value.problem
    assert e.value.line and e.value.line > 1000


def test_gzip_extract(tmp_path):
    import gzip

    gz = tmp_path / "oakland.osm.gz"
    gz.write_bytes(gzip.compress(bz2.decompress(OAKLAND.read_bytes())))
    a, b = load_graph(gz), load_graph(OAKLAND)
    assert set(a.g.nodes) == set(b.g.nodes) and a.meta["crs"] == b.meta["crs"]
    cut = tmp_path / "cut.osm.gz"
    cut.write_bytes(gz.read_bytes()[:5000])
    with pytest.raises(SignlocError, match="truncated"):
        load_graph(cut)


def test_truncated_bz2(tmp_path):
    bad = tmp_path / "cut.osm.bz2"
    bad.write_bytes(MONACO.read_bytes()[:50_000])
    with pytest.raises(SignlocError, match="truncated") as e:
        load_graph(bad)
    assert e.value.path == str(bad)


def test_way_with_missing_node(tmp_path):
    bad = tmp_path / "missing.osm"
    bad.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n'
        ' <node id="1" lat="48.1" lon="10.0"/>\n <node id="2" lat="48.1005" lon="10.0"/>\n'
        ' <way id="77"><nd ref="1"/><nd ref="2"/><nd ref="3"/><tag k="highway" v="footway"/></way>\n'
        "</osm>\n")
    with pytest.raises(SignlocError, match="way 77 references node 3") as e:
        load_graph(bad)
    assert e.value.path == str(bad)


def test_compressed_missing_node_and_garbage(tmp_path):
    bad = tmp_path / "garbage.osm.bz2"
    bad.write_bytes(bz2.compress(b"this is not xml at all"))
    with pytest.raises(SignlocError) as e:
        load_graph(bad)
    assert e.value.path == str(bad)
    empty = tmp_path / "empty.osm"
    empty.write_text('<?xml version="1.0"?>\n<osm version="0.6">\n</osm>\n')
    with pytest.raises(SignlocError, match="no OSM nodes|no walkable"):
        load_graph(empty)


@pytest.mark.slow
def test_cli_reports_bad_osm_file(tmp_path):
    bad = tmp_path / "cut.osm"
    bad.write_bytes(NU_OSM.read_bytes()[:300_000])
    r = subprocess.run([sys.executable, "-m", "signloc", "graph", "info", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert str(bad) in r.stderr and "Traceback" not in r.stderr


def test_largest_component_only_and_parameters():
    import networkx as nx

    src = get_registry().create("map_source", "osm", {"retain_all": False, "turn_tolerance": 3.0})
    g = src.load(OAKLAND)
    walk = g.walkable_subgraph().to_undirected(as_view=True)
    assert nx.number_connected_components(walk) == 1
    full = load_graph(OAKLAND)
    assert g.meta["osm"]["components"] == 3
    assert sum(1 for _ in g.nodes(("intersection", "terminal"))) < sum(
        1 for _ in full.nodes(("intersection", "terminal")))
    with pytest.raises(SignlocError, match="turn_tolerance"):
        get_registry().create("map_source", "osm", {"turn_tolerance": -1})
    with pytest.raises(SignlocError, match="accepts"):
        get_registry().create("map_source", "osm", {"bogus": 1})


def test_turn_vertices_kept_by_distance_to_the_chord_segment():
    """Douglas-Peucker (shapely) measures to the chord *segment*: a hairpin that runs past
    the chord's end keeps its turning vertex (a distance to the infinite line would not)."""
    from signloc_plugins.maps.osm import _rdp_keep

    hairpin = [(0.0, 0.0), (10.0, 0.0), (5.0, 0.1)]  # out 10 m, back 5 m, 0.1 m off the line
    assert _rdp_keep(hairpin, 1.0) == [0, 1, 2]
    straight = [(0.0, 0.0), (5.0, 0.3), (10.0, 0.0)]
    assert _rdp_keep(straight, 1.0) == [0, 2]
    assert _rdp_keep(straight, 0.1) == [0, 1, 2]
    ring = [(0.0, 0.0), (0.2, 0.1), (0.0, 0.2), (0.0, 0.0)]  # a loop within the tolerance
    assert _rdp_keep(ring, 1.0) == [0, 3]
    assert _rdp_keep([(0.0, 0.0), (1.0, 1.0)], 1.0) == [0, 1]
