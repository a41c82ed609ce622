"""Images → a resumable JSON Lines file of `parse-sign` objects, one unit per image
(``parse-signs --out``, ``eval-signs --out``; docs/batch.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signloc.batch.runner import Unit
from signloc.errors import SignlocError


@dataclass
class ImageBatch:
    """What a run did: the records of every unit (input order), how many were read now, and
    the failed ones (name, reason)."""

    records: list[dict[str, Any]]
    parsed: int
    failed: list[tuple[str, str]] = field(default_factory=list)


def made_by(command: str, pipe: Any, folder: str | Path) -> dict[str, Any]:
    """What the records of a sign run depend on (`signloc.batch.provenance`)."""
    from signloc.batch import provenance

    return provenance.made_by(command, pipe.config, pipe.graph,
                              parser=pipe.config.plugin("sign_parser")[0],
                              images=str(Path(folder).resolve()))


def parse_to_jsonl(batch: Any, pipe: Any, units: list[Unit], out: str | Path, *,
                   made_by: dict[str, Any], restart: bool = False,
                   desc: str = "parse-signs") -> ImageBatch:
    """Parse the units' images on `batch` into `out`, resuming what a run with the same
    `made_by` left there (units whose image changed since are redone)."""
    from signloc.batch.output import JsonlOutput
    from signloc.batch.provenance import begin, stamp
    from signloc.batch.runner import run_units
    from signloc.batch.tasks import parse_image, share_signs

    if Path(out).exists() and not Path(out).is_file():  # /dev/stdout: nothing to resume from
        raise SignlocError("cannot write output: it must be a plain file (a run is resumed "
                           "from it, and a run record is kept beside it)", path=Path(out))
    stale = begin(out, made_by, {u.key: stamp(u.arg) for u in units}, restart=restart)
    jl = JsonlOutput(out, key_field="image")
    done = jl.done() - stale
    todo = [u for u in units if u.key not in done]
    res = ImageBatch([], parsed=len(todo))
    shared = share_signs(batch, pipe)
    try:
        for o in run_units(todo, parse_image, batch=batch, shared=shared, desc=desc,
                           total=len(units), done=len(units) - len(todo)):
            rec = {**o.value, "image": o.key} if o.ok else {
                "image": o.key, "signs": [], "skipped": o.error, "error": o.error}
            jl.append(rec)
    finally:
        jl.close()
    keys = [u.key for u in units]
    jl.finish(keys)
    res.records = [jl.records[k] for k in keys]
    res.failed = [(r["image"], r["error"]) for r in res.records if r.get("error")]
    return res


def cues_of(record: dict[str, Any]) -> tuple[list[Any], str | None, str | None]:
    """(cues, skipped, error) of a `parse-sign` object, as `eval-signs` scores them."""
    from signloc.types import Cue

    cues = [Cue(c["label"], dict(c["directions"]), c.get("raw"), c.get("place"))
            for s in record.get("signs", []) for c in s.get("cues", [])]
    return cues, record.get("skipped"), record.get("error")
