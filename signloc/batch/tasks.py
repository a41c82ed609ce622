"""The unit functions of the batch commands, as they run on a worker.

Each takes one unit's argument and a `Shared` input (config and graph, sent to every worker
once); what is expensive to build from the shared input (the sign pipeline with its OCR
engine) is built once per worker process (`signloc.batch.cache`) and reused.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signloc.batch.cache import cached
from signloc.batch.runner import Shared


@dataclass(frozen=True)
class SignInputs:
    """What every image task of a batch shares: the config and the graph (or none)."""

    config: Any
    graph: Any = None


def share_signs(batch: Any, pipe: Any) -> Any:
    """Send `pipe`'s config and graph to the workers once; in-process, `pipe` itself (already
    prepared by the command) serves the tasks."""
    shared = batch.share(SignInputs(pipe.config, pipe.graph))
    if isinstance(shared, Shared):
        cached("sign-pipeline", shared.key, lambda: pipe)
    return shared


def sign_pipeline(shared: Shared) -> Any:
    """The prepared sign pipeline for `shared` (a `SignInputs`), one per worker process."""
    from signloc.signs.pipeline import SignPipeline

    inputs: SignInputs = shared.value
    return cached("sign-pipeline", shared.key,
                  lambda: SignPipeline(inputs.config, inputs.graph).prepare())


def parse_image(path: str, shared: Shared) -> dict[str, Any]:
    """One image's `parse-sign` JSON object."""
    return sign_pipeline(shared).process(path).to_json()


def read_cues(path: str, shared: Shared) -> tuple[list[Any], str | None, str | None]:
    """One image's (cues, skipped, error), what `eval-signs` scores."""
    r = sign_pipeline(shared).process(path)
    return r.cues, r.skipped, r.error


@dataclass(frozen=True)
class LocalizeInputs:
    """What every sequence task of a batch shares."""

    graph: Any
    config: Any
    particles: int | None = None
    seed: int = 0


def localize_sequence(path: str, shared: Shared) -> list[dict[str, Any]]:
    """The result records of one sequence file: the same as ``signloc localize --sequence``
    with the batch's seed (the seed is the unit's, not the worker's)."""
    from signloc.localization.run import Localizer
    from signloc.sequence import read_sequence

    inp: LocalizeInputs = shared.value
    events = read_sequence(path, inp.graph)
    pipe = (sign_pipeline(Shared(SignInputs(inp.config, inp.graph), shared.key))
            if any(ev.type == "image" for ev in events) else None)  # the worker's, built once
    loc = Localizer(inp.graph, inp.config, particles=inp.particles, seed=inp.seed, pipeline=pipe)
    loc.prepare(events, path)
    return list(loc.run(events, Path(path)))


def floor_map(batch: Any) -> Callable[[Callable[[Any], Any], Iterable[Any]], Iterator[Any]]:
    """The ``map_fn`` for `build_venue` on `batch` (one unit per floor) that drops each
    floor's map source object (the plan's extraction: masks, polygons; ~145 MB pickled for a
    large real plan) where the floor was built: neither the stitching nor ``--plot`` reads it
    (the plots draw the floor graph on its image file), so it is never sent back."""
    def run(fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        lean = functools.partial(_without_source, fn)
        return map(lean, jobs) if batch.in_process else batch.map(lean, jobs)

    return run


def _without_source(fn: Callable[[Any], Any], job: Any) -> Any:
    out = fn(job)
    out.result.source_obj = None
    return out
