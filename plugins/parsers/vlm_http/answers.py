"""Answers of a VLM → cues: the schema asked for, and a reader for what models give.

`parse_answer` accepts the schema's ``{"cues": [...]}`` and the shapes models drift
into; JSON is dug out of the prose by `signloc.vlm.iter_json`.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from typing import Any

from signloc.directions import ALL
from signloc.signs.cues import SampleCues, direction_name
from signloc.vlm import iter_json

log = logging.getLogger(__name__)

#: The JSON schema of an answer (strict mode: every key required, nothing else).
CUE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "cues": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "label": {"type": "string"},
                    "direction": {"type": "string", "enum": list(ALL)},
                },
                "required": ["label", "direction"],
                "additionalProperties": False,
            },
        }
    },
    "required": ["cues"],
    "additionalProperties": False,
}

_LABEL_KEYS = ("label", "name", "place", "destination", "location", "target", "text", "title")
_DIR_KEYS = ("direction", "directions", "dir", "arrow", "orientation", "heading")
_LIST_KEYS = ("cues", "signs", "destinations", "navigational_cues", "items", "results", "labels",
              "places", "answer", "output")
_LINE = re.compile(
    r"^\s*(?:[-*•\d.)]+\s+)?[\"']?(?P<label>[^:=\n]*?[^\s:=\"'])[\"']?\s*(?::|=>|->|→|=|–|—|\s-\s)\s*"
    r"[\"']?(?P<dir>[A-Za-z][A-Za-z _-]{1,24}?|[←→↑↓↖↗↙↘])[\"']?\s*[.,;]?\s*$"
)


def _clean_label(value: Any) -> str | None:
    if not isinstance(value, str):
        return None
    label = " ".join(value.replace("\u200b", "").split()).strip(" \"'`*•-–—:;,")
    if not label or len(label) > 200 or direction_name(label) is not None:
        return None  # empty, absurd, or just a direction word
    return label


def _direction_weights(value: Any) -> dict[str, float] | None:
    """A direction value as the model gave it: a name, a list of names, or name → prob."""
    if isinstance(value, str):
        d = direction_name(value)
        return {d: 1.0} if d else None
    if isinstance(value, list | tuple):
        names = [n for v in value if isinstance(v, str) and (n := direction_name(v))]
        if not names:
            return None
        return {n: names.count(n) / len(names) for n in dict.fromkeys(names)}
    if isinstance(value, Mapping):
        out: dict[str, float] = {}
        for k, v in value.items():
            d = direction_name(k)
            try:
                w = float(v)
            except (TypeError, ValueError):
                continue
            if d and w > 0 and math.isfinite(w):
                out[d] = out.get(d, 0.0) + w
        return out or None
    return None


def _item_cue(item: Any) -> tuple[str, dict[str, float]] | None:
    if isinstance(item, Mapping):
        low = {str(k).strip().lower(): v for k, v in item.items()}
        label = next((lab for k in _LABEL_KEYS if k in low and (lab := _clean_label(low[k]))), None)
        dirs = next((d for k in _DIR_KEYS if k in low and (d := _direction_weights(low[k]))), None)
        if label and dirs:
            return label, dirs
        return None
    if isinstance(item, list | tuple) and len(item) == 2:
        label, dirs = _clean_label(item[0]), _direction_weights(item[1])
        return (label, dirs) if label and dirs else None
    if isinstance(item, str):
        found = _cues_from_lines(item)
        return found[0] if found else None
    return None


def _cues_from_value(value: Any) -> SampleCues | None:
    """Cues from a parsed JSON value of any of the shapes models produce (None: no cue list)."""
    if isinstance(value, list):
        cues = [c for c in (_item_cue(it) for it in value) if c]
        return cues if cues or not value else None
    if not isinstance(value, Mapping):
        return None
    low = {str(k).strip().lower(): v for k, v in value.items()}
    for key in _LIST_KEYS:
        if key in low:
            inner = low[key]
            if isinstance(inner, list):
                cues = [c for c in (_item_cue(it) for it in inner) if c]
                return cues if cues or not inner else None  # items, none usable: not an answer
            if isinstance(inner, Mapping):
                return _cues_from_value(inner)
    single = _item_cue(value)
    if single:
        return [single]
    # {"Central Library": "LEFT", "Lift Lobby": "UP"}
    raw = [(_clean_label(k), _direction_weights(v)) for k, v in value.items()]
    pairs = [(lab, d) for lab, d in raw if lab and d]
    return pairs or None


def _cues_from_lines(text: str) -> SampleCues:
    out: SampleCues = []
    for line in text.splitlines()[:200]:
        if len(line) > 300:
            continue
        m = _LINE.match(line)
        if not m:
            continue
        label, d = _clean_label(m.group("label")), direction_name(m.group("dir"))
        if label and d:
            out.append((label, {d: 1.0}))
    return out


def parse_answer(text: str) -> SampleCues | None:
    """The cues of one model answer, or None when it holds nothing usable.

    Accepts the schema's ``{"cues": [...]}`` and the variants models drift into
    (a bare list, ``{"Label": "LEFT"}``, other key names, a direction list or a
    probability map), JSON inside prose or code fences, JSON with trailing commas or
    single quotes, and as a last resort "Label: LEFT" lines. Never raises.
    """
    try:
        for value in iter_json(text):
            cues = _cues_from_value(value)
            if cues is not None:
                return cues
        cues = _cues_from_lines(text) if isinstance(text, str) else []
        return cues or None
    except Exception as exc:
        log.warning("could not parse a VLM answer (%s: %s); the sign gives no cues, the run "
                    "goes on", type(exc).__name__, exc)
        return None
