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
from typing import Annotated, Any, Literal, Required

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
    with_config,
)
from typing_extensions import TypedDict

from signloc.errors import SignlocError
from signloc.graph.model import EDGE_KINDS, NODE_KINDS, NavGraph, dir8_between

FORMAT_VERSION = 1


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


Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]


@with_config(ConfigDict(extra="allow"))
class NodeItem(TypedDict, total=False):
    """One node of the file: id, kind, position (2 or 3 numbers) and any attributes."""

    id: Required[StrictInt | StrictStr]
    kind: Required[Literal[NODE_KINDS]]  # type: ignore[valid-type]
    pos: Required[Annotated[list[Finite], Field(min_length=2, max_length=3)]]
    category: StrictStr | None
    aliases: list[StrictStr] | None


@with_config(ConfigDict(extra="allow"))
class EdgeItem(TypedDict, total=False):
    """One edge of the file: its two node ids, kind, optional length (m) and attributes."""

    source: Required[Any]
    target: Required[Any]
    kind: Required[Literal[EDGE_KINDS]]  # type: ignore[valid-type]
    length: Annotated[Finite, Field(ge=0)] | None


class GraphDoc(BaseModel):
    """The document: format version, meta, and the node and edge arrays (checked per item)."""

    signloc_format: Annotated[StrictInt, Field(ge=1, le=FORMAT_VERSION)]
    meta: dict[str, Any] | None = None
    nodes: list[Any]
    edges: list[Any]


_NODES = TypeAdapter(list[NodeItem])
_EDGES = TypeAdapter(list[EdgeItem])
#: What a bad field must be, as the messages say it.
_EXPECTED = {"id": "an integer or a string", "pos": "2 or 3 finite numbers",
             "category": "a string", "aliases": "a list of strings",
             "length": "a finite number >= 0"}


def from_dict(doc: Any, path: Path | None = None, text: str | None = None) -> NavGraph:
    """Build a graph from the JSON document, validating every node and edge."""

    def fail(problem: str, array: str | None = None, i: int | None = None):
        line = _line_of(text, array, i) if (text and array is not None and i is not None) else None
        raise SignlocError(problem, path=path, line=line)

    head = _document(doc, fail)
    nodes = _items(_NODES, head.nodes, "node", fail)
    edges = _items(_EDGES, head.edges, "edge", fail)
    graph = NavGraph(meta=head.meta or {})
    g = graph.g
    for i, (raw, item) in enumerate(zip(head.nodes, nodes, strict=True)):
        item = {k: item[k] for k in raw}  # the file's order of attributes (byte-stable saves)
        nid, kind, pos = item.pop("id"), item.pop("kind"), item.pop("pos")
        if nid in g:
            fail(f"duplicate node id {nid!r}", "nodes", i)
        g.add_node(nid, kind=kind, pos=pos + [0.0] * (3 - len(pos)), **item)
    for i, (raw, item) in enumerate(zip(head.edges, edges, strict=True)):
        item = {k: item[k] for k in raw}
        u, v, kind = item.pop("source"), item.pop("target"), item.pop("kind")
        for end in (u, v):
            if end not in g:
                fail(f"edge #{i} ({u!r} -> {v!r}) refers to unknown node {end!r}", "edges", i)
        if item.get("length") is None:
            item["length"] = math.dist(g.nodes[u]["pos"], g.nodes[v]["pos"])
        if "dir8" not in item and kind != "contains":
            item["dir8"] = dir8_between(g.nodes[u]["pos"], g.nodes[v]["pos"])
        g.add_edge(u, v, kind=kind, **item)
    return graph


def _document(doc: Any, fail) -> GraphDoc:
    if not isinstance(doc, dict) or "signloc_format" not in doc:
        fail("not a signloc graph (no 'signloc_format' field)")
    try:
        return GraphDoc.model_validate(doc)
    except ValidationError as exc:
        key = exc.errors()[0]["loc"][0]
        if key == "signloc_format":
            fail(f"unsupported signloc_format {doc[key]!r} (this version reads 1..{FORMAT_VERSION})")
        if key == "meta":
            fail("'meta' must be an object")
        fail(f"missing or non-list field {key!r}")
    raise AssertionError  # fail() raised


def _items(adapter: TypeAdapter, items: list[Any], what: str, fail) -> list[dict[str, Any]]:
    """`items` validated by `adapter`; the first bad one fails naming its index and field."""
    try:
        return adapter.validate_python(items)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        i, field = int(err["loc"][0]), (err["loc"][1:] or [None])[0]  # loc[0]: the list index
        fail(_item_problem(what, i, items[i], field, err["type"]), f"{what}s", i)
    raise AssertionError


def _item_problem(what: str, i: int, item: Any, field: Any, kind: str) -> str:
    if not isinstance(item, dict):
        return f"{what} #{i} is not an object"
    if kind == "missing":
        core = ("id", "kind", "pos") if what == "node" else ("source", "target", "kind")
        return f"{what} #{i} is missing {', '.join(k for k in core if k not in item)}"
    nid = item.get("id")
    name = f"node {nid!r}" if what == "node" and field != "id" else f"{what} #{i}"
    if field == "kind":
        expected = NODE_KINDS if what == "node" else EDGE_KINDS
        return f"{name}: unknown kind {item['kind']!r} (expected one of {', '.join(expected)})"
    return f"{name}: {field} must be {_EXPECTED.get(field, 'valid')}, got {item.get(field)!r}"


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
