"""The independent held-out generator (`benchmarks.heldout`) means what a sign means:
one destination per label (the nearest place carrying it, docs/architecture.md §3), and
signs that list several destinations, one per branch first, then more."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.heldout import HeldOut
from signloc.labels import normalize
from signloc.localization.config import filter_params
from signloc.localization.observation import SignObservation
from signloc.types import Cue


def _signs(ho: HeldOut, n: int):
    for _ in range(n):
        v = ho.stops[int(ho.rng.integers(len(ho.stops)))]
        h = float(ho.rng.uniform(-math.pi, math.pi))
        yield v, h, ho.sign(v, h)


def test_a_label_shared_by_places_is_one_destination_the_nearest(campus):
    # "STAIR 1" is a place on COM3 L1 (42) and on B1 (317), "Stair 1" another in COM2
    # (193). Routed per place, a sign on B1 beside 317 said "STAIR 1: UP" (toward the L1
    # landing), which the observation model (nearest of the label's places) scored 0.02
    # at the true pose.
    ho = HeldOut(campus, seed=11, noise="clean")
    keys = [normalize(label) for label, _ in ho.places]
    assert len(keys) == len(set(keys))
    stair1 = [acc for label, acc in ho.places if normalize(label) == "stair 1"]
    assert len(stair1) == 1 and {42, 317, 193} <= set(stair1[0])
    obs = SignObservation(campus, filter_params())
    a = campus.arrays()
    shared = 0
    for v, h, cues in _signs(ho, 400):
        names = [normalize(c["label"]) for c in cues]
        assert len(names) == len(set(names)), cues
        for c in cues:
            if len(campus_places(campus, c["label"])) < 2:
                continue
            shared += 1
            lik = obs.cue_likelihood(obs.prepare([Cue(c["label"], c["directions"])]).cues[0],
                                     np.array([a.index[v]]), np.array([h]))[0]
            assert lik > 0.3, (v, c, lik)
    assert shared >= 10


def campus_places(graph, label: str) -> list:
    return [n for n in graph.labelled_nodes() if graph.node(n)["kind"] == "place"
            and normalize(graph.node(n)["label"]) == normalize(label)]


def test_signs_list_more_places_than_branches(campus):
    # at a dead end every place lies one way; a sign there still lists several of them
    ho = HeldOut(campus, seed=3, noise="clean")
    dead_ends = [s for s in ho.stops if ho.g.out_degree(s) == 1]
    counts = []
    for _ in range(60):
        v = dead_ends[int(ho.rng.integers(len(dead_ends)))]
        cues = ho.sign(v, 0.0)
        counts.append(len(cues))
        planar = {d for c in cues for d in c["directions"] if d not in ("UP", "DOWN", "LOCATIONAL")}
        assert len(planar) <= 1, cues
    assert max(counts) >= 3 and np.mean(counts) >= 2.5, counts


def test_clean_and_realistic_of_one_seed_are_the_same_walks(campus):
    # the benchmark compares clean with realistic signs "on the same walks": sign noise
    # has its own random stream, so a seed's walks, turns and listed places are the same
    # under both noise levels and only the noise differs (before, the noise draws shifted
    # the walk's stream and every sequence after the first was another walk)
    from signloc.labels import normalize as norm

    clean, real = HeldOut(campus, seed=21, noise="clean"), HeldOut(campus, seed=21, noise="realistic")
    noisy = 0
    for _ in range(6):
        c, r = clean.sequence(5), real.sequence(5)
        for form in ("actions", "edge"):
            sc = [e for e in c[form] if e["type"] == "sign"]
            sr = [e for e in r[form] if e["type"] == "sign"]
            assert [e["gt"] for e in sc] == [e["gt"] for e in sr]
        ac = [e for e in c["actions"] if e["type"] == "action"]
        ar = [e for e in r["actions"] if e["type"] == "action"]
        assert [e["moves"] for e in ac] == [e["moves"] for e in ar]
        assert all(abs(x["turn"] - y["turn"]) < 0.2 for x, y in zip(ac, ar, strict=True))
        assert [e for e in c["edge"] if e["type"] != "sign"] == [e for e in r["edge"] if e["type"] != "sign"]
        for s_c, s_r in zip(c["actions"], r["actions"], strict=True):
            if s_c["type"] != "sign":
                continue
            listed = {norm(x["label"]) for x in s_c["cues"]}
            # realistic signs keep the clean sign's places (one may be dropped, a
            # distractor added, letters dropped) in the same order
            kept = [x for x in s_r["cues"] if x["label"] not in
                    ("Toilets", "Exit", "Fire Assembly Point", "Staff Only")]
            assert len(kept) >= len(listed) - 1
            noisy += sum(norm(x["label"]) not in listed for x in kept)
    assert noisy > 0  # the letter drops are there


def test_consistency_ceiling_keeps_the_truth_and_finds_ambiguous_walks(campus, monkeypatch):
    # The held-out diagnosis: the walker's actions and clean signs always fit the true
    # pose under the localizer's action semantics and observation model (no
    # disagreement), yet some walks leave other nodes exactly as consistent by sign 2
    # (information-limited; no filter can single out the truth there).
    import benchmarks.heldout as ho_mod
    from benchmarks.heldout import consistency_ceiling

    ho = HeldOut(campus, seed=205, noise="clean")
    seqs = [ho.sequence(5)["actions"] for _ in range(24)]
    res = consistency_ceiling(campus, seqs)
    assert res["sequences"] == 24 and res["truth_consistent"] == 1.0
    assert 0.5 < res["ceiling"] < 1.0, res
    # the check can fail: moves held to half the 8-way quantization lose true poses
    monkeypatch.setattr(ho_mod, "CEILING_TOLERANCE", math.pi / 16)
    assert consistency_ceiling(campus, seqs)["truth_consistent"] < 1.0


def test_diagnose_actions_classifies_every_failure(campus):
    from benchmarks.heldout import diagnose_actions
    from signloc.config import load_config

    # seed 203's first 8 walks: 3 not localized by sign 2, two of them ambiguous even
    # with clean signs, one lost to sign noise; none reported converged
    res = diagnose_actions(campus, load_config(None), (203,), n=8)
    assert res["sequences"] == 8 and res["failures"] >= 2
    assert res["b_information"] >= 1 and res["a_killed"] == res["d_action_model"] == 0
    assert res["converged_at_failure"] == 0


def test_exact_posterior_realistic_signs_cost_little_under_the_robust_sign_model(campus):
    # seed 205's first 24 walks (dev seed), clean and realistic (directions flipped to a
    # neighbour, letters dropped) under exact inference: with the product of cues and the
    # adjacent-sector confusion the realistic signs single out as many true nodes at sign 2
    # as the clean ones (23 of 24); the paper's geometric mean without confusion loses two
    from benchmarks.heldout import exact_posterior

    gens = {nz: HeldOut(campus, seed=205, noise=nz) for nz in ("clean", "realistic")}
    seqs = {nz: [g.sequence(5)["actions"] for _ in range(24)] for nz, g in gens.items()}
    clean, real = (exact_posterior(campus, seqs[nz]) for nz in ("clean", "realistic"))
    paper = exact_posterior(campus, seqs["realistic"],
                            signs={"combine": "geometric", "direction_confusion": 0.0})
    assert clean["truth_consistent"] == real["truth_consistent"] == 1.0
    assert real["ceiling"] >= clean["ceiling"] - 1e-9 and real["ceiling"] > 0.9, (clean, real)
    assert paper["ceiling"] < real["ceiling"] - 0.05, paper
    with pytest.raises(ValueError, match="action sequences"):
        exact_posterior(campus, [[{"type": "odometry", "delta": [1.0, 0, 0, 0]}]])
