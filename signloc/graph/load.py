"""Open a graph from any supported form: a bundled name or a file in a known format."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph

#: Bundled graphs: name → file inside the package's data folder.
BUNDLED: dict[str, str] = {"campus": "campus.json.gz"}


def bundled_path(name: str) -> Path:
    return Path(str(resources.files("signloc") / "data" / BUNDLED[name]))


def load_graph(spec: str | Path, registry=None, source: str | None = None,
               params: dict | None = None) -> NavGraph:
    """Load a graph: a bundled name (``campus``) or a path read by the map source whose
    suffix matches (or `source`, a map-source plugin name, when given)."""
    from signloc.registry import get_registry

    reg = registry or get_registry()
    s = str(spec)
    if s in BUNDLED and not Path(s).exists():
        from signloc.graph.io_json import read_json

        if params:  # as a JSON graph file refuses them
            raise SignlocError(f"a bundled graph takes no map-source parameters, got "
                               f"{', '.join(sorted(params))}", path=s)

        return read_json(bundled_path(s))
    path = Path(s)
    if not path.exists():
        hint = f" (bundled graphs: {', '.join(BUNDLED)})" if not path.suffix else ""
        raise SignlocError(f"file not found{hint}", path=path)
    if path.is_dir():
        raise SignlocError("is a directory, expected a graph file", path=path)
    if source and source != "auto":
        return reg.create("map_source", source, params).load(path)
    name = path.name.lower()
    candidates = []
    for pname in reg.names("map_source"):
        info = reg.info("map_source", pname)
        suffixes = getattr(info.factory, "suffixes", ())
        best = max((len(sfx) for sfx in suffixes if name.endswith(sfx.lower())), default=0)
        if best:
            candidates.append((best, pname))
    for _, pname in sorted(candidates, reverse=True):
        src = reg.create("map_source", pname, params)
        try:
            if src.sniff(path):
                return src.load(path)
        except OSError as exc:
            raise SignlocError(f"cannot read: {exc.strerror}", path=path) from None
    known = sorted({sfx for p in reg.names("map_source")
                    for sfx in getattr(reg.info("map_source", p).factory, "suffixes", ())})
    raise SignlocError(f"unknown graph format (known: {', '.join(known)})", path=path)


def output_format(path: str | Path) -> str:
    """The format `save_graph` writes to `path` ("json", "graphml" or "geojson"), by its
    extension; raises SignlocError for any other extension."""
    name = Path(path).name.lower()
    if name.endswith((".json", ".json.gz")):
        return "json"
    if name.endswith(".graphml"):
        return "graphml"
    if name.endswith(".geojson"):
        return "geojson"
    raise SignlocError("unknown output format (use .json, .json.gz, .graphml or .geojson)",
                       path=Path(path))


def save_graph(graph: NavGraph, path: str | Path) -> None:
    """Write a graph; the format follows the extension (.json[.gz], .graphml, .geojson)."""
    p = Path(path)
    fmt = output_format(p)
    if fmt == "json":
        from signloc.graph.io_json import write_json as write
    elif fmt == "graphml":
        from signloc.graph.io_graphml import write_graphml as write
    else:
        from signloc.graph.io_geojson import write_geojson as write
    try:
        write(graph, p)
    except OSError as exc:
        raise SignlocError(f"cannot write graph: {exc.strerror or exc}", path=p) from None
