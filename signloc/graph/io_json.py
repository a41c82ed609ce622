"""The native graph file: JSON node-link with a ``signloc_format`` version (docs/formats.md).

```json
{"signloc_format": 1, "meta": {"crs": "EPSG:32648"},
 "nodes": [{"id": 0, "kind": "portal", "pos": [363631.9, 143182.1, 3.0]}, ...],
 "edges": [{"source": 0, "target": 131, "kind": "path", "length": 12.0}, ...]}
```
Written one node or edge per line so that errors can name a line; ``.json.gz`` works too.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError
from signloc.graph.model import EDGE_KINDS, NODE_KINDS, NavGraph, dir8_between

FORMAT_VERSION = 1
_NODE_CORE = ("id", "kind", "pos")
_EDGE_CORE = ("source", "target", "kind")


def _open_text(path: Path, mode: str, gz: bool | None = None):
    if path.name.endswith(".gz") if gz is None else gz:
        return gzip.open(path, mode + "t", encoding="utf-8")
    return open(path, mode, encoding="utf-8")


def _jsonable(v: Any) -> Any:
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def to_dict(graph: NavGraph) -> dict[str, Any]:
    """The graph as the JSON document (plain Python types)."""
    nodes = []
    for n, d in graph.g.nodes(data=True):
        item = {"id": n, "kind": d["kind"], "pos": [float(x) for x in d["pos"]]}
        item.update({k: _jsonable(v) for k, v in d.items() if k not in ("kind", "pos")})
        nodes.append(item)
    edges = []
    for u, v, d in graph.g.edges(data=True):
        item = {"source": u, "target": v, "kind": d["kind"]}
        item.update({k: _jsonable(x) for k, x in d.items() if k != "kind"})
        edges.append(item)
    return {"signloc_format": FORMAT_VERSION, "meta": graph.meta, "nodes": nodes, "edges": edges}


def write_json(graph: NavGraph, path: str | Path) -> None:
    """Write the native JSON file (gzip if the name ends in .gz); one item per line."""
    path = Path(path)
    doc = to_dict(graph)
    from signloc.atomic import atomic_path

    with atomic_path(path, what="graph") as tmp, _open_text(tmp, "w", gz=path.name.endswith(".gz")) as f:
        meta = json.dumps(doc["meta"], sort_keys=True)
        f.write(f'{{"signloc_format": {FORMAT_VERSION},\n "meta": {meta},\n "nodes": [\n')
        f.write(",\n".join("  " + json.dumps(n, separators=(", ", ": ")) for n in doc["nodes"]))
        f.write('\n ],\n "edges": [\n')
        f.write(",\n".join("  " + json.dumps(e, separators=(", ", ": ")) for e in doc["edges"]))
        f.write("\n ]\n}\n")


def read_json(path: str | Path) -> NavGraph:
    """Read and validate a native JSON graph; errors name the file, line and problem."""
    path = Path(path)
    try:
        with _open_text(path, "r") as f:
            text = f.read()
    except FileNotFoundError:
        raise SignlocError("file not found", path=path) from None
    except (OSError, UnicodeDecodeError, EOFError) as exc:
        raise SignlocError(f"cannot read graph file: {exc}", path=path) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SignlocError(f"invalid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    return from_dict(doc, path=path, text=text)


def from_dict(doc: Any, path: Path | None = None, text: str | None = None) -> NavGraph:
    """Build a graph from the JSON document, validating every node and edge."""

    def fail(problem: str, array: str | None = None, i: int | None = None):
        line = _line_of(text, array, i) if (text and array is not None) else None
        raise SignlocError(problem, path=path, line=line)

    if not isinstance(doc, dict) or "signloc_format" not in doc:
        fail("not a signloc graph (no 'signloc_format' field)")
    version = doc["signloc_format"]
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        fail(f"unsupported signloc_format {version!r} (this version reads 1..{FORMAT_VERSION})")
    for key in ("nodes", "edges"):
        if not isinstance(doc.get(key), list):
            fail(f"missing or non-list field {key!r}")
    meta = doc.get("meta") or {}
    if not isinstance(meta, dict):
        fail("'meta' must be an object")
    graph = NavGraph(meta=meta)
    g = graph.g
    for i, item in enumerate(doc["nodes"]):
        if not isinstance(item, dict):
            fail(f"node #{i} is not an object", "nodes", i)
        missing = [k for k in _NODE_CORE if k not in item]
        if missing:
            fail(f"node #{i} is missing {', '.join(missing)}", "nodes", i)
        nid = item["id"]
        if not isinstance(nid, (int, str)) or isinstance(nid, bool):
            fail(f"node #{i}: id must be an integer or a string, got {nid!r}", "nodes", i)
        if nid in g:
            fail(f"duplicate node id {nid!r}", "nodes", i)
        if item["kind"] not in NODE_KINDS:
            fail(f"node {nid!r}: unknown kind {item['kind']!r} (expected one of "
                 f"{', '.join(NODE_KINDS)})", "nodes", i)
        pos = item["pos"]
        if (not isinstance(pos, list) or len(pos) not in (2, 3)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in pos)):
            fail(f"node {nid!r}: pos must be 2 or 3 finite numbers, got {pos!r}", "nodes", i)
        attrs = {k: v for k, v in item.items() if k not in _NODE_CORE}
        cat = attrs.get("category")
        if cat is not None and not isinstance(cat, str):
            fail(f"node {nid!r}: category must be a string, got {cat!r}", "nodes", i)
        aliases = attrs.get("aliases")
        if aliases is not None and not (isinstance(aliases, list)
                                        and all(isinstance(a, str) for a in aliases)):
            fail(f"node {nid!r}: aliases must be a list of strings, got {aliases!r}", "nodes", i)
        p = [float(v) for v in pos] + ([0.0] if len(pos) == 2 else [])
        g.add_node(nid, kind=item["kind"], pos=p, **attrs)
    for i, item in enumerate(doc["edges"]):
        if not isinstance(item, dict):
            fail(f"edge #{i} is not an object", "edges", i)
        missing = [k for k in _EDGE_CORE if k not in item]
        if missing:
            fail(f"edge #{i} is missing {', '.join(missing)}", "edges", i)
        u, v = item["source"], item["target"]
        for end in (u, v):
            if end not in g:
                fail(f"edge #{i} ({u!r} -> {v!r}) refers to unknown node {end!r}", "edges", i)
        if item["kind"] not in EDGE_KINDS:
            fail(f"edge #{i}: unknown kind {item['kind']!r} (expected one of "
                 f"{', '.join(EDGE_KINDS)})", "edges", i)
        attrs = {k: x for k, x in item.items() if k not in _EDGE_CORE}
        length = attrs.get("length")
        if length is None:
            attrs["length"] = math.dist(g.nodes[u]["pos"], g.nodes[v]["pos"])
        elif not isinstance(length, (int, float)) or isinstance(length, bool) or not (
                math.isfinite(length) and length >= 0):
            fail(f"edge #{i}: length must be a finite number >= 0, got {length!r}", "edges", i)
        if "dir8" not in attrs and item["kind"] != "contains":
            attrs["dir8"] = dir8_between(g.nodes[u]["pos"], g.nodes[v]["pos"])
        g.add_edge(u, v, kind=item["kind"], **attrs)
    return graph


def _line_of(text: str, array: str, index: int) -> int | None:
    """1-based line where element `index` of the top-level array `array` starts."""
    key = f'"{array}"'
    at = text.find(key)
    if at < 0:
        return None
    at = text.find("[", at)
    if at < 0:
        return None
    dec = json.JSONDecoder()
    pos = at + 1
    for i in range(index + 1):
        while pos < len(text) and text[pos] in " \t\r\n,":
            pos += 1
        if i == index:
            return text.count("\n", 0, pos) + 1
        try:
            _, pos = dec.raw_decode(text, pos)
        except json.JSONDecodeError:
            return None
    return None
