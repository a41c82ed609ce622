"""Localization benchmark: accuracy on the campus graph, speed with 4448 particles, scale.

``main(out_dir) -> dict`` prints the figures, writes ``localization.json`` into `out_dir`
and returns them. Run alone with ``python -m benchmarks.bench_localization [OUT]``
(``--quick`` for fewer sequences). Timings are medians on one core.

Targets (issue 3): realistic/actions ≥ 90% localized by sign 2 and ≥ 97% success;
clean ≥ 100% success; odometry ≥ 85% by sign 2; sign update with 3 cues ≤ 1 ms warm and
≤ 20 ms cold; motion ≤ 1 ms; resampling ≤ 1 ms; 100k nodes × 1M particles: one 3-cue
update ≤ 300 ms including cold routing, peak memory ≤ 2 GB.

Issue 11: per-edge odometry (one increment per graph edge) by sign 2 ≥ 85%, success
≥ 97%, on held-out sequences from an independent generator (`benchmarks.heldout`: its own
routing and noise) as well as the simulator; kidnapping: a confident wrong pose at the jump
in ≤ 1 of 10 runs, correct again within 2 signs in 10 of 10; resampling ≤ 0.1 ms and the
warm sign update all-in ≤ 0.5 ms (4448 particles, one core).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


_CPU: dict[str, float] = {}


def _median_ms(fn, reps: int, setup=None, name: str | None = None) -> float:
    """Median wall time (ms); the median process CPU time goes to _CPU[name]."""
    times, cpu = [], []
    for _ in range(reps):
        if setup is not None:
            setup()
        t, c = time.perf_counter(), time.process_time()
        fn()
        times.append((time.perf_counter() - t) * 1000.0)
        cpu.append((time.process_time() - c) * 1000.0)
    if name:
        _CPU[name] = float(statistics.median(cpu))
    return float(statistics.median(times))


# ----- accuracy -----------------------------------------------------------------------------
def accuracy(graph, n: int, noise: str, motion: str, seed: int = 100, stops: str = "any") -> dict[str, Any]:
    from signloc.config import load_config
    from signloc.eval.localization import score_sequence, summarize
    from signloc.localization.run import Localizer
    from signloc.sequence import read_sequence
    from signloc.sim.simulate import simulate_to_dir

    with tempfile.TemporaryDirectory() as tmp:
        paths = simulate_to_dir(graph, tmp, n=n, signs=5, noise=noise, motion=motion, seed=seed,
                                stops=stops)
        cfg = load_config(None)
        scores = []
        t0 = time.perf_counter()
        for p in paths:
            events = read_sequence(p, graph)
            signs = [e for e in events if e.type == "sign"]
            recs = list(Localizer(graph, cfg, seed=0).run(events, p))
            scores.append(score_sequence(p.stem, [(e.gt.node, e.gt.heading) for e in signs], recs))
        elapsed = time.perf_counter() - t0
    s = summarize(scores)
    hist: dict[str, int] = {}
    for sc in scores:
        hist[sc.label] = hist.get(sc.label, 0) + 1
    return {"noise": noise, "motion": motion, "stops": stops, "sequences": n,
            "by_sign_1": s["localized_by_sign_1"], "by_sign_2": s["localized_by_sign_2"],
            "success": s["success_rate"], "i_over_n": dict(sorted(hist.items())),
            "seconds": round(elapsed, 2)}


def kidnapping(graph, n: int = 10, motion: str = "actions", seeds: tuple[int, ...] = (300, 1, 2, 3),
               jump: int = 3, signs: int = 9) -> dict[str, Any]:
    """The simulator's kidnapped robot: `jump` signs at one place, then the rest at a
    stop >= 60 m away, `n` runs per seed (one seed of 10 says little: the confident-wrong
    count at the jump ranges 1-3 of 10 between seeds). Counts runs with a converged wrong
    pose at the jump sign, runs correct again within 2 signs, and runs correct at every
    sign from the second after the jump on."""
    from signloc.config import load_config
    from signloc.sim.simulate import simulate

    parts = [_kidnap_scores(graph, simulate(graph, n, signs, "realistic", motion, seed=s, kidnap=jump),
                            load_config(None), jump, {}) for s in seeds]
    keys = ("runs", "false_confident_at_jump", "lost_at_jump", "correct_within_2",
            "correct_from_jump_plus_2")
    return {"source": "simulator", "motion": motion, "seeds": list(seeds),
            **{k: sum(p[k] for p in parts) for k in keys},
            "false_confident_per_seed": [p["false_confident_at_jump"] for p in parts]}


def _kidnap_scores(graph, seqs, cfg, jump: int, info: dict[str, Any]) -> dict[str, Any]:
    from benchmarks.heldout import run_sequence, score

    false_conf = recovered = within = lost = 0
    for i, seq in enumerate(seqs):
        recs = run_sequence(graph, cfg, seq, seed=i)
        ok = score(graph, seq, recs)
        false_conf += bool(recs[jump]["converged"] and not ok[jump])
        lost += bool(recs[jump].get("lost"))
        within += any(ok[jump + 1:jump + 3])
        recovered += all(ok[jump + 2:])
    return {**info, "runs": len(seqs), "false_confident_at_jump": false_conf,
            "lost_at_jump": lost, "correct_within_2": within, "correct_from_jump_plus_2": recovered}


def heldout(graph, n: int = 30, seeds: tuple[int, ...] = (1, 2, 3, 4)) -> dict[str, Any]:
    """Accuracy on sequences of the independent generator (`benchmarks.heldout`), per
    motion form of the same walks, over several generator seeds (4 x 30 = 120 sequences:
    the figures move by about ±0.03 between seeds of 30); plus kidnapping."""
    from benchmarks.heldout import (
        HeldOut,
        consistency_ceiling,
        exact_posterior,
        first_localized,
        run_sequence,
        score,
        score_within,
    )
    from signloc.config import load_config

    cfg = load_config(None)
    out: dict[str, Any] = {}
    for noise, forms in (("realistic", ("edge", "small", "actions")), ("clean", ("actions",))):
        for form in forms:
            firsts: list[int | None] = []
            near: list[int | None] = []
            wrong_converged = signs = 0
            seqs: list[list[dict]] = []
            for seed in seeds:
                ho = HeldOut(graph, seed=seed, noise=noise)
                for i in range(n):
                    seq = ho.sequence(5)[form]
                    seqs.append(seq)
                    recs = run_sequence(graph, cfg, seq, seed=i)
                    ok = score(graph, seq, recs)
                    firsts.append(first_localized(ok))
                    near.append(first_localized(score_within(graph, seq, recs)))
                    wrong_converged += sum(r["converged"] and not c for r, c in zip(recs, ok, strict=True))
                    signs += len(ok)
            m = len(firsts)
            out[f"{noise}/{form}"] = {
                "sequences": m,
                "by_sign_2": sum(f is not None and f <= 2 for f in firsts) / m,
                "success": sum(f is not None for f in firsts) / m,
                "false_confidence": wrong_converged / signs if signs else 0.0,
                # not the paper's measure: the node within 2 m of the ground truth
                "by_sign_2_within_2m": sum(f is not None and f <= 2 for f in near) / m,
                "success_within_2m": sum(f is not None for f in near) / m}
            if form == "actions":
                # exact inference (no sampling) with the filter's own sign model: what the
                # particle filter could reach at sign 2 with that model
                out[f"{noise}/{form}"]["exact_at_sign_2"] = exact_posterior(
                    graph, seqs, signs=cfg.section("filter"))["ceiling"]
            if noise == "clean":
                # what the clean signs and actions up to sign 2 allow at all (the
                # realistic sequences are the same walks with noisier signs)
                out[f"{noise}/{form}"]["ceiling_at_sign_2"] = consistency_ceiling(graph, seqs)["ceiling"]
    for form in ("actions", "edge"):
        ho = HeldOut(graph, seed=7, noise="realistic")
        seqs = [ho.sequence(kidnap=(3, 6))[form] for _ in range(10)]
        out[f"kidnap/{form}"] = _kidnap_scores(graph, seqs, cfg, 3,
                                               {"source": "heldout", "motion": form})
    return out


# ----- speed --------------------------------------------------------------------------------
def speed(graph, reps: int = 200) -> dict[str, float]:
    from signloc.localization import ParticleFilter
    from signloc.registry import get_registry
    from signloc.sim.simulate import Simulator
    from signloc.types import Cue

    sim = Simulator(graph, noise="clean", seed=5)
    a = graph.arrays()
    # signs with exactly 3 cues at random stops
    signs = []
    while len(signs) < 40:
        v = int(sim.stops[int(sim.rng.integers(0, sim.stops.size))])
        cues = sim.sign(v, float(sim.rng.uniform(-math.pi, math.pi)))
        if len(cues) >= 3:
            signs.append([Cue(c["label"], c["directions"]) for c in cues[:3]])
    pf = ParticleFilter(graph, seed=0)
    pf.init_global()
    n = len(pf.particles)
    prior = pf.particles.copy()
    reg = get_registry()
    topo = reg.create("motion_model", "topological", {}, graph=graph)
    odo = reg.create("motion_model", "odometry", {}, graph=graph)
    out: dict[str, float] = {"particles": n}

    # cold: no route, target or label match cached
    k = iter(range(10**9))

    def clear():
        graph.router().clear()
        pf.obs._targets.clear()
        pf.obs._text_targets.clear()
        pf.obs._match_cache.clear()
        pf.particles = prior.copy()

    out["sign_update_cold_ms"] = _median_ms(lambda: pf.update_sign(signs[next(k) % len(signs)]),
                                            min(reps, 60), clear, name="sign_update_cold_ms")
    for s in signs:  # warm every cache
        pf.obs.prepare(s)
    k = iter(range(10**9))

    def reset():
        pf.particles = prior.copy()

    out["sign_update_warm_ms"] = _median_ms(lambda: pf.update_sign(signs[next(k) % len(signs)]), reps, reset, name="sign_update_warm_ms")
    # likelihood alone (no resampling decision): the observation model's share
    prepared = [pf.obs.prepare(s) for s in signs]
    k = iter(range(10**9))
    out["observation_ms"] = _median_ms(
        lambda: pf.obs.likelihood(prepared[next(k) % len(prepared)], prior.node, prior.heading), reps, name="observation_ms")
    # resampling: low-variance + reciprocal share from scored candidate states
    pf.particles = prior.copy()
    pf.particles.weight = np.random.default_rng(0).random(n)
    pf.particles.weight /= pf.particles.weight.sum()
    cn, ch = pf.candidate_states()
    clik = pf.obs.likelihood(prepared[0], cn, ch)
    from signloc.localization.resample import reciprocal_draw

    w0 = pf.particles.weight.copy()

    def resample():
        rec = reciprocal_draw(clik, int(0.05 * n), 0.5, pf.rng)
        pf._resample(rec, cn, ch)

    def rs_reset():
        pf.particles = prior.copy()
        pf.particles.weight = w0.copy()

    out["resample_ms"] = _median_ms(resample, reps, rs_reset, name="resample_ms")
    rng = np.random.default_rng(0)
    act1 = {"type": "action", "moves": ["STRAIGHT"], "turn": 0.0}
    act3 = {"type": "action", "moves": ["STRAIGHT", "LEFT", "STRAIGHT"], "turn": 1.57}
    out["motion_action_1move_ms"] = _median_ms(lambda: topo.move(prior, act1, rng), reps, name="motion_action_1move_ms")
    out["motion_action_3moves_ms"] = _median_ms(lambda: topo.move(prior, act3, rng), reps, name="motion_action_3moves_ms")
    pxyz = prior.copy()
    pxyz.xyz = a.pos[pxyz.node].copy()
    odo_ev = {"type": "odometry", "delta": [2.0, 0.0, 0.0, 0.1]}
    out["motion_odometry_ms"] = _median_ms(lambda: odo.move(pxyz, odo_ev, rng), reps, name="motion_odometry_ms")
    # tracking: particles that already stand on edges and face along them
    tracked = odo.move(pxyz, {"type": "odometry", "delta": [1.0, 0.0, 0.0, 0.0]}, rng)
    small = {"type": "odometry", "delta": [0.03, 0.0, 0.0, 0.0]}
    out["motion_odometry_50hz_ms"] = _median_ms(lambda: odo.move(tracked, small, rng), reps,
                                                name="motion_odometry_50hz_ms")
    # the same with every particle facing along its edge (about half of `tracked` does
    # not: its headings were random), as in steady tracking; reported, not a target
    aligned = tracked.copy()
    aligned.heading = odo.geo.angle[aligned.edge].copy()
    out["motion_odometry_50hz_aligned_ms"] = _median_ms(lambda: odo.move(aligned, small, rng), reps,
                                                        name="motion_odometry_50hz_aligned_ms")
    out.update({f"{k2}_cpu": v for k2, v in _CPU.items()})
    return {k2: (round(v, 3) if isinstance(v, float) else v) for k2, v in out.items()}


# ----- scale --------------------------------------------------------------------------------
def street_grid(side: int = 317, spacing: float = 50.0, places: int = 2000, seed: int = 0):
    """A side×side street grid (≈100k intersections) with labelled places off its nodes."""
    import networkx as nx

    from signloc.directions import quantize8
    from signloc.graph.model import NavGraph

    rng = np.random.default_rng(seed)
    g = nx.DiGraph()
    for i in range(side):
        for j in range(side):
            g.add_node(i * side + j, kind="intersection", pos=[i * spacing, j * spacing, 0.0])
    dir_e, dir_n = int(quantize8(0.0)), int(quantize8(math.pi / 2))
    dir_w, dir_s = int(quantize8(math.pi)), int(quantize8(-math.pi / 2))
    for i in range(side):
        for j in range(side):
            u = i * side + j
            if i + 1 < side:
                g.add_edge(u, u + side, kind="path", length=spacing, dir8=dir_e)
                g.add_edge(u + side, u, kind="path", length=spacing, dir8=dir_w)
            if j + 1 < side:
                g.add_edge(u, u + 1, kind="path", length=spacing, dir8=dir_n)
                g.add_edge(u + 1, u, kind="path", length=spacing, dir8=dir_s)
    syll = ["ka", "lo", "mi", "ra", "te", "su", "no", "vi", "de", "zo", "pa", "qu", "ri", "fa"]
    names = set()
    while len(names) < places:
        w = lambda: "".join(rng.choice(syll, int(rng.integers(2, 4)))).title()  # noqa: E731
        names.add(f"{w()} {w()}")
    graph = NavGraph(g)
    for k, name in enumerate(sorted(names)):
        at = int(rng.integers(0, side * side))
        pid = f"p{k}"
        x, y, _ = g.nodes[at]["pos"]
        graph.add_node(pid, "place", (x + 5.0, y + 5.0, 0.0), label=name)
        graph.add_edge(pid, at, "access")
        graph.add_edge(at, pid, "access")
    return graph, sorted(names)


def _scale_child(n_particles: int) -> dict[str, Any]:
    import resource

    import scipy.sparse.csgraph  # noqa: F401  (library import, not routing)

    from signloc.localization import ParticleFilter
    from signloc.types import Cue

    t = time.perf_counter()
    graph, names = street_grid()
    graph.arrays()
    build_s = time.perf_counter() - t
    pf = ParticleFilter(graph, seed=0)
    pf.init_global(n=n_particles)
    rng = np.random.default_rng(1)
    res = {"nodes": graph.arrays().n, "particles": len(pf.particles), "graph_build_s": round(build_s, 2)}
    times: list[float] = []
    cpu: list[float] = []  # process CPU time: less sensitive to other load on shared cores
    for _rep in range(5):  # each with three new labels: routing is cold every time
        pick = rng.choice(len(names), 3, replace=False)
        cues = [Cue(names[int(i)], {["LEFT", "STRAIGHT", "RIGHT"][m]: 1.0}) for m, i in enumerate(pick)]
        t, c = time.perf_counter(), time.process_time()
        info = pf.update_sign(cues)
        times.append((time.perf_counter() - t) * 1000)
        cpu.append((time.process_time() - c) * 1000)
        res.setdefault("resampled", []).append(info.resampled)
    res["update_cold_ms"] = [round(x, 1) for x in times]
    res["update_cold_median_ms"] = round(statistics.median(times), 1)
    res["update_cold_cpu_median_ms"] = round(statistics.median(cpu), 1)
    res["load_average"] = round(os.getloadavg()[0], 2)
    res["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return res


def scale(n_particles: int = 1_000_000) -> dict[str, Any]:
    """Run the scale test in a fresh process so that its peak memory is its own."""
    code = ("import json,sys; from benchmarks.bench_localization import _scale_child; "
            f"print('RESULT'+json.dumps(_scale_child({n_particles})))")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, env=env,
                          timeout=900)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT"):
            return json.loads(line[6:])
    return {"error": (proc.stderr or proc.stdout)[-2000:]}


def main(out_dir: str | os.PathLike[str] = "bench-out", quick: bool = False) -> dict[str, Any]:
    from signloc.graph.load import load_graph

    graph = load_graph("campus")
    n = 20 if quick else 50
    res: dict[str, Any] = {"accuracy": [], "targets": {}}
    for noise, motion in (("realistic", "actions"), ("clean", "actions"), ("realistic", "odometry"),
                          ("realistic", "odometry-edge")):
        r = accuracy(graph, n, noise, motion)
        res["accuracy"].append(r)
        print(f"accuracy {noise:9s} {motion:8s}: by sign 1 {r['by_sign_1']:.0%}  by sign 2 "
              f"{r['by_sign_2']:.0%}  success {r['success']:.0%}  ({n} sequences, {r['seconds']} s)  "
              f"i/n {r['i_over_n']}")
    res["kidnapping"] = kid = [kidnapping(graph, motion=m) for m in ("actions", "odometry-edge")]
    for k in kid:
        print(f"kidnapping ({k['source']}, {k['motion']}): confident and wrong at the jump "
              f"{k['false_confident_at_jump']}/{k['runs']}, lost {k['lost_at_jump']}/{k['runs']}, "
              f"correct again within 2 signs {k['correct_within_2']}/{k['runs']}, "
              f"correct from 2 signs later on {k['correct_from_jump_plus_2']}/{k['runs']}")
    res["heldout"] = ho = heldout(graph, n=10 if quick else 30)
    for k, v in ho.items():
        print(f"held-out {k}: {v}")
    res["speed"] = sp = speed(graph)
    print(f"speed (campus, {sp['particles']} particles, medians): "
          + ", ".join(f"{k} {v}" for k, v in sp.items() if k != "particles"))
    res["scale"] = sc = scale(200_000 if quick else 1_000_000)
    print(f"scale: {sc}")
    acc = {(r["noise"], r["motion"]): r for r in res["accuracy"]}
    t = res["targets"]
    t["realistic_by2>=0.90"] = acc[("realistic", "actions")]["by_sign_2"] >= 0.90
    t["realistic_success>=0.97"] = acc[("realistic", "actions")]["success"] >= 0.97
    t["clean_success==1"] = acc[("clean", "actions")]["success"] >= 1.0
    t["odometry_by2>=0.85"] = acc[("realistic", "odometry")]["by_sign_2"] >= 0.85
    t["odometry_edge_by2>=0.85"] = acc[("realistic", "odometry-edge")]["by_sign_2"] >= 0.85
    t["odometry_edge_success>=0.97"] = acc[("realistic", "odometry-edge")]["success"] >= 0.97
    for k in kid:
        t[f"kidnap_{k['motion']}_false_confident<=1/10"] = 10 * k["false_confident_at_jump"] <= k["runs"]
        t[f"kidnap_{k['motion']}_recovered_10/10"] = k["correct_from_jump_plus_2"] == k["runs"]
    t["heldout_edge_by2>=0.85"] = ho["realistic/edge"]["by_sign_2"] >= 0.85
    t["heldout_edge_success>=0.97"] = ho["realistic/edge"]["success"] >= 0.97
    t["heldout_actions_by2>=0.90"] = ho["realistic/actions"]["by_sign_2"] >= 0.90
    t["resample<=0.1ms"] = sp["resample_ms_cpu"] <= 0.1
    t["update_warm_cpu<=0.5ms"] = sp["sign_update_warm_ms_cpu"] <= 0.5
    t["update_warm<=1ms"] = sp["sign_update_warm_ms"] <= 1.0
    t["update_warm_cpu<=1ms"] = sp["sign_update_warm_ms_cpu"] <= 1.0
    t["motion_odometry_cpu<=1ms"] = sp["motion_odometry_ms_cpu"] <= 1.0
    t["update_cold<=20ms"] = sp["sign_update_cold_ms"] <= 20.0
    t["motion<=1ms"] = sp["motion_action_3moves_ms"] <= 1.0
    t["resample<=1ms"] = sp["resample_ms"] <= 1.0
    if "update_cold_median_ms" in sc:
        t["scale_update<=300ms"] = sc["update_cold_median_ms"] <= 300.0
        t["scale_update_cpu<=300ms"] = sc["update_cold_cpu_median_ms"] <= 300.0
        t["scale_peak<=2GB"] = sc["peak_rss_mb"] <= 2048.0
    print("targets: " + ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in t.items()))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "localization.json").write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else "bench-out", quick="--quick" in sys.argv)
