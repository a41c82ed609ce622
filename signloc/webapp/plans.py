"""Floor-plan images under the graph: where each pixel lies in graph coordinates.

A plan maps image pixels (column u, row v) to graph x/y by an affine transform
``[[a, b, c], [d, e, f]]`` (x = a·u + b·v + c, y = d·u + e·v + f). A lone plan with a
scale (``--plan IMAGE --px-per-m P``) puts pixel (0, 0) at the origin, x east, y north;
a venue's plans use the registration its map build found (floor frame then similarity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from signloc.errors import SignlocError

IMAGE_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
               ".webp": "image/webp", ".gif": "image/gif"}


@dataclass
class Plan:
    """One floor-plan image and its pixel → graph transform."""

    path: Path
    affine: np.ndarray  # (2, 3)
    width: int
    height: int
    layer: str | None = None  # None: under every layer
    px_per_m: float | None = None
    attrs: dict[str, Any] = field(default_factory=dict)  # floor/building of nodes drawn on it
    _walls: np.ndarray | None = field(default=None, repr=False)

    def to_json(self, i: int) -> dict[str, Any]:
        return {"id": i, "url": f"api/plan/{i}", "name": self.path.name, "layer": self.layer,
                "attrs": self.attrs,
                "width": self.width, "height": self.height,
                "affine": [[float(v) for v in row] for row in self.affine]}

    @property
    def media_type(self) -> str:
        return IMAGE_TYPES.get(self.path.suffix.lower(), "application/octet-stream")

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        m = np.vstack([self.affine, [0.0, 0.0, 1.0]])
        inv = np.linalg.inv(m)
        p = np.asarray(xy, np.float64).reshape(-1, 2)
        return p @ inv[:2, :2].T + inv[:2, 2]

    def walls(self) -> np.ndarray | None:
        """The wall mask (bool, at the floor-plan pipeline's working resolution) found as
        `extract_floor` finds it: thick strokes, less the plan's walkable colour (venue maps
        fill corridors with a saturated colour that would otherwise count as ink); None when
        the scale is unknown."""
        if self._walls is None and self.px_per_m:
            from signloc.mapping.floorplan import FloorplanParams
            from signloc.mapping.floorplan.walls import wall_mask

            p = FloorplanParams()
            wm = wall_mask(self.path, self.px_per_m, p)
            q = wm.raster.px_per_m
            walls = wm.walls & ~_fill_rims(wm.raster.rgb, q)
            self._walls = walls & ~_thick(walls, p.wall_max_thickness_m * q)
            self._wall_scale = wm.raster.scale
        return self._walls

    def on_wall(self, xy: np.ndarray) -> np.ndarray | None:
        walls = self.walls()
        if walls is None:
            return None
        px = self.to_pixels(xy) * self._wall_scale
        c = np.round(px[:, 0]).astype(int)
        r = np.round(px[:, 1]).astype(int)
        inside = (c >= 0) & (r >= 0) & (c < walls.shape[1]) & (r < walls.shape[0])
        hit = np.zeros(len(px), bool)
        hit[inside] = walls[r[inside], c[inside]]
        return hit


def _fill_rims(rgb: np.ndarray, px_per_m: float, px: int = 3) -> np.ndarray:
    """Chromatic pixels at the rim of a bright fill (the darker anti-aliased edge and
    lettering of a yellow corridor): the fill itself is not ink, so its rim would otherwise
    read as a thin wall along every corridor."""
    from scipy import ndimage as ndi

    from signloc.mapping.floorplan import preprocess as pre

    mx = rgb.max(axis=2).astype(np.int16)
    chroma = (mx - rgb.min(axis=2)) > 0.18 * np.maximum(mx, 1)
    return ndi.binary_dilation(pre.light_fill(rgb, px_per_m), iterations=px) & chroma


def _thick(mask: np.ndarray, max_width_px: float) -> np.ndarray:
    """Parts of `mask` thicker than `max_width_px`: filled areas (a corridor colour the
    walkable-colour detection missed, solid blocks), not walls, which are thinner."""
    import cv2

    r = int(np.ceil(max_width_px / 2)) + 1
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    opened = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, disk)
    return cv2.dilate(opened, np.ones((3, 3), np.uint8)).astype(bool)


def image_size(path: Path) -> tuple[int, int]:
    from PIL import Image, UnidentifiedImageError

    if path.suffix.lower() not in IMAGE_TYPES:
        raise SignlocError(f"not a plan image the browser can show (use one of "
                           f"{', '.join(sorted(IMAGE_TYPES))})", path=path)
    try:
        with Image.open(path) as im:
            return im.size
    except FileNotFoundError:
        raise SignlocError("file not found", path=path) from None
    except (UnidentifiedImageError, OSError) as exc:
        raise SignlocError(f"not a readable image ({exc})", path=path) from None


def lone_plan(path: Path, px_per_m: float, layer: str | None = None) -> Plan:
    """A plan at `px_per_m` with pixel (0, 0) at the origin (x east, y north)."""
    if not (math.isfinite(px_per_m) and px_per_m > 0):
        raise SignlocError(f"--px-per-m must be a positive number, got {px_per_m}")
    w, h = image_size(path)
    s = 1.0 / px_per_m
    return Plan(path.resolve(), np.array([[s, 0.0, 0.0], [0.0, -s, 0.0]]), w, h, layer, px_per_m,
                attrs={"floor": layer} if layer else {})


def venue_plans(venue_path: Path) -> tuple[list[Plan], list[str]]:
    """The image floors of a venue manifest placed as its map build registers them.

    Runs the venue's build (floor extraction and registration) to learn each plan's frame;
    returns the plans and the build's warnings (floors that failed are left out).
    """
    from signloc.mapping.floorplan.graph_build import Frame
    from signloc.mapping.registration import Similarity
    from signloc.mapping.venue import build_venue, load_venue

    venue = load_venue(venue_path)
    result = build_venue(venue)
    plans, notes = [], []
    for fr in result.floors:
        if fr.file is None:
            continue
        f = Path(fr.file)
        if f.suffix.lower() not in IMAGE_TYPES:
            continue
        meta = fr.graph.meta if fr.graph is not None else {}
        reg = fr.registration or {}
        if not fr.ok or not meta.get("px_per_m") or not reg:
            notes.append(f"{fr.building}/{fr.floor}: no registered plan ({fr.problem or 'no frame'})")
            continue
        ox, oy = meta.get("origin") or (0.0, 0.0)
        frame = Frame(float(meta["px_per_m"]), float(meta.get("north_deg") or 0.0),
                      (float(ox), float(oy)))
        tx, ty = reg.get("translation") or (0.0, 0.0)
        sim = Similarity(theta=math.radians(float(reg.get("rotation_deg", 0.0))),
                         scale=float(reg.get("scale", 1.0)), tx=float(tx), ty=float(ty),
                         mirror=bool(reg.get("mirror", False)))
        base = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        w0, wu, wv = sim.apply(frame.xy(base))
        affine = np.array([[wu[0] - w0[0], wv[0] - w0[0], w0[0]],
                           [wu[1] - w0[1], wv[1] - w0[1], w0[1]]])
        w, h = image_size(f)
        key = f"{fr.building}/{fr.floor}"  # the floor attribute of stitched nodes
        plans.append(Plan(f.resolve(), affine, w, h, key, float(meta["px_per_m"]),
                          attrs={"floor": key, "building": fr.building}))
    return plans, notes + list(result.warnings)
