"""Running the filter over a sequence of events (used by `signloc localize` and the demo)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.errors import SignlocError
from signloc.localization.filter import ParticleFilter
from signloc.sequence import Event

if TYPE_CHECKING:
    from signloc.config import Config
    from signloc.graph.model import NavGraph

#: The built-in motion plugin used for an event type the configured one does not handle.
FALLBACK_MOTION = {"action": "topological", "odometry": "odometry"}
#: Event types that observe (sign cues, a camera frame); every other type is motion and
#: goes to the motion model that handles it.
OBSERVATION_EVENTS = ("sign", "image")


@dataclass
class Localizer:
    """A particle filter plus its motion models and (lazily) the sign pipeline."""

    graph: NavGraph
    config: Config
    particles: int | None = None
    seed: int | None = None
    registry: Any = None
    on_sign: Callable[[Event, dict[str, Any], ParticleFilter], None] | None = None
    filter: ParticleFilter = field(init=False)
    #: The cues of the last observed sign or frame (an image event's, as its pipeline read them).
    last_cues: list[Any] = field(default_factory=list, init=False)
    _motion: dict[str, Any] = field(default_factory=dict, init=False)
    _pipeline: Any = field(default=None, init=False)
    _places: dict[Any, dict[str, Any]] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        params = self.config.section("filter")
        try:
            self.filter = ParticleFilter(self.graph, params=params, seed=self.seed)
        except ValueError as exc:
            raise SignlocError(str(exc), path=self.config.source, key="filter") from None

    def _where(self, node: Any) -> dict[str, Any]:
        """floor/building of a node, cached (result lines)."""
        hit = self._places.get(node)
        if hit is None:
            hit = self._places[node] = node_floor_building(self.graph, node)
        return hit

    def motion_for(self, etype: str) -> Any:
        if etype in self._motion:
            return self._motion[etype]
        name, _ = self.config.plugin("motion_model")
        model = self.config.create("motion_model", registry=self.registry, graph=self.graph)
        if etype not in getattr(model, "events", ()):
            from signloc.registry import get_registry

            reg = self.registry or get_registry()
            fallback = FALLBACK_MOTION.get(etype)
            if fallback is None or fallback not in reg.names("motion_model"):
                raise SignlocError(f"motion model {name!r} does not handle {etype!r} events "
                                   f"and no built-in one is installed")
            model = reg.create("motion_model", fallback, {}, graph=self.graph)
        self._motion[etype] = model
        self.filter.add_motion(model, (etype,))
        return model

    def prepare(self, events: Iterable[Event], seq_path: str | Path) -> None:
        """Create everything the events will need (the motion model of every motion event
        type, the sign pipeline for image events) so that a bad plugin name or parameter
        is reported before any output is written; a plugin the config names for a slot the
        sequence does not use must exist too (a typo would otherwise pass unnoticed)."""
        from signloc.registry import get_registry

        reg = self.registry or get_registry()
        for slot in self.config.slots:
            name, _ = self.config.plugin(slot)
            try:
                reg.info(slot, name)
            except SignlocError as exc:
                raise SignlocError(exc.problem, path=self.config.source,
                                   key=f"{slot}.plugin") from None
        seen: set[str] = set()
        for ev in events:
            if ev.type in seen:
                continue
            seen.add(ev.type)
            if ev.type not in OBSERVATION_EVENTS:
                self.motion_for(ev.type)
            elif ev.type == "image":
                self._sign_pipeline(ev, Path(seq_path))

    def _sign_pipeline(self, ev: Event, seq_path: Path) -> Any:
        if self._pipeline is None:
            from signloc.signs.pipeline import SignPipeline

            pipe = SignPipeline(self.config, self.graph, registry=self.registry)
            prepare = getattr(pipe, "prepare", None)
            if callable(prepare):  # report a bad plugin name or parameter once, up front
                prepare()
            self._pipeline = pipe
        return self._pipeline

    def _init(self, topometric: bool) -> None:
        """Global initialization, or from the prior of the ``[filter]`` table."""
        p = self.filter.p
        floor, building, node = p["prior_floor"], p["prior_building"], p["prior_node"]
        if not (floor or building or node):
            self.filter.init_global(self.particles, topometric=topometric)
            return
        nid: Any = None
        if node:
            nid = node if node in self.graph else (int(node) if node.lstrip("-").isdigit() else node)
            if nid not in self.graph:
                raise SignlocError(f"prior node {node!r} is not in the graph",
                                   path=self.config.source, key="filter.prior_node")
        heading = p["prior_heading"]
        try:
            self.filter.init_prior(floor=floor or None, building=building or None, node=nid,
                                   sigma=float(p["prior_sigma"]),
                                   heading=None if heading is None or not math.isfinite(heading) else heading,
                                   heading_sigma=float(p["prior_heading_sigma"]), n=self.particles)
        except ValueError as exc:
            raise SignlocError(str(exc), path=self.config.source, key="filter") from None

    def start(self, topometric: bool) -> None:
        """Initialize the filter (globally or from the ``[filter]`` prior) for a run that
        will (``topometric``) or will not carry odometry."""
        self.filter.topometric = topometric
        self._init(topometric)

    def move(self, ev: Event, seq_path: str | Path) -> None:
        """Apply a motion event (action, odometry) with the model that handles its type."""
        self.motion_for(ev.type)
        try:
            self.filter.move(ev.data)
        except (KeyError, ValueError) as exc:
            raise SignlocError(f"bad {ev.type} event: {exc}", path=Path(seq_path),
                               line=ev.line) from None

    def read_frame(self, ev: Event, seq_path: str | Path) -> tuple[list[Any], dict[str, Any]]:
        """The cues of an image event's file and the result's extra fields (see `frame_cues`)."""
        seq_path = Path(seq_path)
        pipe = self._sign_pipeline(ev, seq_path)
        img = Path(ev.data["path"])
        if not img.is_absolute():
            img = seq_path.parent / img
        if not img.exists():
            raise SignlocError(f"image not found: {img}", path=seq_path, line=ev.line)
        return frame_cues(pipe.process(img))

    def observe(self, ev: Event, cues: list[Any], extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Update the filter with a sign's (or a frame's) cues; returns the result record."""
        info = self.filter.update_sign(cues)
        est = self.filter.estimate()
        rec: dict[str, Any] = {"event": ev.index, **est.to_json()}
        if info.ignored or not cues:
            rec["ignored"] = True
        if info.unmatched:
            rec["unmatched"] = info.unmatched
        if info.lost:
            rec["lost"] = True
        rec.update(extra or {})
        self.last_cues = list(cues)
        rec["heading"] = round(rec["heading"], 5)
        rec["confidence"] = round(rec["confidence"], 5)
        for k in ("x", "y", "z"):
            rec[k] = round(rec[k], 3)
        if not all(math.isfinite(rec[k]) for k in ("x", "y", "z", "heading", "confidence")):
            raise SignlocError(f"event {ev.index + 1}: the estimate is not finite (a motion "
                               "event the filter could not follow?)", line=ev.line)
        rec.update(self._where(est.node))
        if self.on_sign is not None:
            self.on_sign(ev, rec, self.filter)
        return rec

    def run(self, events: Iterable[Event], seq_path: str | Path) -> Iterable[dict[str, Any]]:
        """Feed the events to the filter; yields one result record per sign/image event."""
        events = list(events)
        self.prepare(events, seq_path)
        self.start(any(getattr(self._motion.get(e.type), "topometric", False) for e in events))
        for ev in events:
            if ev.type not in OBSERVATION_EVENTS:
                self.move(ev, seq_path)
            elif ev.type == "image":
                yield self.observe(ev, *self.read_frame(ev, seq_path))
            else:
                yield self.observe(ev, ev.cues)


def frame_cues(res: Any) -> tuple[list[Any], dict[str, Any]]:
    """A `SignResult`'s cues (none when the frame was skipped or failed) and the result
    record's ``skipped``/``error`` fields: such a frame counts as "no sign", the run goes on."""
    skipped, error = getattr(res, "skipped", None), getattr(res, "error", None)
    extra: dict[str, Any] = {}
    if skipped:
        extra["skipped"] = skipped
    if error:
        extra["error"] = error
    return ([] if (skipped or error) else list(res.cues)), extra


def node_floor_building(graph: NavGraph, node: Any) -> dict[str, Any]:
    """``floor`` and ``building`` of a node for result lines (docs/architecture.md §6, optional fields):
    its own attributes, else those of the floor node that contains it; keys without a
    value are left out."""
    d = graph.node(node)
    out: dict[str, Any] = {}
    floor, building = d.get("floor"), d.get("building")
    if floor is None or building is None:
        for u, _, e in graph.g.in_edges(node, data=True):
            if e.get("kind") != "contains":
                continue
            du = graph.node(u)
            if du["kind"] == "floor":
                floor = floor if floor is not None else du.get("floor", du.get("label"))
                building = building if building is not None else du.get("building")
            elif du["kind"] == "building" and building is None:
                building = du.get("label", u)
    if floor is not None:
        out["floor"] = floor if isinstance(floor, int | float | str) else str(floor)
    if building is not None:
        out["building"] = building if isinstance(building, int | float | str) else str(building)
    return out


def particles_snapshot(pf: ParticleFilter) -> dict[str, np.ndarray]:
    """Positions and weights of the particles (for plotting)."""
    p = pf.particles
    assert p is not None
    xyz = p.xyz if p.xyz is not None else pf.arrays.pos[p.node]
    return {"xyz": np.array(xyz, copy=True), "weight": p.weight.copy(), "heading": p.heading.copy()}
