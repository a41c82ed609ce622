"""Sequence files (the localizer's input, DESIGN.md §5) and result files (§6), JSON Lines.

`read_sequence` validates every line and raises `SignlocError(path=, line=)` on bad
input: a line that is not JSON, an unknown event type, unknown direction names,
probabilities that are negative or all zero, a ``gt`` node that is not in the graph.
Events come back as `Event` objects holding a canonical dict (``data``) that the motion
plugins receive as their ``event`` argument.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signloc.directions import ALL, LOCATIONAL, distribution_vector, normalize_name
from signloc.errors import SignlocError
from signloc.types import Cue

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

EVENT_TYPES: tuple[str, ...] = ("sign", "action", "odometry", "image")
#: Largest odometry translation (m, per component) and rotation (rad) one increment may
#: carry: more is not a robot's motion but a corrupt log (an increment per corridor is
#: tens of metres, a street block a few hundred).
MAX_ODOMETRY_STEP = 1000.0
MAX_ODOMETRY_TURN = 100.0
#: Direction names an `action` move may use (planar ones, UP and DOWN).
MOVE_NAMES: tuple[str, ...] = tuple(n for n in ALL if n != LOCATIONAL)


@dataclass(frozen=True)
class GroundTruth:
    """Ground-truth pose at an event: a graph node id and optionally a heading (radians)."""

    node: Any
    heading: float | None = None


@dataclass
class Event:
    """One validated line of a sequence file.

    ``index`` is the 0-based line number (the ``event`` field of results), ``line`` the
    1-based one (for messages). ``data`` is the canonical event dict: direction names
    normalized, numbers as floats. ``cues`` is filled for sign events.
    """

    index: int
    line: int
    type: str
    data: dict[str, Any]
    gt: GroundTruth | None = None
    t: float | None = None
    cues: list[Cue] = field(default_factory=list)


def _num(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _parse_cue(raw: Any, j: int) -> Cue:
    if not isinstance(raw, dict):
        raise ValueError(f"cue {j} must be an object with label and directions")
    label = raw.get("label")
    if not isinstance(label, str) or not label.strip():
        raise ValueError(f"cue {j}: label must be a non-empty string")
    dirs = raw.get("directions")
    if dirs is None and isinstance(raw.get("direction"), str):
        dirs = {raw["direction"]: 1.0}  # the annotation form of §6b
    if not isinstance(dirs, dict) or not dirs:
        raise ValueError(f"cue {j} ({label!r}): directions must be a non-empty object")
    try:
        vec = distribution_vector(dirs)
    except ValueError as exc:
        raise ValueError(f"cue {j} ({label!r}): {exc}") from None
    canon = {ALL[i]: float(p) for i, p in enumerate(vec) if p > 0}
    place = raw.get("place")
    return Cue(label=label, directions=canon, raw=raw.get("raw"), place=place)


def _resolve_node(node: Any, graph: NavGraph) -> Any:
    if node in graph:
        return node
    alt = str(node)
    if alt in graph:
        return alt
    if isinstance(node, str) and node.lstrip("-").isdigit() and int(node) in graph:
        return int(node)
    raise ValueError(f"gt node {node!r} is not in the graph")


def parse_event(obj: Any, graph: NavGraph | None = None) -> tuple[str, dict[str, Any],
                                                                    GroundTruth | None,
                                                                    float | None, list[Cue]]:
    """Validate one decoded line; returns (type, canonical data, gt, t, cues).

    Raises ValueError with the problem (the reader adds file and line).
    """
    if not isinstance(obj, dict):
        raise ValueError("an event must be a JSON object")
    etype = obj.get("type")
    if etype not in EVENT_TYPES:
        raise ValueError(f"unknown event type {etype!r} (expected one of {', '.join(EVENT_TYPES)})")
    data: dict[str, Any] = {"type": etype}
    cues: list[Cue] = []
    t = None
    if "t" in obj and obj["t"] is not None:
        t = _num(obj["t"], "t")
        data["t"] = t
    if etype == "sign":
        raw = obj.get("cues")
        if not isinstance(raw, list):
            raise ValueError("a sign event needs a list of cues")
        cues = [_parse_cue(c, j) for j, c in enumerate(raw)]
        data["cues"] = [{"label": c.label, "directions": c.directions} for c in cues]
    elif etype == "action":
        moves = obj.get("moves", [])
        if not isinstance(moves, list):
            raise ValueError("moves must be a list of direction names")
        canon = []
        for m in moves:
            name = normalize_name(m) if isinstance(m, str) else None
            if name is None or name not in MOVE_NAMES:
                raise ValueError(f"unknown move {m!r} (expected one of {', '.join(MOVE_NAMES)})")
            canon.append(name)
        data["moves"] = canon
        data["turn"] = _num(obj.get("turn", 0.0), "turn")
    elif etype == "odometry":
        delta = obj.get("delta")
        if not isinstance(delta, list) or len(delta) != 4:
            raise ValueError("odometry delta must be [forward, sideways, up, rotation]")
        data["delta"] = [_num(v, "odometry delta") for v in delta]
        if max(abs(v) for v in data["delta"][:3]) > MAX_ODOMETRY_STEP:
            raise ValueError(f"odometry delta {delta!r}: a translation over "
                             f"{MAX_ODOMETRY_STEP:g} m in one increment is not plausible")
        if abs(data["delta"][3]) > MAX_ODOMETRY_TURN:
            raise ValueError(f"odometry delta {delta!r}: a rotation over "
                             f"{MAX_ODOMETRY_TURN:g} rad in one increment is not plausible")
    else:  # image
        path = obj.get("path")
        if not isinstance(path, str) or not path:
            raise ValueError("an image event needs a path")
        data["path"] = path
    gt = None
    if obj.get("gt") is not None:
        g = obj["gt"]
        if not isinstance(g, dict) or "node" not in g:
            raise ValueError("gt must be an object with a node")
        node = g["node"]
        if graph is not None:
            node = _resolve_node(node, graph)
        heading = g.get("heading")
        gt = GroundTruth(node, None if heading is None else _num(heading, "gt heading"))
        data["gt"] = {"node": node, "heading": gt.heading}
    return etype, data, gt, t, cues


def iter_json_lines(path: str | os.PathLike[str], what: str) -> Iterator[tuple[int, Any]]:
    """(0-based line index, decoded object) of every non-blank line of a JSON Lines file;
    a missing file, unreadable text or a line that is not JSON names the file (and line)."""
    p = Path(path)
    try:
        fh = p.open(encoding="utf-8")
    except FileNotFoundError:
        raise SignlocError(f"{what} file not found", path=p) from None
    except OSError as exc:
        raise SignlocError(f"cannot read {what}: {exc.strerror}", path=p) from None
    with fh:
        try:
            for i, text in enumerate(fh):
                if not text.strip():
                    continue
                try:
                    yield i, json.loads(text)
                except json.JSONDecodeError as exc:
                    raise SignlocError(f"not JSON: {exc.msg}", path=p, line=i + 1) from None
        except UnicodeDecodeError:
            raise SignlocError("not UTF-8 text", path=p) from None


def iter_sequence(path: str | os.PathLike[str], graph: NavGraph | None = None) -> Iterator[Event]:
    """Events of a sequence file, validated one line at a time (blank lines skipped)."""
    for i, obj in iter_json_lines(path, "sequence"):
        try:
            etype, data, gt, t, cues = parse_event(obj, graph)
        except ValueError as exc:
            raise SignlocError(str(exc), path=Path(path), line=i + 1) from None
        yield Event(index=i, line=i + 1, type=etype, data=data, gt=gt, t=t, cues=cues)


def read_sequence(path: str | os.PathLike[str], graph: NavGraph | None = None) -> list[Event]:
    """All events of a sequence file (see `iter_sequence`)."""
    return list(iter_sequence(path, graph))


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_jsonl(path: str | os.PathLike[str], records: Iterable[dict[str, Any]]) -> None:
    """Write dicts as JSON Lines (numpy scalars converted)."""
    from signloc.atomic import atomic_open

    with atomic_open(path, what="JSON Lines file") as fh:
        for rec in records:
            fh.write(json.dumps(_jsonable(rec), separators=(", ", ": ")) + "\n")


def write_sequence(path: str | os.PathLike[str], events: Iterable[dict[str, Any]]) -> None:
    """Write a sequence file: one event dict per line (the format of DESIGN.md §5)."""
    write_jsonl(path, events)


class ResultWriter:
    """Writes the result file of DESIGN.md §6 line by line, atomically: the lines go to a
    temporary file beside `path` that replaces `path` when the writer closes without an
    error (an existing file survives a failed run). A path that cannot be written is a
    `SignlocError` at construction, before any work."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from signloc.atomic import atomic_open

        self.path = Path(path)
        self._ctx = atomic_open(self.path, what="results")
        self._fh = self._ctx.__enter__()

    def write(self, record: dict[str, Any]) -> None:
        self._fh.write(json.dumps(_jsonable(record)) + "\n")
        self._fh.flush()

    def close(self, failed: bool = False) -> None:
        """Commit the file; with `failed`, discard it and keep the old one."""
        if self._ctx is None:
            return
        ctx, self._ctx = self._ctx, None
        self._fh.close()
        err = RuntimeError("discarded") if failed else None
        try:
            ctx.__exit__(type(err) if err else None, err, None)
        except RuntimeError:
            if not failed:
                raise

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, et: Any, exc: BaseException | None, tb: Any) -> None:
        self.close(failed=et is not None)


def read_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Records of a result file; each must carry an integer ``event`` and a ``node``, and
    its ``heading``, when given, must be a number (or null)."""
    out = []
    for i, rec in iter_json_lines(path, "result"):
        if not isinstance(rec, dict) or not isinstance(rec.get("event"), int) or "node" not in rec:
            raise SignlocError("a result needs an integer event and a node", path=Path(path),
                               line=i + 1)
        h = rec.get("heading")
        if h is not None and (isinstance(h, bool) or not isinstance(h, int | float)):
            raise SignlocError(f"result heading must be a number, got {h!r}", path=Path(path),
                               line=i + 1)
        out.append(rec)
    return out
