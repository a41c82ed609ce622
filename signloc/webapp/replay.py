"""A localization run for the viewer: sequence events, result records, particle summaries.

Particles come from ``localize --particles-out`` when given (exactly what the run saw);
otherwise the viewer re-runs the filter with the same configuration and seed, which is
deterministic, and says whether the re-run reproduced every estimate of the result file
(a different config, seed or particle count shows as a mismatch, never silently).

The cues of an image event (read from the image by the sign pipeline; the result file does
not hold them) come from the particle file (``cues``), from the re-run, or, for a particle
file that lacks them, from running the configured sign pipeline on the image again.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph
from signloc.sequence import iter_json_lines, read_results, read_sequence

log = logging.getLogger(__name__)


@dataclass
class Replay:
    """The frames of a run: one per result record (a sign or image event)."""

    frames: list[dict[str, Any]]
    particles: dict[int, dict[str, Any]] = field(default_factory=dict)
    images: dict[int, Path] = field(default_factory=dict)
    source: str = "none"  # "file", "rerun" or "none"
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"frames": self.frames, "particles_source": self.source,
                "warnings": self.warnings}


def _frames(graph: NavGraph, seq: Path, results: list[dict[str, Any]]):
    events = read_sequence(seq, graph)
    by_index = {e.index: e for e in events}
    frames, images = [], {}
    last = -1
    for k, rec in enumerate(results):
        ev = by_index.get(rec["event"])
        if ev is None:
            raise SignlocError(f"result #{k + 1} refers to event {rec['event']}, which the "
                               f"sequence {seq} does not have (wrong sequence file?)")
        moves = [e.data for e in events if last < e.index < ev.index
                 and e.type in ("action", "odometry")]
        last = ev.index
        node = rec.get("node")
        if node is not None and node not in graph and str(node).lstrip("-").isdigit():
            node = int(node)
        frame = {"frame": k, "event": ev.index, "type": ev.type, "t": ev.t,
                 "cues": ev.data.get("cues", []), "moves": moves,
                 "gt": None if ev.gt is None else {"node": ev.gt.node, "heading": ev.gt.heading},
                 "estimate": {kk: rec.get(kk) for kk in ("x", "y", "z", "heading", "confidence")}
                 | {"node": node},
                 "converged": bool(rec.get("converged")), "lost": bool(rec.get("lost")),
                 "ignored": bool(rec.get("ignored")), "unmatched": rec.get("unmatched") or [],
                 "error": rec.get("error") or rec.get("skipped")}
        if ev.type == "image":
            img = Path(ev.data["path"])
            images[k] = img if img.is_absolute() else seq.parent / img
            frame["image"] = f"api/run/image/{k}"
            frame["cues_from"] = None  # "file", "rerun" or "pipeline" once known
        frames.append(frame)
    return events, frames, images


def load_replay(graph: NavGraph, sequence: str | Path, results: str | Path,
                particles: str | Path | None = None, config=None, seed: int = 0,
                n_particles: int | None = None, rerun: bool = True,
                read_images: bool = True) -> Replay:
    """Read a run; particle summaries from `particles`, else by re-running the filter.

    `read_images`: read the cues of image events nothing recorded with the sign pipeline."""
    seq = Path(sequence)
    recs = read_results(results)
    events, frames, images = _frames(graph, seq, recs)
    rp = Replay(frames, images=images)
    event_to_frame = {f["event"]: f["frame"] for f in frames}
    if particles is not None:
        for i, obj in iter_json_lines(particles, "particle summary"):
            if not isinstance(obj, dict) or not isinstance(obj.get("event"), int) \
                    or not isinstance(obj.get("nodes"), list) or not isinstance(obj.get("mass"), list):
                raise SignlocError("a particle summary needs event, nodes and mass",
                                   path=Path(particles), line=i + 1)
            k = event_to_frame.get(obj["event"])
            if k is not None:
                rp.particles[k] = obj
                if frames[k]["type"] == "image" and isinstance(obj.get("cues"), list):
                    frames[k]["cues"] = _checked_cues(obj["cues"], Path(particles), i + 1)
                    frames[k]["cues_from"] = "file"
        rp.source = "file"
        if len(rp.particles) < len(frames):
            rp.warnings.append(f"the particle file has summaries for {len(rp.particles)} of "
                               f"{len(frames)} events")
    elif rerun:
        _rerun(graph, seq, events, recs, rp, config, seed, n_particles)
    if read_images:
        _read_image_cues(graph, seq, events, rp, config)
    return rp


def _checked_cues(cues: list[Any], path: Path, line: int) -> list[dict[str, Any]]:
    for c in cues:
        if not isinstance(c, dict) or not isinstance(c.get("label"), str) \
                or not isinstance(c.get("directions"), dict):
            raise SignlocError("a recorded cue needs a label and directions", path=path,
                               line=line)
    return cues


def _read_image_cues(graph, seq, events, rp: Replay, config) -> None:
    """Cues of the image frames nothing recorded, read by the configured sign pipeline."""
    todo = [f for f in rp.frames if f["type"] == "image" and f["cues_from"] is None]
    if not todo:
        return
    from signloc.config import load_config
    from signloc.localization.run import Localizer
    from signloc.localization.summary import cue_json

    loc = Localizer(graph, config if config is not None else load_config(None))
    by_index = {e.index: e for e in events}
    failed = 0
    for f in todo:
        try:
            cues, _ = loc.read_frame(by_index[f["event"]], seq)
        except SignlocError as exc:
            log.warning("cannot read the cues of event %s: %s", f["event"], exc)
            failed += 1
            continue
        f["cues"], f["cues_from"] = [cue_json(c) for c in cues], "pipeline"
    where = "the particle file does not record" if rp.source == "file" else "nothing recorded"
    rp.warnings.append(
        f"{where} the cues of {len(todo)} image event"
        f"{'s' if len(todo) > 1 else ''}: they were read again by the sign pipeline"
        + (f" ({failed} could not be read)" if failed else "")
        + "; a new `signloc localize --particles-out` records them")


def _rerun(graph, seq, events, recs, rp: Replay, config, seed, n_particles) -> None:
    from signloc.config import load_config
    from signloc.localization.run import Localizer
    from signloc.localization.summary import cue_json, particle_summary

    cfg = config if config is not None else load_config(None)
    got: dict[int, dict[str, Any]] = {}

    frame_of = {f["event"]: f for f in rp.frames}

    def on_sign(ev, rec, pf):
        got[ev.index] = rec
        rp.particles[len(got) - 1] = particle_summary(pf, ev.index)
        f = frame_of.get(ev.index)
        if ev.type == "image" and f is not None:
            f["cues"], f["cues_from"] = [cue_json(c) for c in loc.last_cues], "rerun"

    loc = Localizer(graph, cfg, particles=n_particles, seed=seed, on_sign=on_sign)
    for _ in loc.run(events, seq):
        pass
    rp.source = "rerun"
    differ = [r["event"] for r in recs
              if r["event"] not in got or str(got[r["event"]]["node"]) != str(r["node"])
              or abs((got[r["event"]]["heading"] or 0) - (r.get("heading") or 0)) > 1e-3]
    if differ:
        rp.warnings.append(
            f"re-running the filter (seed {seed}) does not reproduce the results at "
            f"{len(differ)} of {len(recs)} events (first: event {differ[0]}); the particles "
            "shown are the re-run's. Pass the run's --config/--seed/--particles, or record "
            "them with `signloc localize --particles-out`.")
