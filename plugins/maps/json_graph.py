"""Map source for the native signloc graph JSON (``.json``, ``.json.gz``)."""

from __future__ import annotations

from pathlib import Path

from signloc import hookimpl
from signloc.graph import NavGraph
from signloc.graph.io_json import read_json
from signloc.plugin_params import PluginParams


class JsonGraphSource:
    """signloc graph JSON (node-link with a signloc_format field)."""

    suffixes: tuple[str, ...] = (".json", ".json.gz")

    def sniff(self, path: Path) -> bool:
        return True

    def load(self, path: Path) -> NavGraph:
        return read_json(path)


class JsonGraphParams(PluginParams):
    """No parameters."""


@hookimpl
def register_map_sources(register):
    register("json", JsonGraphSource, params=JsonGraphParams)
