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


def test_odometry_along_an_edge_attaches_to_the_end_node():
    g = plus_graph()
    a = g.arrays()
    m = get_registry().create("motion_model", "odometry", {}, graph=g)
    kd = get_registry().create("motion_model", "odometry", {"grid_cell": 0.0}, graph=g)
    assert m.grid is not None and kd.grid is None
    pts = np.random.default_rng(3).uniform(-15, 15, (500, 3)) * [1, 1, 0]
    # the voxel grid finds the nearest sample to within about two cells (1 m each)
    seg_d = []
    for model in (m, kd):
        k = model.nearest_sample(pts)
        seg_d.append(np.linalg.norm(pts - model.tree.data[k] * [1, 1, 1 / model.z_scale], axis=1))
    assert np.all(seg_d[0] <= seg_d[1] + 2.0) and np.median(seg_d[0] - seg_d[1]) < 0.1
    rng = np.random.default_rng(0)
    p = _particles(g, "C", math.pi / 2, xyz=True)
    q = p
    for _ in range(5):
        q = m.move(q, {"type": "odometry", "delta": [2.0, 0.0, 0.0, 0.0]}, rng)
    ids = np.array(a.ids, dtype=object)[q.node]
    assert np.mean(ids == "N") > 0.8
    assert np.all(np.isfinite(q.xyz)) and abs(np.median(q.xyz[:, 1]) - 10.0) < 1.5
    # walking off the graph (east from N) costs weight and snaps back onto the graph
    w0 = q.weight.sum()
    r = m.move(q, {"type": "odometry", "delta": [0.0, 0.0, 0.0, -math.pi / 2]}, rng)
    r = m.move(r, {"type": "odometry", "delta": [6.0, 0.0, 0.0, 0.0]}, rng)
    assert r.weight.sum() < 0.5 * w0
    # snapped back onto the N arm / door (particles that odometry noise left short of N,
    # e.g. at y = 4, are nearer to the E arm after 6 m east and snap there)
    assert np.mean(np.abs(r.xyz[:, 0]) < 1e-6) > 0.85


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
