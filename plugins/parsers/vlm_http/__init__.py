"""Sign parser ``vlm-http``: a VLM behind any OpenAI-compatible chat-completions server.

The sign crop goes to the model as a base64 data URL with a prompt asking for JSON
(``{"cues": [{"label": ..., "direction": ...}]}``, directions from docs/architecture.md §3), the
OCR lines read inside the sign and — when the graph's labels are known — the place
names most similar to them. The model is sampled ``samples`` times (iterative
prompting, as in the paper) and the answers become an empirical distribution over
directions per label (`signloc.signs.cues.empirical_cues`). Transport, retries,
fallbacks and the cache live in `signloc.vlm.VlmClient`; the prompt in `.prompt`, the
reading of answers in `.answers`; the config keys are the fields of `VlmParserSettings`.

OCR hints: with ``include_ocr`` the lines the text spotter read go into the prompt with
their boxes (pixels of the image as sent), a common way to make a VLM read small text
reliably. ``mode = "hybrid"``: the offline parser (``offline_parser``, default
``offline``) reads the sign first and its cues go into the prompt to be checked and
completed by the VLM; if the VLM cannot be reached or gives no usable answer, the
offline cues are returned (with a warning) instead of failing the frame.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator
from signloc_plugins.parsers.vlm_http.answers import CUE_SCHEMA, parse_answer
from signloc_plugins.parsers.vlm_http.prompt import (
    DEFAULT_INSTRUCTIONS,
    build_prompt,
    candidate_labels,
    reading_order,
)

from signloc import hookimpl
from signloc.errors import SignlocError
from signloc.signs.cues import empirical_cues
from signloc.types import Cue, TextBox
from signloc.vlm import VlmClient, VlmError, VlmSettings
from signloc.vlm.settings import model_signature

__all__ = ["CUE_SCHEMA", "DEFAULT_INSTRUCTIONS", "VlmHttpParser", "VlmParserSettings", "build_prompt",
           "candidate_labels", "parse_answer"]

log = logging.getLogger(__name__)


class VlmParserSettings(VlmSettings):
    """The ``[sign_parser]`` keys of ``vlm-http``: the client's (`signloc.vlm.VlmSettings`)
    with a local default server, and how signs are sampled and prompted."""

    base_url: str = "http://127.0.0.1:8000/v1"
    model: str = Field("", validate_default=True)
    samples: int = Field(5, ge=1, description="answers per sign (iterative prompting)")
    min_support: float = Field(0.5, ge=0.0, le=1.0, description="share of samples a label needs")
    label_merge: float = Field(0.85, gt=0.0, le=1.0, description="similarity at which labels are one")
    spread: float = Field(0.0, ge=0.0, lt=1.0, description="probability spread to the other directions")
    max_labels: int = Field(40, ge=0, description="map labels listed in the prompt")
    include_ocr: bool = Field(True, description="put the OCR lines into the prompt")
    image_format: Literal["png", "jpg", "jpeg"] = "png"
    max_side: int = Field(1024, ge=0, description="longest side of the image sent (pixels; 0: as is)")
    instructions: str = Field("", description="replaces the default instructions")
    ocr_boxes: bool = Field(True, description="give each OCR line its box")
    mode: Literal["vlm", "hybrid"] = Field("vlm", description="hybrid: check the offline parser's cues")
    offline_parser: str = Field("offline", description="the sign parser hybrid mode checks")

    @field_validator("image_format", mode="before")
    @classmethod
    def _lower(cls, value: Any) -> Any:
        return value.lower() if isinstance(value, str) else value


class VlmHttpParser:
    """Parse a sign with a VLM over HTTP (OpenAI-compatible chat completions), sampled
    several times into direction distributions.

    Give it `VlmParserSettings`, or its keys as keywords (as the registry does from the
    config table); ``base_dir`` is the config file's folder (a relative ``cache_dir``
    is taken from there), ``sleep`` is for tests.
    """

    def __init__(self, settings: VlmParserSettings | None = None, /, *,
                 sleep: Callable[[float], None] | None = None,
                 base_dir: str | os.PathLike[str] | None = None, **params: Any) -> None:
        if settings is None:
            settings = VlmParserSettings.parse(params)
        elif params:
            raise TypeError("give either VlmParserSettings or keywords, not both")
        self.settings = s = settings.resolved(base_dir)
        self.client = VlmClient(s, sleep=sleep)
        self.instructions = s.instructions.strip() or DEFAULT_INSTRUCTIONS
        self._offline: Any = None
        #: What the last `parse` did: samples asked/valid, requests sent, cache hit.
        self.last: dict[str, Any] = {}

    @property
    def samples(self) -> int:
        return self.settings.samples

    def __repr__(self) -> str:
        return f"VlmHttpParser(samples={self.samples}, client={self.client!r})"

    def prompt_for(self, texts: list[TextBox], context: Mapping[str, Any], draft: list[Cue] | None = None,
                   crop_size: tuple[int, int] | None = None) -> str:
        """The prompt `parse` would send for this sign (`crop_size`: (width, height) of the
        crop, for the OCR boxes; `draft`: the offline cues to check, hybrid mode)."""
        scale = size = None
        s = self.settings
        if s.ocr_boxes and crop_size is not None and min(crop_size) > 0:
            scale = min(1.0, s.max_side / max(crop_size)) if s.max_side else 1.0
            size = (max(1, round(crop_size[0] * scale)), max(1, round(crop_size[1] * scale)))
        lines = reading_order(texts, scale) if s.include_ocr else []
        plain = reading_order(texts) if s.include_ocr else []
        cands = candidate_labels(context.get("labels"), plain, s.max_labels)
        return build_prompt(lines, cands, self.instructions, draft=draft, size=size if lines else None)

    def _draft(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """The offline parser's cues (hybrid mode); the parser is created once, by name."""
        if self._offline is None:
            from signloc.registry import get_registry

            self._offline = get_registry().create("sign_parser", self.settings.offline_parser)
        return list(self._offline.parse(crop, texts, context))

    def parse(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """Cues of one sign. Raises `signloc.vlm.VlmError` when the server cannot be
        used or none of its answers holds a cue list."""
        context = context or {}
        draft = self._draft(crop, texts, context) if self.settings.mode == "hybrid" else None
        size = (int(crop.shape[1]), int(crop.shape[0])) if isinstance(crop, np.ndarray) and crop.ndim >= 2 else None
        prompt = self.prompt_for(texts, context, draft=draft, crop_size=size)
        try:
            return self._ask(prompt, crop, context)
        except VlmError as exc:
            if draft is None:
                raise
            log.warning("VLM check of %s failed (%s); using the offline cues",
                        context.get("image_name", "a sign"), exc.problem)
            self.last = {"image": context.get("image_name"), "fallback": "offline", "error": str(exc)}
            return draft

    def _ask(self, prompt: str, crop: np.ndarray, context: dict[str, Any]) -> list[Cue]:
        """Sample the VLM and turn its answers into cues (raises `VlmError`)."""
        s = self.settings
        try:
            result = self.client.complete(prompt, image=crop, image_format=s.image_format, max_side=s.max_side,
                                          samples=s.samples, schema=CUE_SCHEMA, schema_name="sign_cues")
        except ValueError as exc:  # the crop is not an image (empty, wrong type)
            raise SignlocError(f"cannot send the sign crop of {context.get('image_name') or 'an image'} "
                               f"to the VLM: {exc}", key="sign_parser") from None
        readings = [parse_answer(t) for t in result.texts]
        valid = sum(r is not None for r in readings)
        self.last = {"image": context.get("image_name"), "samples": len(readings), "valid": valid,
                     "requests": result.requests, "cached": result.from_cache}
        if valid == 0:
            excerpt = " ".join((result.texts[0] if result.texts else "").split())[:120]
            hint = (f" (first: {excerpt!r})" if excerpt else
                    " (all answers were empty; a reasoning model may need a larger max_tokens)")
            raise VlmError(
                f"VLM at {self.client.host} gave no usable answer in {len(readings)} sample(s){hint}",
                host=self.client.host, reason="unusable answer",
            )
        if valid < len(readings):
            log.info("%d of %d VLM answers for %s held no cue list; using the other %d",
                     len(readings) - valid, len(readings), context.get("image_name", "a sign"), valid)
        cues = empirical_cues(readings, min_support=s.min_support, merge_threshold=s.label_merge,
                              smoothing=s.spread)
        log.debug("VLM cues for %s: %s", context.get("image_name", "a sign"),
                  [(c.label, c.directions) for c in cues])
        return cues

    def close(self) -> None:
        self.client.close()


#: The registry reads the config keys (and their defaults) from here.
VlmHttpParser.__signature__ = model_signature(VlmParserSettings, sleep=None, base_dir=None)  # type: ignore[attr-defined]


@hookimpl
def register_sign_parsers(register):
    register("vlm-http", VlmHttpParser, params=VlmParserSettings,
             description="VLM over HTTP (OpenAI-compatible chat completions), sampled into distributions")
