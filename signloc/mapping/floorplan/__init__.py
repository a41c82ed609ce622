"""Floor-plan images → the navigation graph of one floor (the paper's polygon-space extraction).

Stages (one module each): `preprocess` (image loading, compositing, downscaling, colour
clustering, binarization, text/clutter removal), `walls` (working raster → walkable colour
→ wall mask: `wall_mask`, also used by the web editor), `areas` (enclosed areas as
polygons and their classification into traversable spaces and rooms), `skeleton` (centre
lines as a pixel graph, pruned and simplified), `portals` (doors, stairs, lifts),
`graph_build` (metric frame, nodes and edges, the final wall check), `assemble` (places,
portals and stairs into the floor's graph), `pipeline` (`extract_floor`, which runs the
stages in order).
"""

from typing import Any

from signloc.mapping.floorplan.params import FloorplanParams

__all__ = ["FloorplanParams", "extract_floor"]


def __getattr__(name: str) -> Any:
    if name == "extract_floor":  # the pipeline imports the image stack: only when used
        from signloc.mapping.floorplan.pipeline import extract_floor

        return extract_floor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
