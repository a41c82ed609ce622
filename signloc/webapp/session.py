"""The graph being edited: edits as reversible patches, undo/redo and a safe save.

An edit request is a list of operations (docs/navgraphapp.md) applied atomically: either
all apply or the graph is left exactly as it was and a `EditError` names the problem.
Every applied request records the state before and after of each node and edge it
touched; undo and redo swap those states back in, so undo costs what the edit touched,
not a copy of the graph.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signloc.graph.model import NODE_KINDS, NavGraph, dir8_between

#: Node attributes an edit may set (``pos`` through ``move``).
EDITABLE_ATTRS: frozenset[str] = frozenset(
    {"kind", "label", "aliases", "category", "floor", "building", "polygon"})
#: Edge kinds a user may draw (``contains`` is the hierarchy, kept as built).
DRAWABLE_EDGES: tuple[str, ...] = ("path", "access")
MAX_UNDO = 500


class EditError(ValueError):
    """A refused edit; the graph is unchanged."""


class SaveConflict(RuntimeError):
    """The file changed on disk since it was loaded (or last saved)."""


def fingerprint(path: Path) -> str | None:
    """SHA-256 of a file's bytes (None if it does not exist)."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


def layer_of(d: dict[str, Any]) -> str:
    """The editor layer of a node: ``building/floor``, ``floor`` or ``outdoor``."""
    floor = d.get("floor")
    if floor is None or floor == "":
        return "outdoor"
    b, f = d.get("building"), str(floor)
    return f"{b}/{f}" if b and not f.startswith(f"{b}/") else f  # stitched floors: "B/L1"


def _finite_pos(value: Any, what: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) not in (2, 3):
        raise EditError(f"{what}: pos must be a list of 2 or 3 numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise EditError(f"{what}: pos must hold finite numbers, got {value!r}")
        out.append(float(v))
    return out


@dataclass
class _Txn:
    """States before an edit of every node/edge it touched (None: did not exist)."""

    nodes: dict[Any, dict | None] = field(default_factory=dict)
    edges: dict[tuple[Any, Any], dict | None] = field(default_factory=dict)


class EditSession:
    """A graph opened for editing (or viewing), with its save target."""

    def __init__(self, graph: NavGraph, target: Path | None, readonly: bool = False,
                 source: Path | None = None) -> None:
        self.graph = graph
        self.target = target
        self.readonly = readonly
        self.source = source
        self.rev = 0
        self.saved_rev = 0
        self._undo: list[tuple[_Txn, _Txn]] = []
        self._redo: list[tuple[_Txn, _Txn]] = []
        self._disk = fingerprint(target) if target is not None else None
        # the file's order of nodes and edges, so that undoing a deletion saves the same bytes
        self._norder = {n: i for i, n in enumerate(graph.g.nodes)}
        self._eorder = {e: i for i, e in enumerate(graph.g.edges)}

    def ordered(self) -> NavGraph:
        """The graph with nodes and edges in the loaded file's order (new ones last)."""
        import networkx as nx

        g, big = self.graph.g, len(self._norder) + len(self._eorder)
        nodes = sorted(enumerate(g.nodes(data=True)),
                       key=lambda t: (self._norder.get(t[1][0], big), t[0]))
        edges = sorted(enumerate(g.edges(data=True)),
                       key=lambda t: (self._eorder.get(t[1][:2], big), t[0]))
        out: nx.DiGraph = nx.DiGraph()
        out.add_nodes_from(nd for _, nd in nodes)
        out.add_edges_from(ed for _, ed in edges)
        return NavGraph(out, meta=self.graph.meta)

    # ----- state ------------------------------------------------------------------
    def _snap_node(self, n: Any) -> dict | None:
        return copy.deepcopy(dict(self.graph.g.nodes[n])) if n in self.graph.g else None

    def _snap_edge(self, u: Any, v: Any) -> dict | None:
        g = self.graph.g
        return copy.deepcopy(dict(g.edges[u, v])) if g.has_edge(u, v) else None

    def _touch_node(self, t: _Txn, n: Any) -> None:
        if n not in t.nodes:
            t.nodes[n] = self._snap_node(n)

    def _touch_edge(self, t: _Txn, u: Any, v: Any) -> None:
        if (u, v) not in t.edges:
            t.edges[(u, v)] = self._snap_edge(u, v)

    def _restore(self, state: _Txn) -> None:
        """Put nodes and edges back into the given states (None: removed)."""
        with self.graph.edit() as g:  # raw snapshots back in; views recompiled after
            for (u, v), d in state.edges.items():
                if d is None and g.has_edge(u, v):
                    g.remove_edge(u, v)
            for n, d in state.nodes.items():
                if d is None and n in g:
                    g.remove_node(n)
            for n, d in state.nodes.items():
                if d is not None:
                    if n in g:
                        g.nodes[n].clear()
                        g.nodes[n].update(copy.deepcopy(d))
                    else:
                        g.add_node(n, **copy.deepcopy(d))
            for (u, v), d in state.edges.items():
                if d is not None:
                    g.add_edge(u, v)
                    g.edges[u, v].clear()
                    g.edges[u, v].update(copy.deepcopy(d))

    def _after(self, t: _Txn) -> _Txn:
        return _Txn({n: self._snap_node(n) for n in t.nodes},
                    {e: self._snap_edge(*e) for e in t.edges})

    # ----- edits ------------------------------------------------------------------
    def apply(self, ops: Any, base_rev: int | None = None) -> dict[str, Any]:
        """Apply a list of operations as one undo step; returns the change (`patch`)."""
        if self.readonly:
            raise EditError("this graph is open read-only (signloc view)")
        if base_rev is not None and base_rev != self.rev:
            raise SaveConflict(f"the graph changed since revision {base_rev} (now {self.rev}), "
                               "probably in another tab: reload the page")
        if not isinstance(ops, list) or not ops:
            raise EditError("expected a non-empty list of operations")
        t = _Txn()
        try:
            with self.graph.edit():  # the ops edit the raw graph; views recompiled after
                for i, op in enumerate(ops):
                    if not isinstance(op, dict) or not isinstance(op.get("op"), str):
                        raise EditError(f"operation #{i} must be an object with an 'op' name")
                    handler = getattr(self, "_op_" + op["op"], None)
                    if handler is None:
                        raise EditError(f"operation #{i}: unknown op {op['op']!r} (known: "
                                        f"{', '.join(sorted(OPS))})")
                    try:
                        handler(t, op)
                    except EditError as exc:
                        raise EditError(f"operation #{i} ({op['op']}): {exc}") from None
        except Exception:
            self._restore(t)
            raise
        after = self._after(t)
        self._undo.append((t, after))
        del self._undo[:-MAX_UNDO]
        self._redo.clear()
        self.rev += 1
        return self.patch(after)

    def undo(self) -> dict[str, Any]:
        if not self._undo:
            raise EditError("nothing to undo")
        before, after = self._undo.pop()
        self._restore(before)
        self._redo.append((before, after))
        self.rev += 1
        return self.patch(before)

    def redo(self) -> dict[str, Any]:
        if not self._redo:
            raise EditError("nothing to redo")
        before, after = self._redo.pop()
        self._restore(after)
        self._undo.append((before, after))
        self.rev += 1
        return self.patch(after)

    def patch(self, state: _Txn) -> dict[str, Any]:
        """The JSON change the client applies: nodes and edges set or deleted."""
        from signloc.graph.io_json import _jsonable

        nodes = [{"id": n, "deleted": True} if d is None else
                 {"id": n, **{k: _jsonable(v) for k, v in d.items()}}
                 for n, d in state.nodes.items()]
        edges = [{"source": u, "target": v, "deleted": True} if d is None else
                 {"source": u, "target": v, **{k: _jsonable(x) for k, x in d.items()}}
                 for (u, v), d in state.edges.items()]
        return {"rev": self.rev, "nodes": nodes, "edges": edges,
                "can_undo": bool(self._undo), "can_redo": bool(self._redo),
                "dirty": self.rev != self.saved_rev}

    # ----- operations ---------------------------------------------------------------
    def _node(self, nid: Any) -> Any:
        """The graph's id for a client id (ints may arrive as strings and back)."""
        g = self.graph.g
        if isinstance(nid, bool) or not isinstance(nid, int | str):
            raise EditError(f"node id must be an integer or a string, got {nid!r}")
        if nid in g:
            return nid
        raise EditError(f"unknown node {nid!r}")

    def _ids(self, op: dict, key: str = "ids") -> list[Any]:
        ids = op.get(key)
        if not isinstance(ids, list) or not ids:
            raise EditError(f"'{key}' must be a non-empty list of node ids")
        return [self._node(n) for n in ids]

    def _reshape_edges(self, t: _Txn, n: Any, old_pos: list[float]) -> None:
        """After a move: geometric lengths follow the nodes; directions always do."""
        g = self.graph.g
        for u, v in list(g.in_edges(n)) + list(g.out_edges(n)):
            d = g.edges[u, v]
            if d["kind"] == "contains":
                continue
            self._touch_edge(t, u, v)
            pu_old = old_pos if u == n else g.nodes[u]["pos"]
            pv_old = old_pos if v == n else g.nodes[v]["pos"]
            pu, pv = g.nodes[u]["pos"], g.nodes[v]["pos"]
            length = d.get("length")
            if length is None or abs(length - math.dist(pu_old, pv_old)) <= 1e-3 + 1e-6 * length:
                d["length"] = math.dist(pu, pv)
            d["dir8"] = dir8_between(pu, pv)

    def _op_move(self, t: _Txn, op: dict) -> None:
        items = op.get("nodes")
        if not isinstance(items, list) or not items:
            raise EditError("'nodes' must be a non-empty list of {id, pos}")
        for item in items:
            if not isinstance(item, dict):
                raise EditError("'nodes' must hold objects {id, pos}")
            n = self._node(item.get("id"))
            p = _finite_pos(item.get("pos"), f"node {n!r}")
            self._touch_node(t, n)
            d = self.graph.g.nodes[n]
            old = list(d["pos"])
            d["pos"] = [p[0], p[1], p[2] if len(p) == 3 else old[2]]
            self._reshape_edges(t, n, old)

    def _check_attrs(self, attrs: Any) -> dict[str, Any]:
        if not isinstance(attrs, dict):
            raise EditError("'attrs' must be an object")
        bad = sorted(set(attrs) - EDITABLE_ATTRS)
        if bad:
            raise EditError(f"cannot set {', '.join(bad)} (editable: "
                            f"{', '.join(sorted(EDITABLE_ATTRS))}; positions through 'move')")
        if "kind" in attrs and attrs["kind"] not in NODE_KINDS:
            raise EditError(f"unknown kind {attrs['kind']!r} (expected one of {', '.join(NODE_KINDS)})")
        for k in ("label", "category", "polygon"):
            v = attrs.get(k)
            if v is not None and not isinstance(v, str):
                raise EditError(f"{k} must be a string or null, got {v!r}")
        for k in ("floor", "building"):
            v = attrs.get(k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, str | int)):
                raise EditError(f"{k} must be a string, an integer or null, got {v!r}")
        al = attrs.get("aliases")
        if al is not None and not (isinstance(al, list) and all(isinstance(a, str) for a in al)):
            raise EditError(f"aliases must be a list of strings or null, got {al!r}")
        if attrs.get("polygon"):
            from shapely import wkt
            from shapely.errors import GEOSException

            try:
                geom = wkt.loads(attrs["polygon"])
            except (GEOSException, TypeError) as exc:
                raise EditError(f"polygon is not valid WKT: {exc}") from None
            if geom.geom_type in ("Polygon", "MultiPolygon") and not geom.is_valid:
                from shapely.validation import explain_validity

                raise EditError(f"polygon is not a valid area ({explain_validity(geom)})")
        return attrs

    def _set_attrs(self, n: Any, attrs: dict[str, Any]) -> None:
        d = self.graph.g.nodes[n]
        for k, v in attrs.items():
            if v is None or v == "" or v == []:
                if k == "kind":
                    raise EditError("kind cannot be removed")
                d.pop(k, None)
            else:
                d[k] = list(v) if isinstance(v, list) else v

    def _op_set(self, t: _Txn, op: dict) -> None:
        ids = self._ids(op)
        attrs = self._check_attrs(op.get("attrs"))
        for n in ids:
            self._touch_node(t, n)
            self._set_attrs(n, attrs)
            if ("floor" in attrs or "building" in attrs) and \
                    self.graph.g.nodes[n]["kind"] not in ("floor", "building", "world"):
                self._reparent(t, n)

    def _reparent(self, t: _Txn, n: Any) -> None:
        """A node moved to another floor leaves its old floor node for the new one's."""
        g = self.graph.g
        for u, _, d in list(g.in_edges(n, data=True)):
            if d["kind"] == "contains" and g.nodes[u]["kind"] == "floor":
                self._touch_edge(t, u, n)
                g.remove_edge(u, n)
        parent = self._floor_node(g.nodes[n])
        if parent is not None:
            self._touch_edge(t, parent, n)
            g.add_edge(parent, n, kind="contains", length=0.0)

    def new_id(self) -> Any:
        ints = [n for n in self.graph.g if isinstance(n, int) and not isinstance(n, bool)]
        if ints or not len(self.graph):
            return max(ints, default=-1) + 1
        k = len(self.graph)
        while f"n{k}" in self.graph.g:
            k += 1
        return f"n{k}"

    def _op_add_node(self, t: _Txn, op: dict) -> None:
        kind = op.get("kind", "intersection")
        nid = op.get("id")
        if nid is None:
            nid = self.new_id()
        elif isinstance(nid, bool) or not isinstance(nid, int | str):
            raise EditError(f"node id must be an integer or a string, got {nid!r}")
        elif nid in self.graph.g:
            raise EditError(f"node {nid!r} already exists")
        pos = _finite_pos(op.get("pos"), "new node")
        attrs = self._check_attrs({k: v for k, v in op.items() if k not in ("op", "id", "pos")}
                                  | {"kind": kind})
        self._touch_node(t, nid)
        self.graph.add_node(nid, kind, pos + [0.0] * (3 - len(pos)))
        self._set_attrs(nid, {k: v for k, v in attrs.items() if k != "kind"})
        parent = self._floor_node(self.graph.g.nodes[nid])
        if parent is not None:
            self._touch_edge(t, parent, nid)
            self.graph.add_contains(parent, nid)
        op["id"] = nid

    def _floor_node(self, d: dict[str, Any]) -> Any | None:
        """The floor node a new node on this floor belongs to (if the graph has one)."""
        if d.get("floor") is None:
            return None
        for n, fd in self.graph.g.nodes(data=True):
            if (fd["kind"] == "floor" and str(fd.get("floor", fd.get("label"))) == str(d["floor"])
                    and fd.get("building") == d.get("building")):
                return n
        return None

    def _op_delete_nodes(self, t: _Txn, op: dict) -> None:
        g = self.graph.g
        for n in self._ids(op):
            if n not in g:
                continue  # listed twice
            for u, v in list(g.in_edges(n)) + list(g.out_edges(n)):
                self._touch_edge(t, u, v)
            self._touch_node(t, n)
            g.remove_node(n)

    def _edge_ends(self, op: dict) -> tuple[Any, Any]:
        if "source" not in op or "target" not in op:
            raise EditError("an edge needs 'source' and 'target'")
        u, v = self._node(op["source"]), self._node(op["target"])
        if u == v:
            raise EditError(f"an edge from node {u!r} to itself is not allowed")
        return u, v

    def _add_edge(self, t: _Txn, u: Any, v: Any, kind: str) -> None:
        g = self.graph.g
        self._touch_edge(t, u, v)
        pu, pv = g.nodes[u]["pos"], g.nodes[v]["pos"]
        g.add_edge(u, v)
        d = g.edges[u, v]
        d.clear()
        d.update(kind=kind, length=math.dist(pu, pv), dir8=dir8_between(pu, pv))

    def _op_add_edge(self, t: _Txn, op: dict) -> None:
        u, v = self._edge_ends(op)
        kind = op.get("kind", "path")
        if kind not in DRAWABLE_EDGES:
            raise EditError(f"edge kind must be one of {', '.join(DRAWABLE_EDGES)}, got {kind!r}")
        self._add_edge(t, u, v, kind)
        if op.get("both", True):
            self._add_edge(t, v, u, kind)

    def _op_delete_edge(self, t: _Txn, op: dict) -> None:
        u, v = self._edge_ends(op)
        g = self.graph.g
        pairs = [(u, v), (v, u)] if op.get("both", True) else [(u, v)]
        found = [(a, b) for a, b in pairs if g.has_edge(a, b)]
        if not found:
            raise EditError(f"there is no edge between {u!r} and {v!r}")
        for a, b in found:
            self._touch_edge(t, a, b)
            g.remove_edge(a, b)

    def _op_connect(self, t: _Txn, op: dict) -> None:
        """Join a vertical connector (stairs, lift, escalator place) to nodes on its floors."""
        c = self._node(op.get("connector"))
        if not self.graph.is_vertical_place(c):
            raise EditError(f"node {c!r} is not a vertical connector (a place with category "
                            "stairs, lift, escalator or ramp)")
        others = [n for n in self._ids(op, "nodes") if n != c]
        if not others:
            raise EditError("connect needs at least one node besides the connector")
        for n in others:
            self._add_edge(t, c, n, "access")
            self._add_edge(t, n, c, "access")

    # ----- save -------------------------------------------------------------------
    def save(self) -> dict[str, Any]:
        """Write the graph to the target atomically, keeping the previous file as ``.bak``.

        Refused (`SaveConflict`) when the file changed on disk since it was loaded or last
        saved. Nothing is rewritten when the content is unchanged (byte-stable files).
        """
        from signloc.graph.io_json import write_json

        if self.readonly:
            raise EditError("this graph is open read-only (signloc view)")
        if self.target is None:
            raise EditError("no file to save to: start `signloc edit` with --out FILE.json")
        target = self.target
        now = fingerprint(target)
        if now != self._disk:
            raise SaveConflict(f"{target} changed on disk since it was loaded; not overwriting "
                               "it (reload the page to pick up the file, or save with --out "
                               "elsewhere)")
        gz = target.name.endswith(".gz")
        tmp = target.with_name(f".{target.name}.{os.getpid()}.edit" + (".json.gz" if gz else ".json"))
        try:
            write_json(self.ordered(), tmp)
            if now is not None and _same_content(tmp, target, gz):
                tmp.unlink()
                self.saved_rev = self.rev
                return {"path": str(target), "unchanged": True, "bak": None, "rev": self.rev}
            bak = None
            if now is not None:
                bak = target.with_name(target.name + ".bak")
                bak_tmp = bak.with_name(bak.name + ".tmp")
                shutil.copy2(target, bak_tmp)
                bak_tmp.replace(bak)
            tmp.replace(target)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise EditError(f"cannot write {target}: {exc.strerror or exc}") from None
        self._disk = fingerprint(target)
        self.saved_rev = self.rev
        return {"path": str(target), "unchanged": False, "bak": str(bak) if bak else None,
                "rev": self.rev}


def _same_content(a: Path, b: Path, gz: bool) -> bool:
    if not gz:
        return a.read_bytes() == b.read_bytes()
    import gzip

    try:
        return gzip.decompress(a.read_bytes()) == gzip.decompress(b.read_bytes())
    except (OSError, EOFError):
        return False


OPS: tuple[str, ...] = tuple(sorted(n[4:] for n in vars(EditSession) if n.startswith("_op_")))
