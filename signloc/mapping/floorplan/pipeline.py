"""`extract_floor`: a floor-plan image → the NavGraph of one floor.

Stages, each a function with typed inputs and outputs: working raster and walkable colour
(`walls`) → optional OCR (text boxes erased from the line mask and used as labels; a scale
bar) → walls (`walls.ink_walls`) → enclosed areas, traversable vs rooms (`find_areas`) →
centre lines (`centre_lines`: skeleton graph, pruned, simplified) → doors, stairs
(`find_symbols`) → metric graph with place, portal and floor nodes (`assemble.build_graph`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np
from scipy import ndimage as ndi
from shapely.geometry import Polygon

from signloc.errors import SignlocError
from signloc.graph.model import NavGraph
from signloc.mapping.floorplan import areas as A
from signloc.mapping.floorplan import lifts as L
from signloc.mapping.floorplan import portals as P
from signloc.mapping.floorplan import preprocess as pre
from signloc.mapping.floorplan import walls as W
from signloc.mapping.floorplan.assemble import FloorPieces, build_graph
from signloc.mapping.floorplan.door_swings import DoorSwing, find_door_swings, seal_mask
from signloc.mapping.floorplan.graph_build import Frame
from signloc.mapping.floorplan.params import FloorplanParams
from signloc.mapping.floorplan.skeleton import centreline_graph, wall_obstacles

log = logging.getLogger(__name__)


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


@dataclass
class Scale:
    """The working raster and where its scale came from."""

    raster: pre.Raster
    px_per_m: float  # of the original image
    source: str  # "param", "assumed" or "scale bar"
    bar: dict | None = None


@dataclass
class Areas:
    """The enclosed areas of a plan, its footprint and the traversable (corridor) mask."""

    seg: A.Segmentation
    footprint: np.ndarray
    traversable: np.ndarray
    lifts: list[L.LiftBox]
    swings: list[DoorSwing] = field(default_factory=list)  # doors by their swing symbol


class _Clock:
    """Seconds per stage: ``with clock("name"): ...``."""

    def __init__(self) -> None:
        self.t: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        yield
        self.t[stage] = time.perf_counter() - t0


def extract_floor(source: str | Path | np.ndarray, params: FloorplanParams | dict | None = None,
                  spotter=None) -> Extraction:
    """Run the whole pipeline on an image file (or an RGB array) and return the extraction.

    `spotter` injects a text spotter (anything with ``spot(bgr) -> [TextBox]``); otherwise
    ``params.ocr`` creates ``params.ocr_plugin`` through the registry.
    """
    p = params if isinstance(params, FloorplanParams) else FloorplanParams.from_dict(params)
    path = None if isinstance(source, np.ndarray) else Path(source)
    clock = _Clock()
    ocr = p.ocr or spotter is not None
    with clock("preprocess"):
        full = (np.ascontiguousarray(source[..., :3]) if isinstance(source, np.ndarray)
                else pre.load_rgb(Path(source)))
        scale = Scale(W.working_raster(full, float(p.px_per_m or p.default_px_per_m), p),
                      float(p.px_per_m or p.default_px_per_m),
                      "param" if p.px_per_m else "assumed")
        # kept only for a scale bar to be looked for; else the full-resolution image is freed now
        rgb: np.ndarray | None = full if p.px_per_m is None and ocr else None
        del full
        pre.check_not_blank(scale.raster, path)
    with clock("colour"):
        walk = W.walkable_colour(scale.raster, p)
    with clock("ocr"):  # text, and without a given scale a scale bar read from it
        texts = _spot_text(scale.raster, p, spotter) if ocr else []
        if rgb is not None and texts:
            scale, walk = _scale_from_bar(scale, walk, rgb, texts, p)
        rgb = None
    raster, q = scale.raster, scale.raster.px_per_m
    with clock("areas"):
        lines, walls = W.ink_walls(raster, walk.mask, p,
                                   [np.asarray(tb.quad, np.float64) for tb in texts])
        areas = find_areas(raster, walk.mask, lines, walls, p, texts)
        drawn = walls | lines  # the lift boxes' walls stay barriers to the final edge check
        L.clear_symbols(areas.lifts, lines, walls)
        _require_walkable(areas.traversable, p, scale.px_per_m, path)
    with clock("skeleton"):
        trav, sk = centre_lines(areas.traversable, q, p, scale.px_per_m, path, walls, lines)
    with clock("symbols"):
        stairs, textured, doors = find_symbols(raster, walk, lines, areas, p)
    with clock("graph"):
        frame = Frame(q, float(p.north_deg), (float(p.origin[0]), float(p.origin[1])), float(p.z))
        graph, dropped = build_graph(
            FloorPieces(areas.seg, sk, lines, walls, trav, texts, stairs, doors, textured,
                        drawn),
            frame, p)
        _add_meta(graph, scale, walk, p, path, dropped)
    return Extraction(graph, raster, walls, lines, walk.mask, walk.color, areas.seg, trav,
                      stairs + textured,
                      texts, frame, clock.t)


def _scale_from_bar(scale: Scale, walk: W.Walkable, rgb: np.ndarray, texts: list,
                    p: FloorplanParams) -> tuple[Scale, W.Walkable]:
    """A scale bar read from the text: the image resampled at its scale (text boxes and
    the walkable mask follow); unchanged when there is none."""
    from signloc.mapping.floorplan.scale import find_scale_bar

    found = find_scale_bar(scale.raster.ink >= 0.2, texts)
    if found is None:
        return scale, walk
    ppm_work, bar = found
    ppm = ppm_work / scale.raster.scale  # pixels per metre of the original image
    raster = W.working_raster(rgb, ppm, p)
    f = raster.scale / scale.raster.scale
    for tb in texts:
        tb.quad = np.asarray(tb.quad, np.float64) * f
    if walk.color is not None:
        walk = W.Walkable(walk.color, W.walkable_mask(raster, walk.color, p.color_tol))
    return Scale(raster, ppm, "scale bar", bar), walk


def _room_fill(raster: pre.Raster, walkable: np.ndarray | None, lines: np.ndarray,
               walls: np.ndarray) -> np.ndarray | None:
    """The room fills of a venue map (None without a walkable colour; ground colours —
    paper, lawns — are none: `areas.ground_colours`), with the strokes drawn on a room
    (labels, symbols, hatching); thin strokes joined to the walls are partitions between
    rooms and stay out."""
    if walkable is None:
        return None
    colours = pre.room_fill_colors(raster.rgb, raster.ink, walkable, pre.ROOM_FILL_TOL)
    ground = A.ground_colours(raster.rgb, walkable, colours, pre.ROOM_FILL_TOL,
                              max(4.0, 0.01 * min(walkable.shape)))
    room_fill = pre.room_fill_mask(raster.rgb, raster.ink, walkable, pre.ROOM_FILL_TOL, colors=[
        c for c, g in zip(colours, ground, strict=True) if not g])
    on_room = A._cv_morph(room_fill, "dilate", 2.0) & ~A._cv_morph(walkable, "dilate", 2.0)
    strokes = lines & ~walls
    slab, ns = ndi.label(strokes, structure=np.ones((3, 3)))
    if ns:
        touch = np.zeros(ns + 1, bool)
        touch[np.unique(slab[A._cv_morph(walls, "dilate", 1.5) & strokes])] = True
        touch[0] = True
        strokes = ~touch[slab]
    return room_fill | (strokes & on_room)


def find_areas(raster: pre.Raster, walkable: np.ndarray | None, lines: np.ndarray,
               walls: np.ndarray, p: FloorplanParams, texts: list | None = None) -> Areas:
    """Door swings → footprint → enclosed areas (classified; on a line plan the swings'
    openings part them as closed doors would: a venue map's fill colours part them
    already) → lifts (crossed boxes; plain boxes that one of the OCR `texts` names a
    lift) → the traversable mask."""
    q = raster.px_per_m
    swings = (find_door_swings(lines, q, (p.door_swing_min_m, p.door_swing_max_m),
                               p.wall_max_thickness_m) if p.door_swings else [])
    room_fill = _room_fill(raster, walkable, lines, walls)
    footprint = A.footprint_mask(
        walls | room_fill if room_fill is not None else walls, walkable, q,
        max(2.0, p.door_width_m), p.outside_gap_m, p.crop_span_m,
        None if p.footprint_px is None else np.asarray(p.footprint_px, np.float64) * raster.scale)
    seg = A.segment(walls, footprint, walkable, q, p.door_width_m, p.min_area_m2, p.hole_fill_m2,
                    room_fill, lines, None if walkable is None else pre.faint_strokes(raster.rgb, q),
                    seals=seal_mask(walls.shape, swings) if swings and walkable is None else None)
    A.classify(seg, q)
    lifts = L.find_lift_boxes(raster.rgb, raster.ink, q) if p.lifts else []
    if p.lifts and texts:
        lifts = L.add_new_boxes(lifts, L.find_labelled_boxes(texts, raster.rgb, raster.ink, q))
    L.add_lift_areas(seg, lifts, q)  # crossed boxes in a corridor or a room: areas of their own
    return Areas(seg, footprint, A.traversable_mask(seg, max_gap_px=(2 * p.door_width_m * q) ** 2),
                 lifts, swings)


def _require_walkable(trav: np.ndarray, p: FloorplanParams, ppm: float, path: Path | None) -> None:
    if not trav.any():
        raise SignlocError(
            f"no walkable area found (no corridor colour, no area with several openings) at "
            f"{_scale_note(p, ppm)}: check px_per_m, set walkable_color = \"#rrggbb\" for a "
            f"venue map, or lower door_width_m (now {p.door_width_m:g} m) if openings are "
            f"narrower", path=path)


def centre_lines(trav: np.ndarray, q: float, p: FloorplanParams, ppm: float,
                 path: Path | None = None, walls: np.ndarray | None = None,
                 lines: np.ndarray | None = None) -> tuple[np.ndarray, nx.Graph]:
    """The traversable mask with small holes filled, less the wall-thick ink in it, and its
    centre-line graph (pixels), which goes around the walls drawn in it (`wall_obstacles`,
    given `walls` and `lines`)."""
    trav_s = A.fill_small_holes(trav, p.hole_fill_m2 * q * q)
    obst = (wall_obstacles(trav_s, walls, lines, q) if walls is not None and lines is not None
            else None)
    sk = centreline_graph(trav_s, q, p.spur_m, p.simplify_m, p.turn_deg, obstacles=obst,
                          max_merge_m=p.merge_max_m, traced_lines=True)
    if obst is not None:  # wall-thick ones are walls to the graph too; strokes stay strokes
        trav_s &= ~(obst & walls)
    if sk.number_of_edges() == 0:
        raise SignlocError(
            f"walkable area ({trav_s.sum() / q / q:.0f} m²) too small for a centre line at "
            f"{_scale_note(p, ppm)}: check px_per_m, or set walkable_color / lower door_width_m "
            f"(now {p.door_width_m:g} m) so that corridors are not sealed", path=path)
    return trav_s, sk


def find_symbols(raster: pre.Raster, walk: W.Walkable, lines: np.ndarray, areas: Areas,
                 p: FloorplanParams) -> tuple[list[Polygon], list[Polygon], list[P.Door]]:
    """Stair flights by their hatching, textured stairs (a venue map's, drawn in the
    walkable colour) and doors: from gaps in the walls and from door swings (a door
    between two rooms that shows no gap goes into the segmentation's contacts)."""
    q = raster.px_per_m
    stairs: list[Polygon] = []
    textured: list[Polygon] = []
    if p.stairs:
        stairs = P.find_stairs(lines, q, p.stair_min_lines, allowed=areas.footprint)
        if walk.color is not None:
            textured = P.find_texture_stairs(P.mixed_walkable_mask(raster.rgb, walk.color), q)
    P.join_swept(areas.seg, areas.swings, q, p.wall_max_thickness_m,
                 sealed=walk.mask is None)
    doors = P.find_doors(areas.seg, q, p.wall_max_thickness_m, swings=areas.swings)
    A.add_swing_contacts(areas.seg, P.room_swing_contacts(areas.seg, areas.swings, q,
                                                          p.wall_max_thickness_m), q)
    return stairs, textured, doors


def _add_meta(graph: NavGraph, scale: Scale, walk: W.Walkable, p: FloorplanParams,
              path: Path | None, dropped_links: int) -> None:
    raster, ppm = scale.raster, scale.px_per_m
    graph.meta.update({
        "px_per_m": ppm, "scale_assumed": scale.source == "assumed",
        "scale_source": scale.source, "scale_bar": scale.bar, "north_deg": float(p.north_deg),
        "work_px_per_m": raster.px_per_m,
        "walkable_color": list(walk.color) if walk.color else None,
        "image": str(path) if path else None, "image_shape": list(raster.original_shape),
        "ink_threshold": raster.ink_threshold, "doors_unreachable": dropped_links,
    })
    if scale.source == "assumed":
        graph.meta.setdefault("warnings", []).append(
            f"scale assumed ({ppm:g} px/m): give px_per_m, or turn on ocr to read a scale bar")


def _scale_note(p: FloorplanParams, ppm: float) -> str:
    return f"{ppm:g} px/m" + ("" if p.px_per_m else " (assumed: px_per_m not given)")
