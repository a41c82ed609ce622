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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph
from signloc.validation import toml_key_line, where

log = logging.getLogger(__name__)

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
Fraction = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1)]


def _str_or_int(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (str, int)):
        raise ValueError(f"must be str/int, got {type(v).__name__} {v!r}")
    return str(v)


def _building_name(v: str) -> str:
    v = v.strip()
    if not v or "/" in v or ":" in v:
        raise ValueError("building names must be non-empty and contain no '/' or ':'")
    return v


def _xy(v: list[Any]) -> tuple[float, float]:
    if len(v) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                              and math.isfinite(x) for x in v):
        raise ValueError("must be [x, y] metres (finite numbers)")
    return float(v[0]), float(v[1])


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True)


class VenueTable(_Table):
    """``[venue]``."""

    name: str | None = None
    osm: str | None = None
    crs: str | None = None
    buildings: Literal["all", "listed"] = "all"
    connector_radius: Number = 8.0
    entrance_radius: Number = 30.0
    min_iou: Fraction = 0.8
    floor_height: Number = 3.5
    exterior_tolerance: Number = 2.0


class FloorTable(_Table):
    """``[[building.floor]]``: a floor-plan image or a floor graph file, with hints."""

    name: str | None = None
    image: str | None = None
    graph: str | None = None
    level: int | None = None
    elevation: Number | None = None
    height: Number | None = None
    scale: Positive | None = None
    north: Number | None = None
    mirror: bool = False
    register_: bool = Field(True, alias="register")
    origin: Annotated[tuple[float, float] | None, BeforeValidator(
        lambda v: v if v is None else _xy(v) if isinstance(v, list) else v)] = None
    rotation: Number = 0.0
    scale_factor: Positive = 1.0
    fix_scale: bool = False
    source: str | None = None
    params: dict[str, Any] = Field(default_factory=dict)
    ground: bool | None = None
    min_iou: Fraction | None = None


class BuildingTable(_Table):
    """``[[building]]``."""

    name: Annotated[str, AfterValidator(_building_name)]
    osm_name: str | None = None
    osm_id: Annotated[str | None, BeforeValidator(lambda v: v if v is None else _str_or_int(v))] = None
    floor_height: Number | None = None
    floor: list[FloorTable] = Field(default_factory=list)


class LinkTable(_Table):
    """``[[link]]``: floors of different buildings joined at their closest walkable nodes."""

    from_: str = Field(alias="from")
    to: str
    max_distance: Positive = 20.0


class Manifest(_Table):
    """A venue manifest (docs/mapping.md): the tables and their keys, typed."""

    venue: VenueTable = Field(default_factory=VenueTable)
    osm_params: dict[str, Any] = Field(default_factory=dict)
    building: list[BuildingTable] = Field(default_factory=list)
    link: list[LinkTable] = Field(default_factory=list)


#: What an array element or table at a manifest key must be (for type errors).
_SHAPES = {"building": "an array of tables ([[building]])", "link": "an array of tables ([[link]])",
           "building[]": "a table ([[building]])", "link[]": "a table ([[link]])",
           "floor[]": "a table ([[building.floor]])", "floor": "an array of tables ([[building.floor]])"}
_MISSING_HINT = {"from": ' ("<building>/<floor>")', "to": ' ("<building>/<floor>")'}
_TYPE_NAMES = {"int_type": "int", "string_type": "str", "bool_type": "bool", "list_type": "list",
               "tuple_type": "list", "dict_type": "dict"}


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The manifest table model at a location (None inside free-form tables)."""
    model: Any = Manifest
    for part in loc:
        if isinstance(part, int):
            continue
        field = next((f for n, f in model.model_fields.items() if (f.alias or n) == part), None)
        if field is None:
            return None
        inner = [t for t in _walk_types(field.annotation) if isinstance(t, type) and issubclass(t, BaseModel)]
        if not inner:
            return None
        model = inner[0]
    return model


def _walk_types(t: Any) -> list[Any]:
    args = get_args(t)
    return [t] if not args else [x for a in args for x in _walk_types(a)]


def _problem(err: Mapping[str, Any]) -> tuple[str, str]:
    """(key, problem) in the manifest's words for one pydantic error."""
    loc, typ, v = tuple(err["loc"]), err["type"], err.get("input")
    if typ == "extra_forbidden":
        model = _model_at(loc[:-1])
        known = sorted((f.alias or n) for n, f in model.model_fields.items()) if model else []
        what = "table" if len(loc) == 1 else "key"
        return where(loc), f"unknown {what} (known: {', '.join(known)})"
    if typ == "missing":
        return where(loc), f"missing key {loc[-1]!r}{_MISSING_HINT.get(loc[-1], '')}"
    if typ in ("list_type", "dict_type", "model_type") and loc:
        shape = _SHAPES.get(f"{loc[-2]}[]" if isinstance(loc[-1], int) else str(loc[-1]))
        if shape or typ == "model_type" or len(loc) == 1:
            return where(loc), f"must be {shape or 'a table'}"
    if typ == "float_type":
        return where(loc), (f"must be a number, got {v!r}" if isinstance(v, bool) else
                           f"must be int/float, got {type(v).__name__} {v!r}")
    if typ == "finite_number":
        return where(loc), f"must be a finite number, got {v!r}"
    if typ == "greater_than":
        return where(loc), f"must be > {err['ctx']['gt']:g}"
    if typ in ("greater_than_equal", "less_than_equal"):
        return where(loc), "must be in [0, 1]"
    if typ == "literal_error":
        return where(loc), f"must be {err['ctx']['expected']}, got {v!r}"
    if typ == "value_error":
        return where(loc), str(err["ctx"]["error"])
    if typ in _TYPE_NAMES:
        return where(loc), f"must be {_TYPE_NAMES[typ]}, got {type(v).__name__} {v!r}"
    return where(loc), err["msg"]


def parse_manifest(doc: dict[str, Any], path: Path) -> Manifest:
    """The manifest's tables typed and checked; the first problem raises SignlocError (file, key)."""
    try:
        return Manifest.model_validate(doc)
    except ValidationError as exc:
        errors = exc.errors()  # an unknown table first, as a reader scans the file
        first = next((e for e in errors if e["type"] == "extra_forbidden" and len(e["loc"]) == 1),
                     errors[0])
        key, problem = _problem(first)
        raise SignlocError(problem, path=path, key=key) from None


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


def load_venue(path: str | Path) -> Venue:
    """Read and validate a venue manifest; relative file names are relative to it. A
    problem names the manifest, the line of the key where it is written, and the key."""
    path = Path(path)
    try:
        return _load_venue(path)
    except SignlocError as exc:
        raise _with_line(exc, path) from None


def _with_line(exc: SignlocError, path: Path) -> SignlocError:
    """`exc` with the manifest line of its key added, when it names a key of `path`."""
    if exc.line is not None or not exc.key or exc.path != str(path):
        return exc
    return SignlocError(exc.problem, path=path, line=toml_key_line(path, exc.key), key=exc.key)


def _load_venue(path: Path) -> Venue:
    m = parse_manifest(_read_toml(path), path)
    base = path.parent
    osm = None
    if m.venue.osm is not None:
        osm = (base / m.venue.osm).resolve()
        if not osm.is_file():
            raise SignlocError(f"OSM file not found: {osm}", path=path, key="venue.osm")
    buildings = [_building(bt, i, m.venue.floor_height, base, path, osm is not None)
                 for i, bt in enumerate(m.building)]
    names = [b.name for b in buildings]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise SignlocError(f"duplicate building name {n!r}", path=path, key=f"building[{i}].name")
    v = m.venue
    return Venue(path=path, name=v.name if v.name is not None else path.stem, osm=osm,
                 osm_params=m.osm_params, buildings=buildings, keep_buildings=v.buildings,
                 connector_radius=v.connector_radius, entrance_radius=v.entrance_radius,
                 exterior_tolerance=v.exterior_tolerance, min_iou=v.min_iou, crs=v.crs,
                 links=_links(m.link, buildings, path))


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SignlocError("venue file not found", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SignlocError(f"cannot read venue file: {exc}", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        raise SignlocError(f"invalid TOML: {exc}", path=path, line=line) from None


def _building(bt: BuildingTable, i: int, floor_height: float, base: Path, path: Path,
              has_osm: bool) -> BuildingSpec:
    bkey = f"building[{i}]"
    if (bt.osm_name is not None or bt.osm_id is not None) and not has_osm:
        raise SignlocError("osm_name/osm_id need venue.osm", path=path, key=bkey)
    b = BuildingSpec(bt.name, bkey, bt.osm_name, bt.osm_id)
    height = bt.floor_height if bt.floor_height is not None else floor_height
    for j, ft in enumerate(bt.floor):
        f = _floor(ft, f"{bkey}.floor[{j}]", j, height, base, path,
                   has_footprint=b.osm_name is not None or b.osm_id is not None)
        if any(g.name == f.name for g in b.floors):
            raise SignlocError(f"duplicate floor name {f.name!r} in building {b.name!r}",
                               path=path, key=f"{f.key}.name")
        b.floors.append(f)
    return b


def _floor(ft: FloorTable, fkey: str, j: int, height: float, base: Path, path: Path,
           has_footprint: bool) -> FloorSpec:
    has = [k for k in ("image", "graph") if getattr(ft, k) is not None]
    if len(has) != 1:
        raise SignlocError("give exactly one of 'image' (a floor plan) or 'graph' "
                           "(a floor graph file)", path=path, key=fkey)
    f = (base / getattr(ft, has[0])).resolve()
    if not f.is_file():
        raise SignlocError(f"file not found: {f}", path=path, key=f"{fkey}.{has[0]}")
    level = ft.level if ft.level is not None else j
    name = ft.name if ft.name is not None else f"L{level}"
    if not name or "/" in name or ":" in name:
        raise SignlocError("floor names must be non-empty and contain no '/' or ':'",
                           path=path, key=f"{fkey}.name")
    if not ft.register_ and ft.origin is None:
        raise SignlocError("register = false needs 'origin' (and optionally 'rotation')",
                           path=path, key=f"{fkey}.origin")
    if ft.register_ and not has_footprint and ft.origin is None:
        raise SignlocError("a registered floor needs the building's osm_name/osm_id "
                           "(or set register = false and origin)", path=path, key=fkey)
    z = ft.elevation if ft.elevation is not None else level * (ft.height if ft.height is not None
                                                               else height)
    return FloorSpec(
        name=name, level=level, z=float(z), file=f, kind=has[0], key=fkey,
        hints={k: getattr(ft, k) for k in ("scale", "north") if getattr(ft, k) is not None},
        source=ft.source, params=dict(ft.params), register=ft.register_, mirror=ft.mirror,
        fix_scale=ft.fix_scale, origin=ft.origin, rotation=ft.rotation,
        scale_factor=ft.scale_factor, ground=ft.ground, min_iou=ft.min_iou)


def _links(tables: list[LinkTable], buildings: list[BuildingSpec],
           path: Path) -> list[tuple[str, str, float]]:
    known = {f"{b.name}/{f.name}" for b in buildings for f in b.floors}
    for i, lt in enumerate(tables):
        for end, value in (("from", lt.from_), ("to", lt.to)):
            if value not in known:
                raise SignlocError(f"no floor {value!r} in the manifest (floors: "
                                   f"{', '.join(sorted(known)) or 'none'})", path=path,
                                   key=f"link[{i}].{end}")
    return [(lt.from_, lt.to, lt.max_distance) for lt in tables]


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


def _load_osm(path: Path, registry, params: dict[str, Any]) -> NavGraph:
    """The OSM graph of `path`, parsed once per process for the same file and parameters
    (repeated builds in one session reuse it); callers get a copy they may edit."""
    import copy
    import json

    st = path.stat()
    cached = _parsed_osm(str(path.resolve()), st.st_size, st.st_mtime_ns,
                         json.dumps(params, sort_keys=True, default=str), registry)
    return NavGraph(cached.g.copy(), meta=copy.deepcopy(cached.meta))


@functools.lru_cache(maxsize=2)
def _parsed_osm(path: str, size: int, mtime_ns: int, params_json: str, registry) -> NavGraph:
    """One parse per (file version, parameters, registry); the two most recent are kept."""
    import json

    from signloc.graph.load import load_graph

    return load_graph(Path(path), registry=registry, source="osm", params=json.loads(params_json))


@dataclass(frozen=True)
class FloorJob:
    """One floor's inputs to `build_floor`: its manifest entries and its OSM footprint."""

    building: BuildingSpec
    floor: FloorSpec
    osm_building: Any | None = None  # the matched OSM building node id
    osm_label: str | None = None
    footprint: str | None = None  # its polygon (WKT, world metres)
    min_iou: float = 0.8  # the venue's default


@dataclass
class FloorOutcome:
    """What `build_floor` made of one floor: its result, the piece to stitch (if any)."""

    result: FloorResult
    piece: Any | None = None  # FloorPiece, when the floor is built and registered
    warnings: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)


def build_venue(venue: Venue, *, progress: bool = False, registry=None,
                map_fn: Callable[..., Iterable[FloorOutcome]] = map) -> BuildResult:
    """Build the venue's graph: load OSM → match buildings → floors (extract + register,
    one `build_floor` call per floor through `map_fn`, e.g. an executor's ``map``) → stitch."""
    import time

    from tqdm import tqdm

    from signloc.registry import get_registry

    reg = registry or get_registry()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    osm, osm_stats = _osm_stage(venue, reg, progress)
    timings["osm"] = time.perf_counter() - t0
    dropped: list[str] = []
    osm_ids, warnings = match_buildings(venue, osm, dropped)
    jobs = [_floor_job(venue, b, f, osm, osm_ids) for b in venue.buildings for f in b.floors]
    outcomes = list(tqdm(map_fn(functools.partial(build_floor, registry=reg), jobs),
                         total=len(jobs), desc="floors", disable=not progress, leave=False))
    for stage in ("floors", "registration"):
        timings[stage] = sum(o.seconds.get(stage, 0.0) for o in outcomes)
    results = [o.result for o in outcomes]
    registered = [o.piece for o in outcomes if o.piece is not None]
    for o in outcomes:
        warnings.extend(o.warnings)
    t3 = time.perf_counter()
    graph, stitch_info = _stitch_stage(venue, registered, osm, osm_ids, results, dropped,
                                       warnings, progress)
    timings["stitch"] = time.perf_counter() - t3
    for fr in results:
        if not fr.ok:
            dropped.append(f"{fr.building}/{fr.floor} ({venue.path.name}: {fr.key}, "
                           f"{Path(fr.file).name if fr.file else 'no file'}): {fr.problem}")
    if graph is not None and not registered and any(b.floors for b in venue.buildings):
        warnings.append("no floor could be built; the graph holds the OSM data only")
    return BuildResult(graph, results, osm_stats, dropped, warnings, stitch_info, timings)


def _osm_stage(venue: Venue, reg, progress: bool) -> tuple[NavGraph | None, dict[str, Any]]:
    """Load the venue's OSM file (an [osm_params] problem is named by its manifest key)."""
    from tqdm import tqdm

    if venue.osm is None:
        return None, {}
    params = dict(venue.osm_params)
    if venue.crs:
        params.setdefault("crs", venue.crs)
    with tqdm(total=1, desc="OSM", disable=not progress, leave=False) as bar:
        try:
            osm = _load_osm(venue.osm, reg, params)
        except SignlocError as exc:
            if exc.key and exc.key.startswith("map_source"):  # a bad [osm_params] key
                raise _with_line(SignlocError(exc.problem, path=venue.path, key="osm_params"
                                              + exc.key[len("map_source"):]), venue.path) from None
            raise
        bar.update()
    stats = dict(osm.meta.get("osm", {}))
    stats["file"] = str(venue.osm)
    stats["crs"] = osm.meta.get("crs")
    return osm, stats


def match_buildings(venue: Venue, osm: NavGraph | None,
                    dropped: list[str]) -> tuple[dict[str, Any], list[str]]:
    """The OSM building node of each manifest building (and warnings for those not found);
    with ``buildings = "listed"`` the other OSM buildings are removed from `osm`."""
    osm_ids: dict[str, Any] = {}
    warnings: list[str] = []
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
        osm.remove_nodes(drop)
        if drop:
            dropped.append(f"{len(drop)} OSM buildings not listed in the manifest (buildings = 'listed')")
    return osm_ids, warnings


def _floor_job(venue: Venue, b: BuildingSpec, f: FloorSpec, osm: NavGraph | None,
               osm_ids: dict[str, Any]) -> FloorJob:
    bid = osm_ids.get(b.name)
    d = osm.node(bid) if bid is not None and osm is not None else {}
    return FloorJob(b, f, bid, d.get("label"), d.get("polygon"), venue.min_iou)


def build_floor(job: FloorJob, registry=None) -> FloorOutcome:
    """Extract one floor (map source or graph file) and register it to its OSM footprint.

    A function of the floor's own inputs only, so that floors can be built in parallel
    (`build_venue`'s ``map_fn``). Failures are reported in the result, never raised.
    """
    import time

    from signloc.registry import get_registry

    b, f = job.building, job.floor
    out = FloorOutcome(FloorResult(b.name, f.name, ok=False, file=str(f.file), key=f.key))
    t = time.perf_counter()
    fg = _extract_floor(job, registry or get_registry(), out.result)
    out.seconds["floors"] = time.perf_counter() - t
    if fg is None:
        return out
    t = time.perf_counter()
    out.piece = _register_floor(job, fg, out)
    out.seconds["registration"] = time.perf_counter() - t
    out.result.ok = out.piece is not None
    return out


def _extract_floor(job: FloorJob, reg, fr: FloorResult) -> NavGraph | None:
    """The floor graph in local coordinates, or None with `fr.problem` set."""
    b, f = job.building, job.floor
    try:
        fg, src = _load_floor(f, b.name, reg)
    except SignlocError as exc:
        fr.problem = f"cannot read the floor: {exc}"
        return None
    except Exception as exc:
        log.warning("floor %s/%s: the map source failed on %s (%s: %s); the build goes on "
                    "without this floor", b.name, f.name, f.file, type(exc).__name__, exc)
        log.debug("map source failure on %s", f.file, exc_info=True)
        fr.problem = (f"the map source failed on {f.file}: {type(exc).__name__}: {exc} "
                      "(run with SIGNLOC_DEBUG=1 -v -v for details)")
        return None
    fr.graph, fr.source_obj = fg, src
    c = fg.counts()
    fr.nodes, fr.edges = dict(c["nodes"]), dict(c["edges"])
    if c["summary"]["traversable"] == 0 or c["summary"]["walkable_edges"] == 0:
        fr.problem = "no walkable area found (no traversable nodes or walkable edges)"
        return None
    return fg


def _register_floor(job: FloorJob, fg: NavGraph, out: FloorOutcome):
    """The floor as a `FloorPiece` in world metres (manual origin or IoU registration to the
    OSM footprint), or None with the result's problem set."""
    from shapely import wkt

    from signloc.mapping.registration import Similarity
    from signloc.mapping.stitch import FloorPiece

    b, f, fr = job.building, job.floor, out.result
    piece = FloorPiece(fg, b.name, f.name, f.level, f.z, None, f.ground)
    manual = Similarity(math.radians(f.rotation), f.scale_factor, *(f.origin or (0.0, 0.0)))
    if not f.register:
        piece.transform = manual
        fr.registration = {"method": "manual", **manual.as_dict()}
        return piece
    if job.footprint is None:
        if f.origin is not None:
            piece.transform = manual
            fr.registration = {"method": "manual (no OSM footprint)", **manual.as_dict()}
            return piece
        fr.problem = "no OSM footprint to register to (building not found in the OSM file)"
        return None
    r = _iou_registration(job, piece, wkt.loads(job.footprint), fr)
    if r is None:
        return None
    piece.transform = r.transform
    out.warnings.extend(_hint_warnings(piece.key, f, r.transform))
    return piece


def _iou_registration(job: FloorJob, piece, footprint, fr: FloorResult):
    """`register_polygons` of the floor's exterior to the footprint, if good enough."""
    from shapely.errors import GEOSException

    from signloc.mapping.registration import register_polygons
    from signloc.mapping.stitch import floor_polygon

    f = job.floor
    poly = floor_polygon(piece.graph)
    if poly is None:
        fr.problem = "the floor graph has no floor node with an exterior polygon"
        return None
    try:
        r = register_polygons(poly, footprint, allow_mirror=f.mirror, allow_scale=not f.fix_scale,
                              prior_rotation=0.0 if _north_known(f) else None)
    except (GEOSException, ValueError, ArithmeticError) as exc:
        log.warning("floor %s: registration failed on degenerate polygons (%s: %s); this floor "
                    "is not placed", piece.key, type(exc).__name__, exc)
        fr.problem = f"registration failed: {type(exc).__name__}: {exc}"
        return None
    fr.iou = round(r.iou, 4)
    fr.registration = {"method": "iou", "osm_building": job.osm_building, **r.as_dict()}
    need = f.min_iou if f.min_iou is not None else job.min_iou
    if r.iou < need:
        fr.problem = (f"registration IoU {r.iou:.3f} below min_iou {need} against "
                      f"OSM building {job.osm_building} ({job.osm_label})")
        return None
    return r


def _north_known(f: FloorSpec) -> bool:
    """Only a north given in the manifest is a prior (the source's default 0 is not)."""
    return "north" in f.hints or "north_deg" in f.params


def _hint_warnings(key: str, f: FloorSpec, T) -> list[str]:
    """Hints that disagree with the registration are worth a look."""
    out = []
    if "scale" in f.hints and abs(math.log(T.scale)) > math.log(1.3):
        out.append(f"{key}: registration scales the plan by "
                   f"{T.scale:.2f}; check its scale hint ({f.hints['scale']} px/m)")
    if _north_known(f):
        rot = math.degrees(math.atan2(math.sin(T.theta), math.cos(T.theta)))
        if abs(rot) > 30:
            out.append(f"{key}: registration turns the plan by {rot:.0f} degrees "
                       "although its north is given; check the north hint")
    return out


def _stitch_stage(venue: Venue, registered: list, osm: NavGraph | None, osm_ids: dict[str, Any],
                  results: list[FloorResult], dropped: list[str], warnings: list[str],
                  progress: bool) -> tuple[NavGraph | None, dict[str, Any]]:
    """Stitch the registered floors and OSM; per-floor counts go back into `results`."""
    from tqdm import tqdm

    from signloc.mapping.stitch import stitch

    if not registered and osm is None:
        return None, {}
    with tqdm(total=1, desc="stitching", disable=not progress, leave=False) as bar:
        graph, rep = stitch(registered, osm, osm_ids, connector_radius=venue.connector_radius,
                            entrance_radius=venue.entrance_radius,
                            exterior_tolerance=venue.exterior_tolerance, links=venue.links)
        bar.update()
    dropped.extend(rep.dropped)
    warnings.extend(rep.warnings)
    res_of = {(r.building, r.floor): r for r in results}
    for key, info in rep.floors.items():
        building, floor = key.split("/", 1)
        fr = res_of[(building, floor)]
        fr.nodes, fr.edges = info["nodes"], info["edges"]
    graph.meta["venue"] = venue.name
    return graph, {"vertical": rep.vertical, "entrances": rep.entrances, "links": rep.links}
