"""JSON out of a model's answer: prose, code fences, ``<think>`` blocks, and the
broken JSON models write (trailing commas, single quotes, bare keys, comments, Python
literals, missing commas, answers cut short by ``max_tokens``).

Strict `json.loads` first; what it refuses goes to `json_repair`, a maintained
repairer, from the text's first bracket and — when that reading holds nothing — from
the next few brackets, so that a "[sic]" in the prose does not hide the answer.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from itertools import accumulate
from typing import Any

_THINK = re.compile(r"<think>.*?</think>", re.S | re.I)
_FENCE = re.compile(r"```[ \t]*[A-Za-z0-9_-]*[^\n]*\n(.*?)(?:```|\Z)", re.S)
_OPEN = re.compile(r"[{\[]")
_MAX_TEXT = 200_000  # strict parsing
_MAX_REPAIR = 32_000  # json_repair reads ~3 µs a character: bound the work on huge answers
_MAX_STARTS = 8  # brackets to start a repair from, per text
_MAX_DEPTH = 64  # deeper nesting is no answer (and json_repair recurses)


def _strict(text: str) -> Any:
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return None
    return value if isinstance(value, dict | list) else None


def _too_deep(text: str) -> bool:
    steps = (1 if c in "{[" else -1 if c in "}]" else 0 for c in text)
    return max(accumulate(steps, initial=0)) > _MAX_DEPTH


def _repaired(text: str) -> Any:
    import json_repair

    if _too_deep(text):
        return None
    try:
        value = json_repair.loads(text)
    except (ValueError, TypeError, RecursionError, IndexError):
        return None
    # an empty container read out of broken text is noise ("[" alone), not an empty answer
    return value if isinstance(value, dict | list) and value else None


def _readings(text: str) -> Iterator[Any]:
    """Values read from `text`: strictly, else repaired from each of its first brackets."""
    value = _strict(text.strip())
    if value is not None:
        yield value
        return
    starts = [m.start() for m in _OPEN.finditer(text, 0, _MAX_REPAIR)][:_MAX_STARTS]
    for i in starts:
        chunk = text[i:i + _MAX_REPAIR]
        value = _repaired(chunk)
        if value is None:
            continue
        yield value
        if isinstance(value, list) and chunk[0] == "{":  # several objects, read as one list
            yield from (v for v in value if isinstance(v, dict | list))


def iter_json(text: str) -> Iterator[Any]:
    """Every JSON object or array found in a model's answer, most likely first: the
    whole text, then the contents of Markdown code fences. Never raises."""
    if not isinstance(text, str) or not text.strip():
        return
    text = _THINK.sub(" ", text[:_MAX_TEXT])
    low = text.lower()
    if "<think>" in low and "</think>" not in low:  # thinking cut short: the answer is after it
        text = text[low.index("<think>") + 7:]
    seen: list[Any] = []
    for source in [text] + [m.group(1) for m in _FENCE.finditer(text)]:
        for value in _readings(source):
            if value not in seen:
                seen.append(value)
                yield value


def extract_json(text: str, default: Any = None) -> Any:
    """The first JSON object/array in `text` (see `iter_json`), or `default`."""
    return next(iter_json(text), default)
