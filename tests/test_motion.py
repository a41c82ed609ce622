"""Motion plugins (topological actions, odometry) on hand-made graphs and across the two
floors of the campus graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from loc_graphs import plus_graph, two_floor_graph

from signloc.particles import Particles
from signloc.registry import get_registry


def _particles(graph, node_id, heading, n=300, xyz=False):
    a = graph.arrays()
    node = np.full(n, a.index[node_id], dtype=np.int64)
    return Particles(node, np.full(n, float(heading)), np.full(n, 1.0 / n),
                     a.pos[node].copy() if xyz else None)


def test_plugins_are_registered():
    names = get_registry().names("motion_model")
    assert {"topological", "odometry"} <= set(names)


def test_topological_moves_and_slip():
    g = plus_graph()
    a = g.arrays()
    m = get_registry().create("motion_model", "topological", {"slip": 0.2, "heading_noise": 0.0}, graph=g)
    rng = np.random.default_rng(0)
    p = _particles(g, "C", 0.3)  # facing a little north of east
    q = m.move(p, {"type": "action", "moves": ["STRAIGHT-LEFT"], "turn": 0.0}, rng)
    ids = np.array(a.ids, dtype=object)[q.node]
    # 45° left of the heading is nearest to north; east is beyond max_turn, so no slip there
    assert set(ids) == {"N"}
    assert np.allclose(q.heading, math.pi / 2)
    # facing south-east: RIGHT is nearest to south, STRAIGHT-RIGHT has south and east ...
    p = _particles(g, "C", -math.pi / 4 + 0.05)
    wide = get_registry().create("motion_model", "topological",
                                 {"slip": 0.2, "heading_noise": 0.0, "max_turn": 1.0}, graph=g)
    q = wide.move(p, {"type": "action", "moves": ["STRAIGHT"], "turn": 0.0}, rng)
    ids = np.array(a.ids, dtype=object)[q.node]
    # ... both within a wider max_turn of straight ahead: mostly east (nearer), some south by slip
    assert set(ids) == {"E", "S"} and 0.05 < np.mean(ids == "S") < 0.4
    q = m.move(_particles(g, "C", 0.0), {"type": "action", "moves": ["RIGHT"], "turn": 0.0}, rng)
    ids = np.array(a.ids, dtype=object)[q.node]
    assert np.mean(ids == "S") > 0.75 and set(ids) <= {"S", "E", "W"}
    # a move with no edge: particles stay and lose weight
    p = _particles(g, "N", math.pi / 2)  # facing north at the north end: only the door ahead
    q = m.move(p, {"type": "action", "moves": ["LEFT"], "turn": 0.0}, rng)
    assert np.all(q.node == a.index["N"]) and q.weight.sum() < p.weight.sum()


def test_topological_up_down_two_floors():
    g = two_floor_graph()
    a = g.arrays()
    m = get_registry().create("motion_model", "topological", {"slip": 0.0}, graph=g)
    rng = np.random.default_rng(0)
    p = _particles(g, "g3", 0.0)
    q = m.move(p, {"type": "action", "moves": ["STRAIGHT-LEFT", "UP", "STRAIGHT"], "turn": 0.0}, rng)
    assert np.all(q.node == a.index["u3"]) or np.mean(a.pos[q.node, 2] > 3) > 0.99


def test_topological_up_on_campus(campus):
    a = campus.arrays()
    m = get_registry().create("motion_model", "topological", {"slip": 0.0}, graph=campus)
    rng = np.random.default_rng(0)
    p = _particles(campus, 317, 0.0)  # STAIR 1 on COM3_B1 (z=0)
    q = m.move(p, {"type": "action", "moves": ["UP"], "turn": 0.0}, rng)
    assert np.all(q.node == a.index[42])  # STAIR 1 on COM3_L1 (z=3)
    q = m.move(q, {"type": "action", "moves": ["DOWN"], "turn": 0.0}, rng)
    assert np.all(q.node == a.index[317])


@pytest.mark.parametrize("model, event", [
    ("topological", {"type": "action", "moves": ["UP"], "turn": 0.0}),
    ("odometry", {"type": "odometry", "delta": [0.8, 0.0, 3.0, 0.0]})])
def test_heading_is_spread_after_a_vertical_move(campus, model, event):
    """A robot leaves stairs or a lift facing a way the connector does not tell: about half
    the particles keep the predicted heading, the rest spread over every direction."""
    m = get_registry().create("motion_model", model, {}, graph=campus)
    p = _particles(campus, 317, 0.0, xyz=model == "odometry")
    q = m.move(p, event, np.random.default_rng(2))
    assert np.mean(campus.arrays().pos[q.node, 2] > 2.5) > 0.9  # went up
    kept = np.abs(q.heading - np.median(q.heading)) < 0.2
    assert 0.35 < kept.mean() < 0.8
    sectors = np.bincount(((q.heading[~kept] + np.pi) // (np.pi / 4)).astype(int), minlength=8)
    assert (sectors > 0).all()
    plain = get_registry().create("motion_model", model, {"vertical_heading_spread": 0.0},
                                  graph=campus)
    r = plain.move(p, event, np.random.default_rng(2))
    assert np.std(r.heading) < 0.2


def test_odometry_walks_along_the_graph_and_pays_for_motion_it_cannot_explain():
    g = plus_graph()
    a = g.arrays()
    m = get_registry().create("motion_model", "odometry", {}, graph=g)
    rng = np.random.default_rng(0)
    p = _particles(g, "C", math.pi / 2, xyz=True)
    q = p
    for _ in range(5):
        q = m.move(q, {"type": "odometry", "delta": [2.0, 0.0, 0.0, 0.0]}, rng)
    ids = np.array(a.ids, dtype=object)[q.node]
    assert np.mean(ids == "N") > 0.8
    assert np.all(np.isfinite(q.xyz)) and abs(np.median(q.xyz[:, 1]) - 10.0) < 1.5
    # every particle stays on the graph: on the N arm, x = 0
    assert np.all(np.abs(q.xyz[:, 0]) < 1e-9)
    # walking east from N, where no edge goes, costs weight; the particles stay on the graph
    w0 = q.weight.sum()
    r = m.move(q, {"type": "odometry", "delta": [0.0, 0.0, 0.0, -math.pi / 2]}, rng)
    r = m.move(r, {"type": "odometry", "delta": [6.0, 0.0, 0.0, 0.0]}, rng)
    assert r.weight.sum() < 0.5 * w0
    assert np.all(np.abs(r.xyz[:, 0]) < 1e-9)
    # sideways drift is not motion along the edge: 3 m left while facing north stays put
    s = m.move(q, {"type": "odometry", "delta": [0.0, 3.0, 0.0, 0.0]}, rng)
    assert abs(np.median(s.xyz[:, 1]) - np.median(q.xyz[:, 1])) < 0.5


def test_odometry_turns_at_a_junction_whatever_the_rate():
    """Turning right at C and walking 8 m east ends on the E arm however the motion is cut."""
    g = plus_graph()
    a = g.arrays()
    m = get_registry().create("motion_model", "odometry", {}, graph=g)
    for parts in (1, 4, 400):
        rng = np.random.default_rng(parts)
        q = _particles(g, "S", math.pi / 2, xyz=True)  # 10 m south of C, facing north
        steps = [[10.0 / parts, 0.0, 0.0, 0.0]] * parts + [[0.0, 0.0, 0.0, -math.pi / 2]]
        steps += [[8.0 / parts, 0.0, 0.0, 0.0]] * parts
        for d in steps:
            q = m.move(q, {"type": "odometry", "delta": d}, rng)
        ids = np.array(a.ids, dtype=object)[q.node]
        assert np.mean(ids == "E") > 0.8, parts
        assert abs(np.median(q.xyz[:, 0]) - 8.0) < 1.0 and np.mean(np.abs(q.xyz[:, 1]) < 1e-9) > 0.8


@pytest.mark.parametrize("up", [True, False])
def test_odometry_changes_floor_on_campus(campus, up):
    a = campus.arrays()
    m = get_registry().create("motion_model", "odometry", {}, graph=campus)
    rng = np.random.default_rng(1)
    src, dst = (317, 42) if up else (42, 317)
    i, j = a.index[src], a.index[dst]
    d = a.pos[j] - a.pos[i]
    heading = math.atan2(d[1], d[0])
    p = _particles(campus, src, heading, xyz=True)
    q = m.move(p, {"type": "odometry", "delta": [float(math.hypot(d[0], d[1])), 0.0, float(d[2]), 0.0]}, rng)
    z = q.xyz[:, 2]
    floors = [campus.node(a.ids[k]).get("floor") for k in q.node]
    target_floor = campus.node(dst)["floor"]
    assert np.mean(np.abs(z - a.pos[j, 2]) < 0.5) > 0.9
    assert np.mean([f == target_floor for f in floors]) > 0.9


def _climb_317_to_42(campus, m, rng):
    a = campus.arrays()
    i, j = a.index[317], a.index[42]
    d = a.pos[j] - a.pos[i]
    p = _particles(campus, 317, math.atan2(d[1], d[0]), xyz=True)
    return m.move(p, {"type": "odometry", "delta": [float(math.hypot(d[0], d[1])), 0.0,
                                                    float(d[2]), 0.0]}, rng)


@pytest.mark.parametrize("spread", [0.5, 0.0])
def test_odometry_leaves_switchback_stairs_by_the_landing_exit(campus, spread):
    """Up the stairs 317 → 42, then 3 m on: the only way off the landing (to 21) points
    back 156° from the stairs' direction. Particles that trust the heading cannot take it;
    a share `vertical_heading_spread` leaves by a drawn exit, facing along it, and
    carries the weight."""
    a = campus.arrays()
    m = get_registry().create("motion_model", "odometry", {"vertical_heading_spread": spread},
                              graph=campus)
    rng = np.random.default_rng(4)
    q = _climb_317_to_42(campus, m, rng)
    q.heading[:] = q.heading[0]  # every particle trusts the stairs' direction
    r = m.move(q, {"type": "odometry", "delta": [3.0, 0.0, 0.0, 0.0]}, rng)
    geo = m.geo
    exit_angle = math.atan2(*(a.pos[a.index[21]] - a.pos[a.index[42]])[1::-1])
    facing = np.abs(np.angle(np.exp(1j * (r.heading - exit_angle)))) < 0.2
    left = (geo.src[r.edge] == a.index[42]) & (geo.dst[r.edge] == a.index[21]) & facing
    if spread == 0.0:
        assert not left.any()
        return
    assert 0.35 < left.mean() < 0.65
    assert np.median(r.frac[left]) * geo.planar[r.edge[left]].mean() > 2.0  # walked on
    w = r.weight / r.weight.sum()
    assert w[left].sum() > 0.9  # the others paid for 3 m of motion the graph cannot explain


def test_odometry_walking_into_a_wall_keeps_costing():
    """Past the end of a dead end the weight keeps falling with the distance (no floor
    after which more unexplained motion is free), however the walk is cut."""
    g = plus_graph()
    m = get_registry().create("motion_model", "odometry", {}, graph=g)
    ratios = []
    for metres in (4.0, 12.0, 30.0):
        for parts in (1, 10):
            rng = np.random.default_rng(3)
            good = _particles(g, "C", math.pi / 2, n=200, xyz=True)  # north along C→N
            bad = _particles(g, "N", math.pi / 2, n=200, xyz=True)  # north from the end of N
            both = Particles(np.concatenate([good.node, bad.node]),
                             np.concatenate([good.heading, bad.heading]),
                             np.full(400, 1.0 / 400), np.concatenate([good.xyz, bad.xyz]))
            q = both
            for _ in range(parts):
                q = m.move(q, {"type": "odometry", "delta": [min(metres, 8.0) / parts, 0, 0, 0]}, rng)
            for _ in range(parts):  # the good ones are at N now: both walk on into the wall
                q = m.move(q, {"type": "odometry", "delta": [(metres - min(metres, 8.0)) / parts, 0, 0, 0]}, rng)
            ratios.append((metres, parts, q.weight[200:].sum() / q.weight[:200].sum()))
    by_m = {}
    for metres, _parts, r in ratios:
        by_m.setdefault(metres, []).append(r)
    r4, r12, r30 = (float(np.median(by_m[k])) for k in (4.0, 12.0, 30.0))
    assert r4 > r12 > r30 and r30 < 1e-6, ratios
    for rs in by_m.values():  # the same however the walk is cut (within noise)
        assert abs(math.log(max(rs[0], 1e-300)) - math.log(max(rs[1], 1e-300))) < 0.3 * abs(math.log(min(rs))) + 0.5, ratios


def test_odometry_branch_table_matches_scoring_every_candidate(campus):
    """The per-(node, direction) branch table makes the same turn and walk choices as
    scoring every candidate edge (up to the table's 0.7° direction bins)."""
    import copy

    a = campus.arrays()
    m = get_registry().create("motion_model", "odometry", {}, graph=campus)
    assert m._branches is not None
    exact = copy.copy(m)
    exact._branches = None
    rng = np.random.default_rng(0)
    n = 4000
    node = rng.choice(np.nonzero(a.traversable)[0], n)
    p = Particles(node, rng.uniform(-math.pi, math.pi, n), np.full(n, 1.0 / n), a.pos[node].copy())
    for delta in ([2.0, 0.0, 0.0, 0.1], [6.0, 0.3, 0.0, 1.2], [0.03, 0.0, 0.0, 0.0]):
        ev = {"type": "odometry", "delta": delta}
        q1 = m.move(p, ev, np.random.default_rng(5))
        q2 = exact.move(p, ev, np.random.default_rng(5))
        assert np.mean(q1.edge == q2.edge) > 0.99
        assert np.allclose(q1.weight, q2.weight, atol=1e-3)


def test_odometry_direct_construction_is_lax_but_bounded():
    # Python callers pass numpy scalars and integral floats (config tables are strict)
    import pydantic
    from signloc_plugins.motion.odometry import OdometryMotion

    m = OdometryMotion(plus_graph(), max_edges=np.int64(5), trans_noise=np.float32(0.1))
    assert m.max_edges == 5 and type(m.max_edges) is int
    assert OdometryMotion(plus_graph(), max_edges=64.0).max_edges == 64
    with pytest.raises(pydantic.ValidationError):
        OdometryMotion(plus_graph(), max_edges=2.5)
    with pytest.raises(pydantic.ValidationError):
        OdometryMotion(plus_graph(), trans_noise=-1.0)
