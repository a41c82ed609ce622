"""Venue manifests (TOML) and the map build: floor plans + OSM → one stitched graph.

A venue file names the OSM file, the buildings to take from it and, per building, its
floors (a floor-plan image read by a map source, or a prepared floor graph file), with
level, height and scale/orientation hints. `load_venue` validates it (unknown keys and
missing files raise SignlocError naming the file and key); `build_venue` runs the
stages (OSM → floors → registration → stitching) and reports per floor what was built,
the registration IoU, and what failed and why; a failing floor does not stop the others.
The format is documented in docs/mapping.md.
"""

from __future__ import annotations

import functools
import logging
import math
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph

log = logging.getLogger(__name__)

VENUE_KEYS = {
    "name": str, "osm": str, "crs": str, "buildings": str, "connector_radius": (int, float),
    "entrance_radius": (int, float), "min_iou": (int, float), "floor_height": (int, float),
    "exterior_tolerance": (int, float),
}
TOP_KEYS = {"venue", "osm_params", "building", "link"}
LINK_KEYS = {"from": str, "to": str, "max_distance": (int, float)}
BUILDING_KEYS = {
    "name": str, "osm_name": str, "osm_id": (str, int), "floor_height": (int, float),
    "floor": list,
}
FLOOR_KEYS = {
    "name": str, "image": str, "graph": str, "level": int, "elevation": (int, float),
    "height": (int, float), "scale": (int, float), "north": (int, float), "mirror": bool,
    "register": bool, "origin": list, "rotation": (int, float), "scale_factor": (int, float),
    "fix_scale": bool, "source": str, "params": dict, "ground": bool, "min_iou": (int, float),
}
#: Manifest hints → parameters of the ``floorplan`` map source.
FLOORPLAN_PARAM_NAMES = {"scale": "px_per_m", "north": "north_deg"}


@dataclass
class FloorSpec:
    name: str
    level: int
    z: float
    file: Path
    kind: str  # "image" or "graph"
    key: str  # manifest key path, for messages
    hints: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    register: bool = True
    mirror: bool = False
    fix_scale: bool = False
    origin: tuple[float, float] | None = None
    rotation: float = 0.0
    scale_factor: float = 1.0
    ground: bool | None = None
    min_iou: float | None = None


@dataclass
class BuildingSpec:
    name: str
    key: str
    osm_name: str | None = None
    osm_id: str | None = None
    floors: list[FloorSpec] = field(default_factory=list)


@dataclass
class Venue:
    path: Path
    name: str
    osm: Path | None
    osm_params: dict[str, Any]
    buildings: list[BuildingSpec]
    keep_buildings: str = "all"  # "all" OSM buildings or only the "listed" ones
    connector_radius: float = 8.0
    entrance_radius: float = 30.0
    exterior_tolerance: float = 2.0
    min_iou: float = 0.8
    crs: str | None = None
    links: list[tuple[str, str, float]] = field(default_factory=list)


def _check(table: dict, allowed: dict, where: str, path: Path) -> None:
    for k, v in table.items():
        if k not in allowed:
            raise SignlocError(f"unknown key (known: {', '.join(sorted(allowed))})", path=path,
                               key=f"{where}.{k}" if where else k)
        typ = allowed[k]
        if isinstance(v, bool) and typ in ((int, float), int):
            raise SignlocError(f"must be a number, got {v!r}", path=path, key=f"{where}.{k}")
        if not isinstance(v, typ):
            names = typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
            raise SignlocError(f"must be {names}, got {type(v).__name__} {v!r}", path=path,
                               key=f"{where}.{k}")
        if isinstance(v, float) and not math.isfinite(v):  # TOML allows nan and inf
            raise SignlocError(f"must be a finite number, got {v!r}", path=path, key=f"{where}.{k}")


def load_venue(path: str | Path) -> Venue:
    """Read and validate a venue manifest; relative file names are relative to it."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SignlocError("venue file not found", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SignlocError(f"cannot read venue file: {exc}", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        raise SignlocError(f"invalid TOML: {exc}", path=path, line=line) from None
    base = path.parent
    for k in doc:
        if k not in TOP_KEYS:
            raise SignlocError(f"unknown table (known: {', '.join(sorted(TOP_KEYS))})",
                               path=path, key=k)
    vt = doc.get("venue", {})
    if not isinstance(vt, dict):
        raise SignlocError("must be a table", path=path, key="venue")
    _check(vt, VENUE_KEYS, "venue", path)
    osm = None
    if "osm" in vt:
        osm = (base / vt["osm"]).resolve()
        if not osm.is_file():
            raise SignlocError(f"OSM file not found: {osm}", path=path, key="venue.osm")
    keep = vt.get("buildings", "all")
    if keep not in ("all", "listed"):
        raise SignlocError(f"must be 'all' or 'listed', got {keep!r}", path=path, key="venue.buildings")
    osm_params = doc.get("osm_params", {})
    if not isinstance(osm_params, dict):
        raise SignlocError("must be a table", path=path, key="osm_params")
    floor_height = float(vt.get("floor_height", 3.5))
    blds = doc.get("building", [])
    if not isinstance(blds, list):
        raise SignlocError("must be an array of tables ([[building]])", path=path, key="building")
    buildings: list[BuildingSpec] = []
    seen_b: set[str] = set()
    for i, bt in enumerate(blds):
        bkey = f"building[{i}]"
        if not isinstance(bt, dict):
            raise SignlocError("must be a table ([[building]])", path=path, key=bkey)
        _check(bt, BUILDING_KEYS, bkey, path)
        if "name" not in bt:
            raise SignlocError("missing key 'name'", path=path, key=f"{bkey}.name")
        bname = bt["name"].strip()
        if not bname or "/" in bname or ":" in bname:
            raise SignlocError("building names must be non-empty and contain no '/' or ':'",
                               path=path, key=f"{bkey}.name")
        if bname in seen_b:
            raise SignlocError(f"duplicate building name {bname!r}", path=path, key=f"{bkey}.name")
        seen_b.add(bname)
        if ("osm_name" in bt or "osm_id" in bt) and osm is None:
            raise SignlocError("osm_name/osm_id need venue.osm", path=path, key=bkey)
        b = BuildingSpec(bname, bkey, bt.get("osm_name"),
                         None if "osm_id" not in bt else str(bt["osm_id"]))
        bh = float(bt.get("floor_height", floor_height))
        seen_f: set[str] = set()
        for j, ft in enumerate(bt.get("floor", [])):
            fkey = f"{bkey}.floor[{j}]"
            if not isinstance(ft, dict):
                raise SignlocError("must be a table ([[building.floor]])", path=path, key=fkey)
            _check(ft, FLOOR_KEYS, fkey, path)
            has = [k for k in ("image", "graph") if k in ft]
            if len(has) != 1:
                raise SignlocError("give exactly one of 'image' (a floor plan) or 'graph' "
                                   "(a floor graph file)", path=path, key=fkey)
            f = (base / ft[has[0]]).resolve()
            if not f.is_file():
                raise SignlocError(f"file not found: {f}", path=path, key=f"{fkey}.{has[0]}")
            level = int(ft.get("level", j))
            name = str(ft.get("name", f"L{level}"))
            if not name or "/" in name or ":" in name:
                raise SignlocError("floor names must be non-empty and contain no '/' or ':'",
                                   path=path, key=f"{fkey}.name")
            if name in seen_f:
                raise SignlocError(f"duplicate floor name {name!r} in building {bname!r}",
                                   path=path, key=f"{fkey}.name")
            seen_f.add(name)
            height = float(ft.get("height", bh))
            z = float(ft["elevation"]) if "elevation" in ft else level * height
            origin = ft.get("origin")
            if origin is not None and (len(origin) != 2 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in origin)):
                raise SignlocError("must be [x, y] metres (finite numbers)", path=path,
                                   key=f"{fkey}.origin")

            register = bool(ft.get("register", True))
            if not register and origin is None:
                raise SignlocError("register = false needs 'origin' (and optionally 'rotation')",
                                   path=path, key=f"{fkey}.origin")
            if register and b.osm_name is None and b.osm_id is None and origin is None:
                raise SignlocError("a registered floor needs the building's osm_name/osm_id "
                                   "(or set register = false and origin)", path=path, key=fkey)
            for k in ("scale", "scale_factor"):
                if k in ft and not ft[k] > 0:
                    raise SignlocError("must be > 0", path=path, key=f"{fkey}.{k}")
            if "min_iou" in ft and not 0 <= ft["min_iou"] <= 1:
                raise SignlocError("must be in [0, 1]", path=path, key=f"{fkey}.min_iou")
            hints = {k: ft[k] for k in ("scale", "north") if k in ft}
            b.floors.append(FloorSpec(
                name=name, level=level, z=z, file=f, kind=has[0], key=fkey, hints=hints,
                source=ft.get("source"), params=dict(ft.get("params", {})),
                register=register, mirror=bool(ft.get("mirror", False)),
                fix_scale=bool(ft.get("fix_scale", False)),
                origin=tuple(float(v) for v in origin) if origin else None,
                rotation=float(ft.get("rotation", 0.0)),
                scale_factor=float(ft.get("scale_factor", 1.0)),
                ground=ft.get("ground"), min_iou=ft.get("min_iou")))
        buildings.append(b)
    min_iou = float(vt.get("min_iou", 0.8))
    if not 0 <= min_iou <= 1:
        raise SignlocError("must be in [0, 1]", path=path, key="venue.min_iou")
    known_floors = {f"{b.name}/{f.name}" for b in buildings for f in b.floors}
    links: list[tuple[str, str, float]] = []
    raw_links = doc.get("link", [])
    if not isinstance(raw_links, list):
        raise SignlocError("must be an array of tables ([[link]])", path=path, key="link")
    for i, lt in enumerate(raw_links):
        lkey = f"link[{i}]"
        if not isinstance(lt, dict):
            raise SignlocError("must be a table ([[link]])", path=path, key=lkey)
        _check(lt, LINK_KEYS, lkey, path)
        for end in ("from", "to"):
            if end not in lt:
                raise SignlocError(f"missing key {end!r} (\"<building>/<floor>\")", path=path,
                                   key=f"{lkey}.{end}")
            if lt[end] not in known_floors:
                raise SignlocError(f"no floor {lt[end]!r} in the manifest (floors: "
                                   f"{', '.join(sorted(known_floors)) or 'none'})", path=path,
                                   key=f"{lkey}.{end}")
        dmax = float(lt.get("max_distance", 20.0))
        if not dmax > 0:
            raise SignlocError("must be > 0", path=path, key=f"{lkey}.max_distance")
        links.append((lt["from"], lt["to"], dmax))
    return Venue(path=path, name=str(vt.get("name", path.stem)), osm=osm, osm_params=osm_params,
                 buildings=buildings, keep_buildings=keep,
                 connector_radius=float(vt.get("connector_radius", 8.0)),
                 entrance_radius=float(vt.get("entrance_radius", 30.0)),
                 exterior_tolerance=float(vt.get("exterior_tolerance", 2.0)),
                 min_iou=min_iou, crs=vt.get("crs"), links=links)


# ----- building -----------------------------------------------------------------------------
@dataclass
class FloorResult:
    building: str
    floor: str
    ok: bool
    problem: str | None = None
    iou: float | None = None
    registration: dict[str, Any] | None = None
    nodes: dict[str, int] = field(default_factory=dict)
    edges: dict[str, int] = field(default_factory=dict)
    file: str | None = None
    key: str | None = None  # where the floor is in the manifest, e.g. building[0].floor[1]
    graph: NavGraph | None = None  # the floor graph in local coordinates (for plots)
    source_obj: Any = None


@dataclass
class BuildResult:
    graph: NavGraph | None
    floors: list[FloorResult]
    osm_stats: dict[str, Any]
    dropped: list[str]
    warnings: list[str]
    stitch: dict[str, Any]
    timings: dict[str, float]

    @property
    def failures(self) -> list[FloorResult]:
        return [f for f in self.floors if not f.ok]

    def summary(self) -> dict[str, Any]:
        """The build summary as plain data (also written beside the graph by the CLI)."""
        g = self.graph
        counts = g.counts() if g is not None else None
        return {
            "nodes": dict(counts["nodes"]) if counts else {},
            "edges": dict(counts["edges"]) if counts else {},
            "floors": [{"building": f.building, "floor": f.floor, "ok": f.ok, "file": f.file,
                        "key": f.key,
                        "problem": f.problem, "iou": f.iou, "nodes": f.nodes, "edges": f.edges,
                        "registration": f.registration} for f in self.floors],
            "osm": self.osm_stats,
            "dropped": self.dropped,
            "warnings": self.warnings,
            "stitch": self.stitch,
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
        }


def _find_osm_building(osm: NavGraph, b: BuildingSpec) -> Any | None:
    """The OSM building node for a manifest building (by OSM id, else by name)."""
    from signloc.labels import normalize

    if b.osm_id is not None:
        oid = b.osm_id.strip()
        cands = [oid] if oid.startswith("osm:") else (
            [f"osm:{oid}"] if "/" in oid else [f"osm:way/{oid}", f"osm:relation/{oid}", f"osm:node/{oid}"])
        for c in cands:
            if c in osm.g and osm.node(c)["kind"] == "building":
                return c
        return None
    want = normalize(b.osm_name or b.name)
    hits = []
    for n in osm.nodes("building"):
        d = osm.node(n)
        names = [d.get("label")] + list(d.get("aliases") or [])
        if any(x and normalize(x) == want for x in names):
            hits.append(n)
    if not hits:
        return None
    # several footprints with the same name: the largest
    return max(hits, key=lambda n: osm.node(n).get("area", 0.0))


def _load_floor(spec: FloorSpec, bname: str, registry) -> tuple[NavGraph, Any]:
    """Run the floor's map source (floor-plan image) or read its graph file."""
    from signloc.graph.load import load_graph

    if spec.kind == "graph":
        return load_graph(spec.file, registry=registry, source=spec.source,
                          params=spec.params or None), None
    name = spec.source or "floorplan"
    params = dict(spec.params)
    for hint, value in spec.hints.items():
        params.setdefault(FLOORPLAN_PARAM_NAMES.get(hint, hint) if name == "floorplan" else hint,
                          value)
    if name == "floorplan":
        params.setdefault("floor", spec.name)
        params.setdefault("building", bname)
    src = registry.create("map_source", name, params)
    return src.load(spec.file), src


_OSM_CACHE: dict[tuple, NavGraph] = {}


def _load_osm(path: Path, registry, params: dict[str, Any]) -> NavGraph:
    """The OSM graph of `path`, parsed once per process for the same file and parameters
    (repeated builds in one session reuse it); callers get a copy they may edit."""
    import copy
    import json

    from signloc.graph.load import load_graph

    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns,
           json.dumps(params, sort_keys=True, default=str), id(registry))
    if key not in _OSM_CACHE:
        graph = load_graph(path, registry=registry, source="osm", params=params)
        while len(_OSM_CACHE) >= 2:
            _OSM_CACHE.pop(next(iter(_OSM_CACHE)))
        _OSM_CACHE[key] = graph
    cached = _OSM_CACHE[key]
    return NavGraph(cached.g.copy(), meta=copy.deepcopy(cached.meta))


def extract_floor(item: tuple[FloorSpec, str], registry=None) -> tuple[NavGraph | None, Any, str | None]:
    """One floor's graph and map source object, or (None, None, why not): `build_venue`'s
    per-floor step (a function of the floor alone, so that floors can be read in parallel)."""
    from signloc.registry import get_registry

    spec, bname = item
    try:
        fg, src = _load_floor(spec, bname, registry or get_registry())
    except SignlocError as exc:
        return None, None, f"cannot read the floor: {exc}"
    except Exception as exc:  # a map source failing on one plan must not stop the build
        log.debug("floor %s/%s failed", bname, spec.name, exc_info=True)
        return None, None, (f"the map source failed on {spec.file}: {type(exc).__name__}: "
                            f"{exc} (run with SIGNLOC_DEBUG=1 -v -v for details)")
    return fg, src, None


def build_venue(venue: Venue, *, progress: bool = False, registry=None,
                map_fn: Callable[..., Iterable[Any]] = map) -> BuildResult:
    """Build the venue's graph: OSM, floors, registration, stitching (see module doc).
    `map_fn` runs `extract_floor` over the floors (``map``; an executor's map to read
    them in parallel); results in the floors' order."""
    import time

    from shapely import wkt
    from tqdm import tqdm

    from signloc.mapping.registration import Similarity, register_polygons
    from signloc.mapping.stitch import FloorPiece, floor_polygon, stitch
    from signloc.registry import get_registry

    reg = registry or get_registry()
    timings: dict[str, float] = {}
    dropped: list[str] = []
    warnings: list[str] = []
    osm = None
    osm_stats: dict[str, Any] = {}
    t0 = time.perf_counter()
    if venue.osm is not None:
        params = dict(venue.osm_params)
        if venue.crs:
            params.setdefault("crs", venue.crs)
        with tqdm(total=1, desc="OSM", disable=not progress, leave=False) as bar:
            try:
                osm = _load_osm(venue.osm, reg, params)
            except SignlocError as exc:
                if exc.key and exc.key.startswith("map_source"):  # a bad [osm_params] key
                    raise SignlocError(exc.problem, path=venue.path,
                                       key="osm_params" + exc.key[len("map_source"):]) from None
                raise
            bar.update()
        osm_stats = dict(osm.meta.get("osm", {}))
        osm_stats["file"] = str(venue.osm)
        osm_stats["crs"] = osm.meta.get("crs")
    timings["osm"] = time.perf_counter() - t0

    # match buildings
    osm_ids: dict[str, Any] = {}
    for b in venue.buildings:
        if osm is None or (b.osm_name is None and b.osm_id is None):
            continue
        bid = _find_osm_building(osm, b)
        if bid is None:
            what = f"osm_id {b.osm_id}" if b.osm_id else f"osm_name {b.osm_name!r}"
            warnings.append(f"{b.name}: no OSM building with {what}; its floors need an origin")
        else:
            osm_ids[b.name] = bid
    if osm is not None and venue.keep_buildings == "listed":
        keep = set(osm_ids.values())
        drop = [n for n in list(osm.nodes("building")) if n not in keep]
        osm.g.remove_nodes_from(drop)
        osm.invalidate()
        if drop:
            dropped.append(f"{len(drop)} OSM buildings not listed in the manifest (buildings = 'listed')")

    # floors
    results: list[FloorResult] = []
    pieces: list[FloorPiece] = []
    all_floors = [(b, f) for b in venue.buildings for f in b.floors]
    t1 = time.perf_counter()
    extracted = map_fn(functools.partial(extract_floor, registry=registry),
                       [(f, b.name) for b, f in all_floors])
    for (b, f), (fg, src, problem) in tqdm(zip(all_floors, extracted, strict=True),
                                           total=len(all_floors), desc="floors",
                                           disable=not progress, leave=False):
        fr = FloorResult(b.name, f.name, ok=False, file=str(f.file), key=f.key)
        results.append(fr)
        if problem is not None:
            fr.problem = problem
            continue
        fr.graph, fr.source_obj = fg, src
        c = fg.counts()
        fr.nodes, fr.edges = dict(c["nodes"]), dict(c["edges"])
        walkable = c["summary"]["walkable_edges"]
        if c["summary"]["traversable"] == 0 or walkable == 0:
            fr.problem = "no walkable area found (no traversable nodes or walkable edges)"
            continue
        pieces.append(FloorPiece(fg, b.name, f.name, f.level, f.z, None, f.ground))
        fr.ok = True
    timings["floors"] = time.perf_counter() - t1

    # registration
    t2 = time.perf_counter()
    spec_of = {(b.name, f.name): (b, f) for b, f in all_floors}
    res_of = {(r.building, r.floor): r for r in results}
    registered: list[FloorPiece] = []
    for piece in tqdm(pieces, desc="registration", disable=not progress, leave=False):
        b, f = spec_of[(piece.building, piece.name)]
        fr = res_of[(piece.building, piece.name)]
        manual = Similarity(math.radians(f.rotation), f.scale_factor,
                            *(f.origin or (0.0, 0.0)))
        if not f.register:
            piece.transform = manual
            fr.registration = {"method": "manual", **manual.as_dict()}
            registered.append(piece)
            continue
        bid = osm_ids.get(b.name)
        poly = floor_polygon(piece.graph)
        footprint = None
        if bid is not None and osm.node(bid).get("polygon"):
            footprint = wkt.loads(osm.node(bid)["polygon"])
        if footprint is None:
            if f.origin is not None:
                piece.transform = manual
                fr.registration = {"method": "manual (no OSM footprint)", **manual.as_dict()}
                registered.append(piece)
                continue
            fr.ok = False
            fr.problem = "no OSM footprint to register to (building not found in the OSM file)"
            continue
        if poly is None:
            fr.ok = False
            fr.problem = "the floor graph has no floor node with an exterior polygon"
            continue
        # only a north given in the manifest is a prior (the source's default 0 is not)
        north_known = "north" in f.hints or "north_deg" in f.params
        try:
            r = register_polygons(poly, footprint, allow_mirror=f.mirror,
                                  allow_scale=not f.fix_scale,
                                  prior_rotation=0.0 if north_known else None)
        except Exception as exc:  # degenerate polygons (shapely/scipy errors): this floor only
            log.debug("registration of %s failed", piece.key, exc_info=True)
            fr.ok = False
            fr.problem = f"registration failed: {type(exc).__name__}: {exc}"
            continue
        fr.iou = round(r.iou, 4)
        fr.registration = {"method": "iou", "osm_building": bid, **r.as_dict()}
        need = f.min_iou if f.min_iou is not None else venue.min_iou
        if r.iou < need:
            fr.ok = False
            fr.problem = (f"registration IoU {r.iou:.3f} below min_iou {need} against "
                          f"OSM building {bid} ({osm.node(bid).get('label')})")
            continue
        piece.transform = r.transform
        registered.append(piece)
        # hints that disagree with the registration are worth a look
        if "scale" in f.hints and abs(math.log(r.transform.scale)) > math.log(1.3):
            warnings.append(f"{piece.key}: registration scales the plan by "
                            f"{r.transform.scale:.2f}; check its scale hint ({f.hints['scale']} px/m)")
        if north_known:
            rot = math.degrees(math.atan2(math.sin(r.transform.theta), math.cos(r.transform.theta)))
            if abs(rot) > 30:
                warnings.append(f"{piece.key}: registration turns the plan by {rot:.0f} degrees "
                                "although its north is given; check the north hint")
    timings["registration"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    graph = None
    stitch_info: dict[str, Any] = {}
    if registered or osm is not None:
        with tqdm(total=1, desc="stitching", disable=not progress, leave=False) as bar:
            graph, rep = stitch(registered, osm, osm_ids, connector_radius=venue.connector_radius,
                                entrance_radius=venue.entrance_radius,
                                exterior_tolerance=venue.exterior_tolerance,
                                links=venue.links)
            bar.update()
        dropped.extend(rep.dropped)
        warnings.extend(rep.warnings)
        stitch_info = {"vertical": rep.vertical, "entrances": rep.entrances, "links": rep.links}
        for key, info in rep.floors.items():
            bname, fname = key.split("/", 1)
            fr = res_of[(bname, fname)]
            fr.nodes, fr.edges = info["nodes"], info["edges"]
        graph.meta["venue"] = venue.name
    timings["stitch"] = time.perf_counter() - t3
    for fr in results:
        if not fr.ok:
            dropped.append(f"{fr.building}/{fr.floor} ({venue.path.name}: {fr.key}, "
                           f"{Path(fr.file).name}): {fr.problem}")
    if graph is not None and not registered and venue.buildings and any(b.floors for b in venue.buildings):
        warnings.append("no floor could be built; the graph holds the OSM data only")
    return BuildResult(graph, results, osm_stats, dropped, warnings, stitch_info, timings)
