"""Graph-constrained odometry on held-out sequences (an independent generator,
`benchmarks.heldout`, not the project's simulator): the same walk at one increment per
edge, in ≤ 2 m increments and at 50 Hz gives the same estimates (± one node); kidnapping
is reported as lost instead of a confident wrong pose."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.heldout import HeldOut, first_localized, run_sequence, score, score_within
from signloc.config import Config


def test_score_is_the_papers_node_match_and_within_2m_is_reported_beside_it(campus):
    # campus stops 410 and 439 are 1.1 m apart (an OSM junction split in two); 409 is 16 m away
    sign = {"type": "sign", "cues": [], "gt": {"node": 410, "heading": 0.0}}
    recs = [{"node": n, "heading": h} for n, h in ((410, 0.3), (439, 0.3), (439, 2.0), (409, 0.0))]
    events = [sign] * len(recs)
    assert score(campus, events, recs) == [True, False, False, False]
    assert score_within(campus, events, recs) == [True, True, False, False]


def _near(graph, a, b) -> bool:
    return a == b or graph.g.has_edge(a, b) or graph.g.has_edge(b, a)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 11])
def test_same_walk_at_any_rate_gives_the_same_estimates(campus, seed):
    ho = HeldOut(campus, seed=seed, noise="clean")
    forms = ho.sequence(3)
    assert len(forms["hz50"]) > 20 * len(forms["edge"])  # really many small increments
    cfg = Config()
    cfg.set("filter.particles", 1500)
    recs = {k: run_sequence(campus, cfg, forms[k], seed=1) for k in ("edge", "small", "hz50")}
    for k in ("small", "hz50"):
        same = [_near(campus, a["node"], b["node"]) for a, b in zip(recs["edge"], recs[k], strict=True)]
        assert all(same[1:]), (k, [r["node"] for r in recs["edge"]], [r["node"] for r in recs[k]])
    correct = score(campus, forms["edge"], recs["edge"])
    assert correct[-1], correct


@pytest.mark.slow
def test_per_edge_odometry_localizes_held_out_sequences(campus):
    ho = HeldOut(campus, seed=21, noise="realistic")
    firsts = []
    for i in range(8):
        seq = ho.sequence(5)["edge"]
        firsts.append(first_localized(score(campus, seq, run_sequence(campus, Config(), seq, seed=i))))
    assert sum(f is not None for f in firsts) >= 7, firsts
    assert sum(f is not None and f <= 3 for f in firsts) >= 6, firsts


@pytest.mark.slow
def test_kidnapping_is_reported_lost_not_confident(campus):
    ho = HeldOut(campus, seed=5, noise="clean")
    false_conf = recovered = 0
    runs = 6
    for i in range(runs):
        seq = ho.sequence(kidnap=(3, 4))["edge"]
        recs = run_sequence(campus, Config(), seq, seed=i)
        ok = score(campus, seq, recs)
        false_conf += bool(recs[3]["converged"] and not ok[3])
        recovered += all(ok[5:])
        assert all(np.isfinite([r["x"], r["y"], r["heading"]]).all() for r in recs)
    assert false_conf <= 1 and recovered >= runs - 1, (false_conf, recovered)


@pytest.mark.slow
def test_simulated_kidnap_under_actions_is_seldom_confident_and_wrong(campus):
    # seeds 1 and 2 of the simulator's kidnapped robot: with contradiction_fit 0.35 the
    # converged belief kept its wrong pose through the jump sign in 4 of these 20 runs
    from benchmarks.bench_localization import _kidnap_scores
    from signloc.sim.simulate import simulate

    seqs = [s for seed in (1, 2)
            for s in simulate(campus, 10, 6, "realistic", "actions", seed=seed, kidnap=3)]
    k = _kidnap_scores(campus, seqs, Config(), 3, {})
    assert k["false_confident_at_jump"] <= 2 and k["correct_within_2"] >= 19, k
