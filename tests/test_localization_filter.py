"""The particle filter on small hand-made graphs: one sign puts the mass where it must."""

from __future__ import annotations

import math

import numpy as np
import pytest
from loc_graphs import plus_graph, two_floor_graph

from signloc.localization import ParticleFilter
from signloc.registry import get_registry
from signloc.types import Cue


def _mass(pf, node_id, heading=None, tol=math.pi / 4):
    p = pf.particles
    sel = p.node == pf.arrays.index[node_id]
    if heading is not None:
        sel &= np.abs((p.heading - heading + math.pi) % (2 * math.pi) - math.pi) <= tol
    return float(p.weight[sel].sum())


def _check(pf):
    p = pf.particles
    assert len(p) > 0
    assert np.all(np.isfinite(p.weight)) and np.all(np.isfinite(p.heading))
    assert abs(p.weight.sum() - 1.0) < 1e-9


def test_global_init_is_nodes_times_headings():
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    assert len(pf.particles) == 5 * 16  # C, N, E, S, W x 16 headings
    pf.init_global(n=200)
    assert len(pf.particles) == 200


def test_sign_a_left_at_plus_junction():
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    pf.update_sign([Cue("Archive", {"LEFT": 1.0})])
    # "A <-": at C the robot must face north; the same sign read at C facing east is wrong
    assert _mass(pf, "C", math.pi / 2) > 5 * _mass(pf, "C", 0.0)
    # a second cue "B ^" leaves only C facing north
    pf.update_sign([Cue("Archive", {"LEFT": 1.0}), Cue("Bookshop", {"STRAIGHT": 1.0})])
    est = pf.estimate()
    assert est.node == "C"
    assert abs((est.heading - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi) < math.pi / 8
    assert est.confidence > 0.5 and est.converged
    _check(pf)


def test_fuzzy_labels_and_unmatched_cues():
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    before = pf.particles.weight.copy()
    info = pf.update_sign([Cue("Zanzibar Harbour Authority", {"LEFT": 1.0})])
    assert info.ignored and info.unmatched == ["Zanzibar Harbour Authority"]
    assert np.array_equal(before, pf.particles.weight)
    info = pf.update_sign([Cue("CAFE", {"RIGHT": 1.0}), Cue("Nowhere Land", {"LEFT": 1.0}),
                           Cue("dokc", {"BACK": 1.0})])
    assert not info.ignored and info.unmatched == ["Nowhere Land"]
    # Cafe to the right and Dock behind: at C facing north
    assert _mass(pf, "C", math.pi / 2) == max(_mass(pf, n, h) for n in "CNESW"
                                              for h in np.arange(8) * math.pi / 4 - math.pi)


def test_a_one_character_label_matches_no_place(campus):
    # campus place 358 is labelled "1." (normalized "1", too short to index); the held-out
    # signs named it and the query matched "B1" (ratio 0.67), a place 20 m away in
    # another direction: a wrong cue on every such sign. One character names no place.
    from signloc.labels import LabelIndex
    from signloc.localization.config import filter_params
    from signloc.localization.observation import SignObservation

    idx = LabelIndex.from_graph(campus)
    assert not idx.scores("1.").any() and idx.match("1.") == []
    assert idx.best("B1") is not None  # two characters still match
    obs = SignObservation(campus, filter_params(), labels=idx)
    assert obs.match("1.") == [] and obs.match("B1")
    pf = ParticleFilter(campus, seed=0)
    pf.init_global()
    info = pf.update_sign([Cue("1.", {"LEFT": 1.0})])
    assert info.ignored and info.unmatched == ["1."]


def test_contradictory_signs_never_nan():
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    for _ in range(5):
        pf.update_sign([Cue("Archive", {"LEFT": 1.0}), Cue("Archive", {"RIGHT": 1.0}), Cue("Archive", {"BACK": 1.0}),
                        Cue("Bookshop", {"UP": 1.0})])
        _check(pf)
    for combine in ("product", "geometric"):
        pf = ParticleFilter(plus_graph(), params={"combine": combine, "likelihood_floor": 0.0}, seed=1)
        pf.init_global()
        for _ in range(3):
            pf.update_sign([Cue("Archive", {"LEFT": 1.0}), Cue("Archive", {"RIGHT": 1.0})])
            _check(pf)


def test_recovery_after_a_wrong_sign():
    pf = ParticleFilter(plus_graph(), seed=3)
    pf.init_global()
    good = [Cue("Archive", {"LEFT": 1.0}), Cue("Bookshop", {"STRAIGHT": 1.0})]
    for _ in range(3):
        pf.update_sign(good)
    assert pf.estimate().node == "C"
    # deliberately wrong: everything points the other way
    wrong = [Cue("Archive", {"RIGHT": 1.0}), Cue("Bookshop", {"BACK": 1.0}), Cue("Dock", {"STRAIGHT": 1.0})]
    info = pf.update_sign(wrong)
    assert info.resampled and info.reciprocal > 0
    _check(pf)
    for _ in range(2):
        pf.update_sign(good)
    est = pf.estimate()
    assert est.node == "C" and abs(est.heading - math.pi / 2) < math.pi / 4


def test_wrong_convergence_recovers_with_reciprocal_sampling():
    g = plus_graph()
    pf = ParticleFilter(g, seed=5)
    # a confident but wrong prior: at E facing south
    pf.init_prior(node="E", sigma=0.5, heading=-math.pi / 2, heading_sigma=0.05)
    assert pf.estimate().node == "E"
    good = [Cue("Archive", {"LEFT": 1.0}), Cue("Bookshop", {"STRAIGHT": 1.0}), Cue("Cafe", {"RIGHT": 1.0})]
    info = pf.update_sign(good)
    assert info.lost and info.fit < 0.1
    for _ in range(2):
        pf.update_sign(good)
    assert pf.estimate().node == "C"


def test_up_down_and_locational_cues():
    g = two_floor_graph()
    pf = ParticleFilter(g, seed=0)
    pf.init_global()
    pf.update_sign([Cue("Library", {"UP": 1.0})])
    a = pf.arrays
    z = a.pos[pf.particles.node, 2]
    assert pf.particles.weight[z < 1].sum() > 0.9
    pf.init_global()
    pf.update_sign([Cue("Gym", {"DOWN": 1.0})])
    z = a.pos[pf.particles.node, 2]
    assert pf.particles.weight[z > 1].sum() > 0.9
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    pf.update_sign([Cue("Archive", {"LOCATIONAL": 1.0})])
    assert pf.estimate().node == "W"


def test_priors():
    g = two_floor_graph()
    pf = ParticleFilter(g, seed=0)
    pf.init_prior(floor="L1")
    assert {g.node(pf.arrays.ids[i])["floor"] for i in np.unique(pf.particles.node)} == {"L1"}
    pf.init_prior(node="g1", sigma=3.0, heading=0.0, heading_sigma=0.1, n=500)
    assert pf.estimate().node == "g1"
    assert abs(pf.estimate().heading) < 0.2


def test_actions_move_mass_along_the_right_edges():
    g = plus_graph()
    reg = get_registry()
    motion = reg.create("motion_model", "topological", {"slip": 0.0}, graph=g)
    pf = ParticleFilter(g, motion={"action": motion}, seed=0)
    pf.init_prior(node="C", sigma=0.1, heading=math.pi / 2, heading_sigma=0.05, n=400)
    pf.move({"type": "action", "moves": ["STRAIGHT"], "turn": 0.0})
    assert _mass(pf, "N", math.pi / 2) > 0.99
    pf.move({"type": "action", "moves": ["BACK", "LEFT"], "turn": math.pi / 2})
    # back to C (facing south), left = east, then turn left: facing north at E
    assert _mass(pf, "E", math.pi / 2) > 0.99
    _check(pf)


def test_motion_events_go_to_the_model_that_handles_their_type():
    """Models register for the event types they name; one that walks particles along edges
    (``topometric``) gets them placed on the graph, a topological one does not."""
    g = plus_graph()
    reg = get_registry()
    topo = reg.create("motion_model", "topological", {"slip": 0.0}, graph=g)
    odo = reg.create("motion_model", "odometry", {}, graph=g)
    pf = ParticleFilter(g, motion=[topo, odo], seed=0)
    assert pf.motion == {"action": topo, "odometry": odo}
    pf.init_prior(node="C", sigma=0.1, heading=math.pi / 2, heading_sigma=0.05, n=400)
    pf.move({"type": "action", "moves": ["STRAIGHT"], "turn": 0.0})
    assert pf.particles.edge is None and not pf.topometric
    pf.move({"type": "odometry", "delta": [0.0, 0.0, 0.0, math.pi]})
    assert pf.particles.edge is not None and pf.topometric
    pf.move({"type": "odometry", "delta": [10.0, 0.0, 0.0, 0.0]})  # back south to C
    assert _mass(pf, "C", -math.pi / 2) > 0.8

    class Wheel:
        events = ("wheel",)

        def move(self, particles, event, rng):
            return particles

    pf.add_motion(Wheel())
    pf.move({"type": "wheel"})
    try:
        ParticleFilter(g, motion=[topo], seed=0).move({"type": "odometry", "delta": [1, 0, 0, 0]})
    except ValueError as exc:
        assert "odometry" in str(exc)
    else:
        raise AssertionError("an event type no model handles must be refused")


@pytest.mark.slow
def test_state_round_trip_continues_exactly_in_topometric_mode(campus):
    """get_state/set_state (the service's snapshots) carry every particle array, the flags,
    the generator and the jitter pool: a restored filter goes on exactly as the original."""
    import json

    from benchmarks.heldout import HeldOut
    from signloc.config import Config
    from signloc.localization.run import Localizer
    from signloc.sequence import Event, parse_event

    seq = HeldOut(campus, seed=4, noise="realistic").sequence(4)["edge"]
    evs = [Event(i, i + 1, *parse_event(o, campus)) for i, o in enumerate(seq)]
    half = len(evs) // 2

    def feed(loc, part):
        return [loc.observe(e, e.cues) if e.type == "sign" else loc.move(e, "x") for e in part]

    ref = Localizer(campus, Config(), seed=3)
    ref.start(True)
    out_ref = feed(ref, evs)
    a = Localizer(campus, Config(), seed=3)
    a.start(True)
    feed(a, evs[:half])
    meta, arrays = a.filter.get_state()
    assert {"edge", "frac", "resid", "xyz"} <= set(arrays)
    b = Localizer(campus, Config(), seed=99)
    b.start(True)
    b.filter.set_state(json.loads(json.dumps(meta)), {k: v.copy() for k, v in arrays.items()})
    out_b = feed(b, evs[half:])
    assert [r for r in out_ref[half:] if r] == [r for r in out_b if r]


def test_cached_state_likelihood_matches_and_follows_new_routes():
    """The per-cue cache over the candidate-state table gives exactly the uncached values,
    and is not used once the cue's targets were recomputed (a new route)."""
    pf = ParticleFilter(plus_graph(), seed=0)
    pf.init_global()
    cues = [Cue("Archive", {"LEFT": 1.0}), Cue("Bookshop", {"STRAIGHT": 0.7, "UP": 0.3}),
            Cue("Cafe", {"LOCATIONAL": 1.0})]
    node, heading = pf.candidate_states()
    hb = pf._all_states[2]
    sign = pf.obs.prepare(cues)
    plain = pf.obs.likelihood(sign, node, heading)
    first = pf.obs.likelihood(sign, node, heading, hb, fixed_states=True)
    again = pf.obs.likelihood(sign, node, heading, hb, fixed_states=True)
    assert np.array_equal(plain, first) and np.array_equal(plain, again)
    again *= 0.5  # the caller's array, not the cache's
    assert np.array_equal(plain, pf.obs.likelihood(sign, node, heading, hb, fixed_states=True))
    # other arrays with the same values are not the cached table
    other = pf.obs.likelihood(sign, node.copy(), heading.copy(), fixed_states=True)
    assert np.array_equal(plain, other)
    # new targets (route cache cleared, a route changed): the cache must not answer
    pf.obs._targets.clear()
    pf.obs._text_targets.clear()
    sign2 = pf.obs.prepare(cues)
    archive = sign2.cues[0].targets[0][0]
    archive.comb = np.roll(archive.comb, 1)
    changed = pf.obs.likelihood(sign2, node, heading, hb, fixed_states=True)
    assert np.array_equal(changed, pf.obs.likelihood(sign2, node, heading))
    assert not np.array_equal(changed, plain)


def test_kidnapped_on_a_plus_junction_is_lost_at_once_then_found():
    # converged at C facing north; then carried, unreported, to N facing south
    pf = ParticleFilter(plus_graph(), seed=2)
    pf.init_global()
    at_c = [Cue("Archive", {"LEFT": 1.0}), Cue("Bookshop", {"STRAIGHT": 1.0}), Cue("Cafe", {"RIGHT": 1.0})]
    for _ in range(2):
        info = pf.update_sign(at_c)
        est = pf.estimate()
    assert est.node == "C" and est.converged
    info = pf.update_sign(at_c)  # a sign that agrees with the belief: not lost
    assert not info.lost and pf.estimate().converged and info.moved < 0.1
    at_n = [Cue("Bookshop", {"BACK": 1.0}), Cue("Dock", {"STRAIGHT": 1.0}), Cue("Archive", {"STRAIGHT": 1.0})]
    info = pf.update_sign(at_n)
    _check(pf)
    est = pf.estimate()
    assert info.lost and not est.converged and info.moved > 0.1
    assert info.reciprocal > 0
    for _ in range(2):
        pf.update_sign(at_n)
        _check(pf)
    est = pf.estimate()
    assert est.node == "N" and abs(est.heading + math.pi / 2) < math.pi / 4 and est.converged


@pytest.mark.parametrize("prior", [0.0, 0.1, 0.99])
def test_contradictory_signs_never_nan_whatever_the_kidnap_prior(prior):
    pf = ParticleFilter(plus_graph(), params={"kidnap_prior": prior, "likelihood_floor": 0.0,
                                              "combine": "product"}, seed=4)
    pf.init_prior(node="E", sigma=0.5, heading=0.0, heading_sigma=0.05)
    for cues in ([Cue("Archive", {"LEFT": 1.0}), Cue("Archive", {"RIGHT": 1.0})],
                 [Cue("Bookshop", {"UP": 1.0}), Cue("Cafe", {"BACK": 1.0})],
                 [Cue("Dock", {"STRAIGHT": 1.0})]):
        info = pf.update_sign(cues)
        _check(pf)
        est = pf.estimate()
        assert math.isfinite(info.fit) and 0.0 <= info.moved <= 1.0
        assert all(math.isfinite(v) for v in (est.x, est.y, est.heading, est.confidence))


@pytest.mark.parametrize(("seed", "run", "loc_seed"), [(14, 5, 35), (21, 2, 102)])
def test_simulated_kidnaps_that_stayed_confident_and_recovered_late(campus, seed, run, loc_seed):
    # simulator kidnappings (dev seeds, not the benchmark's) where the fit rule
    # (contradiction_fit 0.45) kept a converged wrong pose at the jump sign and was wrong
    # at both following signs (main at 21c8e93); the likelihood-ratio test reports them
    # lost at the jump, and the filter is right again within 2 signs
    from benchmarks.heldout import run_sequence, score
    from signloc.config import Config
    from signloc.sim.simulate import simulate

    seq = simulate(campus, 10, 9, "realistic", "actions", seed=seed, kidnap=3)[run]
    recs = run_sequence(campus, Config(), seq, seed=loc_seed)
    ok = score(campus, seq, recs)
    assert ok[2] and recs[2]["converged"]  # converged and right before the jump
    assert recs[3].get("lost") and not recs[3]["converged"]
    assert ok[4] or ok[5], ok


def test_direction_confusion_moves_a_named_direction_toward_its_neighbours():
    # "Archive <-" read at C (Archive lies west): facing north the way is LEFT (the named
    # sector), facing north-east it is BACK-LEFT (a neighbour), facing east BACK (two off)
    from signloc.localization.config import filter_params
    from signloc.localization.observation import SignObservation

    g = plus_graph()
    node = np.full(3, g.arrays().index["C"])
    heading = np.array([math.pi / 2, math.pi / 4, 0.0])
    cue = [Cue("Archive", {"LEFT": 1.0})]

    def lik(conf):
        obs = SignObservation(g, filter_params({"direction_confusion": conf, "likelihood_floor": 0.0}))
        return obs.likelihood(obs.prepare(cue), node, heading)

    plain, confused = lik(0.0), lik(0.2)
    assert plain[0] > 0.99 and plain[1] < 0.1  # exp(-(π/4 / σ)²) one sector off
    # a tenth of the reading goes to each neighbour: one sector off now scores about 0.1 more
    assert confused[1] - plain[1] == pytest.approx(0.1, abs=0.02)
    assert confused[0] == pytest.approx(0.8 * plain[0] + 0.1 * 2 * plain[1], rel=1e-3)
    assert abs(confused[2] - plain[2]) < 0.02  # two sectors off gains only a neighbour's tail


@pytest.mark.parametrize("combine", ["product", "geometric"])
def test_fit_is_per_cue_whatever_the_number_of_cues(combine):
    # at C facing north Archive lies LEFT; a sign saying STRAIGHT-LEFT fits it moderately.
    # Three such cues fit it as well per cue as one does, so the fit thresholds
    # (resample_fit, lost_fit) mean the same for any sign: no "lost" from the cue count
    def update(cues):
        pf = ParticleFilter(plus_graph(), params={"combine": combine}, seed=0)
        pf.init_prior(node="C", sigma=0.1, heading=math.pi / 2, heading_sigma=0.01)
        return pf.update_sign(cues)

    one = update([Cue("Archive", {"STRAIGHT-LEFT": 1.0})])
    three = update([Cue("Archive", {"STRAIGHT-LEFT": 1.0})] * 3)
    assert 0.1 < one.fit < 0.5
    assert three.fit == pytest.approx(one.fit, abs=0.01)
    assert not one.lost and not three.lost


def test_many_cues_do_not_underflow():
    # 1000 copies of a vague cue (best state ~0.34) are a product of 1000 likelihoods
    # (~1e-460): far below the smallest
    # double unless computed in logs. The sign must still update the belief (no NaN,
    # not lost, not re-spread) and give the same estimate as the single cue does
    def update(cues):
        pf = ParticleFilter(plus_graph(), params={"combine": "product"}, seed=0)
        pf.init_prior(node="C", sigma=0.1, heading=math.pi / 2, heading_sigma=0.01)
        pf.update_sign([Cue("Archive", {"LEFT": 1.0})])
        assert pf.estimate().converged
        info = pf.update_sign(cues)
        return pf, info

    cue = Cue("Archive", {"LEFT": 0.34, "STRAIGHT": 0.33, "RIGHT": 0.33})
    few_pf, few = update([cue])
    many_pf, many = update([cue] * 1000)
    assert np.all(np.isfinite(many_pf.particles.weight))
    assert not many.lost and not few.lost
    assert many.fit == pytest.approx(few.fit, abs=0.01)
    assert many_pf.estimate().node == few_pf.estimate().node == "C"


def test_zero_confidence_cues_do_not_dilute_the_fit():
    # J is the effective number of cues (the sum of match confidences): a doubtful extra
    # cue that says nothing must not pull the per-cue fit toward 1
    pf = ParticleFilter(plus_graph(), params={"combine": "product"}, seed=0)
    sign = pf.obs.prepare([Cue("Archive", {"LEFT": 1.0})] * 3)
    assert pf.obs.cue_count(sign) == pytest.approx(3.0)
    for c in sign.cues[1:]:
        c.confidence = 0.0
    assert pf.obs.cue_count(sign) == pytest.approx(1.0)
    assert pf.obs.fit_power(sign) == pytest.approx(1.0)


def test_contradictory_many_cues_without_floor_stay_finite():
    # with no floor, contradictory cues rule out every state (log-likelihood -inf
    # everywhere): the filter must keep a finite, normalized belief, fit 0, no NaN
    pf = ParticleFilter(plus_graph(), params={"combine": "product", "likelihood_floor": 0.0}, seed=0)
    pf.init_global()
    info = pf.update_sign([Cue("Archive", {"LEFT": 1.0}), Cue("Archive", {"RIGHT": 1.0})] * 200)
    w = pf.particles.weight
    assert np.all(np.isfinite(w)) and w.sum() == pytest.approx(1.0)
    assert math.isfinite(info.fit) and math.isfinite(info.moved)
    assert pf.update_sign([]).ignored
