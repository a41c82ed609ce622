"""Run independent units of work in-process or on a Dask cluster (docs/batch.md).

`Batch` is where the work runs: in this process (one worker, no scheduler: exactly the
serial loop), a `LocalCluster` of worker processes it starts, or a running cluster it
connects to. `run_units` submits one task per unit and yields the outcomes **in input
order** as they arrive (out-of-order ones are held back), so a caller can write them
straight to disk. A unit that raises is an outcome with an error, never an exception; a
worker that dies mid-task has the task rescheduled on another one by the scheduler.
"""

from __future__ import annotations

import itertools
import logging
import os
import sys
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from signloc.errors import SignlocError

log = logging.getLogger(__name__)

#: Environment variable naming a running Dask scheduler (like ``--scheduler``).
SCHEDULER_ENV = "SIGNLOC_SCHEDULER"

_LOCAL_KEYS = itertools.count()
#: Dask settings of the local cluster's workers where the user has not set them (their
#: defaults poll every 10-100 ms: the statistical profiler and the monitors cost a worker
#: ~0.2 s of CPU per 0.9 s task on a loaded 2-core machine; benchmarks/bench_batch.py).
#: ``DASK_*`` variables or Dask config files set them back. Dask's nanny also starts workers
#: with ``MALLOC_TRIM_THRESHOLD_=65536``, which pins glibc's mmap threshold at 128 KiB: every
#: image-sized array is then mapped and unmapped afresh, +15-25 % CPU per OCR frame; the
#: workers get glibc's own (adaptive) setting instead.
QUIET_WORKERS: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "500ms",
}
#: Tasks in flight on a cluster: this many per worker thread (at least WINDOW_MIN).
WINDOW_PER_THREAD = 8
WINDOW_MIN = 64


@dataclass(frozen=True)
class Unit:
    """One independent piece of work: `key` names it (in reports, in the output, for resume)
    and `arg` is what the unit function gets (picklable)."""

    key: str
    arg: Any


@dataclass
class Outcome:
    """A finished unit: its value, or `error` (one line: why it failed)."""

    key: str
    value: Any = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class Shared:
    """A heavy input sent to every worker once (`Batch.share`). Unit functions get the
    value; `key` identifies it, for per-worker caches of objects built from it."""

    value: Any
    key: str


#: most local worker processes per core (`--workers 100000` started that many processes)
OVERSUBSCRIBE = 4


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Batch:
    """Where units run. ``Batch(workers=1)`` with no scheduler: in this process.
    ``workers=N`` (N > 1; 0 or None = the cores): a local cluster of N single-threaded
    worker processes. ``scheduler=ADDRESS`` (or ``$SIGNLOC_SCHEDULER``): a running cluster.
    Use as a context manager; the local cluster is shut down on exit. Workers compute on one
    thread each (`signloc.batch.worker.OneThread`) and a local cluster's workers poll less
    (`QUIET_WORKERS`); ``quiet_workers=False`` keeps Dask's own settings."""

    def __init__(self, workers: int | None = 1, scheduler: str | None = None, *,
                 progress: bool = False, retries: int = 1, quiet: bool = False,
                 quiet_workers: bool = True) -> None:
        self.scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
        if workers is not None and workers < 0:
            raise SignlocError(f"workers must be at least 0 (0 or None: one per core), got {workers}")
        most = OVERSUBSCRIBE * default_workers()
        if self.scheduler is None and workers is not None and workers > most:
            raise SignlocError(f"--workers must be at most {most} ({OVERSUBSCRIBE} per core "
                               f"here: each is a process with its own OCR engine), got {workers}")
        self.workers = workers or default_workers()
        self.progress = progress
        self.retries = retries
        self.quiet = quiet
        self.quiet_workers = quiet_workers  # False: Dask's own worker settings (benchmarks)
        self.client: Any = None
        self._cluster: Any = None

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 1

    def __enter__(self) -> Batch:
        if self.in_process:
            return self
        self.client = self._connect() if self.scheduler else self._start_local()
        if self.quiet_workers:
            from signloc.batch.worker import OneThread

            try:
                self.client.register_plugin(OneThread(), name="signloc-one-thread")
            except Exception as exc:  # workers without signloc: nothing of the batch can run
                self.__exit__()
                raise SignlocError(f"the Dask workers cannot set up signloc ({type(exc).__name__}: "
                                   f"{exc}); is the same signloc installed on them? "
                                   "(docs/batch.md)") from None
        return self

    def _connect(self) -> Any:
        from distributed import Client

        try:
            client = Client(self.scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise SignlocError(f"cannot reach the Dask scheduler at {self.scheduler}: "
                               f"{exc}") from None
        self._say(f"dask: connected to {self.scheduler} "
                  f"({len(client.scheduler_info()['workers'])} workers)")
        return client

    def _start_local(self) -> Any:
        import dask
        from distributed import Client, LocalCluster

        settings = _unset(QUIET_WORKERS) if self.quiet_workers else {}
        if _TRIM in settings:
            _drop_inherited_trim()
        with dask.config.set(settings):  # the workers' config is taken from here now
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                         processes=True, dashboard_address="127.0.0.1:0",
                                         host="127.0.0.1")
        client = Client(self._cluster)
        self._say(f"dask: local cluster of {self.workers} worker processes; dashboard "
                  f"{client.dashboard_link}")
        return client

    def __exit__(self, *exc: Any) -> None:
        for thing in (self.client, self._cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # a cluster that is going away anyway
                    log.debug("closing %s failed", thing, exc_info=True)
        self.client = self._cluster = None

    def _say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def share(self, value: Any) -> Shared | Any:
        """Send `value` to every worker once; pass the handle to `run_units` as `shared`."""
        if self.client is None:
            return Shared(value, f"local-{next(_LOCAL_KEYS)}")
        return self.client.scatter(value, broadcast=True, hash=True)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """``map(fn, items)`` on the cluster, results in order (exceptions raised). For
        library hooks that take an executor-style ``map_fn`` (build_venue)."""
        items = list(items)
        units = [Unit(str(i), x) for i, x in enumerate(items)]
        for out in run_units(units, _apply, batch=self, shared=fn, desc="map", progress=False):
            if out.error is not None:
                raise SignlocError(f"item {out.key} failed: {out.error}")
            yield out.value


_TRIM = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"


def _drop_inherited_trim() -> None:
    """Forget a ``MALLOC_TRIM_THRESHOLD_`` that an earlier Dask nanny in this process wrote
    into its environment (nannies set their workers' variables there before spawning), so
    that new workers do not inherit it; a value other than Dask's own is the user's: kept."""
    import dask

    shipped = dask.config.get(_TRIM.rsplit(".", 1)[0], {},
                              config=dask.config.merge(*dask.config.defaults))
    if os.environ.get("MALLOC_TRIM_THRESHOLD_") == str(shipped.get("MALLOC_TRIM_THRESHOLD_")):
        del os.environ["MALLOC_TRIM_THRESHOLD_"]


def _unset(settings: dict[str, Any]) -> dict[str, Any]:
    """The `settings` whose keys still have Dask's shipped default (not set by the user)."""
    import dask

    shipped = dask.config.merge(*dask.config.defaults)
    out = {}
    for key, value in settings.items():
        cur, ref = dask.config.get(key, None), dask.config.get(key, None, config=shipped)
        if cur == ref:
            out[key] = value
    return out


def _apply(arg: Any, fn: Shared) -> Any:
    return fn.value(arg)


def _run_one(fn: Callable[..., Any], arg: Any, shared: Any, key: str | None) -> tuple[bool, Any]:
    """A unit on a worker: (True, value) or (False, reason). Exceptions are returned, not
    raised, so that a deterministic failure is not retried."""
    try:
        if key is None:
            return True, fn(arg)
        return True, fn(arg, Shared(shared, key))
    except SignlocError as exc:
        return False, exc.format()
    except Exception as exc:  # one unit's bug must not end the batch
        log.debug("unit failed", exc_info=True)
        return False, f"{type(exc).__name__}: {exc}"


def _outcome(key: str, ok: bool, value: Any) -> Outcome:
    return Outcome(key, value=value) if ok else Outcome(key, error=str(value))


def run_units(units: Sequence[Unit], fn: Callable[..., Any], *, batch: Batch,
              shared: Any = None, desc: str = "units", total: int | None = None,
              done: int = 0, progress: bool | None = None) -> Iterator[Outcome]:
    """Run ``fn(unit.arg[, shared])`` for every unit and yield the outcomes in input order.

    `shared`: a `Batch.share` handle (the function gets a `Shared` with the value) or None.
    `total`/`done`: for the progress bar when some units were done before (resume);
    `progress`: show it (default: the batch's setting).
    """
    from tqdm import tqdm

    bar = tqdm(total=total if total is not None else len(units), initial=done, desc=desc,
               unit="unit", file=sys.stderr, leave=False,
               disable=not (batch.progress if progress is None else progress))
    with bar:
        stream = _local(units, fn, shared) if batch.client is None else _remote(
            units, fn, shared, batch, desc)
        for out in stream:
            bar.update()
            if out.error:
                bar.write(f"signloc: {desc}: {out.key} failed: {out.error}", file=sys.stderr)
            yield out


def _local(units: Sequence[Unit], fn: Callable[..., Any], shared: Any) -> Iterator[Outcome]:
    value, key = (shared.value, shared.key) if isinstance(shared, Shared) else (shared, None)
    if shared is not None and not isinstance(shared, Shared):
        key = "local"
    for u in units:
        yield _outcome(u.key, *_run_one(fn, u.arg, value, key))


def _remote(units: Sequence[Unit], fn: Callable[..., Any], shared: Any,
            batch: Batch, desc: str) -> Iterator[Outcome]:
    """Units on the cluster: a window of tasks in flight (the scheduler never holds a
    100k-frame batch at once), outcomes yielded in input order as they complete."""
    from distributed import Future, as_completed

    client = batch.client
    if shared is not None and not isinstance(shared, Future):
        shared = batch.share(shared)
    key = shared.key if shared is not None else None
    run = uuid.uuid4().hex[:12]
    threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
    window = max(WINDOW_MIN, WINDOW_PER_THREAD * threads)
    live: dict[str, tuple[int, Future]] = {}
    pending = iter(enumerate(units))
    done = as_completed()

    def refill() -> None:
        """Top the window up in one message to the scheduler (`Client.map`), once half of
        it has completed."""
        if len(live) > window // 2:
            return
        chunk = list(itertools.islice(pending, window - len(live)))
        if not chunk:
            return
        futs = client.map(_run_one, [fn] * len(chunk), [u.arg for _, u in chunk],
                          [shared] * len(chunk), [key] * len(chunk),
                          key=[f"{desc}-{run}-{i}" for i, _ in chunk],
                          retries=batch.retries, pure=False)
        for (i, _), f in zip(chunk, futs, strict=True):
            live[f.key] = (i, f)
        done.update(futs)

    refill()
    held: dict[int, Outcome] = {}
    nxt = 0
    try:
        for fut in done:
            i, _ = live.pop(fut.key)
            try:
                held[i] = _outcome(units[i].key, *fut.result())
            except Exception as exc:  # KilledWorker after repeated worker deaths, a lost scheduler
                held[i] = Outcome(units[i].key, error=f"{type(exc).__name__}: {exc}")
            fut.release()
            refill()
            while nxt in held:
                yield held.pop(nxt)
                nxt += 1
    finally:
        for _, f in live.values():
            f.cancel()
