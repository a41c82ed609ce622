"""The response cache: one JSON file per request key, written atomically.

Keys are sha256 digests of everything that shapes the answers (image bytes, prompt,
model, sampling parameters), so a re-run of an evaluation sends nothing. Files are
plain JSON (never pickle): a damaged or foreign file is ignored with a warning and
fetched again; a cache that cannot be written is only a warning.
"""

from __future__ import annotations

import hashlib
import json
import logging
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError

log = logging.getLogger(__name__)

#: Cache file layout version (bump when the stored JSON changes incompatibly).
CACHE_VERSION = 1


def cache_key(ident: dict[str, Any]) -> str:
    """sha256 of `ident` (JSON, keys sorted) with the layout version."""
    blob = json.dumps({"v": CACHE_VERSION, **ident}, sort_keys=True, ensure_ascii=False, default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


class ResponseCache:
    """Answers by key under `folder` (``folder/ab/abcdef....json``); None: no cache."""

    def __init__(self, folder: Path | None) -> None:
        self.folder = folder

    def path(self, key: str) -> Path | None:
        return None if self.folder is None else self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> list[str] | None:
        """The cached answers, or None (absent, unreadable or not ours)."""
        path = self.path(key)
        if path is None or not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            texts = data["answers"]
            if data.get("version") != CACHE_VERSION or not isinstance(texts, list) or not all(
                isinstance(t, str) for t in texts
            ):
                raise ValueError("unexpected content")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("ignoring unreadable VLM cache file %s: %s", path, exc)
            return None
        return texts

    def put(self, key: str, texts: list[str], *, prompt: str, **meta: Any) -> bool:
        """Store `texts` (with `meta`: model, host...); False when it could not be written."""
        path = self.path(key)
        if path is None:
            return False
        record = {"version": CACHE_VERSION, "key": key, **meta,
                  "created": datetime.now(UTC).isoformat(timespec="seconds"),
                  "prompt_sha256": hashlib.sha256(prompt.encode("utf-8")).hexdigest(), "answers": texts}
        from signloc.atomic import atomic_open

        try:
            with atomic_open(path, "w", what="VLM cache file") as fh:
                json.dump(record, fh, ensure_ascii=False)
        except (OSError, SignlocError) as exc:
            log.warning("could not write VLM cache file %s: %s", path, exc)
            return False
        return True
