"""The five plugin slots (docs/architecture.md §2) as typed interfaces, and the one table
(`SLOT_TABLE`) that says, per slot, its protocol, its registration hook and its default plugin.

A plugin implements one of these protocols and registers a factory for it through the
hooks of `signloc.hookspecs`, with a parameter model (`signloc.plugin_params.PluginParams`).
The registry validates the plugin's config table against the model and calls the factory
with the model's fields as keyword arguments plus the context it names (`CONTEXT`); the
object it makes is checked against the slot's protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from signloc.types import Cue, SignRegion, TextBox

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph
    from signloc.particles import Particles

#: Keyword arguments a factory may take that are not config parameters: the graph being
#: localized on, the folder of the config file, the `signloc.config.Config` itself.
CONTEXT: tuple[str, ...] = ("graph", "base_dir", "config")


@runtime_checkable
class MapSource(Protocol):
    """Reads a map file into a `NavGraph` (a whole graph or the pieces of one floor/area).

    ``suffixes`` lists the file name endings it handles (".json", ".osm.bz2");
    `sniff` may look inside a file to claim formats that share an ending.
    """

    suffixes: tuple[str, ...]

    def sniff(self, path: Path) -> bool: ...

    def load(self, path: Path) -> NavGraph: ...


@runtime_checkable
class TextSpotter(Protocol):
    """Finds text in an image (H×W×3 uint8, BGR as OpenCV reads it).

    A spotter may also offer ``refine(image, texts) -> list[TextBox]``: a second, closer
    read of the frame given the first read's lines. The sign pipeline calls it (when
    present) only on frames the shortlist keeps; it is optional, so it is not part of the
    protocol that `create()` checks. When ``refine`` takes a ``panels`` keyword and the
    sign detector offers ``panel_around(image, line, height, window, read=None)`` (the
    sign panel behind a text line, by the detector's colour rule), the pipeline passes it."""

    def spot(self, image: np.ndarray) -> list[TextBox]: ...


@runtime_checkable
class SignDetector(Protocol):
    """Finds candidate sign regions in an image, given the text already spotted in it."""

    def detect(self, image: np.ndarray, texts: list[TextBox]) -> list[SignRegion]: ...


@runtime_checkable
class SignParser(Protocol):
    """Turns one sign (the crop and the text inside it) into navigational cues.

    ``context`` carries at least ``image_name`` (str) and ``labels`` (the graph's place
    labels, for prompts and snapping; empty without a graph); the pipeline also passes
    ``graph``, ``frame`` (the whole image) and ``crop_origin`` ((x, y) of the crop in it).
    Parsers ignore keys they do not use.
    """

    def parse(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]: ...


@runtime_checkable
class MotionModel(Protocol):
    """Moves particles for one motion event (`action` or `odometry`, docs/architecture.md §5).

    Factories receive ``graph`` (the `NavGraph`) as a keyword argument.
    ``events`` names the event types it handles. ``move`` must not change the model's own
    tables in place: the service builds one model per graph and gives every session a shallow
    copy of it (signloc/service/shared.py).
    """

    events: tuple[str, ...]

    def move(self, particles: Particles, event: dict[str, Any], rng: np.random.Generator) -> Particles: ...


@dataclass(frozen=True)
class Slot:
    """One plugin slot: its config table name, protocol, pluggy hook and default plugin."""

    name: str
    protocol: type
    hook: str
    default: str

    @property
    def title(self) -> str:
        """The slot as words ("text spotter")."""
        return self.name.replace("_", " ")


SLOT_TABLE: tuple[Slot, ...] = (
    # "auto": the map source whose suffixes and sniff() claim the file (signloc.graph.load)
    Slot("map_source", MapSource, "register_map_sources", "auto"),
    Slot("text_spotter", TextSpotter, "register_text_spotters", "ppocr"),
    Slot("sign_detector", SignDetector, "register_sign_detectors", "text-cluster"),
    # mock (ground truth from an annotation file) only when named
    Slot("sign_parser", SignParser, "register_sign_parsers", "offline"),
    Slot("motion_model", MotionModel, "register_motion_models", "topological"),
)

#: slot name → Slot
SLOT_BY_NAME: dict[str, Slot] = {s.name: s for s in SLOT_TABLE}
SLOTS: tuple[str, ...] = tuple(SLOT_BY_NAME)


def protocol_members(protocol: type) -> tuple[str, ...]:
    """The attributes and methods an object needs to satisfy `protocol`."""
    names = [n for n in getattr(protocol, "__annotations__", {}) if not n.startswith("_")]
    names += [n for n, v in vars(protocol).items() if callable(v) and not n.startswith("_")]
    return tuple(dict.fromkeys(names))


def missing_members(obj: Any, protocol: type) -> list[str]:
    """The members of `protocol` that `obj` lacks (methods must be callable)."""
    missing = []
    for name in protocol_members(protocol):
        want_callable = callable(vars(protocol).get(name))
        if not hasattr(obj, name) or (want_callable and not callable(getattr(obj, name))):
            missing.append(name)
    return missing
