"""The floor-plan extraction's parameters (`FloorplanParams`), apart from the pipeline so
the ``floorplan`` plugin can declare them to the registry without importing the image
stack (scipy, shapely, OpenCV) at start-up."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from signloc.errors import SignlocError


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
    from signloc.mapping.floorplan.preprocess import parse_color

    parse_color(value, key="map_source.walkable_color")  # SignlocError naming the key
    return value


def _footprint(value: Any) -> Any:
    if value is None:
        return None
    import numpy as np

    try:
        fp = np.asarray(value, np.float64)
        ok = fp.ndim == 2 and fp.shape[1] == 2 and len(fp) >= 3 and np.isfinite(fp).all()
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"must be a polygon [[x, y], ...] of at least 3 image pixels, got {value!r}")
    return value


def _no_vlm(value: bool) -> bool:
    if value:
        raise ValueError("the floor-plan VLM review does not exist (vlm is kept only so older "
                         "configs with vlm = false load); set vlm = false or leave it out")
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
    ``stroke_run_m`` (an edge may cross a stroke drawn on walkable space — a door swing, a
    fire door, a stair tread — but not run over one for longer than this),
    ``exterior_simplify_m``, ``merge_max_m`` (skeleton junctions closer than the corridor's
    half-width are merged into one, but never ones farther apart than this: in a hall the
    half-width is metres, and merging there makes a star of long edges through walls).
    Outside: ``outside_gap_m`` (openings of the outer contour up to this width — double
    doors, arcades, open walkways — do not let the outside in), ``crop_span_m`` (where walls
    run into the image edge no more than this apart, the plan is cropped there: the edge
    closes the outline and a corridor cut by it stays walkable), ``footprint_px`` (the
    building's outline as [[x, y], ...] pixels of the image — a user polygon, or the
    registered OSM footprint drawn into the image: replaces the outline found in the
    drawing).
    ``outline_walls`` (fill wall outlines left open — for wall-only CAD renderings; on full
    CAD sheets it also fills furniture channels and cuts corridors: false by default;
    "auto" = when the plan is downscaled more than 2×). ``double_walls`` (fill walls drawn
    as two parallel thin outlines with blank paper between, a wall-thickness apart — CAD
    drawings; "auto", the default: when the plan is downscaled more than 2×, as CAD
    sheets are; true on a CAD plan drawn at the working resolution).
    Symbols: ``stairs`` (detect hatching), ``lifts`` (detect the crossed-box symbol),
    ``stair_min_lines``, ``door_swings`` (find doors from their swing symbol — a leaf and
    a quarter-circle arc — also where the wall shows no gap), ``door_swing_min_m`` /
    ``door_swing_max_m`` (the leaf lengths looked for, 0.3–2 m; min ≤ max). ``assume_doors``: which rooms without a drawn opening that share a
    wall with a corridor get an assumed door: ``"labelled"`` (default: named rooms,
    stairs and lifts; when no text was read at all, every room), ``"all"`` or ``"none"`` —
    an unnamed closed box is more often a shaft or a void than a room with an undrawn door.
    Optional step: ``ocr`` (run the text spotter ``ocr_plugin`` with ``ocr_params``: labels
    and text removal). ``vlm`` and ``vlm_params`` only load older configs: the VLM review
    was never built, so ``vlm`` must be false.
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
    stroke_run_m: Positive = 0.2
    exterior_simplify_m: Number = 0.5
    outside_gap_m: Number = 8.0
    crop_span_m: Number = 15.0
    footprint_px: Annotated[Any, AfterValidator(_footprint)] = None
    outline_walls: Literal[True, False, "auto"] = False
    double_walls: Literal[True, False, "auto"] = "auto"
    stairs: bool = True
    lifts: bool = True
    stair_min_lines: int = 4
    assume_doors: Literal["labelled", "all", "none"] = "labelled"
    ocr: bool = False
    ocr_plugin: str = "ppocr"
    ocr_params: dict[str, Any] = Field(default_factory=dict)
    vlm: Annotated[bool, AfterValidator(_no_vlm)] = False
    vlm_params: dict[str, Any] = Field(default_factory=dict)
    # centre lines (issue 9, graph side): skeleton junctions closer than their half-width
    # are merged, but never farther apart than this (in a hall: no star of long edges)
    merge_max_m: Positive = 2.0
    # doors from their swing symbol (leaf + quarter arc), leaves this long (metres)
    door_swings: bool = True
    door_swing_min_m: Annotated[float, Field(strict=True, ge=0.3, le=2.0)] = 0.6
    # validated with its default too, so that a min above the default max is refused
    door_swing_max_m: Annotated[float, Field(strict=True, ge=0.3, le=2.0, validate_default=True)] = 1.2

    @field_validator("door_swing_max_m")
    @classmethod
    def _swing_range(cls, v: float, info: ValidationInfo) -> float:
        lo = info.data.get("door_swing_min_m")
        if lo is not None and v < lo:
            raise ValueError(f"must be at least door_swing_min_m ({lo:g}), got {v:g}")
        return v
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
