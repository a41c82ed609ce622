"""Venue manifests and ``signloc build-map`` (floor graphs built in code + the real NU OSM)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import shapely
from mapping_helpers import NU_OSM, SHARED, make_floor, nu_graph
from shapely import wkt

from signloc.cli import main
from signloc.errors import SignlocError
from signloc.graph.load import load_graph, save_graph
from signloc.mapping.registration import Similarity
from signloc.mapping.venue import build_venue, load_venue

pytestmark = pytest.mark.skipif(not NU_OSM.exists(), reason="shared OSM data not present")


def _local(poly, theta):
    c = poly.centroid
    return Similarity(theta, 1.0, 0, 0).compose(Similarity(0, 1, -c.x, -c.y)).apply_geom(poly)


def _footprint(name):
    g = nu_graph()
    b = next(n for n in g.nodes("building") if g.node(n).get("label") == name)
    return wkt.loads(g.node(b)["polygon"])


@pytest.fixture(scope="module")
def venue_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("venue")
    fisk = _local(_footprint("Fisk Hall"), 0.3)
    save_graph(make_floor(fisk, name="L0"), d / "fisk_l0.json")
    save_graph(make_floor(fisk, entrance=False, name="L1"), d / "fisk_l1.json")
    norris = _local(_footprint("Norris University Center"), -1.1)
    save_graph(make_floor(norris, name="G"), d / "norris_g.json")
    # a floor whose exterior is nothing like its footprint: registration IoU stays low
    save_graph(make_floor(shapely.box(0, 0, 200, 4), name="X"), d / "thin.json")
    (d / "empty.json").write_text('{"signloc_format": 1, "nodes": [], "edges": []}\n')
    return d


def _write(d: Path, text: str, name: str = "venue.toml") -> Path:
    p = d / name
    p.write_text(text.replace("@OSM@", str(NU_OSM)))
    return p


GOOD = """
[venue]
name = "NU test"
osm = "@OSM@"
min_iou = 0.85

[osm_params]
turn_tolerance = 1.0

[[building]]
name = "Fisk"
osm_name = "Fisk Hall"
floor_height = 4.0
[[building.floor]]
name = "L0"
graph = "fisk_l0.json"
level = 0
[[building.floor]]
name = "L1"
graph = "fisk_l1.json"
level = 1

[[building]]
name = "Norris"
osm_name = "Norris University Center"
[[building.floor]]
name = "G"
graph = "norris_g.json"
"""


def test_manifest_loads(venue_dir):
    v = load_venue(_write(venue_dir, GOOD))
    assert v.name == "NU test" and v.osm == NU_OSM.resolve()
    assert [b.name for b in v.buildings] == ["Fisk", "Norris"]
    l1 = v.buildings[0].floors[1]
    assert l1.z == 4.0 and l1.level == 1 and l1.kind == "graph"
    assert v.buildings[1].floors[0].z == 0.0


@pytest.mark.parametrize("edit,key,problem,at", [
    (("[venue]", "[venue]\ncolour = 1"), "venue.colour", "unknown key", "colour = 1"),
    (("[osm_params]", "[oops]\n[osm_params]"), "oops", "unknown table", "[oops]"),
    (('osm_name = "Fisk Hall"', 'osm_name = "Fisk Hall"\nheight = 3'), "building[0].height", "unknown key",
     "height = 3"),
    (('graph = "fisk_l0.json"', 'graph = "fisk_l0.json"\nscal = 20'), "building[0].floor[0].scal", "unknown key",
     "scal = 20"),
    (('graph = "fisk_l0.json"', 'graph = "nowhere.json"'), "building[0].floor[0].graph", "file not found",
     'graph = "nowhere.json"'),
    (('osm = "@OSM@"', 'osm = "missing.osm"'), "venue.osm", "not found", 'osm = "missing.osm"'),
    (('graph = "fisk_l0.json"', 'graph = "fisk_l0.json"\nimage = "fisk_l0.json"'), "building[0].floor[0]",
     "exactly one", None),
    (("level = 0", 'level = "ground"'), "building[0].floor[0].level", "must be int", 'level = "ground"'),
    (('name = "L1"', 'name = "L0"'), "building[0].floor[1].name", "duplicate floor", 'name = "L0"'),
    (("min_iou = 0.85", "min_iou = 1.5"), "venue.min_iou", "[0, 1]", "min_iou = 1.5"),
    (('name = "Norris"', 'name = "Fisk"'), "building[1].name", "duplicate building", 'name = "Fisk"'),
])
def test_manifest_errors_name_file_line_and_key(venue_dir, edit, key, problem, at):
    text = GOOD.replace(*edit, 1)
    p = _write(venue_dir, text, "bad.toml")
    with pytest.raises(SignlocError) as e:
        load_venue(p)
    assert e.value.path == str(p) and e.value.key == key and problem in e.value.problem
    lines = p.read_text().splitlines()
    edited = GOOD[:GOOD.index(edit[0])].count("\n")  # 0-based line where the edit starts
    if at is None:  # a problem of the whole table: the line of its header
        want = next(i for i in range(edited, -1, -1) if lines[i].startswith("[")) + 1
    else:
        want = next(i for i in range(edited, len(lines)) if lines[i].strip() == at) + 1
    assert e.value.line == want, (e.value.line, want, lines[e.value.line - 1] if e.value.line else None)
    assert f"{p}:{want}: {key}: " in str(e.value)


def test_manifest_syntax_error_names_line(venue_dir):
    p = _write(venue_dir, GOOD + "\n[[building]\n", "syntax.toml")
    with pytest.raises(SignlocError) as e:
        load_venue(p)
    assert e.value.path == str(p) and "TOML" in e.value.problem


@pytest.mark.slow
def test_build_venue_registers_and_stitches(venue_dir):
    res = build_venue(load_venue(_write(venue_dir, GOOD)))
    assert not res.failures
    ious = {f"{f.building}/{f.floor}": f.iou for f in res.floors}
    assert all(v >= 0.95 for v in ious.values()), ious
    g = res.graph
    assert {"Fisk/L0", "Fisk/L1", "Norris/G"} <= {g.node(n).get("floor") for n in g.nodes("floor")}
    assert len(res.stitch["vertical"]) == 2  # Fisk stairs + lift
    # route from Norris (outdoors, through its door) to a room on Fisk's upper floor
    room = next(n for n in g.nodes("place") if g.node(n).get("label") == "Room 102"
                and g.node(n)["floor"] == "Fisk/L1")
    start = next(n for n in g.nodes("portal") if g.node(n).get("floor") == "Norris/G"
                 and g.node(n).get("category") == "entrance")
    route = g.router().route_to_places([room])
    import math

    assert math.isfinite(route.dist[g.arrays().index[start]])
    s = res.summary()
    assert s["floors"][0]["iou"] >= 0.95 and s["osm"]["crs"] == "EPSG:32616"


@pytest.mark.slow
def test_failed_floors_are_reported_and_the_rest_is_built(venue_dir, tmp_path, capsys):
    text = GOOD + """
[[building.floor]]
name = "thin"
graph = "thin.json"
level = 1
[[building.floor]]
name = "hollow"
graph = "empty.json"
level = 2
"""
    p = _write(venue_dir, text, "partial.toml")
    out = tmp_path / "g.json"
    summary = tmp_path / "summary.json"
    plots = tmp_path / "plots"
    rc = main(["build-map", str(p), "--out", str(out), "--summary", str(summary), "--no-progress",
               "--plot", str(plots)])
    text_out = capsys.readouterr().out
    assert rc == 0 and out.exists()
    assert "Norris/thin: FAILED" in text_out and "IoU" in text_out and "below min_iou" in text_out
    assert "Norris/hollow: FAILED" in text_out and "no walkable area" in text_out
    s = json.loads(summary.read_text())
    failed = {f["floor"]: f["problem"] for f in s["floors"] if not f["ok"]}
    assert set(failed) == {"thin", "hollow"}
    assert len(s["dropped"]) >= 2
    assert any("building[1].floor[1]" in d and "thin.json" in d for d in s["dropped"])
    assert f"{p}: building[1].floor[2] (" in text_out  # the hollow floor, named in the manifest
    g = load_graph(out)
    assert "Norris/thin:0" not in g and "Norris/G:0" in g
    # overlays: one per floor that could be read (failed ones titled so), and the stitched one
    names = sorted(x.name for x in plots.iterdir())
    assert names == ["floor_Fisk_L0.png", "floor_Fisk_L1.png", "floor_Norris_G.png",
                     "floor_Norris_hollow.png", "floor_Norris_thin.png", "stitched.png"]
    assert all((plots / n).stat().st_size > 10_000 for n in names)


def test_nothing_built_exits_2(venue_dir, tmp_path, capsys):
    text = """
[venue]
[[building]]
name = "Hollow"
[[building.floor]]
name = "G"
graph = "empty.json"
register = false
origin = [0.0, 0.0]
"""
    p = _write(venue_dir, text, "none.toml")
    out = tmp_path / "g.json"
    rc = main(["build-map", str(p), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists() and "nothing could be built" in err


@pytest.mark.slow
def test_invalid_manifest_exits_2_via_cli(venue_dir, tmp_path):
    p = _write(venue_dir, GOOD.replace("[venue]", "[venue]\nbogus = true"), "cli_bad.toml")
    r = subprocess.run([sys.executable, "-m", "signloc", "build-map", str(p), "--out",
                        str(tmp_path / "g.json")], capture_output=True, text=True)
    assert r.returncode == 2 and "venue.bogus" in r.stderr and "Traceback" not in r.stderr


def test_manual_placement_without_osm(venue_dir, tmp_path):
    text = """
[venue]
name = "offline"
[[building]]
name = "Lab"
[[building.floor]]
name = "L0"
graph = "fisk_l0.json"
register = false
origin = [1000.0, 2000.0]
rotation = 90.0
"""
    res = build_venue(load_venue(_write(venue_dir, text, "manual.toml")))
    assert not res.failures
    g = res.graph
    f = next(n for n in g.nodes("floor"))
    x, y, _ = g.node(f)["pos"]
    assert abs(x - 1000.0) < 60 and abs(y - 2000.0) < 60
    assert g.node("building:Lab")["label"] == "Lab"


@pytest.mark.slow
def test_floor_plan_images_through_the_floorplan_plugin(venue_dir, tmp_path):
    pytest.importorskip("signloc_plugins.maps.floorplan")
    from signloc.registry import get_registry

    if "floorplan" not in get_registry().names("map_source"):
        pytest.skip("floorplan map source not registered")
    image = SHARED / "floorplans" / "navigatum_tum_mi" / "mi_overlay_EG.png"
    if not image.exists():
        pytest.skip("floor plan image not present")
    text = f"""
[venue]
name = "image"
[[building]]
name = "MI"
[[building.floor]]
name = "EG"
image = "{image}"
register = false
origin = [0.0, 0.0]
scale = 10.0
[building.floor.params]
ocr = false
"""
    res = build_venue(load_venue(_write(venue_dir, text, "image.toml")))
    fr = res.floors[0]
    assert fr.ok, fr.problem
    assert fr.nodes.get("intersection", 0) > 10


def test_bad_osm_params_name_the_manifest_key(venue_dir):
    p = _write(venue_dir, GOOD.replace("turn_tolerance = 1.0", "turn_tol = 1.0"), "osmkey.toml")
    with pytest.raises(SignlocError) as e:
        build_venue(load_venue(p))
    assert e.value.path == str(p) and e.value.key == "osm_params.turn_tol"
    assert p.read_text().splitlines()[e.value.line - 1] == "turn_tol = 1.0"
    assert "turn_tolerance" in e.value.problem  # lists the accepted parameters


@pytest.mark.slow


def test_osm_only_venue(venue_dir, tmp_path, capsys):
    p = _write(venue_dir, '[venue]\nosm = "@OSM@"\nbuildings = "all"\n'
               '[osm_params]\nturn_tolerance = 1.0\n', "osm_only.toml")
    out = tmp_path / "campus.json"
    assert main(["build-map", str(p), "--out", str(out), "--no-progress"]) == 0
    g = load_graph(out)
    assert sum(1 for _ in g.nodes("building")) == 473
    assert "OSM ways left out" in capsys.readouterr().out


def test_listed_buildings_only(venue_dir):
    text = GOOD.replace('buildings = "all"', "").replace("[venue]", '[venue]\nbuildings = "listed"')
    res = build_venue(load_venue(_write(venue_dir, text, "listed.toml")))
    labels = sorted(res.graph.node(n).get("label") for n in res.graph.nodes("building"))
    assert labels == ["Fisk Hall", "Norris University Center"]
    assert any("not listed" in d for d in res.dropped)


def test_unreadable_plan_fails_that_floor_only(venue_dir):
    (venue_dir / "notimage.png").write_text("this is not an image\n")
    text = GOOD + """
[[building.floor]]
name = "bad"
image = "notimage.png"
level = 3
"""
    res = build_venue(load_venue(_write(venue_dir, text, "badimage.toml")))
    (bad,) = res.failures
    assert bad.floor == "bad" and ("notimage.png" in bad.problem or "floorplan" in bad.problem)
    assert sum(f.ok for f in res.floors) == 3 and res.graph is not None


@pytest.mark.slow
def test_registration_contradicting_hints_is_reported(venue_dir):
    half = Similarity(0.0, 0.5, 0, 0).apply_geom(_local(_footprint("Fisk Hall"), 0.8))
    save_graph(make_floor(half, name="L0"), venue_dir / "fisk_half.json")
    text = f"""
[venue]
osm = "{NU_OSM}"
[[building]]
name = "Fisk"
osm_name = "Fisk Hall"
[[building.floor]]
name = "L0"
graph = "fisk_half.json"
scale = 20.0
north = 0.0
"""
    res = build_venue(load_venue(_write(venue_dir, text, "hints.toml")))
    assert not res.failures and res.floors[0].iou > 0.95
    assert any("scales the plan by 2.00" in w for w in res.warnings)
    assert any("turns the plan by" in w for w in res.warnings)


def test_links_between_buildings(venue_dir):
    bad = GOOD + '\n[[link]]\nfrom = "Fisk/L0"\nto = "Norris/L9"\n'
    with pytest.raises(SignlocError) as e:
        load_venue(_write(venue_dir, bad, "badlink.toml"))
    assert e.value.key == "link[0].to" and "Norris/G" in e.value.problem
    far = GOOD + '\n[[link]]\nfrom = "Fisk/L0"\nto = "Norris/G"\nmax_distance = 15\n'
    res = build_venue(load_venue(_write(venue_dir, far, "farlink.toml")))
    assert res.stitch["links"] == []  # Fisk and Norris are far apart: reported, not linked
    assert any("link Fisk/L0 - Norris/G" in w and "not linked" in w for w in res.warnings)


@pytest.mark.parametrize("value, key", [("origin = [nan, 0.0]", "origin"),
                                        ("origin = [0.0, 0.0]\nrotation = inf", "rotation")])
def test_non_finite_numbers_fail_at_load(venue_dir, tmp_path, value, key):
    text = f"""
[venue]
[[building]]
name = "Lab"
[[building.floor]]
name = "L0"
graph = "fisk_l0.json"
register = false
{value}
"""
    p = _write(venue_dir, text, f"nan_{key}.toml")
    with pytest.raises(SignlocError, match=f"floor\\[0\\].{key}.*finite"):
        load_venue(p)
    out = tmp_path / "g.json"
    assert main(["build-map", str(p), "--out", str(out), "--no-progress"]) == 2
    assert not out.exists()


@pytest.mark.slow


def test_floors_build_through_an_executor(venue_dir):
    """build_floor is a function of one floor's inputs: an executor's map gives the same build."""
    from concurrent.futures import ThreadPoolExecutor

    from signloc.mapping.venue import FloorJob

    v = load_venue(_write(venue_dir, GOOD))
    seen: list[FloorJob] = []

    with ThreadPoolExecutor(2) as ex:
        def pool_map(fn, jobs):
            jobs = list(jobs)
            seen.extend(jobs)
            return ex.map(fn, jobs)

        par = build_venue(v, map_fn=pool_map)
    serial = build_venue(v)
    assert [(j.building.name, j.floor.name) for j in seen] == [("Fisk", "L0"), ("Fisk", "L1"),
                                                               ("Norris", "G")]
    assert seen[0].footprint and seen[0].osm_building  # the OSM footprint travels with the job
    assert sorted(map(str, par.graph.g.nodes)) == sorted(map(str, serial.graph.g.nodes))
    assert par.graph.g.number_of_edges() == serial.graph.g.number_of_edges()
    assert [f.iou for f in par.floors] == [f.iou for f in serial.floors]
    assert par.warnings == serial.warnings
