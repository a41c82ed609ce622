"""Simulated campus runs with rendered sign images, shared by the service and bag tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from signloc.sequence import write_sequence
from signloc.sim.simulate import simulate

#: The fields of a result record that must agree between two runs of the same events.
SAME = ("event", "node", "heading", "x", "y", "z", "confidence", "converged")

OFFLINE_CONFIG = '[sign_parser]\nplugin = "offline"\n'


def campus_run(graph: Any, out: Path, motion: str = "odometry", signs: int = 4, seed: int = 5,
               dt: float = 0.5, photos: int = 2, t0: float = 0.0) -> tuple[list[dict[str, Any]], Path]:
    """A simulated run where every `photos`-th sign is a rendered photo (an image event), every
    event carries a timestamp ``t`` (``t0`` + ``dt`` apart); returns the events and the file."""
    from signloc.sim.render_signs import render_sequence_images

    out.mkdir(parents=True, exist_ok=True)
    seq = simulate(graph, n=1, signs=signs, noise="realistic", motion=motion, seed=seed)[0]
    rendered = render_sequence_images(seq, graph, out / "frames", seed=seed)
    events, k = [], 0
    for i, (ev, im) in enumerate(zip(seq, rendered, strict=True)):
        if ev["type"] == "sign":
            ev = {key: v for key, v in im.items() if key != "truth"} if k % photos == 0 else ev
            k += 1
        events.append({**ev, "t": round(t0 + i * dt, 3)})
    path = out / f"{motion}.jsonl"
    write_sequence(path, events)
    return events, path


def localize_in_process(graph: Any, config: Any, events: list[dict[str, Any]],
                        odometry: bool = False) -> list[dict[str, Any]]:
    """The result records of one fresh `Localizer` (seed 0) fed sign/action/odometry events."""
    from signloc.localization.run import Localizer
    from signloc.sequence import Event, parse_event

    loc = Localizer(graph, config, seed=0)
    loc.start(odometry)
    out = []
    for i, obj in enumerate(events):
        etype, data, gt, t, cues = parse_event(obj, graph)
        ev = Event(i, i + 1, etype, data, gt, t, cues)
        if etype == "sign":
            out.append(loc.observe(ev, cues))
        else:
            loc.move(ev, "<events>")
    return out


def localize_reference(seq: Path, config: Path, out: Path) -> list[dict[str, Any]]:
    """What `signloc localize` writes for a sequence."""
    from signloc.cli import main

    assert main(["localize", "--sequence", str(seq), "--out", str(out), "--config", str(config)]) == 0
    return [json.loads(line) for line in out.read_text().splitlines()]


def same(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The fields of `SAME` where two records differ (empty when they agree)."""
    return {k: (a.get(k), b.get(k)) for k in SAME if a.get(k) != b.get(k)}
