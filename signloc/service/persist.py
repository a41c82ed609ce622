"""A session's state as a snapshot (meta + particle arrays) and its journal entries, and
the restore: load a snapshot, then re-apply the journal (see `signloc.service.store`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.sequence import Event
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.service.session import Session

FORMAT = 1


def snapshot(s: Session) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, arrays) of a session now: copies, so a thread may write them while the
    session goes on."""
    fmeta, arrays = s.loc.filter.get_state()
    meta = {"format": FORMAT, "spec": s.spec, "next_index": s.next_index, "applied": s.applied,
            "applied_t": None if s.applied_t == -math.inf else s.applied_t,
            "last_t": s.last_t, "last": s.last, "counts": dict(s.counts), "filter": fmeta}
    return meta, {k: np.array(v, copy=True) for k, v in arrays.items()}


def journal_entry(seq: int, ev: Event, obj: dict[str, Any], cues: list[Cue],
                  extra: dict[str, Any]) -> dict[str, Any]:
    """The journal line of an applied event (an image's cues as read, not its bytes)."""
    entry: dict[str, Any] = {"seq": seq, "i": ev.index, "obj": obj}
    if ev.type == "image":
        entry["cues"] = [c.to_json() for c in cues]
        entry["extra"] = extra
    return entry


def restore(s: Session, meta: dict[str, Any], arrays: dict[str, np.ndarray],
            journal: list[dict[str, Any]]) -> int:
    """Load a snapshot into `s` and re-apply its journal; returns the events replayed."""
    s.loc.filter.set_state(meta["filter"], arrays)
    s.next_index, s.applied = int(meta["next_index"]), int(meta["applied"])
    s.applied_t = -math.inf if meta["applied_t"] is None else float(meta["applied_t"])
    s.last_t, s.last = meta["last_t"], meta["last"]
    s.counts.update(meta.get("counts", {}))
    n = 0
    for entry in sorted(journal, key=lambda e: e["seq"]):
        if entry["seq"] >= s.applied:
            _replay(s, entry)
            n += 1
    return n


def _replay(s: Session, entry: dict[str, Any]) -> None:
    ev = s.parse(entry["obj"], entry["i"])
    cues = [Cue(**c) for c in entry.get("cues", [])]
    s.apply(ev, entry["obj"], cues, entry.get("extra", {}), journal=False)
    s.next_index = max(s.next_index, entry["i"] + 1)
    if ev.t is not None:
        s.applied_t = max(s.applied_t, ev.t)
        s.last_t = ev.t if s.last_t is None else max(s.last_t, ev.t)
