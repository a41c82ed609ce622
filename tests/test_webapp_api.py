"""NavGraphApp's HTTP API on its own (httpx against a real server on 127.0.0.1)."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from signloc.graph.io_json import read_json
from tests.webapp_helpers import (
    campus_json,
    campus_run,
    edit_state,
    image_run,
    plan_view,
    running,
)


@pytest.fixture()
def campus_app(tmp_path):
    path = campus_json(tmp_path)
    state = edit_state(path)
    with running(state) as url:
        with httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token}) as c:
            yield c, state, path


def _graph(c):
    r = c.get("/api/graph")
    assert r.status_code == 200, r.text
    return r.json()


def test_every_request_needs_the_token(tmp_path):
    state = edit_state(campus_json(tmp_path))
    with running(state) as url:
        for path in ("/", "/api/graph", "/static/app.js", "/api/validate"):
            assert httpx.get(url + path).status_code == 403
            assert httpx.get(url + path, headers={"X-Signloc-Token": "wrong"}).status_code == 403
        assert httpx.post(url + "/api/save").status_code == 403
        assert httpx.get(url + "/api/graph", params={"token": state.token}).status_code == 200
        page = httpx.get(url + "/", params={"token": state.token})
        assert page.status_code == 200 and "NavGraphApp" in page.text
        # the page's cookie lets its scripts and API calls through
        name = f"signloc_token_{url.rsplit(':', 1)[1]}"  # per port
        cookie = page.cookies.get(name)
        assert cookie == state.token
        assert httpx.get(url + "/static/app.js", cookies={name: cookie}).status_code == 200
        assert httpx.get(url + "/static/app.js", cookies={name: "x"}).status_code == 403


def test_load_campus(campus_app):
    c, _, _ = campus_app
    g = _graph(c)
    assert len(g["nodes"]) == 604 and len(g["edges"]) == 1690
    assert g["layers"][0] == "outdoor"
    assert {"COM 3/COM3_L1", "COM 3/COM3_B1", "COM 2/COM2_L1"} <= set(g["layers"])
    rings = [n for n in g["nodes"] if n.get("rings")]
    assert len(rings) == 200 and all(len(r) >= 4 for n in rings for r in n["rings"])
    assert not g["readonly"] and g["rev"] == 0


def test_edits_round_trip_through_save(campus_app, tmp_path):
    c, state, path = campus_app
    original = path.read_bytes()
    g = _graph(c)
    node = next(n for n in g["nodes"] if n["kind"] == "intersection" and n["layer"] == "outdoor")
    x, y, z = node["pos"]
    r = c.post("/api/edit", json={"base_rev": 0, "ops": [
        {"op": "move", "nodes": [{"id": node["id"], "pos": [x + 5, y - 3]}]}]})
    assert r.status_code == 200, r.text
    patch = r.json()
    assert patch["rev"] == 1 and patch["can_undo"]
    moved = next(n for n in patch["nodes"] if n["id"] == node["id"])
    assert moved["pos"] == [x + 5, y - 3, z]
    # the node's path edges follow it (geometric lengths)
    assert patch["edges"] and all(e["length"] > 0 for e in patch["edges"] if e["kind"] == "path")
    r = c.post("/api/edit", json={"base_rev": 1, "ops": [
        {"op": "add_node", "kind": "place", "pos": [x + 10, y], "label": "Robot Lab",
         "aliases": ["RL"], "category": "lab"},
    ]})
    new = next(n for n in r.json()["nodes"] if n.get("label") == "Robot Lab")
    r = c.post("/api/edit", json={"base_rev": 2, "ops": [
        {"op": "add_edge", "source": node["id"], "target": new["id"], "kind": "access"},
        {"op": "set", "ids": [node["id"]], "attrs": {"label": "Junction A"}}]})
    assert r.status_code == 200, r.text
    assert c.post("/api/save").json()["unchanged"] is False
    saved = read_json(path)
    assert saved.node(node["id"])["pos"] == [x + 5, y - 3, z]
    assert saved.node(node["id"])["label"] == "Junction A"
    assert saved.node(new["id"])["aliases"] == ["RL"]
    assert saved.g.edges[node["id"], new["id"]]["kind"] == "access"
    assert saved.g.has_edge(new["id"], node["id"])
    assert (path.parent / "campus.json.bak").read_bytes() == original
    # `signloc graph info` shows the edits
    info = subprocess.run([sys.executable, "-m", "signloc", "graph", "info", str(path), "--json"],
                          capture_output=True, text=True, check=True)
    counts = json.loads(info.stdout)
    assert counts["nodes"]["place"] == 167 and counts["edges"]["access"] == 432


def test_undo_redo_and_byte_stable_save(campus_app):
    c, _, path = campus_app
    original = path.read_bytes()
    g = _graph(c)
    nid = g["nodes"][5]["id"]
    c.post("/api/edit", json={"ops": [{"op": "set", "ids": [nid], "attrs": {"label": "X"}}]})
    c.post("/api/edit", json={"ops": [{"op": "delete_nodes", "ids": [nid]}]})
    assert not any(n["id"] == nid for n in _graph(c)["nodes"])
    r = c.post("/api/undo").json()
    assert next(n for n in r["nodes"] if n["id"] == nid)["label"] == "X"
    assert len(_graph(c)["edges"]) == 1690  # the node's edges came back with it
    c.post("/api/undo")
    assert c.post("/api/undo").status_code == 400  # nothing left to undo
    c.post("/api/redo")
    c.post("/api/undo")
    restored = next(n for n in _graph(c)["nodes"] if n["id"] == nid)
    assert restored == g["nodes"][5]
    r = c.post("/api/save").json()
    assert r["unchanged"] is True and path.read_bytes() == original
    assert not (path.parent / "campus.json.bak").exists()


def test_gz_graph_saves_byte_stable(tmp_path):
    import shutil

    from signloc.graph.load import bundled_path

    path = tmp_path / "campus.json.gz"
    shutil.copy(bundled_path("campus"), path)
    before = path.read_bytes()
    state = edit_state(path)
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        assert c.post("/api/save").json()["unchanged"] is True
        assert path.read_bytes() == before
        c.post("/api/edit", json={"ops": [{"op": "delete_nodes", "ids": [0]}]})
        assert c.post("/api/save").json()["unchanged"] is False
    assert 0 not in read_json(path) and gzip.decompress(path.read_bytes())


def test_save_refused_when_the_file_changed_on_disk(campus_app):
    c, _, path = campus_app
    c.post("/api/edit", json={"ops": [{"op": "set", "ids": [0], "attrs": {"label": "mine"}}]})
    other = path.read_text().replace('"signloc_format": 1', '"signloc_format": 1 ', 1)
    path.write_text(other)  # another tab / editor saved meanwhile
    r = c.post("/api/save")
    assert r.status_code == 409 and "changed on disk" in r.json()["error"]
    assert path.read_text() == other


def test_stale_revision_is_refused(campus_app):
    c, _, _ = campus_app
    assert c.post("/api/edit", json={"base_rev": 0, "ops": [
        {"op": "set", "ids": [0], "attrs": {"label": "a"}}]}).status_code == 200
    r = c.post("/api/edit", json={"base_rev": 0, "ops": [
        {"op": "set", "ids": [0], "attrs": {"label": "b"}}]})
    assert r.status_code == 409 and "another tab" in r.json()["error"]


@pytest.mark.parametrize("ops, problem", [
    ([{"op": "move", "nodes": [{"id": 999999, "pos": [1, 2]}]}], "unknown node 999999"),
    ([{"op": "move", "nodes": [{"id": 0, "pos": ["a", 2]}]}], "finite numbers"),
    ([{"op": "move", "nodes": [{"id": 0, "pos": [float("nan"), 2]}]}], "JSON"),
    ([{"op": "add_edge", "source": 0, "target": "nowhere"}], "unknown node 'nowhere'"),
    ([{"op": "add_edge", "source": 0, "target": 0}], "itself"),
    ([{"op": "add_edge", "source": 0, "target": 1, "kind": "contains"}], "edge kind"),
    ([{"op": "set", "ids": [0], "attrs": {"kind": "castle"}}], "unknown kind"),
    ([{"op": "set", "ids": [0], "attrs": {"pos": [0, 0]}}], "cannot set pos"),
    ([{"op": "set", "ids": [0], "attrs": {"aliases": "x"}}], "aliases"),
    ([{"op": "set", "ids": [0], "attrs": {"polygon": "POLYGON ((0 0, 1 1"}}], "not valid WKT"),
    ([{"op": "set", "ids": [0], "attrs": {"polygon": "POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))"}}],
     "not a valid area (Self-intersection"),
    ([{"op": "connect", "connector": 0, "nodes": [1]}], "not a vertical connector"),
    ([{"op": "teleport"}], "unknown op"),
    # a good edit before a bad one is rolled back too
    ([{"op": "set", "ids": [0], "attrs": {"label": "half"}},
      {"op": "delete_nodes", "ids": [0, "ghost"]}], "unknown node 'ghost'"),
])
def test_bad_edits_are_refused_and_change_nothing(campus_app, ops, problem):
    c, _, _ = campus_app
    before = _graph(c)
    body = json.dumps({"ops": ops}) if problem != "JSON" else '{"ops": [{"op": "move", ' \
        '"nodes": [{"id": 0, "pos": [NaN, 2]}]}]}'
    r = c.post("/api/edit", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 400
    if problem != "JSON":
        assert problem in r.json()["error"]
    after = _graph(c)
    assert after["nodes"] == before["nodes"] and after["edges"] == before["edges"]
    assert after["rev"] == before["rev"]


def test_bad_request_bodies(campus_app):
    c, _, _ = campus_app
    assert c.post("/api/edit", content=b"not json").status_code == 400
    assert c.post("/api/edit", json=[1, 2]).status_code == 400
    assert c.post("/api/edit", json={"ops": []}).status_code == 400


def test_no_path_outside_the_opened_files(campus_app, tmp_path):
    c, _, _ = campus_app
    secret = tmp_path / "secret.txt"
    secret.write_text("top secret")
    for p in ("/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
              "/static/..%2f..%2f..%2f..%2fetc%2fpasswd", f"/static/{secret}",
              "/api/plan/0", "/api/plan/-1", "/api/plan/..%2f..%2fsecret.txt",
              "/api/run/image/0", f"/{secret}", "/static/%2fetc%2fpasswd"):
        r = c.get(p)
        assert r.status_code in (400, 404), (p, r.status_code)
        assert "root:" not in r.text and "top secret" not in r.text


def test_export_geojson(campus_app):
    c, _, _ = campus_app
    r = c.get("/api/export.geojson")
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    doc = r.json()
    assert doc["type"] == "FeatureCollection"
    nodes = [f for f in doc["features"] if f["properties"]["feature"] == "node"]
    points = [f for f in nodes if f["geometry"] is not None]
    assert len(nodes) == 604
    # only hierarchy nodes without a position of their own carry no geometry (not a point at 0, 0)
    assert all(f["properties"]["kind"] in ("world", "building", "floor")
               for f in nodes if f["geometry"] is None)
    assert all(f["geometry"]["type"] == "Point" for f in points) and len(points) >= 600
    lon, lat = points[0]["geometry"]["coordinates"]
    assert 103 < lon < 104.5 and 1 < lat < 1.6  # Singapore, in WGS84


def test_validation_finds_each_kind_of_problem(tmp_path):
    from PIL import Image, ImageDraw

    from signloc.graph.io_json import write_json
    from signloc.graph.model import NavGraph

    g = NavGraph()
    for i, x in enumerate([0, 10, 20]):
        g.add_node(i, "intersection", [x, -10, 0])
    g.add_path(0, 1)
    g.add_path(1, 2)
    g.add_node(3, "intersection", [40, -40, 0])  # isolated
    g.add_node(4, "place", [5, -15, 0], label="Office")  # no route
    g.add_node(5, "place", [12, -5, 0], label="office")  # duplicate label (case)
    g.add_node(6, "portal", [12, -9, 0])
    g.add_path(6, 1)
    g.add_edge(5, 6, "access")
    g.add_edge(6, 5, "access")
    g.add_node(7, "place", [20, -12, 0], label="Stairs", category="stairs")  # one end
    g.add_edge(7, 2, "access")
    g.add_edge(2, 7, "access")
    path = tmp_path / "g.json"
    write_json(g, path)
    # a plan at 10 px/m with a thick wall at x = 15 m between nodes 1 and 2
    img = Image.new("RGB", (500, 500), "white")
    ImageDraw.Draw(img).rectangle([147, 0, 153, 499], fill="black")
    img.save(tmp_path / "plan.png")
    state = edit_state(path, plan=tmp_path / "plan.png", px_per_m=10.0)
    with running(state) as url:
        r = httpx.get(url + "/api/validate", headers={"X-Signloc-Token": state.token}).json()
    assert r["walls_checked"]
    by = {}
    for issue in r["issues"]:
        by.setdefault(issue["type"], []).append(issue)
    assert [i["nodes"] for i in by["isolated"]] == [[3], [4]]
    assert [i["nodes"][0] for i in by["unreachable"]] == [4]
    assert by["duplicate_label"][0]["nodes"] == [4, 5]
    assert [i["nodes"] for i in by["one_ended_connector"]] == [[7]]
    assert [sorted(i["nodes"]) for i in by["crosses_wall"]] == [[1, 2]]
    assert all(len(i["at"]) == 2 and i["layer"] == "outdoor" for i in r["issues"])


def test_draw_a_graph_from_scratch_over_a_plan(tmp_path):
    from PIL import Image

    Image.new("RGB", (400, 300), "white").save(tmp_path / "plan.png")
    out = tmp_path / "new.json"
    state = edit_state(out, plan=tmp_path / "plan.png", px_per_m=20.0, floor="L1")
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        g = _graph(c)
        assert g["nodes"] == [] and g["layers"] == ["L1"]
        assert g["layer_attrs"] == {"L1": {"floor": "L1"}}
        assert g["plans"][0]["affine"] == [[0.05, 0.0, 0.0], [0.0, -0.05, 0.0]]
        assert c.get("/api/plan/0").content[:4] == b"\x89PNG"
        ops = [{"op": "add_node", "kind": "intersection", "pos": [1, -1], "floor": "L1"},
               {"op": "add_node", "kind": "terminal", "pos": [9, -1], "floor": "L1"}]
        p = c.post("/api/edit", json={"ops": ops}).json()
        a, b = (n["id"] for n in p["nodes"])
        c.post("/api/edit", json={"ops": [{"op": "add_edge", "source": a, "target": b}]})
        r = c.post("/api/save").json()
        assert r["bak"] is None and r["path"] == str(out.resolve())
    g = read_json(out)
    assert len(g) == 2 and g.g.edges[a, b]["length"] == pytest.approx(8.0)
    assert g.meta["plan"] == {"image": "plan.png", "px_per_m": 20.0}


def test_viewer_api_replays_a_run(tmp_path, campus):
    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    run = campus_run(tmp_path)
    replay = load_replay(campus, run["sequence"], run["results"], run["particles"])
    state = AppState(EditSession(campus, None, readonly=True), replay=replay)
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        assert _graph(c)["readonly"]
        info = c.get("/api/run").json()
        frames = info["frames"]
        assert len(frames) == 5 and info["particles_source"] == "file"
        assert all(f["type"] == "sign" and f["cues"] and f["gt"] for f in frames)
        assert frames[1]["moves"], "the actions between signs are listed"
        ps = c.get("/api/run/particles/4").json()
        assert ps["nodes"] and sum(ps["mass"]) == pytest.approx(1.0, abs=1e-3)
        r = c.post("/api/edit", json={"ops": [{"op": "delete_nodes", "ids": [0]}]})
        assert r.status_code == 400 and "read-only" in r.json()["error"]
        assert c.post("/api/save").status_code == 400
    # re-running the filter (same defaults, seed 0) reproduces the run exactly
    again = load_replay(campus, run["sequence"], run["results"])
    assert again.source == "rerun" and not again.warnings
    assert again.particles[4]["nodes"] == replay.particles[4]["nodes"]
    # another seed does not, and says so
    other = load_replay(campus, run["sequence"], run["results"], seed=7, n_particles=200)
    assert other.warnings and "does not reproduce" in other.warnings[0]


def test_edit_command_prints_url_and_serves(tmp_path):
    path = campus_json(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "signloc", "edit", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        url = line.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:") and "?token=" in url
        r = httpx.get(url.replace("/?", "/api/graph?"), timeout=10)
        assert r.status_code == 200 and len(r.json()["nodes"]) == 604
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.mark.parametrize("args, problem", [
    (["edit", "{tmp}/missing.json"], "file not found"),
    (["edit", "{tmp}/new.json", "--plan", "{tmp}/plan.png"], "--plan needs --px-per-m"),
    (["edit", "campus", "--out", "{tmp}/x.graphml"], "--out must be a .json"),
    (["edit", "{tmp}/new.json", "--plan", "{tmp}/nope.png", "--px-per-m", "10"], "file not found"),
    (["edit", "{tmp}/new.json", "--plan", "{tmp}/bad.png", "--px-per-m", "10"], "not a readable image"),
    (["view", "--sequence", "{tmp}/none.jsonl", "--results", "{tmp}/none.jsonl"], "not found"),
])
@pytest.mark.slow
def test_bad_command_lines_exit_2(tmp_path, args, problem):
    (tmp_path / "bad.png").write_bytes(b"not an image")
    cmd = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = subprocess.run([sys.executable, "-m", "signloc", *cmd], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and problem in r.stderr, r.stderr


@pytest.mark.slow
def test_venue_plans_lie_where_the_map_build_puts_the_floor(tmp_path):
    import numpy as np
    from PIL import Image
    from shapely import wkt

    from signloc.mapping.venue import build_venue, load_venue
    from signloc.sim.render_plan import write_plan
    from signloc.webapp.plans import venue_plans

    r = write_plan(tmp_path, 101, "lines", px_per_m=20.0)
    (tmp_path / "venue.toml").write_text(f"""
[venue]
name = "drawn"
[[building]]
name = "B"
[[building.floor]]
name = "L1"
image = "{Path(r['image']).name}"
level = 0
scale = 20.0
register = false
origin = [100.0, 50.0]
rotation = 30.0
""")
    plans, notes = venue_plans(tmp_path / "venue.toml")
    assert len(plans) == 1 and plans[0].layer == "B/L1", notes
    plan = plans[0]
    graph = build_venue(load_venue(tmp_path / "venue.toml")).graph
    from signloc.webapp.session import layer_of

    # the plan lies under the layer of the stitched floor's nodes (floor "B/L1", building "B")
    assert {layer_of(d) for _, d in graph.g.nodes(data=True) if d.get("floor")} == {"B/L1"}
    assert plan.attrs == {"floor": "B/L1", "building": "B"}
    floor = next(d for _, d in graph.g.nodes(data=True) if d["kind"] == "floor")
    ext = np.asarray(wkt.loads(floor["polygon"]).exterior.coords)
    px = plan.to_pixels(ext)
    # the registered exterior, taken back to pixels, outlines the drawing's ink
    ink = np.asarray(Image.open(r["image"]).convert("L")) < 128
    rows, cols = np.nonzero(ink)
    assert px[:, 0].min() == pytest.approx(cols.min(), abs=15)
    assert px[:, 0].max() == pytest.approx(cols.max(), abs=15)
    assert px[:, 1].min() == pytest.approx(rows.min(), abs=15)
    assert px[:, 1].max() == pytest.approx(rows.max(), abs=15)
    # and the affine turns by the manifest's 30 degrees, 1/20 m per pixel
    a = np.asarray(plan.affine)
    assert np.hypot(a[0, 0], a[1, 0]) == pytest.approx(0.05, rel=1e-3)
    assert np.degrees(np.arctan2(a[1, 0], a[0, 0])) == pytest.approx(30.0, abs=0.5)


def test_connect_floors_through_a_stair(campus_app):
    c, state, _ = campus_app
    g = state.session.graph
    l1 = next(n for n, d in g.g.nodes(data=True) if d.get("floor") == "COM3_L1" and d["kind"] == "intersection")
    b1 = next(n for n, d in g.g.nodes(data=True) if d.get("floor") == "COM3_B1" and d["kind"] == "intersection")
    pos = g.node(l1)["pos"]
    r = c.post("/api/edit", json={"ops": [{"op": "add_node", "kind": "place", "pos": pos,
                                           "label": "New Stair", "category": "stairs",
                                           "floor": "COM3_L1", "building": "COM 3"}]}).json()
    stair = next(n["id"] for n in r["nodes"] if n.get("label") == "New Stair")
    # the new place joined its floor's hierarchy
    assert any(e["kind"] == "contains" and e["target"] == stair for e in r["edges"])
    c.post("/api/edit", json={"ops": [{"op": "connect", "connector": stair, "nodes": [l1]}]})
    issues = c.get("/api/validate").json()["issues"]
    assert stair in [i["nodes"][0] for i in issues if i["type"] == "one_ended_connector"]
    c.post("/api/edit", json={"ops": [{"op": "connect", "connector": stair, "nodes": [b1]}]})
    issues = c.get("/api/validate").json()["issues"]
    assert stair not in [i["nodes"][0] for i in issues if i["type"] == "one_ended_connector"]
    assert g.is_walkable_edge(stair, b1) and g.is_walkable_edge(l1, stair)


def test_viewer_shows_the_image_of_an_image_event(tmp_path, campus):
    from PIL import Image

    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    Image.new("RGB", (64, 48), "blue").save(tmp_path / "sign.png")
    (tmp_path / "seq.jsonl").write_text(
        '{"type": "action", "moves": ["STRAIGHT"]}\n'
        '{"type": "image", "path": "sign.png", "gt": {"node": 0}}\n')
    (tmp_path / "res.jsonl").write_text(
        '{"event": 1, "node": 0, "x": 1.0, "y": 2.0, "z": 0.0, "heading": 0.5, '
        '"confidence": 0.3, "converged": false, "ignored": true, "skipped": "no sign found"}\n')
    (tmp_path / "parts.jsonl").write_text(
        '{"event": 1, "nodes": [0, 1], "mass": [0.7, 0.3], "heading": [0.1, 2.0], '
        '"concentration": [1.0, 0.5]}\n')
    replay = load_replay(campus, tmp_path / "seq.jsonl", tmp_path / "res.jsonl",
                         tmp_path / "parts.jsonl")
    state = AppState(EditSession(campus, None, readonly=True), replay=replay)
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        f = c.get("/api/run").json()["frames"][0]
        assert f["type"] == "image" and f["ignored"] and f["error"] == "no sign found"
        assert f["moves"] == [{"type": "action", "moves": ["STRAIGHT"], "turn": 0.0}]
        img = c.get("/" + f["image"])
        assert img.status_code == 200 and img.headers["content-type"] == "image/png"
        assert c.get("/api/run/image/1").status_code == 404


@pytest.mark.slow
def test_viewer_shows_the_cues_the_pipeline_read_from_an_image(tmp_path, campus):
    """Rendered sign images read by the real pipeline inside `localize`: the particle file
    records each frame's cues, and the viewer serves them (recorded, re-run, or re-read)."""
    from signloc.config import load_config
    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    run = image_run(tmp_path)
    lines = [json.loads(s) for s in run["particles"].read_text().splitlines()]
    assert [ln["event"] for ln in lines] == sorted(run["truth"])
    for ln in lines:
        cues = ln["cues"]
        assert cues and all(c["place"] in campus for c in cues)
        read = " ".join(f"{c['raw']} {c['label']}".lower() for c in cues)
        shown = [t["label"].lower() for t in run["truth"][ln["event"]]]
        assert sum(t in read for t in shown) >= len(shown) / 2, (shown, read)
        assert all(sum(c["directions"].values()) == pytest.approx(1.0, abs=1e-3) for c in cues)
    recorded = {ln["event"]: ln["cues"] for ln in lines}

    replay = load_replay(campus, run["sequence"], run["results"], run["particles"])
    assert not replay.warnings
    state = AppState(EditSession(campus, None, readonly=True), replay=replay)
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        frames = c.get("/api/run").json()["frames"]
    assert [f["type"] for f in frames] == ["image", "image"]
    assert {f["event"]: f["cues"] for f in frames} == recorded
    assert all(f["cues_from"] == "file" for f in frames)

    # the viewer's re-run (same config and seed) reads the same cues and keeps them
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    again = load_replay(campus, run["sequence"], run["results"], config=cfg)
    assert again.source == "rerun" and not again.warnings
    assert {f["event"]: f["cues"] for f in again.frames} == recorded
    assert all(f["cues_from"] == "rerun" for f in again.frames)

    # an older particle file without cues: the sign pipeline reads the images again
    old = tmp_path / "old_particles.jsonl"
    old.write_text("".join(json.dumps({k: v for k, v in ln.items() if k != "cues"}) + "\n"
                           for ln in lines))
    reread = load_replay(campus, run["sequence"], run["results"], old, config=cfg)
    assert {f["event"]: f["cues"] for f in reread.frames} == recorded
    assert all(f["cues_from"] == "pipeline" for f in reread.frames)
    assert "does not record the cues of 2 image events" in reread.warnings[0]


def test_recorded_cues_that_are_malformed_name_file_and_line(tmp_path, campus):
    from signloc.errors import SignlocError
    from signloc.webapp.replay import load_replay

    (tmp_path / "seq.jsonl").write_text('{"type": "image", "path": "sign.png"}\n')
    (tmp_path / "res.jsonl").write_text(
        '{"event": 0, "node": 0, "x": 1.0, "y": 2.0, "z": 0.0, "heading": 0.5, '
        '"confidence": 0.3, "converged": false}\n')
    (tmp_path / "parts.jsonl").write_text(
        '{"event": 0, "nodes": [0], "mass": [1.0], "heading": [0.1], "concentration": [1.0], '
        '"cues": [{"label": "Canteen"}]}\n')
    with pytest.raises(SignlocError, match="needs a label and directions") as exc:
        load_replay(campus, tmp_path / "seq.jsonl", tmp_path / "res.jsonl", tmp_path / "parts.jsonl")
    assert "parts.jsonl:1:" in str(exc.value)


@pytest.mark.slow
def test_viewer_shows_a_plan_behind_the_run(tmp_path):
    run, state = plan_view(tmp_path)
    with running(state) as url:
        c = httpx.Client(base_url=url, headers={"X-Signloc-Token": state.token})
        g = _graph(c)
        assert g["readonly"] and g["replay"]
        (plan,) = g["plans"]
        assert plan["layer"] is None and (plan["width"], plan["height"]) == (1200, 1300)
        assert plan["affine"] == [[0.1, 0.0, 0.0], [0.0, -0.1, 0.0]]
        img = c.get("/" + plan["url"])
        assert img.status_code == 200 and img.content == run["plan"].read_bytes()
        assert len(c.get("/api/run").json()["frames"]) == 4
        # the plan's walls are known, so the validation checks edges against them
        assert c.get("/api/validate").json()["walls_checked"]


@pytest.mark.parametrize("extra, problem", [
    (["--plan", "{tmp}/plan.png"], "--plan needs --px-per-m"),
    (["--px-per-m", "10"], "--px-per-m goes with --plan"),
    (["--plan", "{tmp}/nope.png", "--px-per-m", "10"], "file not found"),
    (["--plan", "{tmp}/bad.png", "--px-per-m", "10"], "not a readable image"),
    (["--plan", "{tmp}/plan.png", "--px-per-m", "-3"], "--px-per-m must be a positive"),
    (["--venue", "{tmp}/none.toml"], "none.toml"),
])
@pytest.mark.slow
def test_view_refuses_a_bad_plan_before_replaying(tmp_path, extra, problem):
    from PIL import Image

    Image.new("RGB", (20, 20)).save(tmp_path / "plan.png")
    (tmp_path / "bad.png").write_bytes(b"not an image")
    cmd = ["view", "--sequence", "{tmp}/none.jsonl", "--results", "{tmp}/none.jsonl", *extra]
    r = subprocess.run([sys.executable, "-m", "signloc",
                        *[a.replace("{tmp}", str(tmp_path)) for a in cmd]],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and problem in r.stderr, r.stderr
    assert "none.jsonl" not in r.stderr  # the plan is checked first


@pytest.mark.slow
def test_view_command_serves_a_run(tmp_path):
    run = campus_run(tmp_path, signs=3)
    proc = subprocess.Popen([sys.executable, "-m", "signloc", "view", "--sequence",
                             str(run["sequence"]), "--results", str(run["results"]),
                             "--particle-summaries", str(run["particles"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().split(": ", 1)[1].strip()
        r = httpx.get(url.replace("/?", "/api/run?"), timeout=10)
        assert r.status_code == 200 and len(r.json()["frames"]) == 3
    finally:
        proc.terminate()
        proc.wait(10)


def test_delete_edge_and_move_to_another_floor(campus_app):
    c, state, _ = campus_app
    g = state.session.graph
    u, v = next((u, v) for u, v, d in g.g.edges(data=True)
                if d["kind"] == "path" and g.g.has_edge(v, u))
    r = c.post("/api/edit", json={"ops": [{"op": "delete_edge", "source": u, "target": v}]})
    assert r.status_code == 200 and not g.g.has_edge(u, v) and not g.g.has_edge(v, u)
    assert c.post("/api/edit", json={"ops": [{"op": "delete_edge", "source": u, "target": v}]}
                  ).status_code == 400
    c.post("/api/undo")
    assert g.g.has_edge(u, v) and g.g.has_edge(v, u)
    assert c.post("/api/edit", json={"ops": [{"op": "add_node", "id": u, "pos": [0, 0]}]}
                  ).json()["error"].endswith("already exists")
    # a node set to another floor leaves its floor node's hierarchy for the new one
    n = next(n for n, d in g.g.nodes(data=True) if d.get("floor") == "COM3_L1"
             and any(g.node(p)["kind"] == "floor" for p in g.g.predecessors(n)))
    old = next(p for p in g.g.predecessors(n) if g.node(p)["kind"] == "floor")
    c.post("/api/edit", json={"ops": [{"op": "set", "ids": [n],
                                       "attrs": {"floor": "COM3_B1"}}]})
    parents = [p for p in g.g.predecessors(n) if g.node(p)["kind"] == "floor"]
    assert len(parents) == 1 and parents[0] != old and g.node(parents[0])["floor"] == "COM3_B1"
    c.post("/api/undo")
    assert [p for p in g.g.predecessors(n) if g.node(p)["kind"] == "floor"] == [old]


def test_wall_check_on_a_real_venue_plan(shared_data):
    """TUM Physik I (yellow corridors, grey room walls): edges along corridors pass, edges
    through the building's outer wall or across rooms are flagged. (The hall edge 6–3 crosses
    a light-grey line drawn across the hall's entrance, which the image-chosen ink threshold
    of the floor-plan pipeline reads as a wall: it is not asserted either way.)"""
    import numpy as np

    from signloc.graph.model import NavGraph
    from signloc.webapp.plans import lone_plan
    from signloc.webapp.validate import wall_crossings

    image = shared_data / "floorplans" / "navigatum_roomfinder" / "rf175_physik1_garching_EG.png"
    plan = lone_plan(image, 4.9129)
    g = NavGraph()
    pixels = {0: (200, 359), 1: (400, 359), 2: (300, 440), 3: (300, 300), 4: (60, 100),
              5: (60, 300), 6: (300, 359)}
    for n, (c, r) in pixels.items():
        g.add_node(n, "intersection", list(plan.affine @ np.array([c, r, 1.0])) + [0.0])
    for u, v in [(0, 1), (6, 3), (6, 2), (4, 5)]:  # corridor, hall, outer wall, rooms
        g.add_path(u, v)
    found = wall_crossings(g, lambda layer, xy: plan.on_wall(xy))
    flagged = {tuple(sorted(i["nodes"])) for i in found}
    assert (2, 6) in flagged and (4, 5) in flagged  # the outer wall, across rooms
    assert (0, 1) not in flagged  # along the yellow corridor, past its lettering and rims


@pytest.mark.slow
def test_edit_refuses_a_port_in_use(tmp_path):
    import socket

    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    port = busy.getsockname()[1]
    try:
        r = subprocess.run([sys.executable, "-m", "signloc", "edit", "campus", "--port", str(port)],
                           capture_output=True, text=True, timeout=60)
    finally:
        busy.close()
    assert r.returncode == 2 and "cannot listen" in r.stderr and "Traceback" not in r.stderr
