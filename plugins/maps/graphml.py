"""Map source for GraphML graphs written by signloc (``.graphml``)."""

from __future__ import annotations

from pathlib import Path

from signloc import hookimpl
from signloc.graph import NavGraph
from signloc.graph.io_graphml import read_graphml
from signloc.plugin_params import PluginParams


class GraphMLSource:
    """GraphML exported by signloc (pos as x/y/z, lists as JSON text)."""

    suffixes: tuple[str, ...] = (".graphml",)

    def sniff(self, path: Path) -> bool:
        return True

    def load(self, path: Path) -> NavGraph:
        return read_graphml(path)


class GraphMLParams(PluginParams):
    """No parameters."""


@hookimpl
def register_map_sources(register):
    register("graphml", GraphMLSource, params=GraphMLParams)
