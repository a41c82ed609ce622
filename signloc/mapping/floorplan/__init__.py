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

from signloc.mapping.floorplan.pipeline import FloorplanParams, extract_floor

__all__ = ["FloorplanParams", "extract_floor"]
