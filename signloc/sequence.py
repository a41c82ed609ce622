"""Sequence files (the localizer's input, docs/architecture.md §5) and result
files (§6), JSON Lines.

Every line is one of the typed events (`SignEvent`, `ActionEvent`, `OdometryEvent`,
`ImageEvent`: TypedDicts in a pydantic union told apart by ``type``). `read_sequence` validates every
line and raises `SignlocError(path=, line=)` on bad input: a line that is not JSON, an
unknown event type, unknown direction names, probabilities that are negative or all zero,
non-finite or implausible odometry, a ``gt`` node that is not in the graph. Events come
back as `Event` objects holding the validated dict (``data``, typed as ``typed``) that the
motion plugins receive as their ``event`` argument.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Annotated, Any, Literal, NotRequired

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    Strict,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
)
from typing_extensions import TypedDict

from signloc.directions import ALL, LOCATIONAL, distribution_vector, normalize_name
from signloc.errors import SignlocError
from signloc.types import Cue
from signloc.validation import first_error, where

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph

#: Largest odometry translation (m, per component) and rotation (rad) one increment may
#: carry: more is not a robot's motion but a corrupt log (an increment per corridor is
#: tens of metres, a street block a few hundred).
MAX_ODOMETRY_STEP = 1000.0
MAX_ODOMETRY_TURN = 100.0
#: Direction names an `action` move may use (planar ones, UP and DOWN).
MOVE_NAMES: tuple[str, ...] = tuple(n for n in ALL if n != LOCATIONAL)

#: A finite JSON number (an int is taken as a float; a bool or a string is refused).
Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]


@dataclass(frozen=True)
class GroundTruth:
    """Ground-truth pose at an event: a graph node id and optionally a heading (radians)."""

    node: Any
    heading: float | None = None


def _resolve_node(node: Any, graph: NavGraph) -> Any:
    """`node` as the graph spells it (``"224"`` for 224 and back); ValueError if absent."""
    if node in graph:
        return node
    alt = str(node)
    if alt in graph:
        return alt
    if isinstance(node, str) and node.lstrip("-").isdigit() and int(node) in graph:
        return int(node)
    raise ValueError(f"gt node {node!r} is not in the graph")


def _gt_node(node: Any, info: ValidationInfo) -> Any:
    graph = (info.context or {}).get("graph")
    return node if graph is None else _resolve_node(node, graph)


class GroundTruthItem(TypedDict):
    """``gt``: the node the robot stands at (checked against the graph when one is given)
    and its heading (rad, None when unknown)."""

    node: Annotated[StrictInt | StrictStr, AfterValidator(_gt_node)]
    heading: NotRequired[Finite | None]


def _with_heading(gt: GroundTruthItem) -> GroundTruthItem:
    gt.setdefault("heading", None)
    return gt


def _non_blank(label: str) -> str:
    if not label.strip():
        raise ValueError("must be a non-empty string")
    return label


def _canonical_directions(dirs: dict[str, Any]) -> dict[str, float]:
    if not dirs:
        raise ValueError("must be a non-empty object")
    vec = distribution_vector(dirs)
    return {ALL[i]: float(p) for i, p in enumerate(vec) if p > 0}


def _single_direction(raw: Any) -> Any:
    """``{"direction": NAME}`` (the annotation form) means probability 1 for NAME."""
    if isinstance(raw, dict) and raw.get("directions") is None and isinstance(raw.get("direction"), str):
        return {**raw, "directions": {raw["direction"]: 1.0}}
    return raw


class CueItem(TypedDict):
    """One cue of a sign event: a label and its direction probabilities (normalized to sum
    1, names canonical); ``raw`` (the text as read) and ``place`` (a node id) are optional."""

    label: Annotated[StrictStr, AfterValidator(_non_blank)]
    directions: Annotated[dict[str, Any], AfterValidator(_canonical_directions)]
    raw: NotRequired[Any]
    place: NotRequired[Any]


def _move(name: str) -> str:
    canon = normalize_name(name)
    if canon is None or canon not in MOVE_NAMES:
        raise ValueError(f"unknown move {name!r} (expected one of {', '.join(MOVE_NAMES)})")
    return canon


def _plausible(delta: list[float]) -> list[float]:
    if len(delta) != 4:
        raise ValueError(f"must be [forward, sideways, up, rotation], got {delta!r}")
    if max(abs(v) for v in delta[:3]) > MAX_ODOMETRY_STEP:
        raise ValueError(f"{delta!r}: a translation over {MAX_ODOMETRY_STEP:g} m in one "
                         "increment is not plausible")
    _check_turn(delta[3], delta, "increment")
    return delta


def _plausible_turn(turn: float) -> float:
    _check_turn(turn, turn, "action")
    return turn


def _check_turn(turn: float, shown: object, what: str) -> None:
    if abs(turn) > MAX_ODOMETRY_TURN:
        raise ValueError(f"{shown!r}: a rotation over {MAX_ODOMETRY_TURN:g} rad in one {what} "
                         "is not plausible")


Gt = Annotated[GroundTruthItem, AfterValidator(_with_heading)]


class SignEvent(TypedDict):
    """A sign seen by the robot: its cues (docs/architecture.md §5). Every event may carry
    ``t`` (s) and ``gt``; unknown fields are dropped."""

    type: Literal["sign"]
    cues: list[Annotated[CueItem, BeforeValidator(_single_direction)]]
    t: NotRequired[Finite]
    gt: NotRequired[Gt]


class ActionEvent(TypedDict):
    """Topological motion: direction names walked (STRAIGHT, LEFT, UP, ...) and a turn (rad)."""

    type: Literal["action"]
    moves: NotRequired[list[Annotated[StrictStr, AfterValidator(_move)]]]
    turn: NotRequired[Annotated[Finite, AfterValidator(_plausible_turn)]]
    t: NotRequired[Finite]
    gt: NotRequired[Gt]


class OdometryEvent(TypedDict):
    """A metric odometry increment [forward, sideways, up (m), rotation (rad)]."""

    type: Literal["odometry"]
    delta: Annotated[list[Finite], AfterValidator(_plausible)]
    t: NotRequired[Finite]
    gt: NotRequired[Gt]


class ImageEvent(TypedDict):
    """A camera frame to read signs from (a path relative to the sequence file)."""

    type: Literal["image"]
    path: Annotated[StrictStr, Field(min_length=1)]
    t: NotRequired[Finite]
    gt: NotRequired[Gt]


def _action_defaults(ev: Any) -> Any:
    if ev.get("type") == "action":
        ev.setdefault("moves", [])
        ev.setdefault("turn", 0.0)
    return ev


def _drop_null_t(obj: Any) -> Any:
    """``"t": null`` and ``"gt": null`` mean no time stamp and no ground truth."""
    if isinstance(obj, dict) and (obj.get("t", 0) is None or obj.get("gt", 0) is None):
        return {k: v for k, v in obj.items() if not (k in ("t", "gt") and v is None)}
    return obj


#: One line of a sequence file: an event of one of the types, told apart by ``type``; the
#: validated event is a plain dict (what motion models receive as ``event``).
TypedEvent = SignEvent | ActionEvent | OdometryEvent | ImageEvent
EVENT_TYPES: tuple[str, ...] = ("sign", "action", "odometry", "image")
_EVENTS: TypeAdapter[TypedEvent] = TypeAdapter(
    Annotated[TypedEvent, Field(discriminator="type"), BeforeValidator(_drop_null_t),
              AfterValidator(_action_defaults)])


@dataclass
class Event:
    """One validated line of a sequence file.

    ``index`` is the 0-based line number (the ``event`` field of results), ``line`` the
    1-based one (for messages). ``data`` is the canonical event dict (a `TypedEvent`:
    direction names normalized, numbers as floats). ``cues`` is filled for sign events.
    """

    index: int
    line: int
    type: str
    data: dict[str, Any]
    gt: GroundTruth | None = None
    t: float | None = None
    cues: list[Cue] = field(default_factory=list)

    @property
    def typed(self) -> TypedEvent:
        """``data`` with its type: `SignEvent`, `ActionEvent`, `OdometryEvent` or `ImageEvent`."""
        return self.data  # type: ignore[return-value]


def parse_typed(obj: Any, graph: NavGraph | None = None) -> TypedEvent:
    """Validate one decoded line into its event dict (``gt`` nodes resolved in `graph`).

    Raises ValueError with the problem (the reader adds file and line).
    """
    try:
        return _EVENTS.validator.validate_python(obj, context={"graph": graph})
    except ValidationError as exc:
        raise ValueError(_event_problem(exc)) from None


def _event_problem(exc: ValidationError) -> str:
    err = exc.errors(include_url=False)[0]
    kind, loc = err["type"], err["loc"]
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        tag = (err.get("ctx") or {}).get("tag")
        return f"unknown event type {tag!r} (expected one of {', '.join(EVENT_TYPES)})"
    if not loc:
        return "an event must be a JSON object"
    loc, text = first_error(exc)
    what = " ".join(p for p in (str(loc[0]), where(loc[1:])) if p)
    return f"{what}: {text}"


def event_parts(ev: TypedEvent) -> tuple[str, dict[str, Any], GroundTruth | None, float | None,
                                         list[Cue]]:
    """(type, canonical data, gt, t, cues) of a validated event (the fields of `Event`)."""
    g = ev.get("gt")
    gt = None if g is None else GroundTruth(g["node"], g["heading"])
    cues = [Cue(label=c["label"], directions=c["directions"], raw=c.get("raw"), place=c.get("place"))
            for c in ev["cues"]] if ev["type"] == "sign" else []
    return ev["type"], ev, gt, ev.get("t"), cues  # type: ignore[return-value]


def parse_event(obj: Any, graph: NavGraph | None = None) -> tuple[str, dict[str, Any],
                                                                    GroundTruth | None,
                                                                    float | None, list[Cue]]:
    """Validate one decoded line; returns (type, canonical data, gt, t, cues) (see
    `parse_typed`, `event_parts`). Raises ValueError with the problem."""
    return event_parts(parse_typed(obj, graph))


def iter_json_lines(path: str | os.PathLike[str], what: str) -> Iterator[tuple[int, Any]]:
    """(0-based line index, decoded object) of every non-blank line of a JSON Lines file;
    a missing file, unreadable text or a line that is not JSON names the file (and line)."""
    p = Path(path)
    try:
        fh = p.open(encoding="utf-8-sig")  # a BOM (Windows editors) is no content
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
            model = parse_typed(obj, graph)
        except ValueError as exc:
            raise SignlocError(str(exc), path=Path(path), line=i + 1) from None
        yield Event(i, i + 1, *event_parts(model))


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
    """Write a sequence file: one event dict per line (the format of docs/architecture.md §5)."""
    write_jsonl(path, events)


class ResultWriter:
    """Writes the result file of docs/architecture.md §6 line by line, atomically: the lines go to a
    temporary file beside `path` that replaces `path` when the writer closes without an
    error (an existing file survives a failed run). A path that cannot be written is a
    `SignlocError` at construction, before any work."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from signloc.atomic import atomic_open

        self.path = Path(path)
        self._ctx: AbstractContextManager[IO[Any]] | None = atomic_open(self.path, what="results")
        self._fh = self._ctx.__enter__()

    def write(self, record: dict[str, Any]) -> None:
        try:
            self._fh.write(json.dumps(_jsonable(record)) + "\n")
            self._fh.flush()
        except BrokenPipeError:  # `--out /dev/stdout | head`: the reader has all it wants
            raise
        except OSError as exc:  # a full disk, a device that refuses (/dev/full)
            raise SignlocError(f"cannot write results: {exc.strerror or exc}",
                               path=self.path) from None

    def close(self, failed: bool = False) -> None:
        """Commit the file; with `failed`, discard it and keep the old one."""
        if self._ctx is None:
            return
        ctx, self._ctx = self._ctx, None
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
