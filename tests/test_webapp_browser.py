"""NavGraphApp in a real browser (Debian's Chromium through Playwright), as a user works:
drag a node, draw an edge, edit a label, undo/redo, box-select and move, validate, search,
save, reload; step through a localization run in the viewer.

Set SIGNLOC_SCREENSHOTS=DIR to keep the screenshots.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from signloc.graph.io_json import read_json
from tests.webapp_helpers import (
    campus_json,
    campus_run,
    chromium_page,
    edit_state,
    image_run,
    not_blank,
    plan_view,
    running,
)

pytestmark = pytest.mark.slow


def _shot(page, tmp_path: Path, name: str) -> bytes:
    png = page.screenshot()
    keep = os.environ.get("SIGNLOC_SCREENSHOTS")
    target = Path(keep) if keep else tmp_path
    target.mkdir(parents=True, exist_ok=True)
    (target / f"{name}.png").write_bytes(png)
    share, colours = not_blank(png)
    assert share > 0.04 and colours > 20, f"{name}: looks blank ({share:.3f}, {colours} colours)"
    return png


def _open(page, url: str, token: str) -> None:
    page.goto(f"{url}/?token={token}")
    page.wait_for_function("window.app && (window.app.ready || window.app.error)", timeout=30000)
    assert page.evaluate("window.app.error || null") is None


def _lonely_node(page, layer="outdoor", kinds=("intersection",), exclude=(), near=None):
    """A node of the layer on screen, at least 30 px from any other node (the nearest to
    node `near` when given)."""
    return page.evaluate("""([layer, kinds, exclude, near]) => {
      const r = document.getElementById('map').getBoundingClientRect();
      const ns = (app.byLayer.get(layer) || []).map(n => [n, app.screenOf(n.id)]);
      if (near !== null) { const c = app.screenOf(near);
        ns.sort((u, v) => Math.hypot(u[1][0] - c[0], u[1][1] - c[1]) - Math.hypot(v[1][0] - c[0], v[1][1] - c[1])); }
      const inside = ([n, p]) => p[0] > r.left + 60 && p[0] < r.right - 120 && p[1] > r.top + 60 && p[1] < r.bottom - 60;
      for (const [n, p] of ns) {
        if (!kinds.includes(n.kind) || exclude.includes(n.id) || !inside([n, p])) continue;
        if (ns.every(([m, q]) => m === n || Math.hypot(q[0] - p[0], q[1] - p[1]) > 30)) return n.id;
      }
      return null; }""", [layer, list(kinds), list(exclude), near])


def _wait_rev(page, rev: int) -> None:
    page.wait_for_function(f"window.app.rev >= {rev}", timeout=10000)


def test_editor_user_flow(tmp_path):
    path = campus_json(tmp_path)
    state = edit_state(path)
    graph = state.session.graph
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        _shot(page, tmp_path, "editor_campus")

        # drag a node 60 px right and 40 px down
        a = _lonely_node(page)
        assert a is not None
        x0, y0, z0 = graph.node(a)["pos"]
        sx, sy = page.evaluate("(id) => app.screenOf(id)", a)
        scale = page.evaluate("app.view.s")
        page.mouse.move(sx, sy)
        page.mouse.down()
        page.mouse.move(sx + 30, sy + 20, steps=4)
        page.mouse.move(sx + 60, sy + 40, steps=4)
        page.mouse.up()
        _wait_rev(page, 1)
        x1, y1, z1 = graph.node(a)["pos"]
        assert x1 - x0 == pytest.approx(60 / scale, rel=0.02)
        assert y1 - y0 == pytest.approx(-40 / scale, rel=0.02) and z1 == z0

        # draw an edge between the moved node and another one
        b = _lonely_node(page, exclude=[a] + list(graph.g.successors(a)), near=a)
        assert b is not None and not graph.g.has_edge(a, b)
        page.click("button[data-tool=edge]")
        for n in (a, b):
            px, py = page.evaluate("(id) => app.screenOf(id)", n)
            page.mouse.click(px, py)
        _wait_rev(page, 2)
        assert graph.g.edges[a, b]["kind"] == "path" and graph.g.has_edge(b, a)
        page.keyboard.press("Escape")
        page.click("button[data-tool=select]")

        # edit b's label in the properties panel
        px, py = page.evaluate("(id) => app.screenOf(id)", b)
        page.mouse.click(px, py)
        page.fill("#props input[name=label]", "Fountain Junction")
        page.fill("#props input[name=aliases]", "Fountain, FJ")
        page.click("#apply")
        _wait_rev(page, 3)
        assert graph.node(b)["label"] == "Fountain Junction"
        assert graph.node(b)["aliases"] == ["Fountain", "FJ"]

        # undo (button) and redo (keyboard)
        page.click("#undo")
        _wait_rev(page, 4)
        assert "label" not in graph.node(b)
        page.mouse.click(5, 300)  # focus the page, not an input
        page.keyboard.press("Control+y")
        _wait_rev(page, 5)
        assert graph.node(b)["label"] == "Fountain Junction"

        # search finds it; clicking the hit selects it
        page.fill("#search", "fountain")
        page.click("#results li")
        assert page.evaluate("[...app.sel]") == [f"i{b}"]
        # the jump zoomed in on b: zoom out with the wheel until a is in view again
        box = page.locator("#map").bounding_box()
        for _ in range(8):
            pa = page.evaluate("(id) => app.screenOf(id)", a)
            if box["x"] + 40 < pa[0] < box["x"] + box["width"] - 40 and \
                    box["y"] + 40 < pa[1] < box["y"] + box["height"] - 40:
                break
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.wheel(0, 300)
            page.wait_for_timeout(50)
        scale = page.evaluate("app.view.s")

        # box-select (shift-drag) around a and b, then move both by dragging one
        pa = page.evaluate("(id) => app.screenOf(id)", a)
        pb = page.evaluate("(id) => app.screenOf(id)", b)
        lo = (min(pa[0], pb[0]) - 12, min(pa[1], pb[1]) - 12)
        hi = (max(pa[0], pb[0]) + 12, max(pa[1], pb[1]) + 12)
        page.keyboard.down("Shift")
        page.mouse.move(*lo)
        page.mouse.down()
        page.mouse.move(*hi, steps=5)
        page.mouse.up()
        page.keyboard.up("Shift")
        selected = page.evaluate("app.sel.size")
        assert selected >= 2, (page.evaluate("[...app.sel]"), a, b, pa, pb, lo, hi)
        before = {k: list(graph.node(k)["pos"]) for k in (a, b)}
        page.mouse.move(*pa)
        page.mouse.down()
        page.mouse.move(pa[0], pa[1] + 30, steps=5)
        page.mouse.up()
        _wait_rev(page, 6)
        for k in (a, b):
            assert graph.node(k)["pos"][1] - before[k][1] == pytest.approx(-30 / scale, rel=0.05)

        # validation: the panel lists problems; a click jumps to one
        page.click("#validate")
        page.wait_for_selector("#issues li")
        page.click("#issues li >> nth=0")
        assert page.evaluate("app.sel.size") >= 1

        # another floor
        page.select_option("#layer", "COM 3/COM3_L1")
        _shot(page, tmp_path, "editor_com3_l1")

        page.click("#save")
        page.wait_for_function("document.getElementById('status').textContent.startsWith('saved')")
        assert page.errors == []

        # reload: the page shows the saved graph
        _open(page, url, state.token)
        assert page.evaluate("(id) => app.nodes.get('i' + id).label", b) == "Fountain Junction"
    saved = read_json(path)
    assert saved.node(b)["label"] == "Fountain Junction" and saved.g.has_edge(a, b)
    assert saved.node(a)["pos"] == pytest.approx(graph.node(a)["pos"])
    assert (path.parent / "campus.json.bak").exists()


def test_two_tabs_cannot_lose_each_others_edits(tmp_path):
    state = edit_state(campus_json(tmp_path))
    with running(state) as url, chromium_page() as one:
        two = one.context.new_page()  # a second tab of the same browser
        _open(one, url, state.token)
        _open(two, url, state.token)
        one.evaluate("edit([{op: 'set', ids: [0], attrs: {label: 'from tab one'}}])")
        _wait_rev(one, 1)
        two.evaluate("edit([{op: 'set', ids: [0], attrs: {label: 'from tab two'}}])")
        two.wait_for_function("document.getElementById('status').classList.contains('error')")
        assert "another tab" in two.inner_text("#status")
        assert state.session.graph.node(0)["label"] == "from tab one"
        # tab two reloaded the graph and can edit on top of it
        two.wait_for_function("window.app.rev === 1")
        assert two.evaluate("app.nodes.get('i0').label") == "from tab one"


def test_draw_from_scratch_over_a_real_plan_in_the_browser(tmp_path, shared_data):
    # a real venue plan (TUM Physik I, ground floor; 4.9129 px/m from its georeference)
    plan = shared_data / "floorplans" / "navigatum_roomfinder" / "rf175_physik1_garching_EG.png"
    ppm = 4.9129
    out = tmp_path / "drawn.json"
    state = edit_state(out, plan=plan, px_per_m=ppm, floor="EG")
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        _shot(page, tmp_path, "editor_real_plan")
        page.click("button[data-tool=edge]")
        box = page.locator("#map").bounding_box()
        # click along a line: each click adds a node joined to the previous one
        for i in range(4):
            page.mouse.click(box["x"] + box["width"] * (0.25 + 0.15 * i), box["y"] + box["height"] / 2)
            _wait_rev(page, 2 * i + 1)
        _shot(page, tmp_path, "editor_from_scratch")
        page.keyboard.press("Control+s")
        page.wait_for_function("document.getElementById('status').textContent.startsWith('saved')")
        page.click("#validate")
        page.wait_for_selector("#issue-counts div")
        assert "(no wall mask)" not in page.inner_text("#issue-counts")
    g = read_json(out)
    assert len(g) == 4 and g.counts()["summary"]["walkable_edges"] == 6
    assert {d["floor"] for _, d in g.g.nodes(data=True)} == {"EG"}
    xs = sorted(d["pos"][0] for _, d in g.g.nodes(data=True))
    assert 0 < xs[0] < xs[-1] < 799 / ppm  # on the plan, in metres
    assert g.meta["plan"] == {"image": plan.name, "px_per_m": ppm}


def test_viewer_steps_through_a_run(tmp_path, campus):
    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    run = campus_run(tmp_path)
    replay = load_replay(campus, run["sequence"], run["results"], run["particles"])
    state = AppState(EditSession(campus, None, readonly=True), replay=replay)
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        assert page.inner_text("#frame-label") == "1 / 5"
        assert page.locator("#tools").is_hidden() and page.locator("#timeline").is_visible()
        assert "cues" in page.inner_text("#frame")
        png = _shot(page, tmp_path, "viewer_first")
        import io

        import numpy as np
        from PIL import Image

        arr = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
        orange = (arr[..., 0] > 200) & (abs(arr[..., 1] - 160) < 50) & (arr[..., 2] < 90)
        assert orange.sum() > 50, "particles are drawn"
        page.click("#next")
        page.wait_for_function("document.getElementById('frame-label').textContent === '2 / 5'")
        page.click("#play")
        page.wait_for_function("document.getElementById('frame-label').textContent === '5 / 5'",
                               timeout=15000)
        page.wait_for_function("document.getElementById('play').textContent === 'Play'")
        last = replay.frames[-1]
        text = page.inner_text("#frame")
        assert f"node {last['estimate']['node']}" in text
        assert ("converged" in text) == last["converged"]
        _shot(page, tmp_path, "viewer_last")
        assert page.errors == []


def test_viewer_shows_an_image_events_cues(tmp_path, campus):
    """Sign images read by the real pipeline during `localize`: the panel shows the image
    and the cues read from it, and a cue's place is a click away."""
    from signloc.webapp.replay import load_replay
    from signloc.webapp.server import AppState
    from signloc.webapp.session import EditSession

    run = image_run(tmp_path)
    replay = load_replay(campus, run["sequence"], run["results"], run["particles"])
    state = AppState(EditSession(campus, None, readonly=True), replay=replay)
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        for k, f in enumerate(replay.frames):
            if k:
                page.click("#next")
                page.wait_for_function(f"document.getElementById('frame-label').textContent === '{k + 1} / 2'")
            text = page.inner_text("#frame")
            assert "(image)" in text and "read from the image by the sign pipeline" in text
            assert f["cues"] and all(c["label"] in text for c in f["cues"])
            raw = next(c["raw"] for c in f["cues"] if c["raw"] != c["label"])
            assert f"read “{raw}”" in text
            page.wait_for_function("() => { const i = document.querySelector('#frame img');"
                                   " return i && i.complete && i.naturalWidth > 0; }")
        _shot(page, tmp_path, "viewer_image_cues")
        # a click on a cue shows the place its label snapped to
        place = replay.frames[-1]["cues"][0]["place"]
        page.click("#frame .cue[data-place='0']")
        assert page.evaluate("[...app.sel]") == [("i" if isinstance(place, int) else "s") + str(place)]
        sx, sy = page.evaluate("(id) => app.screenOf(id)", place)
        box = page.locator("#map").bounding_box()
        assert abs(sx - (box["x"] + box["width"] / 2)) < 2 and abs(sy - (box["y"] + box["height"] / 2)) < 2
        assert page.errors == []


def test_dragging_draws_only_the_dragged_nodes(tmp_path):
    """A drag draws the rest of the graph once, then per frame only the dragged nodes and
    their edges over it; what it shows equals a full drawing of the same state."""
    import io

    import numpy as np
    from PIL import Image

    state = edit_state(campus_json(tmp_path))
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        a = _lonely_node(page)
        b = _lonely_node(page, exclude=[a])
        sx, sy = page.evaluate("(id) => app.screenOf(id)", a)
        page.mouse.click(sx, sy)
        bx, by = page.evaluate("(id) => app.screenOf(id)", b)
        page.keyboard.down("Shift")
        page.mouse.click(bx, by)
        page.keyboard.up("Shift")
        assert page.evaluate("app.sel.size") == 2
        page.mouse.move(sx, sy)
        page.mouse.down()
        page.evaluate("() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok)))")
        before = page.evaluate("app.staticDraws")
        for i in range(1, 21):
            page.mouse.move(sx + 4 * i, sy + 2 * i)
            page.evaluate("() => new Promise(requestAnimationFrame)")
        frames = page.evaluate("app.drawCount")
        assert page.evaluate("app.staticDraws") - before <= 1, "a drag frame redrew everything"
        assert page.evaluate("(id) => app.screenOf(id)", a) == pytest.approx([sx + 80, sy + 40], abs=0.5)
        cheap = page.screenshot()
        page.evaluate("() => { const d = app.drag; app.drag = null; draw(); app.drag = d; }")
        full = page.screenshot()
        assert page.evaluate("app.drawCount") > frames
        page.mouse.up()
        _wait_rev(page, 1)
        assert page.errors == []
    a1, a2 = (np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int) for png in (cheap, full))
    differ = np.abs(a1 - a2).max(axis=2) > 40
    assert differ.mean() < 0.002, f"{differ.sum()} pixels differ from a full drawing"
    (tmp_path / "drag.png").write_bytes(cheap)


def test_draw_and_replace_a_places_polygon(tmp_path):
    from shapely import wkt
    from shapely.geometry import Point

    path = campus_json(tmp_path)
    state = edit_state(path)
    graph = state.session.graph
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        a = next(n for n, d in graph.g.nodes(data=True)
                 if d["kind"] == "place" and d.get("floor") == "COM3_L1" and d.get("polygon"))
        old = graph.node(a)["polygon"]
        x, y, _ = graph.node(a)["pos"]
        page.evaluate("([id, x, y]) => { jumpTo('COM 3/COM3_L1', x, y, [id]); app.view.s = 8; redraw(); }",
                      [a, x, y])
        sx, sy = page.evaluate("(id) => app.screenOf(id)", a)
        assert page.inner_text("#draw-poly") == "Redraw polygon"
        page.click("#draw-poly")
        corners = [(-40, -30), (40, -30), (40, 30)]
        for dx, dy in corners:
            page.mouse.click(sx + dx, sy + dy)
        page.mouse.dblclick(sx - 40, sy + 30)  # the last vertex; closes the polygon
        _wait_rev(page, 1)
        poly = wkt.loads(graph.node(a)["polygon"])
        scale = page.evaluate("app.view.s")
        assert len(poly.exterior.coords) == 5  # 4 vertices, closed
        assert poly.area == pytest.approx(80 * 60 / scale ** 2, rel=0.02)
        assert poly.contains(Point(graph.node(a)["pos"][:2]))
        assert page.evaluate("(id) => app.nodes.get('i' + id).rings[0].length", a) == 5
        _shot(page, tmp_path, "editor_polygon")

        # undo brings the old polygon back, redo the drawn one
        page.keyboard.press("Control+z")
        _wait_rev(page, 2)
        assert graph.node(a).get("polygon") == old
        page.keyboard.press("Control+y")
        _wait_rev(page, 3)
        assert wkt.loads(graph.node(a)["polygon"]).equals(poly)

        # P starts drawing again; Escape cancels without an edit; a polygon needs 3 vertices
        page.keyboard.press("p")
        page.mouse.click(sx - 10, sy - 10)
        page.mouse.dblclick(sx + 10, sy - 10)
        assert "at least 3 vertices" in page.inner_text("#status")
        page.keyboard.press("Escape")
        assert page.evaluate("app.poly") is None and page.evaluate("app.rev") == 3

        # a polygon whose edges cross is refused by the server, the graph keeps its polygon
        page.click("#draw-poly")
        for dx, dy in [(-30, -30), (30, 30), (30, -30)]:
            page.mouse.click(sx + dx, sy + dy)
        page.mouse.dblclick(sx - 30, sy + 30)
        page.wait_for_function("document.getElementById('status').textContent.includes('Self-intersection')")
        assert wkt.loads(graph.node(a)["polygon"]).equals(poly)

        # remove it, undo that, save
        page.click("#del-poly")
        _wait_rev(page, 4)
        assert "polygon" not in graph.node(a)
        page.keyboard.press("Control+z")
        _wait_rev(page, 5)
        page.keyboard.press("Control+s")
        page.wait_for_function("document.getElementById('status').textContent.startsWith('saved')")
        assert page.errors == []
    assert wkt.loads(read_json(path).node(a)["polygon"]).equals(poly)


def _pixel(png: bytes, x: float, y: float) -> tuple[int, int, int]:
    import io

    from PIL import Image

    return Image.open(io.BytesIO(png)).convert("RGB").getpixel((round(x), round(y)))


def test_viewer_draws_the_plan_behind_the_run(tmp_path):
    from tests.webapp_helpers import PLAN_MARK

    run, state = plan_view(tmp_path)
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        page.wait_for_function("app.plans.length === 1 && app.plans[0].img.complete")
        page.evaluate("() => { app.view.s = 6; redraw(); }")
        page.wait_for_timeout(100)
        png = _shot(page, tmp_path, "viewer_plan")
        # the plan's magenta block shows where its pixels say it lies, under the run
        mx0, mx1, my0, my1 = PLAN_MARK
        centre = page.evaluate("([x, y]) => { app.view.cx = x; app.view.cy = y; redraw(); "
                               "const r = document.getElementById('map').getBoundingClientRect();"
                               " return [r.left + app.cw / 2, r.top + app.ch / 2]; }",
                               [(mx0 + mx1) / 2, (my0 + my1) / 2])
        page.wait_for_timeout(100)
        png = page.screenshot()
        r, g, b = _pixel(png, *centre)
        assert r > 230 and g < 90 and b > 230, (r, g, b)
        off = _pixel(png, centre[0] + 6 * 6, centre[1])  # 6 m east: the plan's background
        assert off[1] > 200, off
        # the estimate is drawn over the plan
        page.click("#next")
        page.wait_for_function("document.getElementById('frame-label').textContent === '2 / 4'")
        _shot(page, tmp_path, "viewer_plan_frame2")
        assert page.errors == []


def test_connect_floors_and_delete_in_the_browser(tmp_path):
    state = edit_state(campus_json(tmp_path))
    graph = state.session.graph
    with running(state) as url, chromium_page() as page:
        _open(page, url, state.token)
        page.select_option("#layer", "COM 3/COM3_L1")
        page.evaluate("fit(app.byLayer.get(app.layer))")
        p = _lonely_node(page, layer="COM 3/COM3_L1", kinds=("place",))
        page.mouse.click(*page.evaluate("(id) => app.screenOf(id)", p))
        page.fill("#props input[name=category]", "escalator")
        page.click("#apply")
        _wait_rev(page, 1)
        assert graph.is_vertical_place(p)
        # the selection stays while switching floors: shift-click a node one floor down
        page.select_option("#layer", "COM 3/COM3_B1")
        page.evaluate("fit(app.byLayer.get(app.layer))")
        q = _lonely_node(page, layer="COM 3/COM3_B1")
        page.keyboard.down("Shift")
        page.mouse.click(*page.evaluate("(id) => app.screenOf(id)", q))
        page.keyboard.up("Shift")
        page.click("#connect")
        _wait_rev(page, 2)
        assert graph.is_walkable_edge(p, q) and graph.is_walkable_edge(q, p)
        assert graph.is_vertical_edge(p, q)
        # delete q with the Delete key, then undo brings it back with its edges
        page.mouse.click(*page.evaluate("(id) => app.screenOf(id)", q))
        degree = graph.g.degree(q)
        page.keyboard.press("Delete")
        _wait_rev(page, 3)
        assert q not in graph
        page.keyboard.press("Control+z")
        _wait_rev(page, 4)
        assert q in graph and graph.g.degree(q) == degree and graph.g.has_edge(p, q)
        _shot(page, tmp_path, "editor_connect")
        assert page.errors == []
