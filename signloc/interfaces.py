"""The five plugin slots (DESIGN.md §2) as typed interfaces.

A plugin implements one of these protocols and registers a factory for it through the
hooks of `signloc.hookspecs`. Factories are called with the parameters of the plugin's
config table as keyword arguments (plus the keyword-only context documented per slot).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from signloc.types import Cue, SignRegion, TextBox

if TYPE_CHECKING:
    from signloc.graph.model import NavGraph
    from signloc.particles import Particles


SLOTS: tuple[str, ...] = ("map_source", "text_spotter", "sign_detector", "sign_parser", "motion_model")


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
    """Finds text in an image (H×W×3 uint8, BGR as OpenCV reads it)."""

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
    """Moves particles for one motion event (`action` or `odometry`, DESIGN.md §5).

    Factories receive ``graph`` (the `NavGraph`) as a keyword argument.
    ``events`` names the event types it handles.
    """

    events: tuple[str, ...]

    def move(self, particles: Particles, event: dict[str, Any], rng: np.random.Generator) -> Particles: ...
