"""Session persistence in-process: snapshots every few events plus the journal, a torn last
journal line, and the estimates going on exactly as without the interruption."""

from __future__ import annotations

import asyncio
import json

import numpy as np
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


def test_sealing_keeps_its_segments_without_listing_the_folder_again(tmp_path, monkeypatch):
    """The folder is listed once per session (what an earlier run left); then seal and drop
    keep the list, numbers only count up, and a late drop never takes a newer segment."""
    from pathlib import Path

    (tmp_path / "a.journal.4.jsonl").write_text('{"seq": 0}\n')  # left by an earlier run
    st = Store(tmp_path)
    globs = []
    real_glob = Path.glob
    monkeypatch.setattr(Path, "glob", lambda self, pat: globs.append(pat) or real_glob(self, pat))
    sealed = []
    for i in range(1, 4):
        st.append("a", {"seq": i})
        sealed.append(st.seal_journal("a"))
    assert [[p.name for p in s] for s in sealed] == [
        ["a.journal.4.jsonl", "a.journal.5.jsonl"],
        ["a.journal.4.jsonl", "a.journal.5.jsonl", "a.journal.6.jsonl"],
        ["a.journal.4.jsonl", "a.journal.5.jsonl", "a.journal.6.jsonl", "a.journal.7.jsonl"]]
    assert len(globs) == 1
    st.drop_segments(sealed[0])
    st.append("a", {"seq": 4})
    assert [p.name for p in st.seal_journal("a")] == ["a.journal.6.jsonl", "a.journal.7.jsonl",
                                                      "a.journal.8.jsonl"]
    st.drop_segments(sealed[0])  # the same list again, late: nothing newer goes
    assert sorted(p.name for p in real_glob(tmp_path, "a.journal.*")) == [
        "a.journal.6.jsonl", "a.journal.7.jsonl", "a.journal.8.jsonl"]
    assert st.segments("a") == sorted(real_glob(tmp_path, "a.journal.*.jsonl"))
    assert len(globs) == 1
    st.close()


class _HeldWrites:
    """Snapshot writes of a Store held until released (or made to fail: the process died
    before the snapshot's rename)."""

    def __init__(self, store: Store, fail: bool = False) -> None:
        import threading

        self.release, self.started, self.fail = threading.Event(), threading.Event(), fail
        self._write = store.write_snapshot
        store.write_snapshot = self.write  # type: ignore[method-assign]

    def write(self, *args, **kwargs) -> None:
        self.started.set()
        self.release.wait(30)
        if self.fail:
            raise OSError(28, "No space left on device")
        self._write(*args, **kwargs)


def _cfg(every: int):
    cfg = load_config(None)
    cfg.set("service.snapshot_every", every)
    return cfg


def _timed(events: list[dict]) -> list[dict]:
    return [{**e, "t": float(i)} for i, e in enumerate(events)]


def test_events_are_answered_while_a_snapshot_is_written(campus, tmp_path):
    """The snapshot is written by a thread: events go on being applied and journaled; the
    sealed journal segment goes once the snapshot is on disk."""
    events = _timed(simulate(campus, n=1, signs=5, motion="actions", seed=5)[0])
    cfg = _cfg(4)

    async def run() -> None:
        svc = Service(campus, cfg, state_dir=str(tmp_path))
        svc.start()
        svc.create({"id": "w"})
        held = _HeldWrites(svc.store)
        await _feed(svc, "w", events[:4])  # the 4th triggers a snapshot, held in its thread
        assert await asyncio.to_thread(held.started.wait, 10)
        await _feed(svc, "w", events[4:7])  # answered although the write has not finished
        assert [p.name for p in svc.store.segments("w")] == ["w.journal.1.jsonl"]
        assert len((tmp_path / "w.journal.jsonl").read_text().splitlines()) == 3
        held.release.set()
        for _ in range(200):
            if not svc.store.segments("w"):
                break
            await asyncio.sleep(0.01)
        assert svc.store.segments("w") == []
        assert json.loads(str(np.load(tmp_path / "w.npz")["meta"]))["applied"] == 4
        svc.stop()

    asyncio.run(run())


def test_a_snapshot_that_never_landed_loses_nothing(campus, tmp_path):
    """Killed while a snapshot was being written (here: its write fails): the older snapshot
    and the sealed segment plus the new journal restore every acknowledged event, and the
    estimates go on exactly as without the interruption."""
    events = _timed(simulate(campus, n=1, signs=6, motion="actions", seed=6)[0])
    cfg = _cfg(3)
    ref = localize_in_process(campus, cfg, events)
    cut = 8

    async def first() -> list[dict]:
        svc = Service(campus, cfg, state_dir=str(tmp_path))
        svc.start()
        svc.create({"id": "k"})
        got = await _feed(svc, "k", events[:5])
        await asyncio.to_thread(svc.wait_snapshots, 30)  # the 3rd's snapshot is on disk
        await asyncio.sleep(0.05)
        held = _HeldWrites(svc.store, fail=True)
        got += await _feed(svc, "k", events[5:cut])  # the 6th's snapshot is held, then fails
        assert await asyncio.to_thread(held.started.wait, 10)
        assert len(svc.store.segments("k")) == 1
        svc.store.close()  # the crash: no stop()
        held.release.set()
        await asyncio.to_thread(svc.wait_snapshots, 30)
        return got

    async def second() -> list[dict]:
        svc = Service(campus, cfg, state_dir=str(tmp_path))
        svc.start()
        assert svc.sessions["k"].applied == cut
        assert svc.store.segments("k") == []  # the restore wrote a fresh snapshot
        got = await _feed(svc, "k", events[cut:])
        svc.stop()
        return got

    got = asyncio.run(first())
    got += asyncio.run(second())
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert not same(a, b), same(a, b)


def test_a_session_deleted_while_its_snapshot_is_written_stays_deleted(campus, tmp_path):
    events = _timed(simulate(campus, n=1, signs=3, motion="actions", seed=7)[0])

    async def run() -> None:
        svc = Service(campus, _cfg(2), state_dir=str(tmp_path))
        svc.start()
        svc.create({"id": "d"})
        held = _HeldWrites(svc.store)
        await _feed(svc, "d", events[:2])
        assert await asyncio.to_thread(held.started.wait, 10)
        svc.delete("d")
        held.release.set()
        for _ in range(200):
            if "d" not in svc._saving:
                break
            await asyncio.sleep(0.01)
        assert sorted(p.name for p in tmp_path.iterdir()) == []
        svc.stop()

    asyncio.run(run())
    assert Service(campus, _cfg(2), state_dir=str(tmp_path)).store.saved() == []
