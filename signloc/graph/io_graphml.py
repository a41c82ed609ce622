"""GraphML export and import, lossless against the native JSON.

GraphML attributes are scalars, so ``pos`` becomes ``x``, ``y``, ``z`` and list or dict
attributes are stored as JSON text; the graph attribute ``signloc_json_keys`` names them
and ``signloc_id_type`` records whether node ids were integers.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree

import networkx as nx

from signloc.errors import SignlocError
from signloc.graph.io_json import from_dict, to_dict
from signloc.graph.model import NavGraph


def write_graphml(graph: NavGraph, path: str | Path) -> None:
    doc = to_dict(graph)
    out: nx.DiGraph = nx.DiGraph()
    json_keys: set[str] = set()
    ids = [n["id"] for n in doc["nodes"]]
    id_type = "int" if all(isinstance(i, int) for i in ids) else "str"

    def scalarize(d: dict) -> dict:
        res = {}
        for k, v in d.items():
            if v is None:
                continue
            if isinstance(v, (list, dict)):
                json_keys.add(k)
                res[k] = json.dumps(v)
            else:
                res[k] = v
        return res

    for n in doc["nodes"]:
        attrs = {k: v for k, v in n.items() if k not in ("id", "pos")}
        x, y, z = n["pos"]
        out.add_node(str(n["id"]), x=float(x), y=float(y), z=float(z), **scalarize(attrs))
    for e in doc["edges"]:
        attrs = {k: v for k, v in e.items() if k not in ("source", "target")}
        out.add_edge(str(e["source"]), str(e["target"]), **scalarize(attrs))
    out.graph["signloc_format"] = doc["signloc_format"]
    out.graph["signloc_meta"] = json.dumps(doc["meta"])
    out.graph["signloc_id_type"] = id_type
    out.graph["signloc_json_keys"] = json.dumps(sorted(json_keys))
    from signloc.atomic import atomic_path

    with atomic_path(path, what="graph") as tmp:
        nx.write_graphml(out, str(tmp))


def read_graphml(path: str | Path) -> NavGraph:
    path = Path(path)
    try:
        g = nx.read_graphml(str(path))
    except FileNotFoundError:
        raise SignlocError("file not found", path=path) from None
    except (ElementTree.ParseError, nx.NetworkXError, KeyError, ValueError, TypeError,
            OSError) as exc:
        raise SignlocError(f"invalid GraphML: {exc}", path=path) from None
    try:
        json_keys = set(json.loads(g.graph.get("signloc_json_keys", "[]")))
        meta = json.loads(g.graph.get("signloc_meta", "{}"))
    except json.JSONDecodeError as exc:
        raise SignlocError(f"invalid signloc graph attributes: {exc}", path=path) from None
    as_int = g.graph.get("signloc_id_type") == "int"

    def nid(s: str):
        if as_int:
            try:
                return int(s)
            except ValueError:
                raise SignlocError(f"node id {s!r} is not an integer", path=path) from None
        return s

    def unscalar(d: dict, what: str) -> dict:
        try:
            return {k: (json.loads(v) if k in json_keys and isinstance(v, str) else v)
                    for k, v in d.items()}
        except json.JSONDecodeError as exc:
            raise SignlocError(f"{what}: invalid JSON attribute: {exc}", path=path) from None

    nodes = []
    for n, d in g.nodes(data=True):
        d = unscalar(d, f"node {n!r}")
        try:
            pos = [d.pop("x"), d.pop("y"), d.pop("z", 0.0)]
        except KeyError:
            raise SignlocError(f"node {n!r} has no x/y attributes", path=path) from None
        nodes.append({"id": nid(n), "pos": pos, "kind": d.pop("kind", "intersection"), **d})
    edges = [{"source": nid(u), "target": nid(v), **unscalar(d, f"edge ({u!r}, {v!r})")}
             for u, v, d in g.edges(data=True)]
    try:
        version = int(g.graph.get("signloc_format", 1))
    except (TypeError, ValueError):
        raise SignlocError(f"invalid signloc_format {g.graph.get('signloc_format')!r}",
                           path=path) from None
    doc = {"signloc_format": version, "meta": meta, "nodes": nodes, "edges": edges}
    return from_dict(doc, path=path)
