"""Sign parser ``vlm-http``: a VLM behind any OpenAI-compatible chat-completions server.

The sign crop goes to the model as a base64 data URL with a prompt asking for JSON
(``{"cues": [{"label": ..., "direction": ...}]}``, directions from DESIGN.md §3), the
OCR lines read inside the sign and — when the graph's labels are known — the place
names most similar to them. The model is sampled ``samples`` times (iterative
prompting, as in the paper) and the answers become an empirical distribution over
directions per label (`signloc.signs.cues.empirical_cues`). Transport, retries,
fallbacks and the cache live in `signloc.vlm.VlmClient`.

OCR hints: with ``include_ocr`` the lines the text spotter read go into the prompt with
their boxes (pixels of the image as sent), a common way to make a VLM read small text
reliably. ``mode = "hybrid"``: the offline parser (``offline_parser``, default
``offline``) reads the sign first and its cues go into the prompt to be checked and
completed by the VLM; if the VLM cannot be reached or gives no usable answer, the
offline cues are returned (with a warning) instead of failing the frame.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

import numpy as np

from signloc import hookimpl
from signloc.directions import ALL
from signloc.errors import SignlocError
from signloc.labels import normalize
from signloc.plugin_params import ConfigPath, Field, PluginParams
from signloc.signs.cues import SampleCues, direction_name, empirical_cues
from signloc.types import Cue, TextBox
from signloc.vlm import VlmClient, VlmError, iter_json

log = logging.getLogger(__name__)

#: The JSON schema of an answer (strict mode: every key required, nothing else).
CUE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "cues": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "label": {"type": "string"},
                    "direction": {"type": "string", "enum": list(ALL)},
                },
                "required": ["label", "direction"],
                "additionalProperties": False,
            },
        }
    },
    "required": ["cues"],
    "additionalProperties": False,
}

DEFAULT_INSTRUCTIONS = """\
The image shows a navigational (wayfinding) sign. List every destination named on the \
sign together with the direction its arrow points, as seen by a person standing in \
front of the sign and facing it.
Use exactly one of these directions for each destination:
- STRAIGHT: arrow pointing up (go straight ahead)
- STRAIGHT-LEFT / STRAIGHT-RIGHT: arrow pointing diagonally up to the left / right
- LEFT / RIGHT: arrow pointing left / right
- BACK-LEFT / BACK-RIGHT: arrow pointing diagonally down to the left / right
- BACK: arrow pointing down or backwards (go back)
- UP / DOWN: take the stairs, lift or escalator to a higher / lower floor
- LOCATIONAL: no arrow; the sign names the place where it stands ("you are here")
Several destinations may share one arrow. Copy each destination's name as written on \
the sign (without arrows, floor numbers or icons). Do not list text that is not a \
destination (opening hours, warnings, logos).
Answer with JSON only, in this form:
{"cues": [{"label": "Central Library", "direction": "LEFT"}]}
If the sign names no destination, answer {"cues": []}."""

_LABEL_KEYS = ("label", "name", "place", "destination", "location", "target", "text", "title")
_DIR_KEYS = ("direction", "directions", "dir", "arrow", "orientation", "heading")
_LIST_KEYS = ("cues", "signs", "destinations", "navigational_cues", "items", "results", "labels",
              "places", "answer", "output")
_LINE = re.compile(
    r"^\s*(?:[-*•\d.)]+\s+)?[\"']?(?P<label>[^:=\n]*?[^\s:=\"'])[\"']?\s*(?::|=>|->|→|=|–|—|\s-\s)\s*"
    r"[\"']?(?P<dir>[A-Za-z][A-Za-z _-]{1,24}?|[←→↑↓↖↗↙↘])[\"']?\s*[.,;]?\s*$"
)


def _clean_label(value: Any) -> str | None:
    if not isinstance(value, str):
        return None
    label = " ".join(value.replace("\u200b", "").split()).strip(" \"'`*•-–—:;,")
    if not label or len(label) > 200 or direction_name(label) is not None:
        return None  # empty, absurd, or just a direction word
    return label


def _direction_weights(value: Any) -> dict[str, float] | None:
    """A direction value as the model gave it: a name, a list of names, or name → prob."""
    if isinstance(value, str):
        d = direction_name(value)
        return {d: 1.0} if d else None
    if isinstance(value, list | tuple):
        names = [direction_name(v) for v in value if isinstance(v, str)]
        names = [n for n in names if n]
        if not names:
            return None
        return {n: names.count(n) / len(names) for n in dict.fromkeys(names)}
    if isinstance(value, Mapping):
        out: dict[str, float] = {}
        for k, v in value.items():
            d = direction_name(k)
            try:
                w = float(v)
            except (TypeError, ValueError):
                continue
            if d and w > 0 and math.isfinite(w):
                out[d] = out.get(d, 0.0) + w
        return out or None
    return None


def _item_cue(item: Any) -> tuple[str, dict[str, float]] | None:
    if isinstance(item, Mapping):
        low = {str(k).strip().lower(): v for k, v in item.items()}
        label = next((lab for k in _LABEL_KEYS if k in low and (lab := _clean_label(low[k]))), None)
        dirs = next((d for k in _DIR_KEYS if k in low and (d := _direction_weights(low[k]))), None)
        if label and dirs:
            return label, dirs
        return None
    if isinstance(item, list | tuple) and len(item) == 2:
        label, dirs = _clean_label(item[0]), _direction_weights(item[1])
        return (label, dirs) if label and dirs else None
    if isinstance(item, str):
        found = _cues_from_lines(item)
        return found[0] if found else None
    return None


def _cues_from_value(value: Any) -> SampleCues | None:
    """Cues from a parsed JSON value of any of the shapes models produce (None: no cue list)."""
    if isinstance(value, list):
        cues = [c for c in (_item_cue(it) for it in value) if c]
        return cues if cues or not value else None
    if not isinstance(value, Mapping):
        return None
    low = {str(k).strip().lower(): v for k, v in value.items()}
    for key in _LIST_KEYS:
        if key in low:
            inner = low[key]
            if isinstance(inner, list):
                cues = [c for c in (_item_cue(it) for it in inner) if c]
                return cues if cues or not inner else None  # items, none usable: not an answer
            if isinstance(inner, Mapping):
                return _cues_from_value(inner)
    single = _item_cue(value)
    if single:
        return [single]
    # {"Central Library": "LEFT", "Lift Lobby": "UP"}
    pairs = [(_clean_label(k), _direction_weights(v)) for k, v in value.items()]
    pairs = [(lab, d) for lab, d in pairs if lab and d]
    return pairs or None


def _cues_from_lines(text: str) -> SampleCues:
    out: SampleCues = []
    for line in text.splitlines()[:200]:
        if len(line) > 300:
            continue
        m = _LINE.match(line)
        if not m:
            continue
        label, d = _clean_label(m.group("label")), direction_name(m.group("dir"))
        if label and d:
            out.append((label, {d: 1.0}))
    return out


def parse_answer(text: str) -> SampleCues | None:
    """The cues of one model answer, or None when it holds nothing usable.

    Accepts the schema's ``{"cues": [...]}`` and the variants models drift into
    (a bare list, ``{"Label": "LEFT"}``, other key names, a direction list or a
    probability map), JSON inside prose or code fences, JSON with trailing commas or
    single quotes, and as a last resort "Label: LEFT" lines. Never raises.
    """
    try:
        for value in iter_json(text):
            cues = _cues_from_value(value)
            if cues is not None:
                return cues
        cues = _cues_from_lines(text) if isinstance(text, str) else []
        return cues or None
    except Exception as exc:  # belt and braces: a model's answer must never crash a run
        log.debug("could not parse a VLM answer (%s: %s)", type(exc).__name__, exc)
        return None


def _labels_by_norm(labels: Any) -> dict[str, str]:
    """The place labels given in context (a list, a set, a mapping's keys, a LabelIndex),
    by normal form: normalized label -> the first label (whitespace collapsed) with it."""
    if labels is None:
        return {}
    if hasattr(labels, "texts") and not isinstance(labels, str | bytes):
        labels = labels.texts
    if isinstance(labels, Mapping):
        labels = labels.keys()
    if isinstance(labels, str) or not isinstance(labels, Iterable):
        return {}
    out: dict[str, str] = {}
    for lab in labels:
        if isinstance(lab, str) and lab.strip():
            out.setdefault(normalize(lab), " ".join(lab.split()))
    out.pop("", None)
    return out


def candidate_labels(labels: Any, texts: list[str], limit: int) -> list[str]:
    """Up to `limit` place labels, those most similar to the OCR text first."""
    by_norm = _labels_by_norm(labels)
    pool = list(by_norm.values())
    if limit <= 0 or not pool:
        return []
    if not texts:
        return pool[:limit]
    from rapidfuzz import fuzz, process

    queries = [q for q in (normalize(t) for t in texts) if len(q) >= 3]  # "2", "B" match anything
    if not queries:
        return pool[:limit]
    normed = list(by_norm)  # the normal form of each label of `pool`
    # whole-string similarity, plus WRatio's partial matching for lines holding a label and more
    scores = (process.cdist(queries, normed, scorer=fuzz.ratio, workers=1)
              + process.cdist(queries, normed, scorer=fuzz.WRatio, workers=1)).max(axis=0)
    order = np.argsort(-scores, kind="stable")[:limit]
    return [pool[i] for i in order]


def build_prompt(texts: list[str], candidates: list[str], instructions: str = DEFAULT_INSTRUCTIONS,
                 draft: list[Cue] | None = None, size: tuple[int, int] | None = None) -> str:
    """The text part of the request (the image goes beside it): instructions, the OCR
    lines (with their boxes, if `size` (width, height) of the image is given), the
    map's candidate names, and the offline parser's `draft` cues to check (hybrid)."""
    parts = [instructions.strip()]
    if texts:
        lines = "\n".join(f"- {t}" for t in texts)
        where = (f" (boxes are [x0, y0, x1, y1] in pixels of the {size[0]}x{size[1]} image; "
                 "use them to tell which arrow belongs to which line)" if size else "")
        parts.append(f"A text detector read these lines inside the sign (they may contain errors){where}:\n"
                     + lines)
    if candidates:
        lines = "\n".join(f"- {c}" for c in candidates)
        parts.append("Place names on the map (the sign may name some of them, or others; "
                     "copy what the sign says):\n" + lines)
    if draft is not None:
        found = "\n".join(f"- {c.label}: {max(c.directions, key=c.directions.get)}" for c in draft) or "- (none)"
        parts.append("An offline reader (OCR and arrow shapes) found these cues; it often misses "
                     "arrows, misreads small text and takes adverts for destinations. Check each "
                     "against the image: fix its label and direction, drop it if it is not a "
                     "destination, and add the destinations it missed:\n" + found)
    return "\n\n".join(parts)


def _reading_order(texts: list[TextBox], scale: float | None = None) -> list[str]:
    """OCR lines top to bottom, left to right; with `scale`, each with its box in the
    pixels of the image as sent (``"Hall A" [12, 40, 96, 58]``)."""
    boxes = []
    for t in texts or []:
        s = getattr(t, "text", None)
        if not isinstance(s, str) or not s.strip():
            continue
        try:
            x0, y0, x1, y1 = (float(v) for v in t.bbox)
        except Exception:
            x0 = y0 = x1 = y1 = 0.0
        text = " ".join(s.split())
        if scale is not None:
            box = ", ".join(str(max(0, round(v * scale))) for v in (x0, y0, x1, y1))
            text = f"{json.dumps(text, ensure_ascii=False)} [{box}]"
        boxes.append((round((y0 + y1) / 2 / 8), x0, text))
    boxes.sort()
    return list(dict.fromkeys(b[2] for b in boxes))


class VlmHttpParser:
    """Parse a sign with a VLM over HTTP (OpenAI-compatible chat completions), sampled
    several times into direction distributions."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000/v1",
        model: str = "",
        api_key_env: str = "",
        temperature: float = 0.7,
        samples: int = 5,
        timeout: float = 60.0,
        deadline: float | None = 30.0,
        concurrency: int = 4,
        max_retries: int = 4,
        backoff: float = 1.0,
        max_backoff: float = 30.0,
        cache_dir: str | os.PathLike[str] | None = None,
        response_format: str = "json_schema",
        use_n: bool = True,
        max_tokens: int = 512,
        top_p: float | None = None,
        seed: int | None = None,
        min_support: float = 0.5,
        label_merge: float = 0.85,
        spread: float = 0.0,
        max_labels: int = 40,
        include_ocr: bool = True,
        image_format: str = "png",
        max_side: int = 1024,
        instructions: str = "",
        extra_body: dict[str, Any] | None = None,
        ocr_boxes: bool = True,
        mode: str = "vlm",
        offline_parser: str = "offline",
        *,
        sleep: Callable[[float], None] | None = None,
    ) -> None:
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        if not isinstance(min_support, int | float) or not 0.0 <= min_support <= 1.0:
            raise ValueError(f"min_support must be in [0, 1], got {min_support!r}")
        if not isinstance(label_merge, int | float) or not 0.0 < label_merge <= 1.0:
            raise ValueError(f"label_merge must be in (0, 1], got {label_merge!r}")
        if not isinstance(spread, int | float) or not 0.0 <= spread < 1.0:
            raise ValueError(f"spread must be in [0, 1), got {spread!r}")
        if isinstance(max_labels, bool) or not isinstance(max_labels, int) or max_labels < 0:
            raise ValueError(f"max_labels must be an integer >= 0, got {max_labels!r}")
        if not isinstance(image_format, str) or image_format.lower() not in ("png", "jpg", "jpeg"):
            raise ValueError(f"image_format must be png or jpeg, got {image_format!r}")
        if not isinstance(instructions, str):
            raise ValueError(f"instructions must be a string, got {instructions!r}")
        if mode not in ("vlm", "hybrid"):
            raise ValueError(f"mode must be 'vlm' or 'hybrid', got {mode!r}")
        self.client = VlmClient(
            base_url, model, api_key_env=api_key_env or None, temperature=temperature,
            max_tokens=max_tokens, top_p=top_p, seed=seed, timeout=timeout,
            deadline=deadline, concurrency=concurrency, max_retries=max_retries, backoff=backoff,
            max_backoff=max_backoff, response_format=response_format, use_n=use_n,
            cache_dir=cache_dir, extra_body=extra_body, sleep=sleep,
        )
        self.samples = samples
        self.min_support = float(min_support)
        self.label_merge = float(label_merge)
        self.spread = float(spread)
        self.max_labels = max_labels
        self.include_ocr = bool(include_ocr)
        self.image_format = image_format.lower()
        self.max_side = int(max_side)
        self.instructions = instructions.strip() or DEFAULT_INSTRUCTIONS
        self.ocr_boxes = bool(ocr_boxes)
        self.mode = mode
        self.offline_parser = str(offline_parser)
        self._offline: Any = None
        #: What the last `parse` did: samples asked/valid, requests sent, cache hit.
        self.last: dict[str, Any] = {}

    def __repr__(self) -> str:
        return f"VlmHttpParser(samples={self.samples}, client={self.client!r})"

    def prompt_for(self, texts: list[TextBox], context: Mapping[str, Any], draft: list[Cue] | None = None,
                   crop_size: tuple[int, int] | None = None) -> str:
        """The prompt `parse` would send for this sign (`crop_size`: (width, height) of the
        crop, for the OCR boxes; `draft`: the offline cues to check, hybrid mode)."""
        scale = size = None
        if self.ocr_boxes and crop_size is not None and min(crop_size) > 0:
            scale = min(1.0, self.max_side / max(crop_size))
            size = (max(1, round(crop_size[0] * scale)), max(1, round(crop_size[1] * scale)))
        lines = _reading_order(texts, scale) if self.include_ocr else []
        plain = _reading_order(texts) if self.include_ocr else []
        cands = candidate_labels(context.get("labels"), plain, self.max_labels)
        return build_prompt(lines, cands, self.instructions, draft=draft, size=size if lines else None)

    def _draft(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """The offline parser's cues (hybrid mode); the parser is created once, by name."""
        if self._offline is None:
            from signloc.registry import get_registry

            self._offline = get_registry().create("sign_parser", self.offline_parser)
        return list(self._offline.parse(crop, texts, context))

    def parse(self, crop: np.ndarray, texts: list[TextBox], context: dict[str, Any]) -> list[Cue]:
        """Cues of one sign. Raises `signloc.vlm.VlmError` when the server cannot be
        used or none of its answers holds a cue list."""
        context = context or {}
        draft = self._draft(crop, texts, context) if self.mode == "hybrid" else None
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
        try:
            result = self.client.complete(
                prompt, image=crop, image_format=self.image_format, max_side=self.max_side,
                samples=self.samples, schema=CUE_SCHEMA, schema_name="sign_cues",
            )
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
        cues = empirical_cues(readings, min_support=self.min_support,
                              merge_threshold=self.label_merge, smoothing=self.spread)
        log.debug("VLM cues for %s: %s", context.get("image_name", "a sign"),
                  [(c.label, c.directions) for c in cues])
        return cues

    def close(self) -> None:
        self.client.close()


class VlmHttpParams(PluginParams):
    """The ``[sign_parser]`` table of ``vlm-http`` (docs/vlm.md has the details)."""

    base_url: str = Field("http://127.0.0.1:8000/v1", description="API root (a URL ending in "
                          "/chat/completions is used as is)")
    model: str = Field("", description="model name sent in every request (required)")
    api_key_env: str = Field("", description="environment variable with the API key (never logged)")
    temperature: float = Field(0.7, ge=0, description="sampling temperature")
    samples: int = Field(5, ge=1, description="answers per sign (iterative prompting)")
    timeout: float = Field(60.0, description="seconds per HTTP request")
    deadline: float | None = Field(30.0, description="seconds for one sign, all attempts and waits")
    concurrency: int = Field(4, description="parallel requests when samples are fetched one by one")
    max_retries: int = Field(4, ge=0, description="retries after the first attempt")
    backoff: float = Field(1.0, ge=0, description="base of the exponential backoff, seconds")
    max_backoff: float = Field(30.0, ge=0, description="cap of one wait; a longer Retry-After fails at once")
    cache_dir: Literal[""] | ConfigPath | None = Field(
        None, union_mode="left_to_right", description="response cache folder (relative to the config "
        "file; default ~/.cache/signloc/vlm; \"\" disables it)")
    response_format: str = Field("json_schema", description="'json_schema', 'json_object' or 'none': "
                                 "the most constrained mode to try")
    use_n: bool = Field(True, description="try n first (false: one request per sample)")
    max_tokens: int = Field(512, ge=1, description="answer length limit")
    top_p: float | None = Field(None, description="passed through")
    seed: int | None = Field(None, description="passed through; repeated requests use seed + i")
    min_support: float = Field(0.5, ge=0, le=1, description="a label found in fewer than this "
                               "share of the samples is dropped")
    label_merge: float = Field(0.85, gt=0, le=1, description="similarity at which two spellings "
                               "are the same label")
    spread: float = Field(0.0, ge=0, lt=1, description="share of each direction's probability "
                          "moved to its two planar neighbours")
    max_labels: int = Field(40, ge=0, description="at most this many place labels in the prompt")
    include_ocr: bool = Field(True, description="put the OCR lines of the sign in the prompt")
    image_format: str = Field("png", description="'png' or 'jpeg'")
    max_side: int = Field(1024, ge=1, description="larger crops are downscaled before sending")
    instructions: str = Field("", description="replaces the prompt's instruction text")
    extra_body: dict[str, Any] | None = Field(None, description="extra request fields, e.g. "
                                              "{top_k = 20} for vLLM")
    ocr_boxes: bool = Field(True, description="give each OCR line's box in the prompt")
    mode: Literal["vlm", "hybrid"] = Field("vlm", description="'hybrid': the offline parser reads "
                                           "the sign first, the VLM checks and completes its cues")
    offline_parser: str = Field("offline", description="the parser plugin of hybrid mode")


@hookimpl
def register_sign_parsers(register):
    register("vlm-http", VlmHttpParser, params=VlmHttpParams,
             description="VLM over HTTP (OpenAI-compatible chat completions), sampled into distributions")
