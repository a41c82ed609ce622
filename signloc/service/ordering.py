"""A session's accepted events waiting to be applied, in timestamp order.

An image holds the events after it until it has been read (or dropped, or timed out);
events of equal time keep their arrival order.
"""

from __future__ import annotations

import asyncio
import bisect
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from signloc.sequence import Event
from signloc.types import Cue


@dataclass(eq=False)
class Item:
    """An accepted event waiting to be applied."""

    ev: Event
    obj: dict[str, Any]
    t: float
    received: float
    future: asyncio.Future
    data: bytes | None = None  # image bytes
    name: str = ""
    state: str = "queued"  # images: waiting → reading → ready (or dropped)
    cues: list[Cue] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    timer: asyncio.TimerHandle | None = None
    read_ms: float | None = None  # the sign pipeline's time on this frame


class EventQueue:
    """Items sorted by time; `pop_ready` gives the head once it can be applied."""

    def __init__(self) -> None:
        self._items: list[Item] = []

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[Item]:
        return iter(self._items)

    def add(self, item: Item) -> None:
        bisect.insort_right(self._items, item, key=lambda it: it.t)

    def pop_ready(self) -> Item | None:
        """The head, removed, unless it is an image not read yet (or there is none)."""
        if not self._items:
            return None
        head = self._items[0]
        if head.ev.type == "image" and head.state != "ready":
            return None
        return self._items.pop(0)

    def discard(self, item: Item) -> None:
        if item in self._items:
            self._items.remove(item)

    def clear(self) -> list[Item]:
        """Empty the queue; returns what was in it."""
        items, self._items = self._items, []
        return items
