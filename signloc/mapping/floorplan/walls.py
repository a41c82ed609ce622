"""The first stages of a floor-plan extraction: working raster → walkable colour → walls.

`wall_mask` runs them on an image; `extract_floor` runs the same stage functions (with
text boxes from OCR in between), and the web editor's wall check
(`signloc.webapp.plans.Plan.walls`) uses `wall_mask`, so both see the same walls.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from signloc.mapping.floorplan import preprocess as pre
from signloc.mapping.floorplan.areas import _cv_morph

if TYPE_CHECKING:
    from signloc.mapping.floorplan.pipeline import FloorplanParams

Colour = tuple[int, int, int]


@dataclass
class Walkable:
    """The walkable (corridor) colour of a plan and its mask; both None on line plans."""

    color: Colour | None
    mask: np.ndarray | None


@dataclass
class WallMask:
    """A plan's working raster, walkable colour, strokes (`lines`) and `walls` (bool H×W)."""

    raster: pre.Raster
    walkable: Walkable
    lines: np.ndarray
    walls: np.ndarray


def working_raster(rgb: np.ndarray, px_per_m: float, p: FloorplanParams) -> pre.Raster:
    """The plan at the working resolution of `p` (`px_per_m`: of the given image)."""
    return pre.working_raster(rgb, px_per_m, p.work_px_per_m, p.max_pixels, p.ink_threshold)


def walkable_colour(raster: pre.Raster, p: FloorplanParams) -> Walkable:
    """The walkable colour (`p.walkable_color`: detected for "auto", none for "none",
    else the given colour) and its mask on `raster`."""
    wc = p.walkable_color
    color: Colour | None = None
    if isinstance(wc, str) and wc.lower() == "auto":
        color = pre.detect_walkable_color(raster.rgb, raster.ink, raster.px_per_m, p.color_tol)
    elif not (wc is None or (isinstance(wc, str) and wc.lower() == "none")):
        color = pre.parse_color(wc, key="map_source.walkable_color")
    return Walkable(color, walkable_mask(raster, color, p.color_tol))


def walkable_mask(raster: pre.Raster, color: Colour | None, tol: float,
                  bridge_m: float = 0.25) -> np.ndarray | None:
    """The walkable-colour mask, closed over thin strokes drawn across it (fire doors,
    door swings, segment lines: at room-finder scales every stroke is wall-thick)."""
    if color is None:
        return None
    return pre.bridge_strokes(pre.color_mask(raster.rgb, color, tol), raster.ink,
                              raster.px_per_m, bridge_m)


def ink_walls(raster: pre.Raster, walkable: np.ndarray | None, p: FloorplanParams,
              text_quads: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lines, walls) of `raster` (`pre.walls_from_ink`, text boxes erased), less the
    walkable colour's inside (a saturated corridor fill is no wall)."""
    lines, walls = pre.walls_from_ink(raster.ink, raster.px_per_m, p.wall_min_thickness_m,
                                      p.wall_max_thickness_m, p.clutter_m, text_quads,
                                      raster.scale, outline_walls=p.outline_walls,
                                      double_walls=p.double_walls)
    if walkable is not None:
        walls &= ~_cv_morph(walkable, "erode", 1.0)
    return lines, walls


def wall_mask(image: str | Path | np.ndarray, px_per_m: float,
              params: FloorplanParams | dict[str, Any] | None = None) -> WallMask:
    """The walls of a plan image (a path or an RGB array at `px_per_m`) as `extract_floor`
    finds them without OCR: working raster, walkable colour, walls."""
    from signloc.mapping.floorplan.pipeline import FloorplanParams

    p = params if isinstance(params, FloorplanParams) else FloorplanParams.from_dict(params)
    rgb = (pre.load_rgb(image) if not isinstance(image, np.ndarray)
           else np.ascontiguousarray(image[..., :3]))
    raster = working_raster(rgb, float(px_per_m), p)
    del rgb
    walkable = walkable_colour(raster, p)
    lines, walls = ink_walls(raster, walkable.mask, p)
    return WallMask(raster, walkable, lines, walls)
