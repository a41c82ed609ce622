"""Objects a worker process builds once and reuses across tasks (OCR engine, sign
pipeline, localizer caches), keyed by the `Shared` input they are built from."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

_CACHE: OrderedDict[tuple[str, str], Any] = OrderedDict()
_MAX = 4  # a worker serves a few batches at most at once; each entry may hold an OCR engine


def cached(what: str, key: str, build: Callable[[], T]) -> T:
    """The object `build()` made for (`what`, `key`) in this process, made now if needed."""
    k = (what, key)
    if k in _CACHE:
        _CACHE.move_to_end(k)
        return _CACHE[k]
    obj = build()
    _CACHE[k] = obj
    while len(_CACHE) > _MAX:
        _CACHE.popitem(last=False)
    return obj
