"""Sign parsing of image bytes (uploads, bag messages): the same checks as image files."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def safe_name(name: str | None, default: str = "frame.jpg") -> str:
    """A plain file name from a client's name (no folders, no odd characters)."""
    base = Path(name or "").name
    keep = "".join(c for c in base if c.isalnum() or c in "._-")[:120].lstrip(".")
    return keep or default


def parse_bytes(pipeline: Any, data: bytes, name: str) -> Any:
    """Run a `SignPipeline` on encoded image bytes (JPEG, PNG) in memory, with the same
    checks and limits as image files, under `name` (the mock parser keys on it)."""
    return pipeline.process_bytes(data, safe_name(name))
