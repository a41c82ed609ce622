"""Sign parser ``mock``: cues read from a sign annotation file (docs/architecture.md §6b).

For tests, and for evaluating the localizer with ground-truth sign parsing: the cues of
an image are looked up by ``context["image_name"]`` (exact name, then file name, then
a unique path tail). ``spread`` moves that share of each cue's probability to the two
neighbouring directions, to mimic a parser that is sure of the label but not quite of
the arrow. Without annotations (no file configured) or for an image not in the file,
it returns no cues. A relative ``annotations`` path is taken relative to the config
file (`ConfigPath`). The annotations are per image, so with ``once_per_frame`` (default)
the cues are given once per frame: further regions parsed with the same context dict
(the pipeline shares one per frame) get none, and a frame's cues are not duplicated.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.plugin_params import ConfigPath, Field, PluginParams
from signloc.signs.annotations import lookup, read_annotations
from signloc.signs.cues import one_hot_cues
from signloc.types import Cue, TextBox

log = logging.getLogger(__name__)


class MockParser:
    """Cues from an annotation file keyed by image name (ground-truth parsing)."""

    def __init__(self, annotations: str | os.PathLike[str] | None = None, spread: float = 0.0,
                 once_per_frame: bool = True) -> None:
        if isinstance(spread, bool) or not isinstance(spread, int | float) or not 0.0 <= spread < 1.0:
            raise ValueError(f"spread must be a number in [0, 1), got {spread!r}")
        self.spread = float(spread)
        self.once_per_frame = bool(once_per_frame)
        self._last: tuple[Any, str] | None = None  # (context of the frame, image name) last answered
        self.path = None
        if annotations:
            self.path = os.fspath(Path(annotations).expanduser())
        self.annotations = read_annotations(self.path) if self.path else {}
        if not self.path:
            log.debug("mock sign parser without an annotation file: it will return no cues")

    def __repr__(self) -> str:
        return f"MockParser(annotations={self.path!r}, images={len(self.annotations)}, spread={self.spread})"

    def parse(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """The annotated cues of ``context["image_name"]`` (none if it is not annotated)."""
        name = (context or {}).get("image_name")
        if not isinstance(name, str) or not name:
            log.debug("mock sign parser: no image_name in context, no cues")
            return []
        pairs = lookup(self.annotations, name)
        if pairs is None:
            log.debug("mock sign parser: %s is not in %s, no cues", name, self.path or "(no file)")
            return []
        if self.once_per_frame:
            # The pipeline parses each sign region of a frame with one shared context dict;
            # the annotations are per image, so the frame's cues are given once, not per region.
            if self._last is not None and self._last[0] is context and self._last[1] == name:
                log.debug("mock sign parser: cues of %s already given for this frame", name)
                return []
            self._last = (context, name)
        return one_hot_cues(pairs, self.spread)


class MockParams(PluginParams):
    annotations: ConfigPath | None = Field(None, description="sign annotation file (JSONL; relative "
                                           "to the config file); none: no cues")
    spread: float = Field(0.0, description="share of each cue's probability moved to the two "
                          "neighbouring directions, in [0, 1)")
    once_per_frame: bool = Field(True, description="give a frame's cues once, not per sign region")


@hookimpl
def register_sign_parsers(register):
    register("mock", MockParser, params=MockParams, description="cues from a sign annotation file (ground truth)")
