"""Localize a folder of sequences, one unit per sequence (``localize --sequences``,
``eval --localize``): each result file is the one ``localize --sequence`` writes with the
same seed. Resumable: a result file is written atomically once its sequence is done, so a
rerun with the same output folder skips the sequences that have one; the folder's run record
(`RUN_RECORD`) makes a rerun with another config, graph, seed or particle count refuse
rather than mix results."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError


@dataclass
class SequenceBatch:
    """What a folder run did: sequences localized now, skipped (done before), failed."""

    files: list[Path]
    localized: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)


def list_sequences(folder: str | os.PathLike[str]) -> list[Path]:
    """The ``*.jsonl`` files of a sequences folder, sorted by name."""
    d = Path(folder)
    if d.is_file():
        raise SignlocError("is a file; a folder of .jsonl sequences was expected (one sequence: "
                           "localize --sequence)", path=d)
    if not d.is_dir():
        raise SignlocError("sequences folder not found", path=d)
    files = sorted(d.glob("*.jsonl"))
    if not files:
        raise SignlocError("no .jsonl sequence files", path=d)
    return files


def localize_folder(batch: Any, graph: Any, config: Any, sequences: str | Path,
                    out: str | Path, particles: int | None = None, seed: int = 0,
                    restart: bool = False) -> SequenceBatch:
    """Localize every ``*.jsonl`` of `sequences` into ``out/NAME.jsonl`` on `batch`; with
    `restart`, the results of those sequences are removed first, so that nothing is resumed."""
    from signloc.atomic import check_not_input, ensure_dir
    from signloc.batch.runner import Unit, run_units
    from signloc.batch.tasks import LocalizeInputs, localize_sequence
    from signloc.sequence import ResultWriter

    res = SequenceBatch(list_sequences(sequences))
    check_not_input(out, "results folder", {"the sequences folder": sequences})
    outdir = ensure_dir(out, what="results folder")
    if restart:  # with no result left, `_check_run` drops the run record too
        for f in res.files:
            (outdir / f.name).unlink(missing_ok=True)
    stale = _check_run(outdir, graph, config, sequences, particles, seed, res.files)
    done = {f.name for f in res.files if (outdir / f.name).is_file()} - stale
    todo = [f for f in res.files if f.name not in done]
    res.skipped = [f.name for f in res.files if f.name in done]
    shared = batch.share(LocalizeInputs(graph, config, particles, seed))
    units = [Unit(f.name, str(f)) for f in todo]
    for o in run_units(units, localize_sequence, batch=batch, shared=shared, desc="localize",
                       total=len(res.files), done=len(res.skipped)):
        if not o.ok:
            res.failed.append((o.key, o.error or "failed"))
            continue
        with ResultWriter(outdir / o.key) as w:
            for rec in o.value:
                w.write(rec)
        res.localized.append(o.key)
    return res


#: The run record of a results folder (`signloc.batch.provenance`).
RUN_RECORD = ".signloc-run.json"


def _check_run(outdir: Path, graph: Any, config: Any, sequences: str | Path,
               particles: int | None, seed: int, files: list[Path]) -> set[str]:
    """Refuse a results folder made with another config, graph, particles, seed or sequences
    folder; the sequences whose file changed since are redone. A folder without a record
    (results written one by one with ``localize --sequence``) is taken as it is."""
    from signloc.batch.provenance import check_and_record, made_by, stamp

    record_of = made_by("localize", config, graph, particles=particles, seed=seed,
                        sequences=str(Path(sequences).resolve()))
    record = outdir / RUN_RECORD
    if not any((outdir / f.name).is_file() for f in files):
        record.unlink(missing_ok=True)  # no result to mix with: a fresh start
    return check_and_record(record, record_of, {f.name: stamp(f) for f in files},
                            what=outdir, refuse_unrecorded=False,
                            hint="rerun with --restart to start over, or use another results folder")
