"""Graph model and file formats: round trips, GeoJSON for QGIS, bad input."""

from __future__ import annotations

import gzip
import json

import pytest

from signloc.cli import main
from signloc.errors import SignlocError
from signloc.graph import NavGraph
from signloc.graph.io_geojson import to_geojson
from signloc.graph.load import load_graph, save_graph


def _same(a: NavGraph, b: NavGraph) -> None:
    assert a.meta == b.meta
    assert list(a.g.nodes) == list(b.g.nodes)
    for n in a.g.nodes:
        assert a.node(n) == b.node(n), n
    assert set(a.g.edges) == set(b.g.edges)
    for u, v, d in a.g.edges(data=True):
        assert b.g.edges[u, v] == d


@pytest.mark.slow
def test_json_graphml_json_round_trip_is_lossless(campus, tmp_path):
    save_graph(campus, tmp_path / "a.json")
    save_graph(load_graph(tmp_path / "a.json"), tmp_path / "b.graphml")
    back = load_graph(tmp_path / "b.graphml")
    save_graph(back, tmp_path / "c.json.gz")
    _same(campus, load_graph(tmp_path / "c.json.gz"))
    _same(campus, back)
    assert isinstance(next(iter(back.g.nodes)), int)


def test_string_ids_survive_graphml(tmp_path):
    g = NavGraph(meta={"name": "t"})
    g.add_node("a", "intersection", (0, 0))
    g.add_node("b", "place", (3, 4, 1), label="Main Hall", aliases=["Hall"], category="lobby")
    g.add_path("a", "b")
    save_graph(g, tmp_path / "g.graphml")
    back = load_graph(tmp_path / "g.graphml")
    _same(g, back)
    assert back.g.edges["a", "b"]["length"] == pytest.approx(5.0990195)


def test_edge_directions_are_quantized():
    g = NavGraph()
    g.add_node(0, "intersection", (0, 0))
    for i, (x, y) in enumerate([(10, 0), (10, 9), (0, 10), (-10, 1), (-3, -10), (8, -7)], 1):
        g.add_node(i, "terminal", (x, y))
        g.add_path(0, i)
    dirs = [g.g.edges[0, i]["dir8"] for i in range(1, 7)]
    assert dirs == [0, 1, 2, 4, 6, 7]
    assert g.g.edges[1, 0]["dir8"] == 4


def test_walkable_subgraph_and_vertical_connectors(campus):
    w = campus.walkable_subgraph()
    kinds = {campus.g.edges[e]["kind"] for e in w.edges}
    assert kinds == {"path", "access"}
    for u, v in w.edges:
        if campus.g.edges[u, v]["kind"] == "access":
            assert campus.is_vertical_place(u) or campus.is_vertical_place(v)
    vc = campus.vertical_connectors()
    assert 42 in vc and 195 in vc  # STAIR 1, Lift
    vertical = [(u, v) for u, v in w.edges if campus.is_vertical_edge(u, v)]
    assert vertical, "the two campus floors must be joined by vertical edges"
    zs = {round(campus.node(n)["pos"][2]) for e in vertical for n in e}
    assert zs == {0, 3}


def test_geojson_has_points_polygons_lines(campus, tmp_path):
    doc = to_geojson(campus)
    types = {}
    for f in doc["features"]:
        key = "worldless" if f["geometry"] is None else f["properties"]["feature"]
        types.setdefault(key, set()).add(None if f["geometry"] is None else f["geometry"]["type"])
    assert types["node"] == {"Point"}
    assert types["polygon"] <= {"Polygon", "MultiPolygon"}
    assert types["worldless"] == {None}  # the world root: no place, no stray point off Africa
    assert types["edge"] == {"LineString"}
    lon, lat = next(f for f in doc["features"] if f["properties"].get("node_id") == 35)["geometry"]["coordinates"]
    # UTM 48N (Singapore) → about 103.77 E, 1.29 N
    assert 103.7 < lon < 103.8 and 1.2 < lat < 1.35
    save_graph(campus, tmp_path / "c.geojson")
    loaded = json.loads((tmp_path / "c.geojson").read_text())
    assert loaded["type"] == "FeatureCollection"
    assert sum(f["properties"]["feature"] == "node" for f in loaded["features"]) == 604


def test_geojson_is_valid_rfc7946(campus):
    from shapely.geometry import shape

    doc = to_geojson(campus)
    assert any(u == v for u, v in campus.g.edges())  # the campus graph has a self-loop
    polys = 0
    for f in doc["features"]:
        g = f["geometry"]
        if g is None:
            assert f["properties"]["kind"] == "world"
            continue
        geom = shape(g)
        assert geom.is_valid, f["properties"]
        if g["type"] == "LineString":
            assert geom.length > 0, f["properties"]
        if g["type"] == "Point":
            assert 103.7 < g["coordinates"][0] < 103.8  # nothing at UTM (0, 0)
        for p in getattr(geom, "geoms", [geom]) if g["type"].endswith("Polygon") else []:
            polys += 1
            assert p.exterior.is_ccw and all(not r.is_ccw for r in p.interiors)
    assert polys >= 199


def _graph_doc():
    return {"signloc_format": 1, "meta": {}, "nodes": [
        {"id": 1, "kind": "intersection", "pos": [0, 0, 0]},
        {"id": 2, "kind": "terminal", "pos": [1, 0, 0]}],
        "edges": [{"source": 1, "target": 2, "kind": "path"}]}


def _write(path, doc):
    path.write_text("{\n" + ",\n".join(f' "{k}": {json.dumps(v)}' if k not in ("nodes", "edges")
                    else f' "{k}": [\n' + ",\n".join("  " + json.dumps(x) for x in v) + "\n ]"
                    for k, v in doc.items()) + "\n}\n")


def _load_bad(tmp_path, mutate):
    """(path, pytest ExceptionInfo) of loading the small graph changed by `mutate`."""
    doc = _graph_doc()
    mutate(doc)
    path = tmp_path / "bad.json"
    _write(path, doc)
    with pytest.raises(SignlocError) as exc:
        load_graph(path)
    return path, exc


@pytest.mark.parametrize("mutate, message, line", [
    (lambda d: d["nodes"][1].pop("pos"), "node #1 is missing pos", 6),
    (lambda d: d["nodes"][1].update(pos=["a", 0]), "pos must be 2 or 3 finite numbers", 6),
    (lambda d: d["nodes"][0].update(kind="bridge"), "unknown kind 'bridge'", 5),
    (lambda d: d["edges"][0].update(target=99), "unknown node 99", 9),
    (lambda d: d["nodes"].append({"id": 1, "kind": "terminal", "pos": [0, 0]}), "duplicate node id 1", 7),
    (lambda d: d.pop("signloc_format"), "not a signloc graph", None),
    (lambda d: d.update(signloc_format=99), "unsupported signloc_format", None),
    (lambda d: d.pop("edges"), "missing or non-list field 'edges'", None),
])
def test_corrupt_json_graphs_name_file_line_problem(tmp_path, capsys, mutate, message, line):
    path, exc = _load_bad(tmp_path, mutate)
    assert message in exc.value.problem
    assert exc.value.path == str(path)
    if line is not None:
        assert exc.value.line == line
    assert main(["graph", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and message in err


def test_invalid_json_names_the_line(tmp_path, capsys):
    path = tmp_path / "broken.json"
    path.write_text('{"signloc_format": 1,\n "nodes": [\n  {"id": 1,,}\n]}\n')
    assert main(["graph", "info", str(path)]) == 2
    assert f"{path}:3: invalid JSON" in capsys.readouterr().err


def test_missing_unknown_and_garbage_files(tmp_path, capsys):
    assert main(["graph", "info", str(tmp_path / "nope.json")]) == 2
    assert "file not found" in capsys.readouterr().err
    odd = tmp_path / "map.xyz"
    odd.write_text("hello")
    assert main(["graph", "info", str(odd)]) == 2
    assert "unknown graph format" in capsys.readouterr().err
    gz = tmp_path / "g.json.gz"
    gz.write_bytes(b"not gzip at all")
    assert main(["graph", "info", str(gz)]) == 2
    assert "g.json.gz" in capsys.readouterr().err
    gml = tmp_path / "g.graphml"
    gml.write_text("<graphml><oops")
    assert main(["graph", "info", str(gml)]) == 2
    assert "invalid GraphML" in capsys.readouterr().err
    assert main(["graph", "convert", "campus", str(tmp_path / "x.csv")]) == 2
    assert "unknown output format" in capsys.readouterr().err


@pytest.mark.slow
def test_convert_and_plot_commands(tmp_path, capsys):
    out = tmp_path / "campus.graphml"
    assert main(["graph", "convert", "campus", str(out)]) == 0
    assert out.stat().st_size > 10000
    png = tmp_path / "campus.png"
    assert main(["graph", "plot", "campus", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[0] > 500 and img.shape[1] > 500
    assert img[..., :3].std() > 0.05  # something was drawn


def test_written_json_is_gzip_when_asked(campus, tmp_path):
    save_graph(campus, tmp_path / "x.json.gz")
    with gzip.open(tmp_path / "x.json.gz", "rt") as f:
        assert json.loads(f.read())["signloc_format"] == 1
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.slow
def test_geojson_opens_with_gdal(campus, tmp_path):
    """QGIS reads vector files through GDAL/OGR; so does pyogrio (via geopandas)."""
    gpd = pytest.importorskip("geopandas")
    path = tmp_path / "campus.geojson"
    save_graph(campus, path)
    df = gpd.read_file(path)
    assert set(df.geom_type) >= {"Point", "LineString", "Polygon"}
    assert df.crs is not None and df.crs.to_epsg() == 4326
    points = df[df["feature"] == "node"]
    assert len(points) == 604 and "label" in df.columns


@pytest.mark.parametrize("mutate, message, line", [
    (lambda d: d["nodes"][0].update(id=True), "node #0: id must be an integer or a string", 5),
    (lambda d: d["nodes"][1].update(pos=[0, float("inf")]), "node 2: pos must be 2 or 3 finite numbers", 6),
    (lambda d: d["nodes"][1].update(aliases=["a", 1]), "node 2: aliases must be a list of strings", 6),
    (lambda d: d["edges"][0].update(length=-1), "edge #0: length must be a finite number >= 0", 9),
    (lambda d: d["edges"][0].pop("source"), "edge #0 is missing source", 9),
    (lambda d: d.update(meta=[1]), "'meta' must be an object", None),
])
def test_graph_items_are_validated_by_their_models(tmp_path, mutate, message, line):
    _, exc = _load_bad(tmp_path, mutate)
    assert message in exc.value.problem, exc.value.problem
    assert exc.value.line == line


def test_graph_attributes_survive_validation(tmp_path):
    doc = _graph_doc()
    doc["nodes"][0].update(category="room", aliases=["Lib"], level={"n": 2})
    doc["edges"][0]["length"] = 3
    path = tmp_path / "g.json"
    _write(path, doc)
    g = load_graph(path)
    assert g.node(1)["aliases"] == ["Lib"] and g.node(1)["level"] == {"n": 2}
    assert g.node(2)["pos"] == [1.0, 0.0, 0.0]
    assert g.g.edges[1, 2]["length"] == 3 and "dir8" in g.g.edges[1, 2]
