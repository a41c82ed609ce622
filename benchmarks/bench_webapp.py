"""NavGraphApp in Debian's Chromium: load time of the campus graph and of a generated
10k-node street grid (page open → graph drawn), and frame times while panning and while
dragging a node.

Targets (issue 10): campus ≤ 1 s, 10k nodes ≤ 3 s, panning without stalls.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from signloc.graph.io_json import write_json
from signloc.sim.generate import street_grid
from tests.webapp_helpers import campus_json, chromium_page, edit_state, running

REPEAT = 5


def _load_s(page, url: str) -> float:
    t0 = time.perf_counter()
    page.goto(url)
    page.wait_for_function("window.app && window.app.ready", timeout=60000)
    return time.perf_counter() - t0


def _pan(page, steps: int = 120) -> dict:
    """Drag the map across the canvas; returns per-frame draw times and frame intervals."""
    box = page.locator("#map").bounding_box()
    page.evaluate("""() => { window._frames = []; let last = performance.now();
      const tick = (t) => { window._frames.push([t - last, app.lastDrawMs]); last = t;
        if (window._frames.length < 100000) window._raf = requestAnimationFrame(tick); };
      window._raf = requestAnimationFrame(tick); }""")
    # start the drag on an empty spot near a corner (pan, not a node drag)
    x, y = box["x"] + 5, box["y"] + 5
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(steps):
        page.mouse.move(x + 4 * i, y + 3 * i)
    page.mouse.up()
    frames = page.evaluate("() => { cancelAnimationFrame(window._raf); return window._frames; }")
    draws = [d for _, d in frames[1:]]
    gaps = [g for g, _ in frames[1:]]
    return {"frames": len(frames), "draw_ms_median": statistics.median(draws),
            "draw_ms_p95": sorted(draws)[int(0.95 * (len(draws) - 1))],
            "draw_ms_max": max(draws), "frame_interval_ms_median": statistics.median(gaps)}


def _drag(page, steps: int = 60) -> dict:
    """Drag one node (near the canvas centre) across the map; per-frame draw times."""
    node = page.evaluate("""() => { const r = document.getElementById('map').getBoundingClientRect();
      const c = [r.left + r.width / 2, r.top + r.height / 2]; let best = null, bd = Infinity;
      for (const n of app.byLayer.get(app.layer) || []) { if (n.kind !== 'intersection') continue;
        const p = app.screenOf(n.id), d = Math.hypot(p[0] - c[0], p[1] - c[1]);
        if (d < bd) { bd = d; best = n.id; } } return best; }""")
    x, y = page.evaluate("(id) => app.screenOf(id)", node)
    page.mouse.move(x, y)
    page.mouse.down()
    page.evaluate("() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok)))")
    draws = []
    for i in range(1, steps + 1):
        page.mouse.move(x + 2 * i, y + i)
        draws.append(page.evaluate("() => new Promise((ok) => requestAnimationFrame(() => "
                                   "requestAnimationFrame(() => ok(app.lastDrawMs))))"))
    page.mouse.up()
    page.evaluate("() => new Promise((ok) => setTimeout(ok, 300))")  # the move's edit
    later = draws[1:]  # the first frame also draws the background once
    return {"frames": len(draws), "first_frame_ms": draws[0],
            "draw_ms_median": statistics.median(later),
            "draw_ms_p95": sorted(later)[int(0.95 * (len(later) - 1))], "draw_ms_max": max(later)}


def _bench_graph(path: Path) -> dict:
    state = edit_state(path)
    with running(state) as base, chromium_page() as page:
        url = f"{base}/?token={state.token}"
        _load_s(page, url)  # warm-up
        loads = [_load_s(page, url) for _ in range(REPEAT)]
        in_page = page.evaluate("app.loadMs")
        pan = _pan(page)
        drag = _drag(page)
        full = page.evaluate("""() => { const t = [];
          for (let i = 0; i < 10; i++) { const t0 = performance.now(); drawStatic(1);
            ctx.getImageData(0, 0, 1, 1); t.push(performance.now() - t0); }
          t.sort((a, b) => a - b); return t[5]; }""")
        assert not page.errors, page.errors
    return {"nodes": len(state.session.graph), "edges": state.session.graph.g.number_of_edges(),
            "load_s_median": statistics.median(loads), "load_s_max": max(loads),
            "in_page_ms_last": in_page, "full_draw_ms_median": full, "pan": pan,
            "drag": drag}


def main(out_dir: Path) -> dict:
    from tests.webapp_helpers import CHROMIUM

    if not Path(CHROMIUM).exists():
        return {"skipped": f"{CHROMIUM} not installed (apt-get install chromium)"}
    tmp = Path(tempfile.mkdtemp(prefix="bench-webapp-"))
    grid = tmp / "grid10k.json"
    write_json(street_grid(100, 100, places=200, seed=0), grid)
    return {"browser": "Debian chromium (headless, --disable-gpu)", "repeat": REPEAT,
            "campus": _bench_graph(campus_json(tmp)), "grid_10k": _bench_graph(grid)}


if __name__ == "__main__":
    import json

    print(json.dumps(main(Path("bench-out")), indent=2))
