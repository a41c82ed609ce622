"""Map source ``floorplan``: a floor-plan or venue-map image → the NavGraph of one floor.

A thin plugin over `signloc.mapping.floorplan`; its parameters are those of
`FloorplanParams` (see docs/floorplans.md), e.g. ``px_per_m``, ``north_deg``, ``z``,
``floor``, ``walkable_color``, ``ocr``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from signloc import hookimpl
from signloc.graph import NavGraph
from signloc.mapping.floorplan.params import FloorplanParams

if TYPE_CHECKING:
    from signloc.mapping.floorplan.pipeline import Extraction


class FloorplanSource:
    """Floor plans and venue maps (PNG/JPEG/TIFF) → graph of one floor (polygon space)."""

    suffixes: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".tif", ".tiff")

    def __init__(self, spotter: Any = None, **params: Any) -> None:
        self.params = FloorplanParams.from_dict(params)
        self.spotter = spotter
        self.last: Extraction | None = None  # the last Extraction (masks, polygons, timings) for plots

    def sniff(self, path: Path) -> bool:
        with open(path, "rb") as f:
            head = f.read(8)
        return head.startswith((b"\x89PNG", b"\xff\xd8", b"II*\x00", b"MM\x00*"))

    def load(self, path: Path) -> NavGraph:
        from signloc.mapping.floorplan import extract_floor

        self.last = extract_floor(Path(path), self.params, spotter=self.spotter)
        return self.last.graph


@hookimpl
def register_map_sources(register):
    register("floorplan", FloorplanSource, params=FloorplanParams)
