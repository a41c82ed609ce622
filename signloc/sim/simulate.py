"""Simulated sign sequences on any graph (docs/architecture.md §5 format), seeded and reproducible.

A robot walks along walkable edges toward random destinations (so it takes stairs when
the destination is on another floor), stops at traversable nodes, turns to face a sign and
reads it. Each sign has 2–5 cues naming reachable places, pointing in the direction of
shortest travel relative to the robot's heading (quantized to the 8 names; UP/DOWN when
the shortest way starts with a floor change: its first vertical edge within
``vertical_reach`` = 25 m of walking), sometimes a LOCATIONAL cue for a place within a few
metres. Motion between signs is an ``action`` event (the moves the robot made, with the
semantics of `signloc.localization.actions`) or a series of ``odometry`` events: at most
4 m each with the rotation riding on the last one of an edge (``odometry``), or one per
graph edge, as a robot that logs between turns: rotate in place, then up to 60 m forward
(``odometry-edge``). ``kidnap=k`` carries the robot, without any motion event, to a stop
at least 60 m away just before sign k (a kidnapped robot).

Noise models (``noise``):

* ``clean``: exact cues (one direction with probability 1), exact motion.
* ``realistic``: about 1 cue in 10 with a wrong direction (60% a neighbouring one), cues
  missed (10%), label typos (25%), abbreviations (15%) and case changes (40%), soft
  direction distributions (half the cues), a distractor cue naming a place that is not in
  the map (30% of signs), odometry with 3% scale and rotation noise, turn noise 0.03 rad.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.directions import DOWN, LOCATIONAL, PLANAR, UP, quantize8, wrap_angle
from signloc.labels import normalize

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

NOISE_MODELS = ("clean", "realistic")
MOTIONS = ("actions", "odometry", "odometry-edge")
#: the longest single odometry increment of ``odometry-edge`` (longer edges in pieces)
EDGE_PIECE = 60.0
#: the least distance of a kidnapping jump (m)
KIDNAP_DISTANCE = 60.0
#: Where signs stand: any traversable node, or junctions only (degree >= 3: decision points).
STOPS = ("any", "junctions")

DISTRACTORS = (
    "Auditorium", "Exhibition Hall", "Bus Stop", "Taxi Stand", "Admin Office", "Loading Bay",
    "Prayer Room", "First Aid", "Lost and Found", "ATM", "Post Office", "Gymnasium",
    "Swimming Pool", "Concourse", "Visitor Centre", "Security Post", "Bicycle Park",
    "Mailroom", "Printing Room", "Lecture Theatre 9", "Student Lounge", "Nursing Room",
)

ABBREVIATIONS = {
    "seminar": "sem", "room": "rm", "library": "lib", "laboratory": "lab", "lecture": "lect",
    "theatre": "lt", "building": "bldg", "centre": "ctr", "center": "ctr", "restaurant": "rest.",
    "multipurpose": "mp", "halls": "hall", "memorial": "mem.", "innovation": "innov.",
    "singapore": "s'pore", "enterprise": "ent.", "university": "univ.",
}


@dataclass(frozen=True)
class NoiseModel:
    wrong_direction: float
    miss: float
    typo: float
    abbreviation: float
    case: float
    soft: float
    distractor: float
    odo_scale: float
    odo_rot: float
    turn: float


NOISE: dict[str, NoiseModel] = {
    "clean": NoiseModel(0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    "realistic": NoiseModel(0.1, 0.1, 0.25, 0.15, 0.4, 0.5, 0.3, 0.03, 0.03, 0.03),
}


def _typo(text: str, rng: np.random.Generator) -> str:
    chars = list(text)
    for _ in range(int(rng.integers(1, 3))):
        if len(chars) < 3:
            break
        i = int(rng.integers(0, len(chars)))
        op = int(rng.integers(0, 4))
        letter = chr(int(rng.integers(97, 123)))
        if op == 0:
            chars[i] = letter
        elif op == 1:
            del chars[i]
        elif op == 2:
            chars.insert(i, letter)
        elif i + 1 < len(chars):
            chars[i], chars[i + 1] = chars[i + 1], chars[i]
    return "".join(chars)


def _abbreviate(text: str) -> str:
    words = text.split()
    out = [ABBREVIATIONS.get(w.lower(), w) for w in words]
    if out == words and words:
        w = max(words, key=len)
        if len(w) > 6:
            out = [x if x != w else w[:4] + "." for x in words]
    return " ".join(out)


def _case(text: str, rng: np.random.Generator) -> str:
    k = int(rng.integers(0, 3))
    return text.upper() if k == 0 else text.lower() if k == 1 else text.title()


class Simulator:
    """Generates sign sequences on one graph (see the module docstring)."""

    def __init__(self, graph: NavGraph, noise: str = "realistic", motion: str = "actions",
                 seed: int = 0, min_cues: int = 2, max_cues: int = 5,
                 place_scale: float = 60.0, max_groups: int = 400, stops: str = "any",
                 vertical_reach: float = 25.0, spread_directions: bool = True) -> None:
        from scipy.sparse.csgraph import connected_components

        from signloc.localization.actions import ActionGraph
        from signloc.localization.config import filter_params
        from signloc.localization.observation import SignObservation

        if noise not in NOISE:
            raise ValueError(f"unknown noise model {noise!r} (one of {', '.join(NOISE_MODELS)})")
        if motion not in MOTIONS:
            raise ValueError(f"unknown motion {motion!r} (one of {', '.join(MOTIONS)})")
        self.graph = graph
        self.a = graph.arrays()
        self.noise_name, self.noise, self.motion = noise, NOISE[noise], motion
        self.rng = np.random.default_rng(seed)
        self.min_cues, self.max_cues, self.place_scale = min_cues, max_cues, place_scale
        self.vertical_reach = vertical_reach
        self.spread_directions = spread_directions
        self.actions = ActionGraph(graph)
        self.router = graph.router()
        self.obs = SignObservation(graph, filter_params())
        a = self.a
        ncomp, comp = connected_components(a.walk_csr(), directed=True, connection="strong")
        trav = np.nonzero(a.traversable)[0]
        if trav.size == 0:
            raise ValueError("the graph has no traversable nodes")
        sizes = np.bincount(comp[trav], minlength=ncomp)
        big = int(np.argmax(sizes))
        self.in_big = comp == big
        if stops not in STOPS:
            raise ValueError(f"unknown stops {stops!r} (one of {', '.join(STOPS)})")
        deg = np.diff(a.walk_ptr)
        self.stop_mask = a.traversable & self.in_big
        if stops == "junctions":
            junction = self.stop_mask & (deg >= 3)
            if junction.sum() >= 2:
                self.stop_mask = junction
        self.stops = np.nonzero(self.stop_mask)[0]
        # display text per normalized label; groups a robot can be sent to
        display: dict[str, str] = {}
        for nid in graph.labelled_nodes():
            d = graph.node(nid)
            for text in [d["label"], *(d.get("aliases") or [])]:
                display.setdefault(normalize(text), str(text))
        groups = [t for t in self.obs.group_texts if len(t) >= 3 and t in display]
        if len(groups) > max_groups:
            groups = list(self.rng.choice(groups, max_groups, replace=False))
        self.groups = groups
        self.display = display
        distract = []
        for name in DISTRACTORS:
            m = self.obs.labels.best(name, threshold=0.8)
            if m is None:
                distract.append(name)
        self.distractors = distract or ["Nowhere In Particular"]
        self._targets: dict[str, Any] = {}

    def _target(self, text: str):
        t = self._targets.get(text)
        if t is None:
            t = self._targets[text] = self.obs.target(text)
        return t

    # ----- signs -------------------------------------------------------------------------
    def _direction(self, tgt, v: int, heading: float) -> str:
        vert = int(tgt.vertical(self.obs._walk_dz, self.obs._vertical_edge, self.vertical_reach)[v])
        if vert > 0:
            return UP
        if vert < 0:
            return DOWN
        rel = float(tgt.angle[v]) - heading
        return PLANAR[int(quantize8(rel))]

    def _noisy_directions(self, name: str) -> dict[str, float]:
        nz, rng = self.noise, self.rng
        if rng.random() < nz.wrong_direction:
            if name in PLANAR and rng.random() < 0.6:
                k = PLANAR.index(name) + (1 if rng.random() < 0.5 else -1)
                name = PLANAR[k % 8]
            else:
                others = [d for d in (*PLANAR, UP, DOWN) if d != name]
                name = others[int(rng.integers(0, len(others)))]
        if name in PLANAR and rng.random() < nz.soft:
            main = float(rng.uniform(0.6, 0.9))
            k = PLANAR.index(name)
            rest = (1.0 - main) / 2
            return {name: round(main, 3), PLANAR[(k + 1) % 8]: round(rest, 3),
                    PLANAR[(k - 1) % 8]: round(rest, 3)}
        return {name: 1.0}

    def _noisy_label(self, text: str) -> str:
        nz, rng = self.noise, self.rng
        if rng.random() < nz.abbreviation:
            text = _abbreviate(text)
        if rng.random() < nz.typo:
            text = _typo(text, rng)
        if rng.random() < nz.case:
            text = _case(text, rng)
        return text

    def sign(self, v: int, heading: float) -> list[dict[str, Any]]:
        """The cues of a sign at node index v read with the given heading."""
        rng, nz = self.rng, self.noise
        cand, dist = [], []
        near: tuple[float, str] | None = None
        for text in self.groups:
            tgt = self._target(text)
            d = float(tgt.dist[v])
            if tgt.ok[v] and math.isfinite(d):
                cand.append(text)
                dist.append(d)
            if math.isfinite(d) and d <= 10.0 and (near is None or d < near[0]):
                near = (d, text)
        cues = []
        if cand:
            w = np.exp(-np.asarray(dist) / self.place_scale)
            k = min(int(rng.integers(self.min_cues, self.max_cues + 1)), len(cand))
            if self.spread_directions:
                cues = self._spread_pick(cand, w, k, v, heading)
            else:
                pick = rng.choice(len(cand), size=k, replace=False, p=w / w.sum())
                cues = [(cand[int(i)], self._direction(self._target(cand[int(i)]), v, heading))
                        for i in pick]
        if near is not None and rng.random() < 0.2:
            cues.append((near[1], LOCATIONAL))
        out = []
        for text, name in cues:
            if nz.miss and rng.random() < nz.miss and len(cues) > 1:
                continue
            label = self.display[text]
            dirs = {name: 1.0} if name == LOCATIONAL else self._noisy_directions(name)
            out.append({"label": self._noisy_label(label), "directions": dirs})
        if not out and cues:
            text, name = cues[0]
            out.append({"label": self.display[text], "directions": {name: 1.0}})
        if rng.random() < nz.distractor:
            name = PLANAR[int(rng.integers(0, 8))]
            out.append({"label": self.distractors[int(rng.integers(0, len(self.distractors)))],
                        "directions": {name: 1.0}})
        order = rng.permutation(len(out))
        return [out[int(i)] for i in order]

    def _spread_pick(self, cand: list[str], w: np.ndarray, k: int, v: int,
                     heading: float) -> list[tuple[str, str]]:
        """k cues drawn by weight, first one per direction, as wayfinding signs list
        destinations per branch; then more places in directions already named."""
        keys = self.rng.random(len(cand)) ** (1.0 / np.maximum(w, 1e-12))  # weighted order
        order = np.argsort(-keys)[: max(4 * k, 16)]
        named = [(cand[int(i)], self._direction(self._target(cand[int(i)]), v, heading))
                 for i in order]
        first: list[Any] = []
        rest: list[Any] = []
        seen: set[Any] = set()
        for text, name in named:
            (rest if name in seen else first).append((text, name))
            seen.add(name)
        return (first + rest)[:k]

    # ----- walking -----------------------------------------------------------------------
    def _new_dest(self, v: int) -> int:
        for _ in range(20):
            d = int(self.stops[int(self.rng.integers(0, self.stops.size))])
            if d != v:
                return d
        return v

    def _walk(self, v: int, heading: float,
              dest: int) -> tuple[list[int], list[str], int, float, int]:
        """Edges taken from v to the next stop; returns (edges, moves, node, heading, dest)."""
        a, act, rng = self.a, self.actions, self.rng
        n_edges = int(rng.integers(2, 8))
        edges: list[int] = []
        moves: list[str] = []
        x, h = v, heading
        for step in range(n_edges + 20):
            if step >= n_edges and self.stop_mask[x]:
                break
            route = self.router.route_to_indices([dest])
            if x == dest or route.edge[x] < 0:
                dest = self._new_dest(x)
                route = self.router.route_to_indices([dest])
                if route.edge[x] < 0:
                    break
            e = int(route.edge[x])
            move = self.move_name(e, h)
            if self.motion == "actions":
                actual = int(act.best_edge(np.array([x]), np.array([h]), move)[0])
                e = actual if actual >= 0 else e
            edges.append(e)
            moves.append(move)
            h = float(act.heading_after(np.array([e]), np.array([h]))[0])
            x = int(a.walk_dst[e])
        if not self.stop_mask[x]:  # never stop off the state space: stop at the last stop
            x, h, keep = v, heading, 0
            hh = heading
            for i, e in enumerate(edges):
                hh = float(act.heading_after(np.array([e]), np.array([hh]))[0])
                if self.stop_mask[a.walk_dst[e]]:
                    x, h, keep = int(a.walk_dst[e]), hh, i + 1
            edges, moves = edges[:keep], moves[:keep]
        return edges, moves, x, h, dest

    def move_name(self, e: int, heading: float) -> str:
        """The move name of taking edge e with the given heading."""
        act = self.actions
        if act.vertical[e]:
            return UP if self.a.walk_dz[e] > 0 else DOWN
        return PLANAR[int(quantize8(float(self.a.walk_angle[e]) - heading))]

    def _turn(self) -> float:
        choices = np.array([0.0, math.pi / 2, -math.pi / 2, math.pi / 4, -math.pi / 4, math.pi])
        k = self.rng.choice(choices.size, p=[0.3, 0.2, 0.2, 0.1, 0.1, 0.1])
        return float(choices[k] + self.rng.normal(0.0, 0.1))

    def _odometry(self, v: int, heading: float, edges: list[int], turn: float) -> list[dict]:
        if self.motion == "odometry-edge":
            return self._odometry_per_edge(heading, edges, turn)
        a, act, nz, rng = self.a, self.actions, self.noise, self.rng
        events = []
        h = heading
        rot = 0.0
        pending: list[float] | None = None

        def emit(f: float, up: float, r: float) -> None:
            fn = f * (1 + rng.normal(0.0, nz.odo_scale)) if nz.odo_scale else f
            sn = rng.normal(0.0, nz.odo_scale * abs(f)) if nz.odo_scale else 0.0
            rn = r + rng.normal(0.0, nz.odo_rot * (1 + abs(r))) if nz.odo_rot else r
            events.append({"type": "odometry",
                           "delta": [round(fn, 4), round(sn, 4), round(up, 4), round(rn, 5)]})

        for e in edges:
            newh = float(act.heading_after(np.array([e]), np.array([h]))[0])
            rot = wrap_angle(newh - h)
            if pending is not None:
                emit(pending[0], pending[1], rot)
            elif abs(rot) > 1e-9:
                emit(0.0, 0.0, rot)
            h = newh
            d = a.pos[a.walk_dst[e]] - a.pos[a.walk_src[e]]
            length = float(math.hypot(d[0], d[1]))
            chunks = max(1, int(math.ceil(length / 4.0)))
            for c in range(chunks):
                up = float(d[2]) / chunks
                if c < chunks - 1:
                    emit(length / chunks, up, 0.0)
                else:
                    pending = [length / chunks, up]
        if pending is not None:
            emit(pending[0], pending[1], turn)
        else:
            emit(0.0, 0.0, turn)
        return events

    def _odometry_per_edge(self, heading: float, edges: list[int], turn: float) -> list[dict]:
        """One increment per edge: rotate in place toward it, then forward along it (in
        pieces of at most EDGE_PIECE m), noise per increment; the final turn in place."""
        a, act, nz, rng = self.a, self.actions, self.noise, self.rng
        events: list[dict] = []

        def emit(f: float, up: float, r: float) -> None:
            fn = f * (1 + rng.normal(0.0, nz.odo_scale)) if nz.odo_scale else f
            sn = rng.normal(0.0, nz.odo_scale * abs(f)) if nz.odo_scale else 0.0
            rn = r * (1 + rng.normal(0.0, nz.odo_rot)) if nz.odo_rot else r
            events.append({"type": "odometry",
                           "delta": [round(fn, 4), round(sn, 4), round(up, 4), round(rn, 5)]})

        h = heading
        for e in edges:
            newh = float(act.heading_after(np.array([e]), np.array([h]))[0])
            rot = wrap_angle(newh - h)
            if abs(rot) > 1e-9:
                emit(0.0, 0.0, rot)
            h = newh
            d = a.pos[a.walk_dst[e]] - a.pos[a.walk_src[e]]
            length = float(math.hypot(d[0], d[1]))
            pieces = max(1, int(math.ceil(length / EDGE_PIECE)))
            for _ in range(pieces):
                emit(length / pieces, float(d[2]) / pieces, 0.0)
        if abs(turn) > 1e-9:
            emit(0.0, 0.0, turn)
        return events

    def _kidnap(self, v: int) -> int:
        """A stop at least KIDNAP_DISTANCE m from v (the farthest of a few random ones)."""
        a = self.a
        far = self.stops[np.linalg.norm(a.pos[self.stops] - a.pos[v], axis=1) >= KIDNAP_DISTANCE]
        pool = far if far.size else self.stops
        return int(pool[int(self.rng.integers(0, pool.size))])

    def sequence(self, n_signs: int, kidnap: int = 0) -> list[dict[str, Any]]:
        """One sequence of `n_signs` signs with the motion in between (event dicts); with
        `kidnap` = k > 0 the robot is carried elsewhere, unreported, before sign k."""
        a, rng = self.a, self.rng
        v = int(self.stops[int(rng.integers(0, self.stops.size))])
        heading = float(rng.uniform(-math.pi, math.pi))
        dest = self._new_dest(v)
        events: list[dict[str, Any]] = []
        for s in range(n_signs):
            if kidnap and s == kidnap:
                v = self._kidnap(v)
                heading = float(rng.uniform(-math.pi, math.pi))
                dest = self._new_dest(v)
            elif s > 0:
                edges, moves, x, h, dest = self._walk(v, heading, dest)
                turn = self._turn()
                true_h = wrap_angle(h + turn)
                if self.motion == "actions":
                    reported = turn + (rng.normal(0.0, self.noise.turn) if self.noise.turn else 0.0)
                    events.append({"type": "action", "moves": moves, "turn": round(reported, 5)})
                else:
                    events.extend(self._odometry(v, heading, edges, turn))
                v, heading = x, true_h
            events.append({"type": "sign", "cues": self.sign(v, heading),
                           "gt": {"node": a.ids[v], "heading": round(heading, 5)}})
        return events


def simulate(graph: NavGraph, n: int = 10, signs: int = 5, noise: str = "realistic",
             motion: str = "actions", seed: int = 0, stops: str = "any",
             spread_directions: bool = True, kidnap: int = 0) -> list[list[dict[str, Any]]]:
    """`n` simulated sequences of `signs` signs each (lists of event dicts)."""
    if kidnap < 0 or (kidnap and kidnap >= signs):
        raise ValueError(f"kidnap must be 0 (off) or a sign index 1..{signs - 1}, got {kidnap}")
    sim = Simulator(graph, noise=noise, motion=motion, seed=seed, stops=stops,
                    spread_directions=spread_directions)
    return [sim.sequence(signs, kidnap=kidnap) for _ in range(n)]


def simulate_to_dir(graph: NavGraph, out: str | os.PathLike[str], n: int = 10, signs: int = 5,
                    noise: str = "realistic", motion: str = "actions", seed: int = 0,
                    stops: str = "any", spread_directions: bool = True,
                    kidnap: int = 0) -> list[Path]:
    """Write `n` sequences as ``seq_000.jsonl``, ... into `out`; returns the paths."""
    from signloc.atomic import ensure_dir
    from signloc.sequence import write_sequence

    outdir = ensure_dir(out, what="sequence folder")
    paths = []
    for i, seq in enumerate(simulate(graph, n, signs, noise, motion, seed, stops,
                                     spread_directions, kidnap)):
        p = outdir / f"seq_{i:03d}.jsonl"
        write_sequence(p, seq)
        paths.append(p)
    return paths
