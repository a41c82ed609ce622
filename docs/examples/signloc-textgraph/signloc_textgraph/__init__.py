"""Example third-party map source: the made-up ``.tgraph`` text format.

    # comment
    node <id> <kind> <x> <y> [<z>] [label words...]
    path <id> <id>

Each ``path`` line adds a walkable path both ways.
"""

from __future__ import annotations

from pathlib import Path

from signloc import hookimpl
from signloc.errors import SignlocError
from signloc.graph import NavGraph
from signloc.plugin_params import Field, PluginParams


class TextGraphParams(PluginParams):
    """The ``[map_source]`` parameters of ``textgraph``."""

    default_z: float = Field(0.0, description="height (metres) of nodes written without z")


class TextGraphSource:
    """Plain-text graph (.tgraph): node and path lines."""

    suffixes = (".tgraph",)

    def __init__(self, default_z: float = 0.0) -> None:
        self.default_z = default_z

    def sniff(self, path: Path) -> bool:
        return True

    def load(self, path: Path) -> NavGraph:
        graph = NavGraph(meta={"source": path.name})
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            words = line.split("#", 1)[0].split()
            if not words:
                continue
            try:
                if words[0] == "node":
                    nid, kind, x, y = words[1], words[2], float(words[3]), float(words[4])
                    rest = words[5:]
                    z = self.default_z
                    if rest:
                        try:
                            z, rest = float(rest[0]), rest[1:]
                        except ValueError:
                            pass
                    graph.add_node(nid, kind, (x, y, z), label=" ".join(rest) or None)
                elif words[0] == "path":
                    graph.add_path(words[1], words[2])
                else:
                    raise ValueError(f"unknown record {words[0]!r}")
            except (IndexError, ValueError) as exc:
                raise SignlocError(str(exc), path=path, line=lineno) from None
        return graph


@hookimpl
def register_map_sources(register):
    register("textgraph", TextGraphSource, params=TextGraphParams)
