"""Helpers for the NavGraphApp tests: a real uvicorn server on 127.0.0.1 in a thread,
a run (sequence, results, particle summaries) on the campus graph, Debian's Chromium."""

from __future__ import annotations

import contextlib
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage"]


@contextlib.contextmanager
def running(state):
    """Serve `state` on a free port of 127.0.0.1; yields the base URL (no token)."""
    import uvicorn

    from signloc.webapp.server import create_app

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(state), log_level="warning",
                                           lifespan="off"))
    th = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    th.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not th.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        th.join(10)
        sock.close()


def edit_state(path: Path, out: Path | None = None, plan: Path | None = None,
               px_per_m: float | None = None, floor: str | None = None):
    """The AppState `signloc edit PATH [--out] [--plan --px-per-m]` would serve."""
    import argparse

    from signloc.cli.edit_cmd import open_for_edit

    args = argparse.Namespace(graph=str(path), out=str(out) if out else None,
                              plan=str(plan) if plan else None, px_per_m=px_per_m,
                              floor=floor, venue=None)
    return open_for_edit(args)


def campus_json(tmp: Path) -> Path:
    """A writable copy of the bundled campus graph as plain JSON."""
    from signloc.graph.io_json import write_json
    from signloc.graph.load import load_graph

    path = tmp / "campus.json"
    write_json(load_graph("campus"), path)
    return path


def campus_run(tmp: Path, signs: int = 5, seed: int = 3) -> dict[str, Path]:
    """Simulate one campus sequence and localize it, recording particle summaries."""
    from signloc.cli import main
    from signloc.graph.load import load_graph
    from signloc.sim.simulate import simulate_to_dir

    seq = simulate_to_dir(load_graph("campus"), tmp / "seqs", n=1, signs=signs, seed=seed)[0]
    res, parts = tmp / "res.jsonl", tmp / "particles.jsonl"
    assert main(["localize", "--sequence", str(seq), "--out", str(res),
                 "--particles-out", str(parts)]) == 0
    return {"sequence": seq, "results": res, "particles": parts}


def view_state(argv: list[str]):
    """The AppState `signloc view ARGV...` would serve (parsed by the real command line)."""
    from signloc.cli import build_parser
    from signloc.cli.edit_cmd import open_for_view

    return open_for_view(build_parser().parse_args(["view", *argv]))


#: Where the marker block of `plan_run`'s plan lies, in graph metres (x0, x1, y0, y1).
PLAN_MARK = (112.0, 118.0, -8.0, -2.0)
PLAN_PX_PER_M = 10.0


def plan_run(tmp: Path) -> dict[str, Path]:
    """A street grid drawn on a 120 m × 130 m plan image (10 px/m, pixel (0, 0) at the
    origin, y north: the graph lies at y < 0), a simulated run on it with particle
    summaries. The plan is pale with the streets drawn and a magenta block at `PLAN_MARK`."""
    from PIL import Image, ImageDraw

    from signloc.cli import main
    from signloc.graph.io_json import write_json
    from signloc.sim.generate import street_grid
    from signloc.sim.simulate import simulate_to_dir

    g = street_grid(6, 6, places=10, seed=0)
    for _, d in g.g.nodes(data=True):
        x, y, z = d["pos"]
        d["pos"] = [x, y - 115.0, z]
    graph = tmp / "grid.json"
    write_json(g, graph)
    k = PLAN_PX_PER_M
    im = Image.new("RGB", (1200, 1300), (250, 246, 225))
    draw = ImageDraw.Draw(im)
    for u, v in g.g.edges():
        (x0, y0, _), (x1, y1, _) = g.node(u)["pos"], g.node(v)["pos"]
        draw.line([(x0 * k, -y0 * k), (x1 * k, -y1 * k)], fill=(150, 150, 150), width=30)
    mx0, mx1, my0, my1 = PLAN_MARK
    draw.rectangle([mx0 * k, -my1 * k, mx1 * k, -my0 * k], fill=(255, 0, 255))
    plan = tmp / "plan.png"
    im.save(plan)
    seq = simulate_to_dir(g, tmp / "seqs", n=1, signs=4, seed=2)[0]
    res, parts = tmp / "grid_res.jsonl", tmp / "grid_particles.jsonl"
    assert main(["localize", "--graph", str(graph), "--sequence", str(seq), "--out", str(res),
                 "--particles-out", str(parts)]) == 0
    return {"graph": graph, "plan": plan, "sequence": seq, "results": res, "particles": parts}


def plan_view(tmp: Path):
    """`plan_run`'s run and the AppState of `signloc view` over it with its plan."""
    run = plan_run(tmp)
    return run, view_state(["--graph", str(run["graph"]), "--sequence", str(run["sequence"]),
                            "--results", str(run["results"]),
                            "--particle-summaries", str(run["particles"]),
                            "--plan", str(run["plan"]), "--px-per-m", str(PLAN_PX_PER_M)])


OFFLINE = 'sign_parser.plugin="offline"'


def image_run(tmp: Path, signs: int = 2, seed: int = 11) -> dict:
    """A campus run whose signs are rendered images read by the real sign pipeline (PP-OCR,
    text-cluster, the offline parser), localized with particle summaries; also returns the
    cues each image shows (``truth``, by event index)."""
    from signloc.cli import main
    from signloc.graph.load import load_graph
    from signloc.sequence import write_sequence
    from signloc.sim.render_signs import render_sequence_images
    from signloc.sim.simulate import simulate

    graph = load_graph("campus")
    seq = simulate(graph, n=1, signs=signs, noise="clean", seed=seed)[0]
    events = render_sequence_images(seq, graph, tmp / "frames", seed=3)
    truth = {i: e["truth"] for i, e in enumerate(events) if "truth" in e}
    seq_path = tmp / "img_seq.jsonl"
    write_sequence(seq_path, [{k: v for k, v in e.items() if k != "truth"} for e in events])
    res, parts = tmp / "img_res.jsonl", tmp / "img_particles.jsonl"
    assert main(["localize", "--sequence", str(seq_path), "--out", str(res),
                 "--particles-out", str(parts), "--set", OFFLINE]) == 0
    return {"sequence": seq_path, "results": res, "particles": parts, "truth": truth}


@contextlib.contextmanager
def chromium_page(width: int = 1400, height: int = 850):
    """A page of Debian's Chromium (headless, fresh profile) driven by Playwright."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} not found: `make test` installs Debian's chromium (apt-get)")
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="signloc-chromium-")
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
                viewport={"width": width, "height": height})
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.errors = errors
            try:
                yield page
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def not_blank(png: bytes) -> tuple[float, int]:
    """(share of non-background pixels, number of distinct colours) of a screenshot."""
    import io

    import numpy as np
    from PIL import Image

    arr = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    bg = np.all(arr >= 245, axis=2)
    colours = len(np.unique(arr.reshape(-1, 3)[::7], axis=0))
    return float(1 - bg.mean()), colours
