"""A JSON Lines output that grows one record per finished unit and can be resumed.

Each record is appended with one ``write`` and flushed, so an interrupted run leaves every
finished record on disk (at worst a torn last line, which the next run drops). A rerun
with the same file skips the units it holds, and redoes the ones recorded as failed. When
the run ends the file is rewritten atomically in input order if it is not in that order
already (a redone failure, a run over a changed input list).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from typing import IO, Any

from signloc.errors import SignlocError


def _failed(record: dict[str, Any]) -> bool:
    return bool(record.get("error"))


class JsonlOutput:
    """Records keyed by `key_field`; `failed(record)` marks the ones to redo on resume."""

    def __init__(self, path: str | os.PathLike[str], key_field: str,
                 failed: Callable[[dict[str, Any]], bool] = _failed) -> None:
        from signloc.atomic import check_writable

        self.path = check_writable(path, what="output")
        self.key_field = key_field
        self.failed = failed
        self.records: dict[str, dict[str, Any]] = {}
        self._order: list[str] = []  # keys as they are in the file (repeats included)
        self._fh: IO[str] | None = None
        self._read_existing()

    def _read_existing(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):  # a line torn by an interrupted run: drop it
            with open(self.path, "r+b") as fh:
                fh.truncate(end)
        for i, line in enumerate(data[:end].decode("utf-8", "replace").splitlines()):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                raise SignlocError(f"not a JSON line ({exc.msg}); is this an output of this "
                                   "command? (delete it to start over)", path=self.path,
                                   line=i + 1) from None
            if not isinstance(rec, dict) or not isinstance(rec.get(self.key_field), str):
                raise SignlocError(f"a record without a {self.key_field!r}; is this an output "
                                   "of this command?", path=self.path, line=i + 1)
            self.records[rec[self.key_field]] = rec
            self._order.append(rec[self.key_field])

    def done(self) -> set[str]:
        """Keys whose record is in the file and not a failure."""
        return {k for k, r in self.records.items() if not self.failed(r)}

    def append(self, record: dict[str, Any]) -> None:
        """Add one record at the end of the file (written and flushed now)."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        self._fh.write(json.dumps(record, ensure_ascii=False) + "\n")
        self._fh.flush()
        key = record[self.key_field]
        self.records[key] = record
        self._order.append(key)

    def finish(self, keys: Sequence[str]) -> None:
        """Close the file; rewrite it in the order of `keys` (last record per key; keys not
        in `keys` after them) unless it already is in that order."""
        from signloc.atomic import atomic_open

        self.close()
        rank = {k: i for i, k in enumerate(keys)}
        order = sorted(self.records, key=lambda k: (rank.get(k, len(rank)), k))
        if order == self._order:
            return
        with atomic_open(self.path, what="output") as fh:
            for k in order:
                fh.write(json.dumps(self.records[k], ensure_ascii=False) + "\n")
        self._order = order

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
