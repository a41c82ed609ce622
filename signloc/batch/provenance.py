"""What produced a resumable output, so that a rerun never mixes results of two setups.

Beside ``OUT.jsonl`` a run keeps ``OUT.jsonl.run.json``: the digests of what the records
depend on (command, signloc version, config, sign parser, graph, input folder) and a stamp
(size, modification time) of every input file. A rerun with the same ``--out``

- refuses (exit 2, one line naming what changed) when any digest differs, unless told to
  start over (``--restart``, which discards the output);
- redoes the units whose input file changed since it was recorded;
- skips the rest.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError

RUN_SUFFIX = ".run.json"
RESTART = "rerun with --restart to start over, or use another --out"


def digest(value: Any) -> str:
    """A short stable digest of plain data (dict keys sorted; other objects by ``str``)."""
    text = json.dumps(value, sort_keys=True, default=str, ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def config_digest(config: Any) -> str:
    """The digest of a `Config`'s plugin slots and settings (not of where it was read from)."""
    return digest({"slots": config.slots, "sections": config.sections})


def graph_digest(graph: Any) -> str | None:
    """The digest of a `NavGraph`'s nodes with their attributes and of its edges (None: no graph)."""
    if graph is None:
        return None
    h = hashlib.sha256()
    for n, d in sorted(graph.g.nodes(data=True), key=lambda nd: str(nd[0])):
        h.update(json.dumps([str(n), d], sort_keys=True, default=str).encode("utf-8"))
    h.update(str(sorted((str(u), str(v)) for u, v in graph.g.edges())).encode("utf-8"))
    return h.hexdigest()[:16]


def made_by(command: str, config: Any, graph: Any, **inputs: Any) -> dict[str, Any]:
    """The run record's ``made_by``: the command, signloc version, config and graph digests,
    and the run's own inputs (`inputs`, e.g. the input folder resolved, seed, sign parser)."""
    import signloc

    return {"command": command, "signloc": signloc.__version__, "config": config_digest(config),
            "graph": graph_digest(graph), **inputs}


def stamp(path: str | os.PathLike[str]) -> list[int] | None:
    """(size, mtime in ns) of an input file; None when it cannot be read."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def run_file(out: str | os.PathLike[str]) -> Path:
    p = Path(out)
    return p.with_name(p.name + RUN_SUFFIX)


def begin(out: str | os.PathLike[str], made_by: Mapping[str, Any],
          inputs: Mapping[str, list[int] | None], restart: bool = False) -> set[str]:
    """Check that the JSON Lines file `out` (if it holds records) was made by `made_by`,
    record this run beside it, and return the keys whose input stamp differs from the
    recorded one (to redo).

    Raises SignlocError when `out` was made by something else, or has no record of what made
    it; with `restart` the output and its record are removed first (a fresh start).
    """
    out, record = Path(out), run_file(out)
    if restart:
        for p in (out, record):
            p.unlink(missing_ok=True)
    has_records = out.is_file() and out.stat().st_size > 0
    return check_and_record(record, made_by, inputs, what=out, refuse_unrecorded=has_records)


def check_and_record(record: Path, made_by: Mapping[str, Any],
                     inputs: Mapping[str, list[int] | None], *, what: Path,
                     refuse_unrecorded: bool = True, hint: str = RESTART) -> set[str]:
    """`begin` for any output `what` whose run record is `record`; `hint` says how to go
    on when it was made by something else. Without a record: refused, unless not
    `refuse_unrecorded` (nothing there to mix with, or results made by hand)."""
    from signloc.atomic import write_text

    old = _read(record)
    if old is None and refuse_unrecorded:
        raise SignlocError(f"has no record of what produced it ({record.name}); {hint}",
                           path=what)
    if old is not None:
        changed = [k for k in sorted(set(made_by) | set(old["made_by"]))
                   if made_by.get(k) != old["made_by"].get(k)]
        if changed:
            raise SignlocError(f"was made by a run with a different {' and '.join(changed)}; "
                               f"{hint}", path=what)
    before = old["inputs"] if old is not None else {}
    stale = {k for k, v in before.items() if inputs.get(k, v) != v}
    write_text(record, json.dumps({"made_by": dict(made_by), "inputs": {**before, **inputs}},
                                  indent=1, sort_keys=True) + "\n", what="run record")
    return stale


def _read(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise SignlocError(f"unreadable run record ({exc}); rerun with --restart to start over",
                           path=path) from None
    if not isinstance(data, dict) or not isinstance(data.get("made_by"), dict) \
            or not isinstance(data.get("inputs"), dict):
        raise SignlocError("not a run record; rerun with --restart to start over", path=path)
    return data
