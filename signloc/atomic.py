"""Atomic output files: every command writes through these helpers.

A file is written to a temporary name next to its destination and renamed over it only
when complete, so that an existing good file is never replaced by a partial one (an
error half-way leaves the old file as it was). A symbolic link keeps pointing to the new
file; a device or FIFO (``/dev/stdout``, ``/dev/null``) is written in place. A path that cannot be written (its parent
is a file, it is a folder, no permission) is bad input: `SignlocError`, exit status 2.

Usage::

    with atomic_open("out.jsonl") as fh:        # text; "wb" for bytes
        fh.write(...)
    with atomic_path("fig.png") as tmp:         # for writers that want a file name
        fig.savefig(tmp)                        # (the temporary name keeps the suffix)
    write_text("metrics.json", text)
    out_dir = ensure_dir("seqs", what="sequence folder")
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from signloc.errors import SignlocError


def _fail(path: Path, what: str, exc: OSError) -> SignlocError:
    reason = exc.strerror or str(exc)
    if isinstance(exc, IsADirectoryError) or path.is_dir():
        reason = "it is a folder"
    elif isinstance(exc, NotADirectoryError | FileExistsError):
        reason = "a parent of it is a file, not a folder"
    elif isinstance(exc, PermissionError):
        reason = "permission denied"
    return SignlocError(f"cannot write {what}: {reason}", path=path)


def ensure_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Create the folder `path` (and its parents); SignlocError when that is impossible
    (a file stands where a folder is needed, no permission)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SignlocError(f"cannot write {what}: a file exists where a folder is needed", path=p)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _fail(p, what, exc) from None
    return p


def check_writable(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Fail early (SignlocError naming `path`) when it cannot become a file: it is a
    folder, a parent is a file, or the folder is not writable. Creates missing parents."""
    p = Path(path)
    if p.is_dir():
        raise SignlocError(f"cannot write {what}: it is a folder", path=p)
    if p.exists() and not p.is_file():  # a device or FIFO: written in place (atomic_path)
        if not os.access(p, os.W_OK):
            raise SignlocError(f"cannot write {what}: permission denied", path=p)
        return p
    parent = p.parent if str(p.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _fail(p, what, exc) from None
    if not os.access(parent, os.W_OK):
        raise SignlocError(f"cannot write {what}: permission denied", path=p)
    return p


def check_not_input(out: str | os.PathLike[str] | None, what: str,
                    inputs: dict[str, str | os.PathLike[str] | None]) -> None:
    """Refuse an output that is one of the inputs or another output (the same file or
    folder, by any name): it would be overwritten by, or mistaken for, the results.
    `inputs` maps the option that names it (``--sequence``) to its path; None: skipped."""
    if out is None:
        return
    for option, src in inputs.items():
        if src is not None and _same(Path(out), Path(src)):
            raise SignlocError(f"cannot write {what}: {option} names the same path (it would "
                               "be overwritten)", path=Path(out))


def _same(a: Path, b: Path) -> bool:
    # a device or FIFO (`--sequence /dev/stdin --out /dev/stdout` in a terminal: one tty)
    # is a stream, never overwritten as a file: no clash
    if any(p.exists() and not (p.is_file() or p.is_dir()) for p in (a, b)):
        return False
    try:
        return a.samefile(b)
    except OSError:  # one of them does not exist (yet)
        return a.resolve() == b.resolve()


_MODE: list[int] = []


def _file_mode() -> int:
    """0666 less the process umask: the mode `open` would have given a new file."""
    if not _MODE:
        mask = os.umask(0o022)
        os.umask(mask)
        _MODE.append(0o666 & ~mask)
    return _MODE[0]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], what: str = "output") -> Iterator[Path]:
    """A temporary file name beside `path` (same suffix); renamed to `path` when the
    block ends without an exception, removed otherwise."""
    p = check_writable(path, what)
    if p.exists() and not p.is_file():  # a device or FIFO (/dev/null, /dev/stdout): a stream,
        yield p  # written in place; a rename over it would replace the device node itself
        return
    if p.is_symlink():  # replace the file it points to, not the link
        if hasattr(os, "getuid") and p.lstat().st_uid != os.getuid():
            # a link planted by another user (in /tmp) would redirect our output
            raise SignlocError(f"cannot write {what}: it is a symbolic link owned by another "
                               "user (not followed)", path=p)
        p = Path(os.path.realpath(p))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=f".tmp{''.join(p.suffixes[-1:])}",
                                   dir=p.parent if str(p.parent) else ".")
    except OSError as exc:
        raise _fail(p, what, exc) from None
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp's 0600 would stick to the result: a new file gets open()'s mode, a replaced
    # one keeps its own (a private 0600 file stays private)
    try:
        mode = stat.S_IMODE(p.stat().st_mode)
    except OSError:
        mode = _file_mode()
    os.chmod(tmp_path, mode)
    try:
        yield tmp_path
        try:
            os.replace(tmp_path, p)
        except OSError as exc:
            raise _fail(p, what, exc) from None
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", what: str = "output",
                encoding: str | None = "utf-8", fsync: bool = False,
                **kwargs: Any) -> Iterator[IO[Any]]:
    """`open` for writing, atomically (see the module docstring). Mode "w" or "wb";
    `fsync`: flush the data to disk before the rename (state that must survive a crash)."""
    if mode not in ("w", "wb", "wt"):
        raise ValueError(f"atomic_open writes whole files: mode 'w' or 'wb', got {mode!r}")
    with atomic_path(path, what) as tmp:
        enc = None if "b" in mode else encoding
        try:
            fh = open(tmp, mode, encoding=enc, **kwargs)
        except OSError as exc:
            raise _fail(Path(path), what, exc) from None
        try:
            yield fh
            if not fh.closed:
                _commit(fh, fsync, Path(path), what)
        finally:
            with contextlib.suppress(OSError):  # after a failed flush: the data is lost anyway
                fh.close()


def _commit(fh: IO[Any], fsync: bool, path: Path, what: str) -> None:
    """Flush (and fsync) and close: a full disk or a device that refuses (/dev/full) is a
    `SignlocError`, and the rename does not happen."""
    try:
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
        fh.close()
    except BrokenPipeError:  # a reader that stopped (`| head`): not bad input
        raise
    except OSError as exc:
        raise _fail(path, what, exc) from None


def write_text(path: str | os.PathLike[str], text: str, what: str = "output") -> Path:
    """Write a whole text file atomically."""
    with atomic_open(path, "w", what=what) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes, what: str = "output") -> Path:
    """Write a whole binary file atomically."""
    with atomic_open(path, "wb", what=what) as fh:
        fh.write(data)
    return Path(path)
