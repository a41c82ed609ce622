"""The service's shared filter caches and its pose record, in-process: sessions sharing one
template's caches give the estimates of independent filters; the start warms them; the
covariance is the weighted one of the particles, around the circular mean heading; the
client reports an unreachable service in one line."""

from __future__ import annotations

import asyncio
import math
import socket

import numpy as np
import pytest
from runs import localize_in_process, same

from signloc.client import Client
from signloc.config import load_config
from signloc.errors import SignlocError
from signloc.localization.filter import ParticleFilter
from signloc.service.core import Service
from signloc.service.pose import covariance
from signloc.sim.simulate import simulate


def test_sessions_sharing_the_warmed_caches_give_the_estimates_of_independent_filters(campus):
    cfg = load_config(None)
    runs = {m: [{**e, "t": float(i)} for i, e in enumerate(simulate(campus, n=1, signs=6, motion=m, seed=9)[0])]
            for m in ("actions", "odometry")}

    async def serve() -> tuple[dict[str, list[dict]], Service]:
        svc = Service(campus, cfg)
        svc.start()
        for m in runs:
            svc.create({"id": m, "odometry": m == "odometry"})
        got: dict[str, list[dict]] = {m: [] for m in runs}
        for k in range(max(len(v) for v in runs.values())):  # the two robots interleaved
            for m, events in runs.items():
                if k < len(events):
                    res = await svc.sessions[m].accept(dict(events[k])).future
                    if events[k]["type"] == "sign":
                        got[m].append(res)
        svc.stop()
        return got, svc

    got, svc = asyncio.run(serve())
    shared = svc.template().filter.obs
    assert all(s.loc.filter.obs is shared for s in svc.sessions.values())
    assert len(shared.group_texts) > 0 and shared.target(shared.group_texts[0]) is shared.target(shared.group_texts[0])
    for m, events in runs.items():
        ref = localize_in_process(campus, cfg, events, m == "odometry")
        assert len(got[m]) == len(ref) > 0
        for a, b in zip(got[m], ref, strict=True):
            assert not same(a, b), (m, same(a, b))


def test_share_caches_refuses_a_filter_with_other_parameters(campus):
    a = ParticleFilter(campus, params={"headings": 8})
    with pytest.raises(ValueError, match="same parameters"):
        ParticleFilter(campus, params={"headings": 16}).share_caches(a)


def _reference_cov(xy: np.ndarray, heading: np.ndarray, w: np.ndarray) -> np.ndarray:
    w = w / w.sum()
    mh = math.atan2(float(w @ np.sin(heading)), float(w @ np.cos(heading)))
    dh = np.angle(np.exp(1j * (heading - mh)))
    d = np.column_stack([xy - w @ xy, dh])
    return (d * w[:, None]).T @ d


@pytest.mark.parametrize("topometric", [False, True])
def test_covariance_is_weighted_and_circular_across_pi(campus, topometric):
    pf = ParticleFilter(campus, seed=3)
    pf.init_global(500, topometric=topometric)
    p = pf.particles
    rng = np.random.default_rng(1)
    p.heading = np.where(rng.random(len(p)) < 0.5, math.pi - 0.05, -math.pi + 0.05)  # split across ±π
    p.weight = rng.random(len(p))
    xy = (p.xyz if topometric else pf.arrays.pos[p.node])[:, :2]
    got = np.array(covariance(pf))
    np.testing.assert_allclose(got, _reference_cov(xy, p.heading, p.weight), rtol=1e-5, atol=1e-5)
    assert got[2, 2] < 0.01  # not inflated to ~π² by the wrap
    assert np.allclose(got, got.T)


def test_client_reports_an_unreachable_service_in_one_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    with Client(f"http://127.0.0.1:{port}", retries=1) as c, pytest.raises(SignlocError) as e:
        c.health()
    assert "cannot reach the service" in str(e.value) and "\n" not in str(e.value)


def test_motion_models_are_built_once_and_each_session_gets_a_copy(campus):
    """The second session's first action and odometry events build no model: each session
    gets a shallow copy of the first one built (its graph tables shared, its attributes its own)."""
    from signloc.registry import get_registry
    from signloc.service.shared import SharedMotion

    built: list[tuple[str, str]] = []

    class Counting:
        def create(self, slot, name, params=None, **context):
            built.append((slot, name))
            return get_registry().create(slot, name, params, **context)

        def __getattr__(self, attr):
            return getattr(get_registry(), attr)

    async def run() -> list:
        svc = Service(campus, load_config(None))
        svc.plugins = SharedMotion(Counting())
        sessions = [svc.create({"id": f"r{k}", "odometry": True}) for k in range(2)]
        for s in sessions:
            await s.accept({"type": "action", "moves": ["STRAIGHT"], "turn": 0.0, "t": 1.0}).future
            await s.accept({"type": "odometry", "delta": [0.5, 0.0, 0.0, 0.1], "t": 2.0}).future
        return [s.loc.filter.motion for s in sessions]

    first, second = asyncio.run(run())
    assert sorted(built) == [("motion_model", "odometry"), ("motion_model", "topological")]
    for etype in ("action", "odometry"):
        a, b = first[etype], second[etype]
        assert a is not b and type(a) is type(b)
        assert vars(a).keys() == vars(b).keys() and all(vars(a)[k] is vars(b)[k] for k in vars(a))
