"""Localize a folder of sequences, one unit per sequence (``localize --sequences``,
``eval --localize``): each result file is the one ``localize --sequence`` writes with the
same seed. Resumable: a result file is written atomically once its sequence is done, so a
rerun with the same output folder skips the sequences that have one."""

from __future__ import annotations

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


def list_sequences(folder: str | Path) -> list[Path]:
    d = Path(folder)
    if not d.is_dir():
        raise SignlocError("sequences folder not found", path=d)
    files = sorted(d.glob("*.jsonl"))
    if not files:
        raise SignlocError("no .jsonl sequence files", path=d)
    return files


def localize_folder(batch: Any, graph: Any, config: Any, sequences: str | Path,
                    out: str | Path, particles: int | None = None, seed: int = 0) -> SequenceBatch:
    """Localize every ``*.jsonl`` of `sequences` into ``out/NAME.jsonl`` on `batch`."""
    from signloc.atomic import ensure_dir
    from signloc.batch.runner import Unit, run_units
    from signloc.batch.tasks import LocalizeInputs, localize_sequence
    from signloc.sequence import ResultWriter

    res = SequenceBatch(list_sequences(sequences))
    outdir = ensure_dir(out, what="results folder")
    done = {f.name for f in res.files if (outdir / f.name).is_file()}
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
