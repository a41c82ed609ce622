"""``signloc parse-signs DIR --out OUT.jsonl [--workers N | --scheduler ADDRESS]``: the cues of
every image in a folder, one `parse-sign` JSON object per line, in file-name order.

Resumable: a rerun with the same ``--out`` skips the images already in it (and redoes the
ones that failed). Exit 2 when some images failed (each is named on stderr, and its line
carries the ``error``), 0 otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from signloc.cli.common import add_config_options
from signloc.errors import SignlocError

#: The files of a folder that are read as images (by suffix; a file that is not really one
#: is reported as a failed image).
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"})


def add_parser(sub) -> None:
    from signloc.batch.options import add_batch_options
    from signloc.cli.parse_sign_cmd import add_graph_options

    p = sub.add_parser("parse-signs", help="parse the signs of every image in a folder (JSON Lines)")
    p.add_argument("images", metavar="DIR", help="folder of images (JPEG, PNG, ...)")
    p.add_argument("--out", required=True, help="JSON Lines file to write (resumed if it exists)")
    add_config_options(p)
    add_graph_options(p)
    p.add_argument("--parser", help="sign parser plugin (overrides the config; default 'offline')")
    add_batch_options(p)
    p.set_defaults(func=cmd_parse_signs)


def list_images(folder: str | Path) -> list[Path]:
    """The image files of a folder, sorted by name."""
    d = Path(folder)
    if not d.is_dir():
        raise SignlocError("not a folder", path=d)
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not files:
        raise SignlocError(f"no image files ({', '.join(sorted(IMAGE_SUFFIXES))})", path=d)
    return files


def cmd_parse_signs(args: argparse.Namespace) -> int:
    from signloc.batch.options import batch_from_args, report_failures
    from signloc.batch.output import JsonlOutput
    from signloc.batch.runner import Unit, run_units
    from signloc.batch.tasks import parse_image, share_signs
    from signloc.cli.parse_sign_cmd import make_pipeline

    files = list_images(args.images)
    out = JsonlOutput(args.out, key_field="image")
    done = out.done()
    todo = [Unit(p.name, str(p)) for p in files if p.name not in done]
    pipe = make_pipeline(args)  # a bad plugin or config is reported here, before any work
    failed: list[tuple[str, str]] = []
    with batch_from_args(args) as batch:
        shared = share_signs(batch, pipe)
        try:
            for o in run_units(todo, parse_image, batch=batch, shared=shared,
                               desc="parse-signs", total=len(files), done=len(files) - len(todo)):
                rec = o.value if o.ok else {"image": o.key, "signs": [], "skipped": o.error,
                                            "error": o.error}
                out.append(rec)
                if rec.get("error"):
                    failed.append((o.key, rec["error"]))
        finally:
            out.close()
    out.finish([p.name for p in files])
    print(f"wrote {args.out}: {len(files)} images ({len(todo)} parsed now, "
          f"{len(files) - len(todo)} already there)")
    return report_failures(failed, len(files), "images")
