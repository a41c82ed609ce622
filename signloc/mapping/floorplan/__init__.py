"""Floor-plan images → the navigation graph of one floor (the paper's polygon-space extraction).

Stages (one module each): `preprocess` (image loading, compositing, downscaling, colour
clustering, binarization, text/clutter removal), `areas` (enclosed areas as polygons and
their classification into traversable spaces and rooms), `skeleton` (centre lines as a
pixel graph, pruned and simplified), `portals` (doors, stairs, lifts), `graph_build`
(metric frame, nodes and edges), `pipeline` (`extract_floor`, which runs them all).
"""

from signloc.mapping.floorplan.pipeline import FloorplanParams, extract_floor

__all__ = ["FloorplanParams", "extract_floor"]
