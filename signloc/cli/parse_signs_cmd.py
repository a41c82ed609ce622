"""``signloc parse-signs DIR --out OUT.jsonl [--workers N | --scheduler ADDRESS]``: the cues of
every image in a folder, one `parse-sign` JSON object per line, in file-name order.

Resumable: a rerun with the same ``--out`` skips the images already in it (and redoes the
ones that failed or whose file changed); it refuses an ``--out`` made with another config,
parser, graph or folder (``OUT.run.json`` records them; ``--restart`` starts over). Exit 2 when some images failed (each is named on stderr, and its line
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
    from signloc.batch.options import add_restart_option

    add_restart_option(p)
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
    from signloc.atomic import check_writable
    from signloc.batch.options import batch_from_args, report_failures
    from signloc.batch.runner import Unit
    from signloc.batch.signs import made_by, parse_to_jsonl
    from signloc.cli.parse_sign_cmd import make_pipeline

    files = list_images(args.images)
    check_writable(args.out)  # before the run record beside it is read
    pipe = make_pipeline(args)  # a bad plugin or config is reported here, before any work
    units = [Unit(p.name, str(p)) for p in files]
    with batch_from_args(args) as batch:
        res = parse_to_jsonl(batch, pipe, units, args.out, restart=args.restart,
                             made_by=made_by("parse-signs", pipe, args.images))
    print(f"wrote {args.out}: {len(files)} images ({res.parsed} parsed now, "
          f"{len(files) - res.parsed} already there)")
    return report_failures(res.failed, len(files), "images")
