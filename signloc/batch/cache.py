"""Objects a worker process builds once and reuses across tasks (OCR engine, sign
pipeline, localizer caches), keyed by the `Shared` input they are built from."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any, TypeVar

from cachetools import LRUCache

T = TypeVar("T")

#: A worker serves a few batches at most at once; each entry may hold an OCR engine.
_CACHE: LRUCache[tuple[str, str], Any] = LRUCache(maxsize=4)
#: How many objects of each kind this process built (benchmarks check it is one per worker).
BUILT: Counter[str] = Counter()


def cached(what: str, key: str, build: Callable[[], T]) -> T:
    """The object `build()` made for (`what`, `key`) in this process, made now if needed."""
    k = (what, key)
    if k not in _CACHE:
        _CACHE[k] = build()
        BUILT[what] += 1
    return _CACHE[k]

