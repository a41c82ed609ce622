"""`extract_floor`: a floor-plan image → the NavGraph of one floor.

Stages: preprocess (composite, downscale, ink mask, walkable colour) → optional OCR (text
boxes erased from the line mask and used as labels) → walls → enclosed areas (polygons)
→ traversable vs rooms → centre lines (skeleton graph, pruned, simplified) → doors,
stairs, lifts → metric graph with place, portal and floor nodes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError
from scipy import ndimage as ndi
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph
from signloc.mapping.floorplan import areas as A
from signloc.mapping.floorplan import portals as P
from signloc.mapping.floorplan import preprocess as pre
from signloc.mapping.floorplan.graph_build import FloorGraph, Frame
from signloc.mapping.floorplan.skeleton import centreline_graph

log = logging.getLogger(__name__)


def _not_nan(v: float) -> float:
    if v != v:
        raise ValueError("must be a number, got nan")
    return v


#: A number (an int is taken as a float; nan is refused, inf allowed: "no limit").
Number = Annotated[float, Field(strict=True), AfterValidator(_not_nan)]
Positive = Annotated[float, Field(strict=True, gt=0)]


def _walkable_color(value: Any) -> Any:
    if value is None or (isinstance(value, str) and value.lower() in ("auto", "none")):
        return value
    pre.parse_color(value, key="map_source.walkable_color")  # SignlocError naming the key
    return value


def _footprint(value: Any) -> Any:
    if value is None:
        return None
    try:
        fp = np.asarray(value, np.float64)
        ok = fp.ndim == 2 and fp.shape[1] == 2 and len(fp) >= 3 and np.isfinite(fp).all()
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"must be a polygon [[x, y], ...] of at least 3 image pixels, got {value!r}")
    return value


class FloorplanParams(BaseModel):
    """Parameters of the extraction (the ``[map_source]`` table of the ``floorplan`` plugin).

    Scale/frame: ``px_per_m`` (pixels per metre of the image; None: `default_px_per_m` is
    assumed and the graph's meta says so), ``north_deg`` (compass bearing of the image's up
    direction), ``origin`` ([x, y] metres of the image's top-left corner), ``z`` (floor
    height, metres), ``floor`` (floor name), ``building``.
    Raster: ``work_px_per_m`` (working resolution), ``max_pixels`` (cap of the working
    raster), ``ink_threshold`` (255 − min(RGB) at or above which a pixel is a line).
    Walkable colour: ``walkable_color`` ("auto" detects it, "none" for line plans, or
    '#rrggbb' / [r, g, b]), ``color_tol`` (RGB distance).
    Geometry (metres): ``wall_min_thickness_m``, ``wall_max_thickness_m``, ``door_width_m``
    (openings up to this are closed to separate rooms), ``min_area_m2`` (smallest area),
    ``hole_fill_m2`` (obstacles in corridors smaller than this are ignored), ``clutter_m``
    (strokes with a smaller extent are clutter), ``spur_m``, ``simplify_m``, ``turn_deg``,
    ``snap_m`` (a door joins an existing centre-line node this close), ``link_max_m`` (the
    longest straight, wall-free link from a door or a stairs place to a centre line),
    ``exterior_simplify_m``.
    Outside: ``outside_gap_m`` (openings of the outer contour up to this width — double
    doors, arcades, open walkways — do not let the outside in), ``crop_span_m`` (where walls
    run into the image edge no more than this apart, the plan is cropped there: the edge
    closes the outline and a corridor cut by it stays walkable), ``footprint_px`` (the
    building's outline as [[x, y], ...] pixels of the image — a user polygon, or the
    registered OSM footprint drawn into the image: replaces the outline found in the
    drawing).
    ``outline_walls`` (fill wall outlines left open — for wall-only CAD renderings; on full
    CAD sheets it also fills furniture channels and cuts corridors: false by default;
    "auto" = when the plan is downscaled more than 2×).
    Symbols: ``stairs`` (detect hatching), ``lifts`` (detect the crossed-box symbol),
    ``stair_min_lines``. ``assume_doors``: which rooms without a drawn opening that share a
    wall with a corridor get an assumed door: ``"labelled"`` (default: named rooms,
    stairs and lifts; when no text was read at all, every room), ``"all"`` or ``"none"`` —
    an unnamed closed box is more often a shaft or a void than a room with an undrawn door.
    Optional steps: ``ocr`` (run the text spotter ``ocr_plugin`` with ``ocr_params``: labels
    and text removal), ``vlm`` (a VLM review through ``signloc.vlm``; off by default).
    """

    model_config = ConfigDict(extra="forbid", strict=True, validate_assignment=True)

    px_per_m: Positive | None = None
    default_px_per_m: Positive = 10.0
    north_deg: Number = 0.0
    origin: Annotated[tuple[Number, Number], Field(strict=False)] = (0.0, 0.0)
    z: Number = 0.0
    floor: str = "F0"
    building: str | None = None
    work_px_per_m: Positive = 20.0
    max_pixels: int = 12_000_000
    ink_threshold: Annotated[int, Field(ge=1, le=255)] | None = None
    walkable_color: Annotated[Any, AfterValidator(_walkable_color)] = "auto"
    color_tol: Positive = 40.0
    wall_min_thickness_m: Number = 0.15
    wall_max_thickness_m: Positive = 0.6
    door_width_m: Positive = 1.4
    min_area_m2: Positive = 1.5
    hole_fill_m2: Number = 25.0
    clutter_m: Number = 0.8
    spur_m: Number = 1.0
    simplify_m: Number = 0.4
    turn_deg: Number = 35.0
    snap_m: Number = 1.0
    link_max_m: Positive = 15.0
    exterior_simplify_m: Number = 0.5
    outside_gap_m: Number = 8.0
    crop_span_m: Number = 15.0
    footprint_px: Annotated[Any, AfterValidator(_footprint)] = None
    outline_walls: Literal[True, False, "auto"] = False
    stairs: bool = True
    lifts: bool = True
    stair_min_lines: int = 4
    assume_doors: Literal["labelled", "all", "none"] = "labelled"
    ocr: bool = False
    ocr_plugin: str = "ppocr"
    ocr_params: dict[str, Any] = Field(default_factory=dict)
    vlm: bool = False
    vlm_params: dict[str, Any] = Field(default_factory=dict)

    @classmethod
    def from_dict(cls, params: dict[str, Any] | None) -> FloorplanParams:
        """Validate a parameter table (unknown keys and bad values name the key)."""
        from signloc.validation import first_error, where

        params = dict(params or {})
        unknown = [k for k in params if k not in cls.model_fields]
        if unknown:
            raise SignlocError(f"unknown floor-plan parameter {unknown[0]!r}; known: "
                               f"{', '.join(sorted(cls.model_fields))}", key=f"map_source.{unknown[0]}")
        try:
            return cls.model_validate(params)
        except ValidationError as exc:
            loc, problem = first_error(exc)
            raise SignlocError(problem, key=f"map_source.{where(loc)}") from None


def _spot_text(raster: pre.Raster, p: FloorplanParams, spotter) -> list:
    """Text boxes (working pixels) from the injected spotter or the configured plugin."""
    if spotter is None:
        from signloc.errors import PluginNotFound
        from signloc.registry import get_registry

        try:
            spotter = get_registry().create("text_spotter", p.ocr_plugin, p.ocr_params)
        except PluginNotFound as exc:
            raise SignlocError(
                f"ocr = true needs the text spotter plugin {p.ocr_plugin!r}, which is not "
                f"installed ({exc.problem}); set ocr = false to extract without labels",
                key="map_source.ocr") from None
    bgr = np.ascontiguousarray(raster.rgb[..., ::-1])
    return list(spotter.spot(bgr))


def _vlm_review(graph: NavGraph, raster: pre.Raster, p: FloorplanParams) -> None:
    """Hook for the optional VLM step (labelling symbols, removing clutter).

    Needs the shared client `signloc.vlm`; this branch only provides the hook, so asking
    for it without that module is refused with a clear message.
    """
    try:
        import signloc.vlm  # noqa: F401
    except ImportError:
        raise SignlocError("vlm = true needs the shared VLM client (signloc.vlm), which is not "
                           "installed; set vlm = false", key="map_source.vlm") from None
    raise SignlocError("the floor-plan VLM review is not implemented yet (only its hook); "
                       "set vlm = false", key="map_source.vlm")


@dataclass
class Extraction:
    """Everything the pipeline produced (for plots, tests and evaluation)."""

    graph: NavGraph
    raster: pre.Raster
    walls: np.ndarray
    lines: np.ndarray
    walkable: np.ndarray | None
    walkable_color: tuple[int, int, int] | None
    seg: A.Segmentation
    traversable: np.ndarray
    stairs: list[Polygon]
    texts: list
    frame: Frame
    timings: dict[str, float]


def extract_floor(source: str | Path | np.ndarray, params: FloorplanParams | dict | None = None,
                  spotter=None) -> Extraction:
    """Run the whole pipeline on an image file (or an RGB array) and return the extraction.

    `spotter` injects a text spotter (anything with ``spot(bgr) -> [TextBox]``); otherwise
    ``params.ocr`` creates ``params.ocr_plugin`` through the registry.
    """
    p = params if isinstance(params, FloorplanParams) else FloorplanParams.from_dict(params)
    path = None if isinstance(source, np.ndarray) else Path(source)
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    rgb = pre.load_rgb(path) if path is not None else np.ascontiguousarray(source[..., :3])
    ppm = float(p.px_per_m or p.default_px_per_m)
    raster = pre.working_raster(rgb, ppm, p.work_px_per_m, p.max_pixels, p.ink_threshold)
    if p.px_per_m is not None or not (p.ocr or spotter is not None):
        rgb = None  # no scale bar will be looked for: free the full-resolution image now
    pre.check_not_blank(raster, path)
    q = raster.px_per_m
    t["preprocess"] = time.perf_counter() - t0

    # walkable colour
    t0 = time.perf_counter()
    color = None
    wc = p.walkable_color
    if isinstance(wc, str) and wc.lower() == "auto":
        color = pre.detect_walkable_color(raster.rgb, raster.ink, q, p.color_tol)
    elif not (wc is None or (isinstance(wc, str) and wc.lower() == "none")):
        color = pre.parse_color(wc, key="map_source.walkable_color")
    walkable = _walkable_mask(raster, color, p.color_tol)
    t["colour"] = time.perf_counter() - t0

    # text (and, without a given scale, a scale bar read from it)
    t0 = time.perf_counter()
    texts = _spot_text(raster, p, spotter) if (p.ocr or spotter is not None) else []
    scale_source = "param" if p.px_per_m else "assumed"
    bar = None
    if p.px_per_m is None and texts:
        from signloc.mapping.floorplan.scale import find_scale_bar

        found = find_scale_bar(raster.ink >= 0.2, texts)
        if found is not None:
            ppm_work, bar = found
            ppm = ppm_work / raster.scale  # pixels per metre of the original image
            old_scale = raster.scale
            # the image decoded above, resampled at the scale the bar gives
            raster = pre.working_raster(rgb, ppm, p.work_px_per_m, p.max_pixels, p.ink_threshold)
            f = raster.scale / old_scale
            for tb in texts:
                tb.quad = np.asarray(tb.quad, np.float64) * f
            q = raster.px_per_m
            scale_source = "scale bar"
            if color is not None:
                walkable = _walkable_mask(raster, color, p.color_tol)
    rgb = None
    quads = [np.asarray(tb.quad, np.float64) for tb in texts]
    t["ocr"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    lines, walls = pre.walls_from_ink(raster.ink, q, p.wall_min_thickness_m,
                                      p.wall_max_thickness_m, p.clutter_m, quads, raster.scale,
                                      p.outline_walls)
    if walkable is not None:
        walls &= ~A._cv_morph(walkable, "erode", 1.0)
    room_fill = None
    if walkable is not None:
        room_fill = pre.room_fill_mask(raster.rgb, raster.ink, walkable)
        # strokes drawn on a room (labels, symbols, hatching) belong to the room; thin
        # strokes joined to the walls are partitions between rooms and stay out
        on_room = A._cv_morph(room_fill, "dilate", 2.0) & ~A._cv_morph(walkable, "dilate", 2.0)
        strokes = lines & ~walls
        slab, ns = ndi.label(strokes, structure=np.ones((3, 3)))
        if ns:
            touch = np.zeros(ns + 1, bool)
            touch[np.unique(slab[A._cv_morph(walls, "dilate", 1.5) & strokes])] = True
            touch[0] = True
            strokes = ~touch[slab]
        room_fill = room_fill | (strokes & on_room)
    footprint = A.footprint_mask(
        walls | room_fill if room_fill is not None else walls, walkable, q,
        max(2.0, p.door_width_m), p.outside_gap_m, p.crop_span_m,
        None if p.footprint_px is None else np.asarray(p.footprint_px, np.float64) * raster.scale)
    seg = A.segment(walls, footprint, walkable, q, p.door_width_m, p.min_area_m2, p.hole_fill_m2,
                    room_fill)
    A.classify(seg, q)
    trav = A.traversable_mask(seg, max_gap_px=(2 * p.door_width_m * q) ** 2)
    if not trav.any():
        raise SignlocError(
            f"no walkable area found (no corridor colour, no area with several openings) at "
            f"{_scale_note(p, ppm)}: check px_per_m, set walkable_color = \"#rrggbb\" for a "
            f"venue map, or lower door_width_m (now {p.door_width_m:g} m) if openings are "
            f"narrower", path=path)
    t["areas"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    trav_s = A.fill_small_holes(trav, p.hole_fill_m2 * q * q)
    sk = centreline_graph(trav_s, q, p.spur_m, p.simplify_m, p.turn_deg)
    if sk.number_of_edges() == 0:
        raise SignlocError(
            f"walkable area ({trav_s.sum() / q / q:.0f} m²) too small for a centre line at "
            f"{_scale_note(p, ppm)}: check px_per_m, or set walkable_color / lower door_width_m "
            f"(now {p.door_width_m:g} m) so that corridors are not sealed", path=path)
    t["skeleton"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    stairs = []
    if p.stairs:
        stairs = P.find_stairs(lines, q, p.stair_min_lines, allowed=footprint)
        if color is not None:
            stairs += P.find_texture_stairs(P.mixed_walkable_mask(raster.rgb, color), q)
    doors = P.find_doors(seg, q, p.wall_max_thickness_m)
    t["symbols"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    frame = Frame(q, float(p.north_deg), (float(p.origin[0]), float(p.origin[1])), float(p.z))
    # barriers of links through walkable space: walls and the strokes outside it (thin
    # walls, glazing, partitions); strokes drawn on walkable space (door swings, fire
    # doors, labels) are not
    fg = FloorGraph(frame, str(p.floor), p.building, walls=walls | (lines & ~trav_s),
                    link_max_m=p.link_max_m, door_end_m=0.5)
    fg.add_centrelines(sk)
    labels = _labels_in_areas(seg, texts)
    stair_of_area = {i: s for i, s in _stairs_in_areas(seg, stairs).items()
                     if P._flight_sized(seg.areas[i].polygon, q, 0.8, 1.5)}
    place_of: dict[int, Any] = {}
    rooms_px: dict[int, tuple[float, float]] = {}
    for i, a in sorted(seg.areas.items()):
        label = labels.get(i)
        cat = P.category_from_label(label)
        if a.traversable:
            if not label:
                continue
            cat = cat or "corridor"
        elif cat is None:
            if i in stair_of_area:
                cat = "stairs"
            elif p.lifts and P.has_lift_symbol(lines, a.polygon, q):
                cat = "lift"
            else:
                cat = "room"
        wpoly = frame.geom(a.polygon)
        rp = _room_point(a.polygon)
        xy = frame.xy(np.array([[rp.x, rp.y]]))[0]
        rooms_px[i] = (rp.x, rp.y)
        place_of[i] = fg.add_place((float(xy[0]), float(xy[1])), wpoly.simplify(0.1), label, cat,
                                   area_m2=round(a.area_px / q / q, 2))
    dropped_links = 0
    # a plan that names its rooms: most rooms hold a label (street and building names
    # around an unlabelled room-finder map do not make it one)
    rooms = [i for i, a in seg.areas.items() if not a.traversable]
    rooms_labelled = bool(rooms) and sum(1 for i in rooms if labels.get(i)) >= 0.3 * len(rooms)
    for d in doors:
        if d.room not in place_of:
            continue
        cat = fg.graph.node(place_of[d.room]).get("category")
        if d.assumed and (p.assume_doors == "none" or (
                p.assume_doors == "labelled" and rooms_labelled and not labels.get(d.room)
                and cat not in ("stairs", "lift", "escalator"))):
            continue
        xy = frame.xy(np.array([d.xy]))[0]
        pcat = cat if cat in ("stairs", "lift", "escalator") else "door"
        if not d.assumed and not _inside_room(seg.areas[d.room].polygon, rooms_px[d.room], d.xy, q):
            dropped_links += 1  # the room's centre does not see this door: no edge through a wall
            continue
        fg.add_portal(place_of[d.room], (float(xy[0]), float(xy[1])), pcat, p.snap_m,
                      assumed=True if d.assumed else None)
    _add_room_doors(fg, seg, place_of, rooms_px, frame, q)
    # stairs drawn inside traversable space (venue maps): places of their own
    for poly in stairs:
        if any(poly.intersection(seg.areas[i].polygon).area > 0.3 * poly.area
               for i in stair_of_area.keys()):
            continue
        _add_open_stairs(fg, frame, poly, p, seg, place_of)
    exterior = _exterior(seg, walls, frame, p.exterior_simplify_m)
    fg.add_floor(exterior)
    graph = fg.graph
    if p.vlm:
        _vlm_review(graph, raster, p)
    graph.meta.update({
        "px_per_m": ppm, "scale_assumed": scale_source == "assumed", "scale_source": scale_source,
        "scale_bar": bar, "north_deg": float(p.north_deg),
        "work_px_per_m": q, "walkable_color": list(color) if color else None,
        "image": str(path) if path else None, "image_shape": list(raster.original_shape),
        "ink_threshold": raster.ink_threshold, "doors_unreachable": dropped_links,
    })
    if scale_source == "assumed":
        graph.meta.setdefault("warnings", []).append(
            f"scale assumed ({ppm:g} px/m): give px_per_m, or turn on ocr to read a scale bar")
    t["graph"] = time.perf_counter() - t0
    return Extraction(graph, raster, walls, lines, walkable, color, seg, trav_s, stairs, texts,
                      frame, t)


def _add_room_doors(fg: FloorGraph, seg: A.Segmentation, place_of: dict[int, Any],
                    rooms_px: dict[int, tuple[float, float]], frame: Frame, q: float,
                    min_opening_m: float = 0.4) -> int:
    """Doors between two rooms (an office reached through another, a stair core off a
    lobby): the gap joining exactly two rooms and no traversable area becomes a portal
    with access edges to both (each straight and inside its room). Returns how many."""
    n = 0
    for touched, (rr, cc) in A.gap_contacts(seg):
        ids = sorted({int(t) for t in touched if int(t) in seg.areas})
        if (len(ids) != 2 or any(seg.areas[i].traversable for i in ids)
                or any(i not in place_of for i in ids) or len(rr) < min_opening_m * q):
            continue
        door = (float(cc.mean()), float(rr.mean()))
        if not all(_inside_room(seg.areas[i].polygon, rooms_px[i], door, q) for i in ids):
            continue
        xy = frame.xy(np.array([door]))[0]
        pid = fg.add_node(fg.new_id("d"), "portal", (float(xy[0]), float(xy[1])), category="door",
                          between="rooms")
        for i in ids:
            fg.graph.add_edge(place_of[i], pid, "access")
            fg.graph.add_edge(pid, place_of[i], "access")
        n += 1
    return n


def _inside_room(poly: Polygon, centre: tuple[float, float], door: tuple[float, float],
                 px_per_m: float, door_m: float = 0.5) -> bool:
    """Whether the straight access edge from a room's centre to its door stays in the room
    (its outline, symbols and labels ignored; the door's own wall, `door_m`, allowed)."""
    from shapely.geometry import LineString

    shell = Polygon(poly.exterior).buffer(door_m * px_per_m)
    return shell.contains(LineString([centre, door]))


def _scale_note(p: FloorplanParams, ppm: float) -> str:
    return f"{ppm:g} px/m" + ("" if p.px_per_m else " (assumed: px_per_m not given)")


def _walkable_mask(raster: pre.Raster, color, tol: float, bridge_m: float = 0.25):
    """The walkable-colour mask, closed over thin strokes drawn across it (fire doors,
    door swings, segment lines: at room-finder scales every stroke is wall-thick)."""
    if color is None:
        return None
    m = pre.color_mask(raster.rgb, color, tol)
    r = max(1.5, bridge_m * raster.px_per_m)
    return m | (A._cv_morph(m, "close", r) & (raster.ink > 0))


def _labels_in_areas(seg: A.Segmentation, texts: list) -> dict[int, str]:
    """Join the OCR strings whose box centre falls in each area (reading order)."""
    out: dict[int, list[tuple[float, float, str]]] = {}
    h, w = seg.labels.shape
    for tb in texts:
        q = np.asarray(tb.quad, np.float64)
        cx, cy = q.mean(axis=0)
        r, c = int(round(cy)), int(round(cx))
        if not (0 <= r < h and 0 <= c < w):
            continue
        i = int(seg.labels[r, c])
        if i == 0:  # on a letter, or in the hole the erased text left: the area around it
            pt = Point(cx, cy)
            shells = [(a.area_px, k) for k, a in seg.areas.items()
                      if Polygon(a.polygon.exterior).contains(pt)]
            if shells:
                i = min(shells)[1]
            else:
                near = [(a.polygon.distance(pt), k) for k, a in seg.areas.items()]
                if not near:
                    continue
                d, i = min(near)
                if d > 3:
                    continue
        text = str(tb.text).strip()
        if text:
            out.setdefault(i, []).append((cy, cx, text))
    return {i: " ".join(s for _, _, s in sorted(v)) for i, v in out.items()}


def _room_point(poly: Polygon) -> Point:
    """Where a room's place node goes: the centre of its outline (labels and symbols punch
    holes, and a hole reaching the wall makes a notch: both are ignored), else the nearest
    point of the room to that centre."""
    from shapely.ops import nearest_points

    shell = Polygon(poly.exterior)
    c = shell.centroid
    if shell.contains(c):
        return c
    hull = poly.convex_hull
    if hull.area <= 1.25 * shell.area:  # nearly convex, notched by a label: its box centre
        c = poly.minimum_rotated_rectangle.centroid
        if hull.contains(c):
            return c
    return nearest_points(poly, c)[0]


def _stairs_in_areas(seg: A.Segmentation, stairs: list[Polygon]) -> dict[int, Polygon]:
    """Rooms (non-traversable areas) that are mostly stair hatching."""
    out: dict[int, Polygon] = {}
    for poly in stairs:
        for i, a in seg.areas.items():
            if a.traversable or not a.polygon.intersects(poly):
                continue
            inter = a.polygon.intersection(poly).area
            if inter > 0.3 * min(a.polygon.area, poly.area):
                out[i] = poly
    return out


def _add_open_stairs(fg: FloorGraph, frame: Frame, poly: Polygon, p: FloorplanParams,
                     seg: A.Segmentation | None = None,
                     place_of: dict[int, Any] | None = None) -> None:
    """A stair flight drawn in open space: a stairs place and its portal, linked to the
    centre line it sees, else through the room it opens onto (a lift lobby)."""
    from shapely.ops import nearest_points

    wpoly = frame.geom(poly)
    c = wpoly.centroid
    place = fg.add_place((c.x, c.y), wpoly.simplify(0.1), "Stairs", "stairs", detected="hatching")
    if _stairs_via_room(fg, frame, poly, place, seg, place_of):
        return
    near = fg.nearest_point((c.x, c.y))
    if near is None:
        return
    # the portal on the flight's edge facing the centre line (the treads are no wall to
    # the stairs' own access edge), then a wall-free link from there
    near_pt = Point(near)
    q = near_pt if wpoly.contains(near_pt) else nearest_points(wpoly.exterior, near_pt)[0]
    hub = fg.attach((q.x, q.y), p.snap_m)
    if hub is None:
        return
    pid = fg.add_node(fg.new_id("d"), "portal", (q.x, q.y), category="stairs")
    fg.graph.add_edge(place, pid, "access")
    fg.graph.add_edge(pid, place, "access")
    fg.graph.add_path(pid, hub)


def _stairs_via_room(fg: FloorGraph, frame: Frame, poly: Polygon, place: Any,
                     seg: A.Segmentation | None, place_of: dict[int, Any] | None,
                     reach_m: float = 0.5) -> bool:
    """Join a stairs place to the room (not a corridor) it adjoins most, when that room is
    reachable itself: a portal on their common edge with access edges to both."""
    from shapely.ops import nearest_points

    if seg is None or not place_of:
        return False
    grown = poly.buffer(reach_m * frame.px_per_m)
    cands = sorted(((grown.intersection(seg.areas[i].polygon).area, i) for i in place_of
                    if not seg.areas[i].traversable and seg.areas[i].polygon.intersects(grown)),
                   reverse=True)
    # the room must be reached itself (it has a door); else try the centre line
    best = next((i for area, i in cands if area > 0 and any(
        d["kind"] == "access" for _, _, d in fg.graph.g.out_edges(place_of[i], data=True))), None)
    if best is None:
        return False
    room = place_of[best]
    a, b = nearest_points(poly, seg.areas[best].polygon)
    xy = frame.xy(np.array([[(a.x + b.x) / 2, (a.y + b.y) / 2]]))[0]
    pid = fg.add_node(fg.new_id("d"), "portal", (float(xy[0]), float(xy[1])), category="stairs")
    for n in (place, room):
        fg.graph.add_edge(n, pid, "access")
        fg.graph.add_edge(pid, n, "access")
    return True


def _exterior(seg: A.Segmentation, walls: np.ndarray, frame: Frame, tol_m: float):
    """The floor's outline (largest footprint component), simplified, in world metres."""
    poly = A.mask_polygon(seg.footprint, simplify_px=0)
    if poly is None:
        return None
    poly = A._largest(poly)
    poly = Polygon(poly.exterior)
    world = frame.geom(poly).simplify(tol_m)
    return unary_union([world]) if not world.is_valid else world
