"""One way to validate input: pydantic models, their errors turned into one-line problems.

Every file format and settings table is a pydantic model (config tables, ``[filter]``,
floor-plan parameters, sequence events, graph files). `problem` and `where` turn the first
error of a `pydantic.ValidationError` into the ``key: problem`` text that `SignlocError`
prints, so that messages read the same whatever the model: ``expected int, got str 'x'``,
``must be <= 1, got 2``, ``unknown key``, or the text a model's own validator raised.

pydantic is imported by the modules that define models, never by ``import signloc``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pydantic import ValidationError

#: pydantic error type → the type name a user reads in "expected T, got ...".
_TYPE_NAMES = {
    "int_type": "int", "int_parsing": "int", "int_from_float": "int",
    "float_type": "float", "float_parsing": "float",
    "bool_type": "bool", "bool_parsing": "bool",
    "string_type": "str", "dict_type": "table", "list_type": "list", "tuple_type": "list",
    "model_type": "table", "model_attributes_type": "table",
}
_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
           "less_than_equal": "<="}


def problem(err: Mapping[str, Any]) -> str:
    """The problem of one pydantic error (an item of ``ValidationError.errors()``)."""
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "missing"
    if kind in _TYPE_NAMES:
        return f"expected {_TYPE_NAMES[kind]}, got {type(value).__name__} {value!r}"
    if kind in _BOUNDS:
        bound = next(iter(ctx.values()))
        return f"must be {_BOUNDS[kind]} {bound:g}, got {value!r}"
    if kind == "finite_number":
        return f"must be a finite number, got {value!r}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}, got {value!r}"
    if kind in ("value_error", "assertion_error") and "error" in ctx:
        return str(ctx["error"])
    if kind in ("too_short", "too_long"):
        return f"must have {_length_text(ctx)} items, got {value!r}"
    msg = err["msg"]
    return f"{msg[:1].lower()}{msg[1:]}, got {value!r}"


def _length_text(ctx: dict[str, Any]) -> str:
    lo, hi = ctx.get("min_length"), ctx.get("max_length")
    if lo is not None and hi is not None:
        return f"{lo}" if lo == hi else f"{lo} to {hi}"
    return f"at least {lo}" if lo is not None else f"at most {hi}"


def where(loc: Sequence[int | str]) -> str:
    """A location as a user writes it: ``("cues", 0, "directions")`` → ``cues[0].directions``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _is_member_tag(part: int | str) -> bool:
    """Whether a location part names a member of a union (``int``, ``literal['auto']``)."""
    return isinstance(part, str) and ("[" in part or part in _MEMBER_TAGS)


_MEMBER_TAGS = {"int", "float", "str", "bool", "list", "dict", "tuple", "none"}


def first_error(exc: ValidationError) -> tuple[tuple[int | str, ...], str]:
    """(location, problem) of the first error of `exc`; the errors of the members of a
    union at the same place read as one ``expected int or str, got ...``."""
    errors = exc.errors(include_url=False)
    loc = tuple(p for p in errors[0]["loc"] if not _is_member_tag(p))
    alike = [e for e in errors
             if tuple(p for p in e["loc"] if not _is_member_tag(p)) == loc and e["type"] in _TYPE_NAMES]
    if len(alike) > 1 and alike[0] is errors[0]:
        names = " or ".join(dict.fromkeys(_TYPE_NAMES[e["type"]] for e in alike))
        value = errors[0].get("input")
        return loc, f"expected {names}, got {type(value).__name__} {value!r}"
    return loc, problem(errors[0])


def toml_key_line(source: str | PathLike[str] | None, key: str | None) -> int | None:
    """The line where `key` (``table.key``, ``building[0].floor[1].image``) is written in
    a TOML file: its assignment under the deepest table header that holds it, else that
    header's line; None when there is no file or key, the file cannot be read or holds no
    such table.

    Arrays of tables count their ``[[...]]`` headers, so ``floor[1]`` is the second
    ``[[building.floor]]`` under its building."""
    if source is None or not key:
        return None
    path = _key_path(key)
    try:
        lines = Path(source).read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    best: int | None = None
    best_len = 0
    counts: dict[tuple[int | str, ...], int] = {}
    current: tuple[int | str, ...] = ()
    for i, text in enumerate(lines, 1):
        header = _HEADER.match(text)
        if header:
            current = _header_path(header, counts)
            n = len(current)
            if n > best_len and path[:n] == current:
                best, best_len = i, n
        elif current == path[:best_len] and len(path) > best_len:
            name = path[best_len]
            if isinstance(name, str) and _assigns(text, name):
                return i
    return best


#: a whole ``[a.b]`` / ``[[a.b]]`` line (an optional comment after it); not a line of a
#: multi-line array value such as ``  [0, 0],``
_HEADER = re.compile(r"\s*(\[\[?)\s*([\w\-\"' .]+?)\s*\]\]?\s*(?:#.*)?$")


def _key_path(key: str) -> tuple[int | str, ...]:
    """``building[0].floor[1].image`` → ("building", 0, "floor", 1, "image")."""
    return tuple(int(p) if p.isdigit() else p
                 for p in re.findall(r"[^.\[\]]+", key) if p.strip())


def _header_path(m: re.Match, counts: dict[tuple[int | str, ...], int]) -> tuple[int | str, ...]:
    """The key path of a ``[a.b]`` or ``[[a.b]]`` header (arrays of tables indexed)."""
    names = [p.strip().strip("\"'") for p in m.group(2).split(".")]
    parent: tuple[int | str, ...] = ()
    for name in names[:-1]:  # an enclosing array of tables means its latest element
        parent += (name,)
        if parent in counts:
            parent += (counts[parent],)
    parent += (names[-1],)
    if m.group(1) == "[[":
        counts[parent] = counts.get(parent, -1) + 1
        return parent + (counts[parent],)
    return parent


def _assigns(text: str, name: str) -> bool:
    return re.match(rf"\s*[\"']?{re.escape(name)}[\"']?\s*=", text) is not None
