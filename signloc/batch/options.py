"""``--workers N`` / ``--scheduler ADDRESS`` / ``--no-progress`` of the batch commands."""

from __future__ import annotations

import argparse
import sys

from signloc.batch.runner import SCHEDULER_ENV, Batch
from signloc.errors import SignlocError

#: `--workers` given without N (not a string: argparse would pass that through `type`)
PER_CORE = object()


def add_batch_options(p: argparse.ArgumentParser, progress: bool = True) -> None:
    g = p.add_argument_group("batch (docs/batch.md)")
    g.add_argument("--workers", type=int, nargs="?", const=PER_CORE, default=None, metavar="N",
                   help="run on a local Dask cluster of N worker processes (N left out: one "
                   "per core); default: in this process")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help=f"run on the Dask cluster at ADDRESS (tcp://host:8786; default "
                   f"${SCHEDULER_ENV} if set)")
    if progress:
        g.add_argument("--no-progress", action="store_true",
                       help="no progress bar (it goes to stderr, and only when that is a terminal)")


def add_restart_option(p: argparse.ArgumentParser, out: str = "--out") -> None:
    p.add_argument("--restart", action="store_true",
                   help=f"discard what {out} holds and start over (a rerun otherwise resumes "
                   f"it, and refuses an {out} made with another config, parser, graph or "
                   "folder)")


def batch_from_args(args: argparse.Namespace) -> Batch:
    """The `Batch` the options name (not started: use it as a context manager)."""
    if args.workers is None:
        workers: int | None = 1
    elif args.workers is PER_CORE:
        workers = None  # one per core
    elif args.workers < 1:
        raise SignlocError(f"--workers must be at least 1 (or given without N: one per core), "
                           f"got {args.workers}")
    else:
        workers = args.workers
    quiet = getattr(args, "no_progress", False)
    return Batch(workers, args.scheduler, progress=not quiet and sys.stderr.isatty())


def report_failures(failed: list[tuple[str, str]], total: int, what: str) -> int:
    """Print the failed units (name: reason) and return the exit status (2 if any)."""
    if not failed:
        return 0
    print(f"signloc: {len(failed)} of {total} {what} failed:", file=sys.stderr)
    for key, reason in failed:
        print(f"  {key}: {reason}", file=sys.stderr)
    return 2
