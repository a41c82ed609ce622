"""The live service over HTTP on loopback (a real `signloc serve` process):

- one session, sequential, three rounds (medians reported): latency of sign, action and
  odometry events as the client sees it (target p99 ≤ 5 ms), the service's own time and its
  event loop's CPU time on each (its Server-Timing header: the CPU time is what a request
  costs even on a busy machine) and the whole service process's CPU time per event;
- load: 20 sessions × 200 events at once, one client thread each (p50/p99 per event type,
  throughput, errors);
- image events: latency minus the sign pipeline's own time on the same frame (target ≤ 10 ms);
- soak: memory of the service while sessions keep posting, for SIGNLOC_BENCH_SOAK_S seconds
  (default 20; 1800 for the 30-minute run).
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from signloc.client import Client
from signloc.graph.load import load_graph
from signloc.service.process import ServiceProcess
from signloc.sim.simulate import simulate


def _stats(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"n": int(a.size), "p50_ms": round(float(np.median(a)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3), "max_ms": round(float(a.max()), 3)}


def _events(graph, n_sessions: int, per_session: int, seed: int) -> list[list[dict]]:
    out = []
    for k in range(n_sessions):
        motion = "odometry" if k % 2 else "actions"
        evs: list[dict] = []
        s = seed + k
        while len(evs) < per_session:
            evs += simulate(graph, n=1, signs=10, motion=motion, seed=s)[0]
            s += 1000
        out.append([{**e, "t": i * 0.1} for i, e in enumerate(evs[:per_session])])
    return out


def _drive(url: str, sid: str, events: list[dict], lat: dict[str, list[float]], errors: list[str],
           served: dict[str, list[float]] | None = None,
           cpu: dict[str, list[float]] | None = None) -> None:
    """Post `events` one after the other: latency per type seen by the client (and in
    `served` and `cpu`, the service's own time and CPU time on each, from its Server-Timing
    header)."""
    with Client(url) as c:
        for ev in events:
            t0 = time.perf_counter()
            try:
                c.event(sid, ev)
            except Exception as exc:  # counted, reported
                errors.append(f"{type(exc).__name__}: {exc}")
                continue
            lat.setdefault(ev["type"], []).append((time.perf_counter() - t0) * 1e3)
            if served is not None and c.last_server_ms is not None:
                served.setdefault(ev["type"], []).append(c.last_server_ms)
            if cpu is not None and c.last_server_cpu_ms is not None:
                cpu.setdefault(ev["type"], []).append(c.last_server_cpu_ms)


def _single_round(svc: ServiceProcess, graph, seed: int) -> dict:
    """Sequential events of one session at a time: per type the latency the client sees and
    the service's own time (request received to answer sent), and the service's CPU time
    per event (its work, steadier than latency on a loaded machine)."""
    evs = _events(graph, 2, 400, seed=seed)
    lat: dict[str, list[float]] = {}
    served: dict[str, list[float]] = {}
    used: dict[str, list[float]] = {}
    errors: list[str] = []
    cpu = 0.0
    with Client(svc.url) as c:
        for k, seq in enumerate(evs):
            sid = c.create_session(id=f"single-{k}", odometry=bool(k % 2))["id"]
            _drive(svc.url, sid, seq[:20], {}, errors)  # warm up
            c0 = svc.cpu_s()
            _drive(svc.url, sid, seq[20:], lat, errors, served, used)
            cpu += svc.cpu_s() - c0
            c.delete_session(sid)
    n = sum(len(v) for v in lat.values())
    out: dict = {"errors": len(errors), "service_cpu_ms_per_event": round(cpu * 1e3 / max(n, 1), 3)}
    for t, v in sorted(lat.items()):
        srv = _stats(served.get(t, [float("nan")]))
        own = _stats(used.get(t, [float("nan")]))
        out[t] = {**_stats(v), "server_p50_ms": srv["p50_ms"], "server_p99_ms": srv["p99_ms"],
                  "server_cpu_p50_ms": own["p50_ms"], "server_cpu_p99_ms": own["p99_ms"]}
    return out


def _single(svc: ServiceProcess, graph, rounds: int = 3) -> dict:
    """`rounds` single-session rounds (fresh events each); the median of each figure over
    them, and the rounds themselves (on a loaded machine one round's p99 is noise)."""
    runs = [_single_round(svc, graph, seed=100 + 7 * r) for r in range(rounds)]
    med: dict = {"rounds": rounds, "errors": sum(r["errors"] for r in runs),
                 "service_cpu_ms_per_event": _median(r["service_cpu_ms_per_event"] for r in runs)}
    for t in ("action", "odometry", "sign"):
        if all(t in r for r in runs):
            med[t] = {k: _median(r[t][k] for r in runs) for k in runs[0][t] if k != "n"}
    return {"median": med, "runs": runs}


def _median(values) -> float:
    return round(float(np.median(list(values))), 3)


def _first_events(svc: ServiceProcess, sessions: int = 5) -> dict:
    """A new session's first action and first odometry increment (what a robot joining
    waits, and every other session with it while the service builds what they need)."""
    lat: dict[str, list[float]] = {"action": [], "odometry": []}
    cpu: dict[str, list[float]] = {"action": [], "odometry": []}
    firsts = {"action": {"type": "action", "moves": ["STRAIGHT"], "turn": 0.0, "t": 0.0},
              "odometry": {"type": "odometry", "delta": [0.5, 0.0, 0.0, 0.05], "t": 0.0}}
    with Client(svc.url) as c:
        for k in range(sessions):
            for etype, ev in firsts.items():
                sid = c.create_session(id=f"first-{etype}-{k}", odometry=etype == "odometry")["id"]
                t0 = time.perf_counter()
                c.event(sid, ev)
                lat[etype].append((time.perf_counter() - t0) * 1e3)
                cpu[etype].append(c.last_server_cpu_ms or float("nan"))
                c.delete_session(sid)
    return {t: {"median_ms": _median(v), "max_ms": round(max(v), 3),
                "server_cpu_median_ms": _median(cpu[t])} for t, v in lat.items()}


def _load(url: str, graph, sessions: int = 20, per_session: int = 200) -> dict:
    evs = _events(graph, sessions, per_session, seed=200)
    lat: dict[str, list[float]] = {}
    errors: list[str] = []
    with Client(url) as c:
        ids = [c.create_session(id=f"load-{k}", odometry=bool(k % 2))["id"] for k in range(sessions)]
    threads = [threading.Thread(target=_drive, args=(url, sid, seq, lat, errors)) for sid, seq in zip(ids, evs, strict=True)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    with Client(url) as c:
        for sid in ids:
            c.delete_session(sid)
    n = sum(len(v) for v in lat.values())
    return {"sessions": sessions, "events_per_session": per_session, "errors": len(errors),
            "first_error": errors[0] if errors else None, "wall_s": round(wall, 2),
            "throughput_events_per_s": round(n / wall, 1), **{t: _stats(v) for t, v in sorted(lat.items())}}


def _images(url: str, graph, tmp: Path) -> dict:
    from signloc.sim.render_signs import render_sequence_images

    seq = simulate(graph, n=1, signs=8, motion="actions", seed=7)[0]
    frames = [e for e in render_sequence_images(seq, graph, tmp / "frames", seed=1) if e["type"] == "image"]
    data = [(tmp / e["path"]).read_bytes() for e in frames]
    served, read, over = [], [], []
    with Client(url) as c:
        sid = c.create_session(id="images")["id"]
        c.image(sid, data[0], name="warm.jpg", wait=True)
        for k, d in enumerate(data):
            t0 = time.perf_counter()
            res = c.image(sid, d, name=f"f{k}.jpg", wait=True)
            ms = (time.perf_counter() - t0) * 1e3
            served.append(ms)
            read.append(res["read_ms"])
            over.append(ms - res["read_ms"])
        c.delete_session(sid)
    return {"frames": len(data), "pipeline_ms_median": round(float(np.median(read)), 1),
            "served_ms_median": round(float(np.median(served)), 1),
            "overhead_ms_median": round(float(np.median(over)), 2),
            "overhead_ms_max": round(float(np.max(over)), 2)}


def _soak(svc: ServiceProcess, graph, seconds: float) -> dict:
    evs = _events(graph, 4, 400, seed=300)
    stop = time.monotonic() + seconds
    rss = [svc.rss_mb()]
    counts = [0]
    errors: list[str] = []

    def robot(k: int) -> None:
        with Client(svc.url) as c:
            sid = c.create_session(id=f"soak-{k}", odometry=bool(k % 2))["id"]
            t = 0.0
            while time.monotonic() < stop:
                for ev in evs[k]:
                    t += 0.1
                    try:
                        c.event(sid, {**ev, "t": t})
                        counts[0] += 1
                    except Exception as exc:
                        errors.append(str(exc))
                    if time.monotonic() >= stop:
                        break
            c.delete_session(sid)

    threads = [threading.Thread(target=robot, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    while any(t.is_alive() for t in threads):
        time.sleep(min(5.0, max(0.5, seconds / 20)))
        rss.append(svc.rss_mb())
    half = len(rss) // 2
    return {"seconds": seconds, "events": counts[0], "errors": len(errors),
            "rss_mb_start": round(rss[0], 1), "rss_mb_mid": round(rss[half], 1),
            "rss_mb_end": round(rss[-1], 1)}


def main(out_dir: Path) -> dict:
    graph = load_graph("campus")
    soak_s = float(os.environ.get("SIGNLOC_BENCH_SOAK_S", "20"))
    with tempfile.TemporaryDirectory() as tmp, ServiceProcess("--set", 'sign_parser.plugin="offline"',
                                                              "--state-dir", str(Path(tmp) / "state")) as svc:
        res = {"single_session": _single(svc, graph)}
        print(f"single session: {res['single_session']['median']}", flush=True)
        res["first_event_of_a_session"] = _first_events(svc)
        print(f"first events: {res['first_event_of_a_session']}", flush=True)
        res["load_20x200"] = _load(svc.url, graph)
        print(f"load: {res['load_20x200']}", flush=True)
        res["image_events"] = _images(svc.url, graph, Path(tmp))
        print(f"images: {res['image_events']}", flush=True)
        res["soak"] = _soak(svc, graph, soak_s)
        print(f"soak: {res['soak']}", flush=True)
    return res
