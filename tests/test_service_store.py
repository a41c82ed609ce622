"""Session persistence in-process: snapshots every few events plus the journal, a torn last
journal line, and the estimates going on exactly as without the interruption."""

from __future__ import annotations

import asyncio
import json

import pytest
from runs import localize_in_process, same

from signloc.config import load_config
from signloc.errors import SignlocError
from signloc.service.core import Service
from signloc.service.store import Store
from signloc.sim.simulate import simulate


async def _feed(service: Service, sid: str, events: list[dict]) -> list[dict]:
    s = service.sessions[sid]
    out = []
    for obj in events:
        res = await s.accept(dict(obj)).future  # snapshots are written once the answer went
        await asyncio.sleep(0)
        if obj["type"] == "sign":
            out.append(res)
    return out


def test_restore_from_snapshot_and_journal_goes_on_exactly(campus, tmp_path):
    events = simulate(campus, n=1, signs=6, motion="actions", seed=4)[0]
    events = [{**e, "t": float(i)} for i, e in enumerate(events)]
    cfg = load_config(None)
    cfg.set("service.snapshot_every", 3)
    ref = localize_in_process(campus, cfg, events)
    half = len(events) // 2
    half += 1 if half % 3 == 0 else 0  # stop between two snapshots

    async def first() -> list[dict]:
        svc = Service(campus, cfg, state_dir=str(tmp_path))
        svc.start()
        svc.create({"id": "r"})
        got = await _feed(svc, "r", events[:half])
        svc.store.close()  # a crash: no stop(), no final snapshot
        return got

    async def second() -> tuple[list[dict], int]:
        svc = Service(campus, cfg, state_dir=str(tmp_path))
        svc.start()
        applied = svc.sessions["r"].applied
        got = await _feed(svc, "r", events[half:])
        svc.stop()
        return got, applied

    got = asyncio.run(first())
    journal = (tmp_path / "r.journal.jsonl").read_text().splitlines()
    assert 0 < len(journal) < 3  # the rest is in the snapshot
    with (tmp_path / "r.journal.jsonl").open("a") as fh:
        fh.write('{"seq": 99, "i": 99, "obj": {"ty')  # died while writing: never acknowledged
    more, applied = asyncio.run(second())
    assert applied == half
    got += more
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert not same(a, b), same(a, b)


def test_store_refuses_a_corrupt_journal_or_snapshot(tmp_path):
    import numpy as np

    st = Store(tmp_path)
    st.save("a", {"x": 1}, {"node": np.arange(3)})
    st.append("a", {"seq": 0})
    st.close()
    p = tmp_path / "a.journal.jsonl"
    p.write_text('not json\n{"seq": 1}\n')
    with pytest.raises(SignlocError, match="corrupt journal line"):
        st.load("a")
    (tmp_path / "b.npz").write_bytes(b"PK not a zip")
    with pytest.raises(SignlocError, match="not a session snapshot"):
        st.load("b")
    assert st.saved() == ["a", "b"]
    p.write_text(json.dumps({"seq": 0}) + "\n")
    meta, arrays, journal = Store(tmp_path).load("a")
    assert journal == [{"seq": 0}]
    assert meta == {"x": 1} and arrays["node"].tolist() == [0, 1, 2]
    assert not list(tmp_path.glob("*.tmp"))
