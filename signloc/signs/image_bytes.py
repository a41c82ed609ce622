"""Sign parsing of image bytes (uploads, bag messages): the same checked reader as files."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any


def safe_name(name: str | None, default: str = "frame.jpg") -> str:
    """A plain file name from a client's name (no folders, no odd characters)."""
    base = Path(name or "").name
    keep = "".join(c for c in base if c.isalnum() or c in "._-")[:120].lstrip(".")
    return keep or default


def parse_bytes(pipeline: Any, data: bytes, name: str) -> Any:
    """Run a `SignPipeline` on encoded image bytes (JPEG, PNG): they go through the same
    checked reader as image files (size and pixel limits), under `name` (the mock parser
    keys on it)."""
    with tempfile.TemporaryDirectory(prefix="signloc-frame-") as tmp:
        path = Path(tmp) / safe_name(name)
        path.write_bytes(data)
        return pipeline.process(path)
