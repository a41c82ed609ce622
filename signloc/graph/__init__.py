"""The navigation graph: model, file formats, routing."""

from signloc.graph.model import (
    EDGE_KINDS,
    NODE_KINDS,
    TRAVERSABLE_KINDS,
    VERTICAL_CATEGORIES,
    NavGraph,
)

__all__ = ["EDGE_KINDS", "NODE_KINDS", "TRAVERSABLE_KINDS", "VERTICAL_CATEGORIES", "NavGraph"]
