"""Sign annotations: the ground truth of what each image's signs say (docs/architecture.md §6b).

JSON Lines, one image per line::

    {"image": "name.jpg", "cues": [{"label": "Central Library", "direction": "LEFT"}]}

``direction`` is a name of the §3 vocabulary (`signloc.directions.ALL`; case and the
aliases of `signloc.directions.normalize_name` are forgiven and written back canonical).
An image with ``"cues": []`` shows no sign (it still counts for precision). Blank
lines are skipped; extra keys are allowed and ignored (forward compatibility).
Read by ``eval-signs`` and by the ``mock`` sign parser.

`read_annotations` also reads the hand-annotation JSON of AdaCompNUS/Sign-Understanding
(``{"img.jpg": {"text labels": {"Label": "left"}, ...}}``), so the paper's ground truth
can be used as is.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from signloc.directions import ALL, normalize_name
from signloc.errors import SignlocError

Annotations = dict[str, list[tuple[str, str]]]


def _direction(value: Any, path: Path, line: int | None, where: str) -> str:
    canon = normalize_name(value) if isinstance(value, str) else None
    if canon is None:
        raise SignlocError(
            f"{where}: unknown direction {value!r} (expected one of {', '.join(ALL)})",
            path=path, line=line,
        )
    return canon


def _cue(item: Any, path: Path, line: int | None, where: str) -> tuple[str, str]:
    if not isinstance(item, Mapping):
        raise SignlocError(f"{where}: a cue must be an object with label and direction, got {item!r}",
                           path=path, line=line)
    label = item.get("label")
    if not isinstance(label, str) or not label.strip():
        raise SignlocError(f"{where}: cue label must be a non-empty string, got {label!r}",
                           path=path, line=line)
    if "direction" not in item:
        raise SignlocError(f"{where}: cue {label!r} has no direction", path=path, line=line)
    return " ".join(label.split()), _direction(item["direction"], path, line, where)


def _parse_line(obj: Any, path: Path, line: int) -> tuple[str, list[tuple[str, str]]]:
    if not isinstance(obj, dict):
        raise SignlocError(f"expected a JSON object like {{\"image\": ..., \"cues\": [...]}}, "
                           f"got {type(obj).__name__}", path=path, line=line)
    image = obj.get("image")
    if not isinstance(image, str) or not image.strip():
        raise SignlocError(f"'image' must be a non-empty string, got {image!r}", path=path, line=line)
    cues = obj.get("cues")
    if not isinstance(cues, list):
        raise SignlocError(f"image {image!r}: 'cues' must be a list, got {type(cues).__name__}",
                           path=path, line=line)
    return image.strip(), [_cue(c, path, line, f"image {image!r}, cue {i + 1}") for i, c in enumerate(cues)]


def _read_sign_understanding(data: dict[str, Any], path: Path) -> Annotations:
    """The Sign-Understanding layout: image -> {"text labels": {label: direction}}."""
    out: Annotations = {}
    for image, entry in data.items():
        if image.startswith("_"):
            continue  # notes
        if not isinstance(entry, dict):
            raise SignlocError(f"image {image!r}: expected an object with 'text labels'", path=path,
                               key=image)
        labels = entry.get("text labels", {})
        if not isinstance(labels, dict):
            raise SignlocError(f"image {image!r}: 'text labels' must map labels to directions",
                               path=path, key=image)
        out[image] = [(" ".join(str(lab).split()), _direction(d, path, None, f"image {image!r}"))
                      for lab, d in labels.items()]
    return out


def _read_text(p: Path) -> str:
    """The file's text (UTF-8, BOM allowed); unreadable files are a `SignlocError`."""
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SignlocError("annotation file not found", path=p) from None
    except IsADirectoryError:
        raise SignlocError("annotation path is a folder, expected a .jsonl file", path=p) from None
    except OSError as exc:
        raise SignlocError(f"cannot read annotation file: {exc.strerror}", path=p) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = raw[: exc.start].count(b"\n") + 1
        raise SignlocError("not UTF-8 text", path=p, line=bad) from None
    return text


def _json_line(line: str, p: Path, lineno: int) -> Any:
    """One line parsed as JSON; bad JSON is a `SignlocError` naming the line."""
    try:
        return json.loads(line)
    except RecursionError:
        raise SignlocError("invalid JSON: nested too deeply", path=p, line=lineno) from None
    except ValueError as exc:
        raise SignlocError(f"invalid JSON: {exc.msg} (column {exc.colno})"
                           if isinstance(exc, json.JSONDecodeError) else f"invalid JSON: {exc}",
                           path=p, line=lineno) from None


def read_annotations(path: str | os.PathLike[str]) -> Annotations:
    """Read a sign annotation file: image name -> [(label, direction)], in file order.

    Raises `SignlocError` naming the file and line for unreadable files, bad JSON,
    missing or mistyped fields, unknown directions and images listed twice.
    """
    p = Path(path)
    text = _read_text(p)

    if text.lstrip().startswith("{"):
        # one JSON object for the whole file: the Sign-Understanding layout?
        try:
            whole = json.loads(text)
        except (ValueError, RecursionError):
            whole = None
        if isinstance(whole, dict) and "image" not in whole and "cues" not in whole:
            return _read_sign_understanding(whole, p)

    out: Annotations = {}
    first_line: dict[str, int] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        image, cues = _parse_line(_json_line(line, p, lineno), p, lineno)
        if image in out:
            raise SignlocError(f"image {image!r} is listed twice (first on line {first_line[image]})",
                               path=p, line=lineno)
        first_line[image] = lineno
        out[image] = cues
    return out


def _cues_for_write(image: str, cues: Any, path: Path) -> list[dict[str, str]]:
    from signloc.types import Cue

    if not isinstance(cues, Iterable) or isinstance(cues, str | bytes | Mapping):
        raise SignlocError(f"image {image!r}: cues must be a list", path=path)
    out = []
    for i, c in enumerate(cues):
        where = f"image {image!r}, cue {i + 1}"
        label: object
        direction: object
        if isinstance(c, Cue):
            if not c.directions:
                raise SignlocError(f"{where}: cue {c.label!r} has no directions", path=path)
            best = max(c.directions.items(), key=lambda kv: kv[1])[0]
            label, direction = c.label, best
        elif isinstance(c, Mapping):
            label, direction = c.get("label"), c.get("direction")
        elif isinstance(c, tuple | list) and len(c) == 2:
            label, direction = c
        else:
            raise SignlocError(f"{where}: expected (label, direction), got {c!r}", path=path)
        lab, d = _cue({"label": label, "direction": direction}, path, None, where)
        out.append({"label": lab, "direction": d})
    return out


def write_annotations(
    path: str | os.PathLike[str],
    items: Mapping[str, Any] | Iterable[tuple[str, Any]],
) -> Path:
    """Write annotations (image -> cues) as JSON Lines, atomically.

    `items` is a mapping or (image, cues) pairs; cues are (label, direction) pairs,
    ``{"label", "direction"}`` dicts or `signloc.types.Cue` objects (their most
    probable direction). Everything is validated first; nothing is written on error.
    """
    p = Path(path)
    pairs = items.items() if isinstance(items, Mapping) else items
    lines: list[str] = []
    seen: set[str] = set()
    for entry in pairs:
        try:
            image, cues = entry
        except (TypeError, ValueError):
            raise SignlocError(f"expected (image, cues) pairs, got {entry!r}", path=p) from None
        if not isinstance(image, str) or not image.strip():
            raise SignlocError(f"image name must be a non-empty string, got {image!r}", path=p)
        image = image.strip()
        if image in seen:
            raise SignlocError(f"image {image!r} given twice", path=p)
        seen.add(image)
        record = {"image": image, "cues": _cues_for_write(image, cues, p)}
        lines.append(json.dumps(record, ensure_ascii=False))
    from signloc.atomic import write_text

    write_text(p, "".join(line + "\n" for line in lines), what="annotations")
    return p


def lookup(annotations: Mapping[str, Any], image_name: str) -> Any:
    """The entry for an image given as a name or a path: exact, then by file name.

    Returns None when the image is not annotated.
    """
    if not image_name:
        return None
    if image_name in annotations:
        return annotations[image_name]
    name = Path(image_name).name
    if name in annotations:
        return annotations[name]
    # an annotation keyed by a relative path ("frames/0001.jpg"): match by the path's tail
    norm = "/" + image_name.replace("\\", "/").lstrip("/")
    hits = [v for k, v in annotations.items() if norm.endswith("/" + k.replace("\\", "/").lstrip("/"))]
    return hits[0] if len(hits) == 1 else None
