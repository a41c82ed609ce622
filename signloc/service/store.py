"""Sessions on disk: a snapshot (``ID.npz``, written atomically) and a journal of the
events applied since (``ID.journal.jsonl``, one line per event, flushed before the event is
acknowledged). Restoring = loading the snapshot and re-applying the journal, so a killed
service loses no acknowledged event. Only JSON and plain numpy arrays: nothing is unpickled.
"""

from __future__ import annotations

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
        self.root = Path(root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SignlocError(f"cannot create the state folder: {exc.strerror}", path=self.root) from None
        self._journals: dict[str, Any] = {}

    def snapshot_path(self, sid: str) -> Path:
        return self.root / f"{sid}.npz"

    def journal_path(self, sid: str) -> Path:
        return self.root / f"{sid}.journal.jsonl"

    def save(self, sid: str, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Write the snapshot atomically (temp file, fsync, rename), then start an empty journal."""
        from signloc.atomic import atomic_open

        with atomic_open(self.snapshot_path(sid), "wb", what="session snapshot", fsync=True) as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)  # type: ignore[arg-type]  # numpy stub: **arrays read as allow_pickle
        self._reopen_journal(sid)

    def _reopen_journal(self, sid: str) -> None:
        old = self._journals.pop(sid, None)
        if old is not None:
            old.close()
        self._journals[sid] = self.journal_path(sid).open("w", encoding="utf-8")

    def append(self, sid: str, entry: dict[str, Any]) -> None:
        """Journal one applied event (flushed: it survives the process being killed)."""
        fh = self._journals.get(sid)
        if fh is None:
            fh = self._journals[sid] = self.journal_path(sid).open("a", encoding="utf-8")
        fh.write(json.dumps(entry, separators=(",", ":")) + "\n")
        fh.flush()

    def delete(self, sid: str) -> None:
        fh = self._journals.pop(sid, None)
        if fh is not None:
            fh.close()
        self.snapshot_path(sid).unlink(missing_ok=True)
        self.journal_path(sid).unlink(missing_ok=True)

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
        jp = self.journal_path(sid)
        if jp.exists():
            lines = jp.read_text(encoding="utf-8").splitlines()
            for i, text in enumerate(lines):
                try:
                    entries.append(json.loads(text))
                except json.JSONDecodeError:
                    if i == len(lines) - 1:
                        break
                    raise SignlocError("corrupt journal line", path=jp, line=i + 1) from None
        return meta, arrays, entries
