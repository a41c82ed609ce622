"""The simulator: reproducible, valid sequences whose clean cues agree with the routes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from loc_graphs import two_floor_graph

from signloc.cli import main
from signloc.directions import ANGLE, DOWN, UP
from signloc.localization.actions import ActionGraph
from signloc.sequence import read_sequence
from signloc.sim.simulate import simulate, simulate_to_dir


def test_reproducible_and_seeded(campus):
    a = simulate(campus, n=3, signs=4, noise="realistic", seed=7)
    b = simulate(campus, n=3, signs=4, noise="realistic", seed=7)
    c = simulate(campus, n=3, signs=4, noise="realistic", seed=8)
    assert a == b and a != c


def test_clean_cues_point_along_shortest_travel(campus):
    ar = campus.arrays()
    router = campus.router()
    from signloc.labels import LabelIndex

    labels = LabelIndex.from_graph(campus)
    for seq in simulate(campus, n=4, signs=5, noise="clean", seed=1):
        signs = [e for e in seq if e["type"] == "sign"]
        assert len(signs) == 5
        for ev in signs:
            node = ar.index[ev["gt"]["node"]]
            assert ar.traversable[node]
            planar = [c for c in ev["cues"] if next(iter(c["directions"])) in ANGLE]
            assert 2 <= len(ev["cues"]) <= 6
            for cue in planar:
                (name, p), = cue["directions"].items()
                assert p == 1.0
                route = router.route_to_places(labels.groups[labels.best(cue["label"]).text])
                e = route.edge[node]
                assert e >= 0
                rel = ar.walk_angle[e] - ev["gt"]["heading"] - ANGLE[name]
                assert abs((rel + math.pi) % (2 * math.pi) - math.pi) <= math.pi / 8 + 1e-6


def test_actions_replay_to_ground_truth(campus):
    """Replaying the action events with the action semantics reproduces the gt path."""
    ag = ActionGraph(campus)
    ar = campus.arrays()
    for seq in simulate(campus, n=5, signs=5, noise="clean", seed=3):
        node = heading = None
        for ev in seq:
            if ev["type"] == "sign":
                gi = ar.index[ev["gt"]["node"]]
                if node is not None:
                    assert node == gi
                    assert abs((heading - ev["gt"]["heading"] + math.pi) % (2 * math.pi) - math.pi) < 1e-3
                node, heading = gi, ev["gt"]["heading"]
            else:
                n, h = np.array([node]), np.array([heading])
                for m in ev["moves"]:
                    e = ag.best_edge(n, h, m)
                    assert e[0] >= 0
                    h = ag.heading_after(e, h)
                    n = ar.walk_dst[e]
                node, heading = int(n[0]), float((h[0] + ev["turn"] + math.pi) % (2 * math.pi) - math.pi)


def test_realistic_noise_and_odometry(campus):
    seqs = simulate(campus, n=20, signs=5, noise="realistic", motion="odometry", seed=2)
    odo = [e for s in seqs for e in s if e["type"] == "odometry"]
    assert odo and all(len(e["delta"]) == 4 for e in odo)
    cues = [c for s in seqs for e in s if e["type"] == "sign" for c in e["cues"]]
    labels = {c["label"] for c in cues}
    graph_labels = {campus.node(n)["label"] for n in campus.labelled_nodes()}
    assert labels - graph_labels  # typos, abbreviations, case, distractors
    assert any(len(c["directions"]) > 1 for c in cues)  # soft distributions


def test_vertical_cues_on_two_floors():
    g = two_floor_graph()
    seqs = simulate(g, n=10, signs=3, noise="clean", seed=0)
    dirs = {next(iter(c["directions"])) for s in seqs for e in s if e["type"] == "sign" for c in e["cues"]}
    assert UP in dirs or DOWN in dirs


def test_cli_writes_valid_files(tmp_path, campus, capsys):
    rc = main(["simulate", "--graph", "campus", "--out", str(tmp_path), "--n", "2", "--signs", "3",
               "--noise", "clean", "--motion", "odometry", "--seed", "4"])
    assert rc == 0
    files = sorted(tmp_path.glob("*.jsonl"))
    assert len(files) == 2
    for f in files:
        events = read_sequence(f, campus)
        assert sum(e.type == "sign" for e in events) == 3
    assert simulate_to_dir(campus, tmp_path / "again", n=2, signs=3, noise="clean",
                           motion="odometry", seed=4)[0].read_text() == files[0].read_text()


def test_per_edge_odometry_and_kidnapping(campus):
    from signloc.sim.simulate import simulate

    a = campus.arrays()
    seqs = simulate(campus, n=3, signs=4, noise="clean", motion="odometry-edge", seed=2, kidnap=2)
    for seq in seqs:
        odo = [e["delta"] for e in seq if e["type"] == "odometry"]
        # rotations in place, translations without rotation, no piece over 60 m
        assert all(d[3] == 0.0 or (d[0] == 0.0 and d[2] == 0.0) for d in odo)
        assert all(d[0] <= 60.0 + 1e-6 for d in odo) and any(d[0] > 4.0 for d in odo)
        kinds = [e["type"] for e in seq]
        signs = [i for i, k in enumerate(kinds) if k == "sign"]
        assert len(signs) == 4
        # nothing reported between the 2nd and 3rd sign, and the robot is far away
        assert signs[2] == signs[1] + 1
        p1, p2 = (a.pos[a.index[seq[signs[i]]["gt"]["node"]]] for i in (1, 2))
        assert ((p1 - p2) ** 2).sum() ** 0.5 >= 60.0
        assert signs[1] > signs[0] + 1 and signs[3] > signs[2] + 1  # motion elsewhere


@pytest.mark.slow
def test_clean_per_edge_odometry_localizes_with_the_filter(campus):
    from signloc.config import Config
    from signloc.eval.localization import heading_ok
    from signloc.localization.run import Localizer
    from signloc.sequence import Event, parse_event
    from signloc.sim.simulate import simulate

    ok = 0
    for i, seq in enumerate(simulate(campus, n=4, signs=4, noise="clean", motion="odometry-edge",
                                     seed=7)):
        evs = [Event(index=j, line=j + 1, type=t, data=d, gt=g, t=tt, cues=c)
               for j, (t, d, g, tt, c) in enumerate(parse_event(e, campus) for e in seq)]
        recs = list(Localizer(campus, Config(), seed=i).run(evs, "x.jsonl"))
        last, gt = recs[-1], evs[-1].gt
        ok += last["node"] == gt.node and heading_ok(last["heading"], gt.heading)
    assert ok >= 3
