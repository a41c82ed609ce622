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
