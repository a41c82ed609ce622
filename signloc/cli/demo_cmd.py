"""``signloc demo [--out DIR]``: the main job on the bundled campus graph.

Simulates a handful of realistic sign sequences, localizes them, prints the evaluation
table of docs/architecture.md §7 and writes one PNG per sequence: a panel per sign showing the graph
(the ground truth's floor in front), the particles after that sign (dot size ∝ mass), the
estimate and the ground truth.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from signloc.cli.common import add_config_options, seed_arg
from signloc.errors import SignlocError


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="simulate, localize and evaluate on the bundled campus graph")
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--graph", default="campus", help="graph (default: the bundled campus)")
    p.add_argument("--n", type=int, default=6, help="number of sequences (default 6)")
    p.add_argument("--signs", type=int, default=5, help="signs per sequence (default 5)")
    p.add_argument("--noise", choices=("clean", "realistic"), default="realistic")
    p.add_argument("--motion", choices=("actions", "odometry"), default="actions")
    p.add_argument("--seed", type=seed_arg, default=0)
    add_config_options(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    p.set_defaults(func=cmd_demo)


def _floor_of(graph, node: Any) -> str:
    d = graph.node(node)
    return str(d.get("floor") or f"outdoor z={d['pos'][2]:g}")


def plot_sequence(graph, snapshots: list[dict[str, Any]], out: Path, title: str) -> None:
    """Small multiples: one panel per sign (particles, estimate, ground truth)."""
    from matplotlib.lines import Line2D

    from signloc.plot import (
        draw_graph,
        finish_figure,
        floor_groups,
        legend_handles,
        new_figure,
        style_axes,
    )

    groups = floor_groups(graph)
    fig, axes = new_figure(max(len(snapshots), 1), panel_size=4.5)
    a = graph.arrays()
    for ax, snap in zip(axes, snapshots, strict=False):
        gt = snap["gt"]
        floor = _floor_of(graph, gt) if gt is not None else None
        front = groups.get(floor) if floor is not None else None
        draw_graph(ax, graph, alpha=0.12)
        if front:
            draw_graph(ax, graph, front, alpha=0.5)
        xyz, w = snap["xyz"], snap["weight"]
        # aggregate mass on (rounded) positions so dot size shows probability
        key = np.round(xyz[:, :2], 1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        mass = np.bincount(inv.reshape(-1), weights=w)
        ax.scatter(uniq[:, 0], uniq[:, 1], s=6 + 600 * mass, c="#ff7f0e", alpha=0.7,
                   edgecolors="#8c4a00", linewidths=0.3, zorder=9)
        rec = snap["rec"]
        pts = [[rec["x"], rec["y"]]]
        if gt is not None:
            p = a.pos[a.index[gt]]
            pts.append(list(p[:2]))
            ax.scatter([p[0]], [p[1]], marker="*", s=260, c="#2ca02c", edgecolors="k", linewidths=0.5,
                       zorder=11)
            if snap["gt_heading"] is not None:
                h = snap["gt_heading"]
                ax.arrow(p[0], p[1], 8 * math.cos(h), 8 * math.sin(h), color="#2ca02c", width=0.6, zorder=11)
        ax.scatter([rec["x"]], [rec["y"]], marker="X", s=160, c="#d62728", edgecolors="k", linewidths=0.5,
                   zorder=12)
        ax.arrow(rec["x"], rec["y"], 8 * math.cos(rec["heading"]), 8 * math.sin(rec["heading"]),
                 color="#d62728", width=0.6, zorder=12)
        # zoom on where the belief is: the heaviest particle spots, estimate and truth
        order = np.argsort(-mass)
        cum = np.cumsum(mass[order])
        heavy = uniq[order[: int(np.searchsorted(cum, 0.8)) + 1]]
        box = np.vstack([heavy, np.asarray(pts)])
        lo, hi = box.min(axis=0) - 25.0, box.max(axis=0) + 25.0
        span = max(float((hi - lo).max()), 120.0)
        mid = (lo + hi) / 2
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
        ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
        mark = "correct" if snap["ok"] else "wrong"
        ax.set_title(f"sign {snap['i']}: {mark}, conf {rec['confidence']:.2f}"
                     + (" (lost)" if rec.get("lost") else ""), fontsize=9)
        style_axes(ax, crs=graph.meta.get("crs"), fontsize=5)
        _print_cues(ax, snap.get("cues") or [])
    legend = legend_handles(faded=True) + [
        Line2D([], [], ls="", marker="o", color="#ff7f0e", markeredgecolor="#8c4a00",
               markersize=6, label="particles (area: mass)"),
        Line2D([], [], ls="", marker="*", color="#2ca02c", markeredgecolor="k", markersize=10,
               label="ground truth (arrow: heading)"),
        Line2D([], [], ls="", marker="X", color="#d62728", markeredgecolor="k", markersize=8,
               label="estimate (arrow: heading)")]
    finish_figure(fig, out, title=title, dpi=110, legend=legend)


def _print_cues(ax, cues: list[tuple[str, dict[str, float]]], limit: int = 6) -> None:
    """The sign's cues (label → directions) in the panel's upper left corner."""
    if not cues:
        text = "sign: no cues"
    else:
        lines = []
        for label, dirs in cues[:limit]:
            best = sorted(dirs.items(), key=lambda kv: -kv[1])[:2]
            short = label if len(label) <= 26 else label[:25] + "…"
            lines.append(f"{short}: " + ", ".join(f"{d} {p:.2f}" for d, p in best))
        if len(cues) > limit:
            lines.append(f"… {len(cues) - limit} more")
        text = "sign:\n" + "\n".join(lines)
    ax.text(0.02, 0.98, text, transform=ax.transAxes, va="top", ha="left", fontsize=5, zorder=20,
            bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="#999999", alpha=0.85))


def cmd_demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from signloc.atomic import ensure_dir, write_text
    from signloc.cli.common import config_from_args
    from signloc.cli.simulate_cmd import check_counts
    from signloc.eval.localization import format_table, scores_json
    from signloc.graph.load import load_graph
    from signloc.sim.simulate import simulate_to_dir

    check_counts(args)
    out = Path(args.out)
    seq_dir, res_dir, fig_dir = out / "sequences", out / "results", out / "figures"
    for d in (seq_dir, res_dir, fig_dir):
        ensure_dir(d, what="demo folder")
    graph = load_graph(args.graph)
    config = config_from_args(args)
    print(f"simulating {args.n} {args.noise} sequences of {args.signs} signs "
          f"({args.motion}) on {args.graph} ...")
    try:
        paths = simulate_to_dir(graph, seq_dir, n=args.n, signs=args.signs, noise=args.noise,
                                motion=args.motion, seed=args.seed)
    except ValueError as exc:  # as in `signloc simulate`: a graph the simulator cannot use
        raise SignlocError(str(exc), path=args.graph) from None
    scores = []
    for path in tqdm(paths, desc="localizing", unit="seq", disable=None):
        snaps, sc = localize_and_score(graph, config, path, res_dir / path.name, args.seed)
        scores.append(sc)
        if not args.no_plots:
            plot_sequence(graph, snaps, fig_dir / f"{path.stem}.png",
                          f"{path.stem}: localized at {sc.label}")
    print(format_table(scores))
    write_text(out / "metrics.json", json.dumps(scores_json(scores), indent=2), what="metrics")
    print(f"sequences, results, figures and metrics.json in {out}")
    return 0


def localize_and_score(graph, config, path: Path, out: Path, seed: int) -> tuple[list, Any]:
    """Localize one sequence into `out`; (a snapshot per sign for the figure, its score)."""
    from signloc.eval.localization import heading_ok, score_sequence
    from signloc.localization.run import Localizer, particles_snapshot
    from signloc.sequence import ResultWriter, read_sequence

    events = read_sequence(path, graph)
    snaps: list[dict[str, Any]] = []

    def on_sign(ev, rec, pf):
        ok = ev.gt is not None and rec["node"] == ev.gt.node and heading_ok(rec["heading"], ev.gt.heading)
        snaps.append({**particles_snapshot(pf), "rec": dict(rec), "i": len(snaps) + 1,
                      "gt": None if ev.gt is None else ev.gt.node,
                      "gt_heading": None if ev.gt is None else ev.gt.heading, "ok": ok,
                      "cues": [(c.label, dict(c.directions)) for c in ev.cues]})

    loc = Localizer(graph, config, seed=seed, on_sign=on_sign)
    with ResultWriter(out) as w:
        for rec in loc.run(events, path):
            w.write(rec)
    gts = [(s["gt"], s["gt_heading"]) for s in snaps if s["gt"] is not None]
    ests = [s["rec"] for s in snaps if s["gt"] is not None]
    return snaps, score_sequence(path.stem, gts, ests)
