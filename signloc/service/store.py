"""Sessions on disk: a snapshot (``ID.npz``, written atomically) and a journal of the
events applied (``ID.journal.jsonl``, one line per event, flushed before the event is
acknowledged). Restoring = loading the snapshot and re-applying the journal's entries it does
not hold yet (by their ``seq``), so a killed service loses no acknowledged event. Only JSON
and plain numpy arrays: nothing is unpickled.

A snapshot taken while the service runs is written off the event loop: the journal is first
sealed (renamed ``ID.journal.N.jsonl``, N counting up) and a fresh one started, the snapshot is
written in a thread while events keep being journaled, and the sealed segments are deleted
only once it is on disk. Until then the old snapshot plus every segment still cover every
acknowledged event.
"""

from __future__ import annotations

import glob
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from signloc.errors import SignlocError

ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
ARRAYS = ("node", "heading", "weight", "xyz")


class Store:
    """The state folder of a service."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        from signloc.atomic import ensure_dir

        self.root = ensure_dir(root, what="state folder")
        self._journals: dict[str, Any] = {}
        # each session's sealed segments on disk (number, path), oldest first: read from the
        # folder once per session, then kept up to date by sealing and dropping
        self._segments: dict[str, list[tuple[int, Path]]] = {}
        # the number of each session's latest sealed segment: it only counts up, so a list of
        # segments to drop that comes late never names a newer segment
        self._sealed: dict[str, int] = {}

    def snapshot_path(self, sid: str) -> Path:
        return self.root / f"{sid}.npz"

    def journal_path(self, sid: str) -> Path:
        return self.root / f"{sid}.journal.jsonl"

    def segments(self, sid: str) -> list[Path]:
        """The sealed journal segments of a session, oldest first."""
        return [p for _, p in self._numbered_segments(sid)]

    def _numbered_segments(self, sid: str) -> list[tuple[int, Path]]:
        known = self._segments.get(sid)
        if known is None:  # the first look at this session: what an earlier run left
            pat = re.compile(re.escape(sid) + r"\.journal\.(\d+)\.jsonl")
            known = self._segments[sid] = sorted(
                (int(m.group(1)), p) for p in self.root.glob(f"{glob.escape(sid)}.journal.*.jsonl")
                if (m := pat.fullmatch(p.name)))
        return known

    def save(self, sid: str, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Write the snapshot, then start an empty journal (nothing may be journaled
        meanwhile: for a new session, a restore and the final save)."""
        self.write_snapshot(sid, meta, arrays)
        self.reset_journal(sid)

    def reset_journal(self, sid: str) -> None:
        """Start an empty journal (and drop the sealed segments): a snapshot holding every
        event journaled so far has just been written."""
        self.drop_segments(self.segments(sid))
        self._close_journal(sid)
        self._journals[sid] = self.journal_path(sid).open("w", encoding="utf-8")

    def write_snapshot(self, sid: str, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Write the snapshot atomically (temp file, fsync, rename); touches no journal, so a
        thread may run it while the event loop journals."""
        from signloc.atomic import atomic_open

        with atomic_open(self.snapshot_path(sid), "wb", what="session snapshot", fsync=True) as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)  # type: ignore[arg-type]  # numpy stub: **arrays read as allow_pickle

    def seal_journal(self, sid: str) -> list[Path]:
        """Seal the journal for a snapshot taken now: rename it to the next segment and start
        a fresh one; returns the segments that the snapshot, once written, makes redundant."""
        self._close_journal(sid)
        cur = self.journal_path(sid)
        known = self._numbered_segments(sid)
        if cur.exists() and cur.stat().st_size:
            n = self._sealed[sid] = max(self._sealed.get(sid, 0), known[-1][0] if known else 0) + 1
            sealed = self.root / f"{sid}.journal.{n}.jsonl"
            os.replace(cur, sealed)
            known.append((n, sealed))
        return [p for _, p in known]

    def drop_segments(self, segments: list[Path]) -> None:
        gone = set(segments)
        for p in gone:
            p.unlink(missing_ok=True)
        for sid, known in self._segments.items():
            self._segments[sid] = [(n, p) for n, p in known if p not in gone]

    def _close_journal(self, sid: str) -> None:
        fh = self._journals.pop(sid, None)
        if fh is not None:
            fh.close()

    def append(self, sid: str, entry: dict[str, Any]) -> None:
        """Journal one applied event (flushed: it survives the process being killed)."""
        fh = self._journals.get(sid)
        if fh is None:
            fh = self._journals[sid] = self.journal_path(sid).open("a", encoding="utf-8")
        fh.write(json.dumps(entry, separators=(",", ":")) + "\n")
        fh.flush()

    def delete(self, sid: str) -> None:
        self._close_journal(sid)
        self.snapshot_path(sid).unlink(missing_ok=True)
        self.drop_segments([*self.segments(sid), self.journal_path(sid)])
        self._segments.pop(sid, None)
        self._sealed.pop(sid, None)

    def close(self) -> None:
        for fh in self._journals.values():
            fh.close()
        self._journals.clear()

    def saved(self) -> list[str]:
        """Ids of the saved sessions."""
        return sorted(p.name[:-4] for p in self.root.glob("*.npz") if ID_RE.match(p.name[:-4]))

    def load(self, sid: str) -> tuple[dict[str, Any], dict[str, np.ndarray], list[dict[str, Any]]]:
        """(meta, arrays, journal entries) of a saved session; a torn last journal line (the
        process died while writing it, before acknowledging) is ignored."""
        path = self.snapshot_path(sid)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in ARRAYS if k in z.files}
        except (OSError, ValueError, KeyError) as exc:
            raise SignlocError(f"not a session snapshot: {exc}", path=path) from None
        entries = []
        for jp in [*self.segments(sid), self.journal_path(sid)]:
            if jp.exists():
                entries += _journal_entries(jp)
        return meta, arrays, entries


def _journal_entries(path: Path) -> list[dict[str, Any]]:
    """The entries of one journal file; a torn last line (the process died while writing
    it, before acknowledging) is ignored."""
    entries = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, text in enumerate(lines):
        try:
            entries.append(json.loads(text))
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break
            raise SignlocError("corrupt journal line", path=path, line=i + 1) from None
    return entries
