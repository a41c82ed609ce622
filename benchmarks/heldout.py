"""Held-out sequences: an independent generator, *not* `signloc.sim.simulate`.

Routing is its own (networkx Dijkstra on the walkable edges, directions from its own
shortest-path trees), and so are the noise models, so that the localizer is not measured
on the semantics of the simulator it was developed with. Motion is written four ways
from the same walk:

* ``edge``: one odometry increment per graph edge, as a robot that logs between turns:
  rotate in place, then up to 60 m forward (longer edges in pieces), 5 % noise;
* ``small``: the same noisy motion cut into increments of at most 2 m;
* ``hz50``: the same motion at 50 Hz (1.4 m/s walking, 1 rad/s turning);
* ``actions``: action events (moves quantized to the 8 directions, UP/DOWN).

Sign noise (and the noise of reported turns) has a random stream of its own: the clean and
realistic sequences of one seed are the same walks with the same signs, paired.

A sign lists 2-4 places, nearer ones more often, one per direction first and then more
in directions already named; a label shared by several places (a staircase with a place
node on every floor) is one destination, the nearest of them, as signs mean it.

After a vertical edge (stairs, lift) the robot leaves in a random direction (switchback
stairs, lift doors on either side). ``kidnap=(a, b)`` gives a signs at one place, then
carries the robot (no motion reported) to a node at least 60 m away for b signs.
"""

from __future__ import annotations

import math
from typing import Any

import networkx as nx
import numpy as np

from signloc.labels import normalize

NAMES8 = ("STRAIGHT", "STRAIGHT-LEFT", "LEFT", "BACK-LEFT", "BACK", "BACK-RIGHT", "RIGHT",
          "STRAIGHT-RIGHT")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _name8(rel: float) -> str:
    return NAMES8[int(round(_wrap(rel) / (math.pi / 4))) % 8]


class HeldOut:
    """Independent sequence generator on a `NavGraph` (see the module docstring)."""

    def __init__(self, graph, seed: int = 0, noise: str = "realistic") -> None:
        self.graph = graph
        self.rng = np.random.default_rng(seed)
        # sign and action-report noise draw from a stream of their own, so that the clean
        # and realistic sequences of one seed are the same walks with the same signs
        # (paired: their difference is the noise alone)
        self.noise_rng = np.random.default_rng([seed, 1])
        self.noise = noise
        g = nx.DiGraph()
        for u, v, d in graph.g.edges(data=True):
            if graph.is_walkable_edge(u, v, d):
                g.add_edge(u, v, w=max(float(d.get("length", 0.0)), 1e-3))
        big = max(nx.strongly_connected_components(g), key=len)
        self.g = g.subgraph(big).copy()
        self.stops = [n for n in self.g if graph.node(n)["kind"] in ("intersection", "terminal")]
        # one destination per label, as a sign means it: places sharing a label (a
        # staircase with a place node on every floor, two "Stair 1" in two buildings) are
        # one destination, the nearest of them (docs/architecture.md §3)
        groups: dict[str, tuple[str, list]] = {}
        for n in graph.labelled_nodes():
            d = graph.node(n)
            if d["kind"] != "place":
                continue
            acc = [a for a in graph.access_nodes(n) if a in self.g]
            if acc:
                key = normalize(str(d["label"]))
                groups.setdefault(key, (str(d["label"]), []))[1].extend(acc)
        self.places = list(groups.values())
        self._trees: dict[Any, tuple[dict, dict]] = {}

    # ----- geometry ----------------------------------------------------------------------
    def pos(self, n) -> np.ndarray:
        return np.asarray(self.graph.node(n)["pos"], dtype=float)

    def angle(self, u, v) -> float:
        d = self.pos(v) - self.pos(u)
        return math.atan2(d[1], d[0])

    def vertical(self, u, v) -> bool:
        return bool(abs(self.pos(v)[2] - self.pos(u)[2]) > 0.5)

    def _tree(self, target):
        """Distances and next hops toward `target` (Dijkstra on the reversed graph)."""
        if target not in self._trees:
            dist, paths = nx.single_source_dijkstra(self.g.reverse(copy=False), target, weight="w")
            nxt = {n: p[-2] for n, p in paths.items() if len(p) > 1}
            self._trees[target] = (dist, nxt)
        return self._trees[target]

    # ----- signs -------------------------------------------------------------------------
    def _cue_direction(self, v, heading: float, acc: list) -> tuple[str, float] | None:
        best = None
        for a in acc:
            dist, nxt = self._tree(a)
            if v in dist and (best is None or dist[v] < best[0]):
                best = (dist[v], a)
        if best is None:
            return None
        d, a = best
        if d < 1e-6:
            return "LOCATIONAL", 0.0
        # UP/DOWN when the first floor change on the way is within 25 m
        walked, x = 0.0, v
        while x != a:
            y = self._tree(a)[1][x]
            if self.vertical(x, y):
                if walked <= 25.0:
                    return ("UP" if self.pos(y)[2] > self.pos(x)[2] else "DOWN"), d
                break
            walked += self.g.edges[x, y]["w"]
            x = y
        first = self._tree(a)[1][v]
        return _name8(self.angle(v, first) - heading), d

    def sign(self, v, heading: float) -> list[dict[str, Any]]:
        rng = self.rng
        cands = []
        for label, acc in self.places:
            r = self._cue_direction(v, heading, acc)
            if r is not None:
                cands.append((label, r[0], r[1]))
        if not cands:
            return []
        w = np.array([math.exp(-c[2] / 80.0) for c in cands])
        order = rng.choice(len(cands), size=len(cands), replace=False, p=w / w.sum())
        k = int(rng.integers(2, 5))
        # one place per direction first, as signs list destinations per branch; then more
        # places in directions already named, up to k
        first: list[int] = []
        rest: list[int] = []
        named: set[str] = set()
        for i in order:
            (rest if cands[i][1] in named else first).append(int(i))
            named.add(cands[i][1])
        chosen = [cands[i] for i in (first + rest)[:k]]
        cues = [self._noisy(label, d) for label, d, _ in chosen]
        rng = self.noise_rng
        if self.noise == "realistic":
            if len(cues) > 1 and rng.random() < 0.1:
                cues.pop(int(rng.integers(len(cues))))
            if rng.random() < 0.3:
                cues.append({"label": str(rng.choice(["Toilets", "Exit", "Fire Assembly Point",
                                                       "Staff Only"])),
                             "directions": {str(rng.choice(NAMES8)): 1.0}})
        return cues

    def _noisy(self, label: str, d: str) -> dict[str, Any]:
        rng = self.noise_rng
        if self.noise != "realistic":
            return {"label": label, "directions": {d: 1.0}}
        if d in NAMES8 and rng.random() < 0.1:
            j = NAMES8.index(d) + int(rng.choice([-1, 1]))
            d = NAMES8[j % 8]
        if rng.random() < 0.2 and len(label) > 4:
            i = int(rng.integers(len(label)))
            label = label[:i] + label[i + 1:]
        if rng.random() < 0.3:
            label = label.upper()
        dirs = {d: 1.0}
        if d in NAMES8 and rng.random() < 0.5:
            p = float(rng.uniform(0.65, 0.9))
            j = NAMES8.index(d)
            dirs = {d: p, NAMES8[(j + 1) % 8]: (1 - p) / 2, NAMES8[(j - 1) % 8]: (1 - p) / 2}
        return {"label": label, "directions": dirs}

    # ----- walks -------------------------------------------------------------------------
    def _route(self, v, hops: int) -> list:
        """A shortest path from v toward a random destination, cut after `hops` stops."""
        for _ in range(50):
            dest = self.stops[int(self.rng.integers(len(self.stops)))]
            if dest == v:
                continue
            path = nx.shortest_path(self.g, v, dest, weight="w")
            out, stops = [v], 0
            for x in path[1:]:
                out.append(x)
                if x in self.stops:
                    stops += 1
                    if stops >= hops:
                        break
            if out[-1] in self.stops and len(out) > 1:
                return out
        return [v]

    def sequence(self, n_signs: int = 5, kidnap: tuple[int, int] | None = None) -> dict[str, list]:
        """One walk as events in every motion form: {"edge": [...], "small": [...],
        "hz50": [...], "actions": [...]} (identical signs and ground truth)."""
        rng = self.rng
        v = self.stops[int(rng.integers(len(self.stops)))]
        heading = float(rng.uniform(-math.pi, math.pi))
        forms: dict[str, list] = {k: [] for k in ("edge", "small", "hz50", "actions")}
        total = n_signs if kidnap is None else kidnap[0] + kidnap[1]
        act_heading = heading
        for i in range(total):
            if kidnap is not None and i == kidnap[0]:
                far = [s for s in self.stops
                       if np.linalg.norm(self.pos(s) - self.pos(v)) >= 60.0]
                v = far[int(rng.integers(len(far)))]
                heading = act_heading = float(rng.uniform(-math.pi, math.pi))
            elif i > 0:
                path = self._route(v, int(rng.integers(2, 6)))
                moves = []
                for a, b in zip(path[:-1], path[1:], strict=True):
                    heading, act_heading = self._edge_motion(a, b, heading, act_heading, forms,
                                                             moves)
                v = path[-1]
                turn = float(rng.choice([0.0, math.pi / 4, -math.pi / 4, math.pi / 2,
                                         -math.pi / 2, math.pi]))
                turn += float(rng.normal(0.0, 0.1))
                heading = _wrap(heading + turn)
                act_heading = _wrap(act_heading + turn)
                self._emit_turn(turn, forms)
                forms["actions"].append({"type": "action", "moves": moves,
                                         "turn": round(turn + (self.noise_rng.normal(0, 0.03)
                                                       if self.noise == "realistic" else 0.0), 4)})
            cues = self.sign(v, heading)
            ev = {"type": "sign", "cues": cues, "gt": {"node": v, "heading": round(heading, 4)}}
            for f in forms.values():
                f.append(ev)
        return forms

    def _emit_turn(self, r: float, forms: dict[str, list]) -> None:
        rn = r * (1 + 0.05 * self.rng.standard_normal())
        forms["edge"].append({"type": "odometry", "delta": [0.0, 0.0, 0.0, rn]})
        forms["small"].append({"type": "odometry", "delta": [0.0, 0.0, 0.0, rn]})
        k = max(1, int(math.ceil(abs(rn) / (1.0 / 50))))
        forms["hz50"].extend({"type": "odometry", "delta": [0.0, 0.0, 0.0, rn / k]} for _ in range(k))

    def _edge_motion(self, a, b, heading: float, act_heading: float, forms: dict[str, list],
                     moves: list[str]) -> tuple[float, float]:
        rng = self.rng
        pa, pb = self.pos(a), self.pos(b)
        planar = float(np.hypot(*(pb - pa)[:2]))
        dz = float(pb[2] - pa[2])
        vert = self.vertical(a, b)
        ang = self.angle(a, b) if planar >= 0.3 else heading
        # actions: the move relative to the action semantics' heading
        if vert:
            moves.append("UP" if dz > 0 else "DOWN")
            act_heading = ang if planar >= 0.3 else act_heading
        else:
            moves.append(_name8(ang - act_heading))
            act_heading = ang
        # odometry: rotate in place toward the edge, then forward (pieces of <= 60 m)
        rot = _wrap(ang - heading) if planar >= 0.3 else 0.0
        if abs(rot) > 1e-9:
            self._emit_turn(rot, forms)
        heading = _wrap(heading + rot)
        pieces = max(1, int(math.ceil(planar / 60.0))) if planar > 0 else 1
        for _ in range(pieces):
            f = planar / pieces * (1 + 0.05 * rng.standard_normal())
            u = dz / pieces * (1 + 0.05 * rng.standard_normal())
            s = 0.02 * f * rng.standard_normal()
            forms["edge"].append({"type": "odometry", "delta": [f, s, u, 0.0]})
            k = max(1, int(math.ceil(max(abs(f), abs(u)) / 2.0)))
            forms["small"].extend({"type": "odometry", "delta": [f / k, s / k, u / k, 0.0]}
                                  for _ in range(k))
            k = max(1, int(math.ceil(max(abs(f), abs(u)) / (1.4 / 50))))
            forms["hz50"].extend({"type": "odometry", "delta": [f / k, s / k, u / k, 0.0]}
                                 for _ in range(k))
        if vert:  # leaves the stairs or lift facing any way; its moves count from there
            heading = act_heading = float(rng.uniform(-math.pi, math.pi))
        return heading, act_heading


def run_sequence(graph, config, events: list[dict], seed: int = 0) -> list[dict[str, Any]]:
    """Localize one in-memory sequence; returns the result records."""
    from signloc.localization.run import Localizer

    loc = Localizer(graph, config, seed=seed)
    return list(loc.run(_events(graph, events), "heldout.jsonl"))


def _events(graph, events: list[dict]) -> list:
    """In-memory event dicts as the localizer's parsed events (line = index + 1)."""
    from signloc.sequence import Event, parse_event

    evs = []
    for i, obj in enumerate(events):
        etype, data, gt, t, cues = parse_event(obj, graph)
        evs.append(Event(index=i, line=i + 1, type=etype, data=data, gt=gt, t=t, cues=cues))
    return evs


def score(graph, events: list[dict], records: list[dict]) -> list[bool]:
    """Per-sign correctness (node and heading within π/4)."""
    from signloc.eval.localization import heading_ok

    gts = [e["gt"] for e in events if e["type"] == "sign"]
    return [r["node"] == g["node"] and heading_ok(r["heading"], g["heading"])
            for r, g in zip(records, gts, strict=True)]


def score_within(graph, events: list[dict], records: list[dict], metres: float = 2.0) -> list[bool]:
    """Per-sign correctness with the node relaxed to any node within `metres` of the
    ground truth (same floor; heading within π/4 as in `score`). Not the paper's measure
    (node must match): reported beside it to tell metric misses between stops a metre or
    two apart from wrong places."""
    from signloc.eval.localization import heading_ok

    a = graph.arrays()
    gts = [e["gt"] for e in events if e["type"] == "sign"]
    out = []
    for r, g in zip(records, gts, strict=True):
        d = a.pos[a.index[r["node"]]] - a.pos[a.index[g["node"]]]
        near = float(np.hypot(d[0], d[1])) <= metres and abs(float(d[2])) < 1.0
        out.append(near and heading_ok(r["heading"], g["heading"]))
    return out


def first_localized(correct: list[bool]) -> int | None:
    last_wrong = max((i for i, c in enumerate(correct) if not c), default=-1)
    return last_wrong + 2 if last_wrong + 1 < len(correct) else None


#: heading grid (states per node) and move tolerance (the 8-way quantization plus the
#: reported turn's rounding) of `consistency_ceiling`
CEILING_HEADINGS = 180
CEILING_TOLERANCE = math.pi / 8 + 0.03


def consistency_ceiling(graph, sequences: list[list[dict]], at_sign: int = 2) -> dict[str, Any]:
    """How often the first `at_sign` clean signs and the actions between them single out
    the true node at all: an exact posterior over every (traversable node, heading on a
    2° grid) state with hard consistency, not the localizer. A sign's cue counts a state
    consistent when its named direction's sector (±π/8) holds the way toward the place
    (the observation model with a zero floor, sector-flat, product over cues); an action
    keeps the states whose every move finds an edge within the quantization of its
    direction (the action semantics, no slip; after UP/DOWN each state takes one random
    heading, as the motion model's vertical spread does, so that step is sampled, not
    exact). Action sequences only (an odometry event raises ValueError).

    Returns ``{"sequences", "truth_consistent", "ceiling"}``: the share of sequences whose
    truth survives (1.0 when the generator and the models mean the same thing) and the
    expected share localized at sign `at_sign` by a perfect filter that picks uniformly
    among the nodes of largest posterior mass (ties share the credit). Meaningful for
    clean signs only; a realistic sequence of the same walk carries less information
    (`exact_posterior` with the filter's own sign model measures that)."""
    return exact_posterior(graph, sequences, at_sign, HARD_SIGNS)


#: the sign model of `consistency_ceiling`: hard sector consistency, no floor
HARD_SIGNS = {"likelihood_floor": 0.0, "combine": "product", "sigma": 0.05,
              "sector_halfwidth": math.pi / 8, "match_full_score": 0.0,
              "direction_confusion": 0.0}


def exact_posterior(graph, sequences: list[list[dict]], at_sign: int = 2,
                    signs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The exact posterior at sign `at_sign` over every (traversable node, 2° heading)
    state under the sign model `signs` (``[filter]`` overrides; None: the filter's
    defaults) and the hard action model of `consistency_ceiling`: what inference without
    sampling error makes of the signs with that model. Returns ``{"sequences",
    "truth_consistent", "ceiling"}`` as `consistency_ceiling` does ("ceiling": the share
    whose truth is the node of largest mass, ties sharing the credit)."""
    from signloc.localization.config import filter_params
    from signloc.localization.observation import SignObservation
    from signloc.particles import Particles
    from signloc.registry import get_registry
    from signloc.sequence import parse_event

    a = graph.arrays()
    obs = SignObservation(graph, filter_params(signs))
    motion = get_registry().create(
        "motion_model", "topological",
        {"slip": 0.0, "heading_noise": 0.0, "stuck_weight": 0.0, "vertical_heading_spread": 1.0,
         "max_turn": CEILING_TOLERANCE, "max_turn_next": CEILING_TOLERANCE}, graph=graph)
    trav = np.nonzero(a.traversable)[0]
    node0 = np.repeat(trav, CEILING_HEADINGS)
    head0 = np.tile(np.arange(CEILING_HEADINGS) * (2 * math.pi / CEILING_HEADINGS) - math.pi,
                    trav.size)
    rng = np.random.default_rng(0)
    alive = credit = 0.0
    for seq in sequences:
        p = Particles(node0.copy(), head0.copy(), np.ones(node0.size))
        k = 0
        for obj in seq:
            if obj["type"] == "action":
                p = motion.move(p, obj, rng)
                continue
            if obj["type"] != "sign":
                raise ValueError(f"exact_posterior takes action sequences, got {obj['type']!r}")
            _, _, gt, _, cues = parse_event(obj, graph)
            p.weight = p.weight * obs.likelihood(obs.prepare(cues), p.node, p.heading)
            k += 1
            if k < at_sign:
                continue
            mass = np.bincount(p.node, weights=p.weight, minlength=a.n)
            top = mass.max()
            truth = mass[a.index[gt.node]]
            alive += float(truth > 0)
            if top > 0 and truth >= top * (1 - 1e-9):
                credit += 1.0 / int((mass >= top * (1 - 1e-9)).sum())
            break
    n = max(len(sequences), 1)
    return {"sequences": len(sequences), "truth_consistent": alive / n, "ceiling": credit / n}


DISTRACTORS = ("toilets", "exit", "fire assembly point", "staff only")


def _trace(graph, config, events: list[dict], seed: int) -> list[dict[str, Any]]:
    """Localize a sequence; per sign: correct, the mass near the truth just before the
    update, converged, and each matched cue's best place (normalized label)."""
    from signloc.directions import wrap_angle
    from signloc.eval.localization import heading_ok
    from signloc.localization.run import Localizer

    a = graph.arrays()
    evs = _events(graph, events)
    loc = Localizer(graph, config, seed=seed)
    loc.prepare(evs, "heldout.jsonl")
    loc.start(False)
    out = []
    for ev in evs:
        if ev.type != "sign":
            loc.move(ev, "heldout.jsonl")
            continue
        assert ev.gt is not None and loc.filter.particles is not None
        p = loc.filter.particles
        near = (p.node == a.index[ev.gt.node]) & (
            np.abs(wrap_angle(p.heading - ev.gt.heading)) <= math.pi / 4)
        sign = loc.filter.obs.prepare(ev.cues)
        rec = loc.observe(ev, ev.cues)
        out.append({"ok": rec["node"] == ev.gt.node and heading_ok(rec["heading"], ev.gt.heading),
                    "pre": float(p.weight[near].sum()), "converged": bool(rec["converged"]),
                    "matches": [c.matches[0][0] for c in sign.cues]})
    return out


def diagnose_actions(graph, config, seeds: tuple[int, ...], n: int = 30) -> dict[str, Any]:
    """Why realistic action sequences are not localized by sign 2, from paired clean and
    realistic sequences (the same walks). Each failure is classified at its first wrong
    sign from sign 2 on, first match wins:

    * ``a_killed``: the truth's mass before that sign is below its uniform-prior level
      (motion or resampling lost the true pose);
    * ``d_action_model``: the motion model, run without noise from the true pose at the
      sign before, does not reach the true node (a flat walk the action semantics read
      differently);
    * ``c_label``: a cue's best match is a place the clean signs did not name;
    * ``b_noise``: the clean signs of the same walk are localized by sign 2 (the noise —
      a direction flipped to a neighbour, a cue dropped — took the information);
    * ``b_information``: the clean signs fail too (the signs and actions leave other
      places as likely).

    Returns the counts, the number of failures and how many of them were reported
    converged at the failing sign (a failure should not be)."""
    from signloc.particles import Particles
    from signloc.registry import get_registry

    a = graph.arrays()
    exact = get_registry().create("motion_model", "topological",
                                  {"slip": 0.0, "heading_noise": 0.0,
                                   "vertical_heading_spread": 0.0}, graph=graph)
    uniform = 1.0 / max(int(a.traversable.sum()), 1) / 4  # the truth's π/4 window of 2π
    counts = {k: 0 for k in ("a_killed", "d_action_model", "c_label", "b_noise",
                             "b_information")}
    total = converged = 0
    rng = np.random.default_rng(0)
    for seed in seeds:
        gens = {nz: HeldOut(graph, seed=seed, noise=nz) for nz in ("clean", "realistic")}
        for i in range(n):
            seqs = {nz: g.sequence(5)["actions"] for nz, g in gens.items()}
            real = _trace(graph, config, seqs["realistic"], i)
            f = first_localized([r["ok"] for r in real])
            total += 1
            if f is not None and f <= 2:
                continue
            k = next(j for j in range(1, len(real)) if not real[j]["ok"])
            converged += real[k]["converged"]
            signs = [e for e in seqs["clean"] if e["type"] == "sign"]
            act = [e for e in seqs["clean"] if e["type"] == "action"][k - 1]
            g0 = signs[k - 1]["gt"]
            q = exact.move(Particles(np.array([a.index[g0["node"]]]), np.array([g0["heading"]]),
                                     np.ones(1)), act, rng)
            flat = all(m not in ("UP", "DOWN") for m in act["moves"])
            named = {normalize(c["label"]) for s in signs[:k + 1] for c in s["cues"]}
            fc = first_localized([r["ok"] for r in _trace(graph, config, seqs["clean"], i)])
            if real[k]["pre"] < uniform:
                counts["a_killed"] += 1
            elif flat and (q.node[0] != a.index[signs[k]["gt"]["node"]] or q.weight[0] < 1):
                counts["d_action_model"] += 1
            elif any(m not in named and m not in DISTRACTORS for r in real[:k + 1]
                     for m in r["matches"]):
                counts["c_label"] += 1
            elif fc is not None and fc <= 2:
                counts["b_noise"] += 1
            else:
                counts["b_information"] += 1
    return {"sequences": total, "failures": sum(counts.values()), **counts,
            "converged_at_failure": converged}


if __name__ == "__main__":  # python -m benchmarks.heldout --diagnose 201,202,...
    import sys

    from signloc.config import load_config
    from signloc.graph.load import load_graph

    if len(sys.argv) == 3 and sys.argv[1] == "--diagnose":
        print(diagnose_actions(load_graph("campus"), load_config(None),
                               tuple(int(s) for s in sys.argv[2].split(","))))
    else:
        print("usage: python -m benchmarks.heldout --diagnose SEED,SEED,...")
