"""Map source for the SignLoc reference navigation graph (a pickled networkx DiGraph).

The file is loaded with a restricted unpickler that only allows the classes it needs
(networkx graphs and views, numpy array reconstruction, shapely geometry from WKB) and
refuses anything else, so a hostile pickle cannot run code. The mapping to the signloc
model is documented in docs/formats.md ("The reference pickle").
"""

from __future__ import annotations

import ast
import logging
import math
import pickle
import re
from pathlib import Path
from typing import Any

from signloc import hookimpl
from signloc.errors import SignlocError
from signloc.graph import NavGraph
from signloc.plugin_params import Field, PluginParams

log = logging.getLogger(__name__)

_ALLOWED: dict[tuple[str, str], str] = {
    ("networkx.classes.digraph", "DiGraph"): "networkx.classes.digraph",
    ("networkx.classes.graph", "Graph"): "networkx.classes.graph",
    ("networkx.classes.reportviews", "NodeView"): "networkx.classes.reportviews",
    ("networkx.classes.reportviews", "OutEdgeView"): "networkx.classes.reportviews",
    ("networkx.classes.reportviews", "EdgeView"): "networkx.classes.reportviews",
    ("networkx.classes.reportviews", "DegreeView"): "networkx.classes.reportviews",
    ("networkx.classes.coreviews", "AdjacencyView"): "networkx.classes.coreviews",
    ("numpy.core.multiarray", "_reconstruct"): "numpy._core.multiarray",
    ("numpy._core.multiarray", "_reconstruct"): "numpy._core.multiarray",
    ("numpy.core.multiarray", "scalar"): "numpy._core.multiarray",
    ("numpy._core.multiarray", "scalar"): "numpy._core.multiarray",
    ("numpy", "ndarray"): "numpy",
    ("numpy", "dtype"): "numpy",
    ("shapely.io", "from_wkb"): "shapely.io",
    ("shapely.wkb", "loads"): "shapely.wkb",
}

KIND_MAP = {
    "intersection": "intersection",
    "terminal": "terminal",
    "room": "place",
    "portal": "portal",
    "floor": "floor",
    "building": "building",
    "world": "world",
    "parking": "building",  # a car park is an area in the hierarchy, like a building
}
EDGE_MAP = {"action": "path", "virtual": "access", "hierarchical": "contains"}
_RANK = {"world": 0, "building": 1, "floor": 2, "place": 3}
_FLOAT = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler that resolves only the allow-listed globals."""

    def find_class(self, module: str, name: str) -> Any:
        target = _ALLOWED.get((module, name))
        if target is None:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name} (not a navigation graph class)")
        import importlib

        return getattr(importlib.import_module(target), name)


def safe_load(path: Path) -> Any:
    try:
        with open(path, "rb") as f:
            return RestrictedUnpickler(f).load()
    except FileNotFoundError:
        raise SignlocError("file not found", path=path) from None
    except pickle.UnpicklingError as exc:
        raise SignlocError(f"unsafe or invalid pickle: {exc}", path=path) from None
    except (EOFError, ValueError, TypeError, AttributeError, ImportError, IndexError, KeyError) as exc:
        raise SignlocError(f"corrupt pickle: {exc}", path=path) from None


def clean_label(raw: Any) -> tuple[str | None, list[str]]:
    """(label, aliases) from the file's name field: a list of words, a list-looking string,
    a plain string or empty. Parts of one character and 'nan' are dropped."""
    if raw is None:
        return None, []
    if isinstance(raw, float) and math.isnan(raw):
        return None, []
    parts: list[str]
    if isinstance(raw, (list, tuple)):
        parts = [str(p) for p in raw]
    else:
        s = str(raw).strip()
        if s.startswith("[") and s.endswith("]"):
            try:
                val = ast.literal_eval(s)
                parts = [str(p) for p in val] if isinstance(val, (list, tuple)) else [s]
            except (ValueError, SyntaxError):
                parts = [s.strip("[]'\" ")]
        else:
            parts = [s]
    parts = [" ".join(p.split()) for p in parts]
    parts = [p for p in parts if len(p) > 1 and p.lower() != "nan"]
    if not parts:
        return None, []
    label = " ".join(parts)
    aliases = [p for p in dict.fromkeys(parts) if p != label] if len(parts) > 1 else []
    return label, aliases


def _pos(value: Any, node: Any, path: Path) -> list[float]:
    if isinstance(value, str):
        nums = [float(x) for x in _FLOAT.findall(value)]
    else:
        try:
            nums = [float(x) for x in list(value)]
        except TypeError:
            nums = []
    if len(nums) == 2:
        nums.append(0.0)
    if len(nums) != 3 or not all(math.isfinite(x) for x in nums):
        raise SignlocError(f"node {node!r}: unreadable position {value!r}", path=path)
    return nums


def _wkt(value: Any) -> str | None:
    if value is None:
        return None
    if hasattr(value, "wkt"):
        return None if value.is_empty else value.wkt
    s = str(value).strip()
    if not s or s.upper().endswith("EMPTY"):
        return None
    from shapely import wkt
    from shapely.errors import GEOSException

    try:
        return None if wkt.loads(s).is_empty else s
    except GEOSException as exc:
        log.warning("reference graph: polygon dropped, not valid WKT (%s)", exc)
        return None


def _node_attrs(typ: str, d: dict[str, Any]) -> dict[str, Any]:
    """A reference node's attributes in the signloc model (label, aliases, category, polygon)."""
    label, aliases = clean_label(d.get("name"))
    attrs: dict[str, Any] = {"source_type": typ}
    if label:
        attrs["label"] = label
    if aliases:
        attrs["aliases"] = aliases
    if d.get("category"):
        attrs["category"] = str(d["category"])
    elif typ == "parking":
        attrs["category"] = "parking"
    poly = _wkt(d.get("polygon"))
    if poly and poly.startswith(("POLYGON", "MULTIPOLYGON")):
        attrs["polygon"] = poly
    return attrs


def convert(raw: Any, path: Path) -> NavGraph:
    """Map the reference graph to the signloc model, keeping node ids."""
    import networkx as nx

    if not isinstance(raw, nx.Graph):
        raise SignlocError(f"pickle holds a {type(raw).__name__}, not a networkx graph", path=path)
    from collections import Counter

    graph = NavGraph(meta={"source": path.name, "source_format": "signloc-reference-pickle"})
    types = Counter(str(d.get("type")) for _, d in raw.nodes(data=True))
    etypes = Counter(str(d.get("type")) for _, _, d in raw.edges(data=True))
    graph.meta["source_counts"] = {
        "nodes": raw.number_of_nodes(), "edges": raw.number_of_edges(),
        **{f"node type {k}": v for k, v in sorted(types.items())},
        **{f"edge type {k}": v for k, v in sorted(etypes.items())},
    }
    for n, d in raw.nodes(data=True):
        typ = d.get("type")
        if typ not in KIND_MAP:
            raise SignlocError(f"node {n!r}: unknown type {typ!r}", path=path)
        graph.add_node(n, KIND_MAP[typ], _pos(d.get("pos"), n, path), **_node_attrs(typ, d))
    for u, v, d in raw.edges(data=True):
        typ = d.get("type")
        if typ not in EDGE_MAP:
            raise SignlocError(f"edge ({u!r}, {v!r}): unknown type {typ!r}", path=path)
        kind = EDGE_MAP[typ]
        if kind == "contains":
            ru = _RANK.get(graph.g.nodes[u]["kind"], 4)
            rv = _RANK.get(graph.g.nodes[v]["kind"], 4)
            if ru > rv:
                continue  # keep containment parent → child only
        attrs: dict[str, Any] = {"source_type": typ}
        if "weight" in d:
            attrs["weight"] = float(d["weight"])
        graph.add_edge(u, v, kind, 0.0 if kind == "contains" else None, **attrs)
    _assign_floors(graph)
    return graph


def _label_contents(g: Any, f: Any, fname: str, bname: str | None) -> None:
    """Give everything floor `f` contains (transitively, stopping at floors, buildings and
    the world) its `floor` and `building`."""
    stack = [f]
    seen = {f}
    while stack:
        x = stack.pop()
        for c in g.successors(x):
            if c in seen or g.edges[x, c]["kind"] != "contains":
                continue
            if g.nodes[c]["kind"] in ("floor", "building", "world"):
                continue
            seen.add(c)
            g.nodes[c]["floor"] = fname
            if bname:
                g.nodes[c]["building"] = bname
            stack.append(c)


def _assign_floors(graph: NavGraph) -> None:
    """Give every node on a floor its `floor` and `building` from the containment hierarchy."""
    g = graph.g
    for f in list(graph.nodes("floor")):
        fname = g.nodes[f].get("label", str(f))
        bname = None
        for p in g.predecessors(f):
            if g.nodes[p]["kind"] == "building" and g.edges[p, f]["kind"] == "contains":
                bname = g.nodes[p].get("label")
        g.nodes[f]["floor"] = fname
        _label_contents(g, f, fname, bname)
        if bname:
            g.nodes[f]["building"] = bname
    # Portals take the floor of the places they give access to.
    for p in list(graph.nodes("portal")):
        for q in g.successors(p):
            if g.edges[p, q]["kind"] == "access" and "floor" in g.nodes[q]:
                g.nodes[p].setdefault("floor", g.nodes[q]["floor"])
                if "building" in g.nodes[q]:
                    g.nodes[p].setdefault("building", g.nodes[q]["building"])


class ReferencePickleSource:
    """The SignLoc reference graph (.pickle/.pkl), loaded with a restricted unpickler."""

    suffixes: tuple[str, ...] = (".pickle", ".pkl")

    def __init__(self, crs: str | None = None) -> None:
        self.crs = crs

    def sniff(self, path: Path) -> bool:
        with open(path, "rb") as f:
            return f.read(1) == b"\x80"

    def load(self, path: Path) -> NavGraph:
        graph = convert(safe_load(path), path)
        if self.crs:
            graph.meta["crs"] = self.crs
        return graph


class ReferencePickleParams(PluginParams):
    crs: str | None = Field(None, description="CRS of the graph's coordinates (e.g. 'EPSG:32633'), "
                                              "when the pickle does not say")


@hookimpl
def register_map_sources(register):
    register("reference_pickle", ReferencePickleSource, params=ReferencePickleParams)
