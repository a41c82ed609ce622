"""A small client for OpenAI-compatible chat-completions servers that see images.

Used by the ``vlm-http`` sign parser and by any other step that wants a VLM (e.g. an
optional map-building step). It speaks the common subset of the API that vLLM, Ollama,
llama.cpp's ``llama-server`` and hosted APIs share, and papers over where they differ:

* **Several samples** per prompt: the ``n`` parameter where the server honours it;
  servers that refuse it (llama.cpp answers "only one completion choice is allowed")
  or silently ignore it (Ollama returns one choice) are detected, and the missing
  samples are fetched by repeated requests, in parallel up to ``concurrency``.
* **Structured output**: ``response_format`` ``json_schema`` (OpenAI, vLLM, Ollama,
  recent llama.cpp); a server that rejects it with 400/422 is asked again with
  ``json_object``, then with no ``response_format`` at all, and the client remembers.
* **Retries** on connection errors, timeouts and HTTP 408/409/429/5xx, with capped
  exponential backoff plus jitter that honours ``Retry-After`` (seconds or an HTTP
  date) and ``retry-after-ms``; never on other 4xx nor on a 429 whose body says
  ``insufficient_quota`` (that is billing, not load). Failures raise `VlmError`
  naming the host, the status and the server's reason — never the API key.
* **A deadline per call** (``deadline``, seconds, default 30): all attempts, waits and
  samples of one `complete` call share it, so a server that hangs costs at most that
  long per frame, not ``timeout`` × attempts.
* **A response cache** on disk, keyed by sha256 of the image bytes, the prompt, the
  model and the sampling parameters, so that re-running an evaluation sends nothing.

Answers are returned as raw strings; `extract_json` digs a JSON value out of the
prose, code fences, trailing commas and single quotes that models produce.
"""

from __future__ import annotations

import ast
import base64
import hashlib
import json
import logging
import math
import os
import random
import re
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from signloc.config import secret
from signloc.errors import SignlocError

log = logging.getLogger(__name__)

#: Response-format modes, from the most to the least constrained (the fallback order).
FORMAT_MODES: tuple[str, ...] = ("json_schema", "json_object", "none")
#: HTTP statuses worth retrying (besides every 5xx).
RETRY_STATUSES = frozenset({408, 409, 425, 429})
#: Cache file layout version (bump when the stored JSON changes incompatibly).
CACHE_VERSION = 1
_REDACTED = "***"


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/signloc/vlm`` (``~/.cache/signloc/vlm``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "signloc" / "vlm"


class VlmError(SignlocError):
    """A VLM request that failed for good (after retries, or at once for 4xx).

    ``host`` is the server's host:port, ``status`` the HTTP status (None for connection
    errors and timeouts), ``reason`` a short reason ("timeout", "insufficient_quota",
    the server's error message...). The API key never appears in it.
    """

    def __init__(self, problem: str, *, host: str = "", status: int | None = None,
                 reason: str = "", attempts: int = 0) -> None:
        self.host = host
        self.status = status
        self.reason = reason
        self.attempts = attempts
        super().__init__(problem, key="sign_parser")


# ----- images ------------------------------------------------------------------------

def encode_image(image: np.ndarray, fmt: str = "png", max_side: int = 1024,
                 jpeg_quality: int = 90) -> tuple[bytes, str]:
    """Encode a BGR/gray uint8 image for a data URL; returns (bytes, MIME type).

    Images larger than `max_side` on their long side are downscaled (area interpolation)
    so that a huge frame does not become a huge request. Raises ValueError on arrays
    that are not images.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise ValueError(f"image must be H×W or H×W×{{1,3,4}}, got shape {img.shape}")
    if img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError("image is empty")
    fmt = fmt.lower().lstrip(".")
    if fmt in ("jpg", "jpeg"):
        ext, mime, params = ".jpg", "image/jpeg", [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)]
    elif fmt == "png":
        ext, mime, params = ".png", "image/png", []
    else:
        raise ValueError(f"image format must be png or jpeg, got {fmt!r}")
    if max_side and max(img.shape[:2]) > max_side:
        scale = max_side / max(img.shape[:2])
        size = (max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    img = np.ascontiguousarray(img)
    ok, buf = cv2.imencode(ext, img, params)
    if not ok:
        raise ValueError(f"could not encode the image as {fmt}")
    return buf.tobytes(), mime


def data_url(data: bytes, mime: str) -> str:
    """A ``data:`` URL carrying `data` in base64."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


# ----- tolerant JSON -------------------------------------------------------------------

_THINK = re.compile(r"<think>.*?</think>", re.S | re.I)
_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_-]*)[^\n]*\n(.*?)(?:```|\Z)", re.S)
_SMART = str.maketrans({"\u201c": '"', "\u201d": '"', "\u201e": '"', "\u2018": "'", "\u2019": "'"})
_MAX_TEXT = 200_000
_MAX_CANDIDATES = 40
_SCAN_BUDGET = 2_000_000


def _segments(text: str) -> Iterator[tuple[bool, str]]:
    """Split `text` into (is_string_literal, piece) runs; handles both quote kinds."""
    i, n, start = 0, len(text), 0
    while i < n:
        c = text[i]
        if c in "\"'":
            if i > start:
                yield False, text[start:i]
            j = i + 1
            while j < n and text[j] != c:
                if text[j] == "\\":
                    j += 1
                elif text[j] == "\n" and c == "'":  # an apostrophe in prose, not a string
                    break
                j += 1
            if j >= n or text[j] != c:
                # unterminated: treat the quote as plain text
                yield False, text[i:i + 1]
                i += 1
                start = i
                continue
            yield True, text[i:j + 1]
            i = j + 1
            start = i
        else:
            i += 1
    if start < n:
        yield False, text[start:]


def _balanced_spans(text: str) -> Iterator[str]:
    """Outermost {...} / [...] spans (string-aware), and unterminated tails at the end."""
    i, n = 0, len(text)
    budget = _SCAN_BUDGET  # bounds the work on adversarial text ("{{{{...]")
    while i < n:
        if text[i] not in "{[":
            i += 1
            continue
        stack: list[str] = []
        j = i
        quote = ""
        while j < n:
            budget -= 1
            if budget <= 0:
                return
            c = text[j]
            if quote:
                if c == "\\":
                    j += 1
                elif c == quote:
                    quote = ""
                elif c == "\n" and quote == "'":
                    quote = ""
            elif c in "\"'":
                # an apostrophe inside a word ("Levi's") is not a quote
                if c == "'" and j > 0 and text[j - 1].isalnum() and j + 1 < n and text[j + 1].isalnum():
                    pass
                else:
                    quote = c
            elif c in "{[":
                stack.append("}" if c == "{" else "]")
            elif c in "}]":
                if not stack or stack[-1] != c:
                    break
                stack.pop()
                if not stack:
                    yield text[i:j + 1]
                    break
            j += 1
        if stack and j >= n:
            yield text[i:]  # truncated answer (max_tokens): repaired later
            return
        i = j + 1 if not stack and j < n else i + 1


def _repair(text: str) -> str:
    """Make JSON-ish text parseable by Python's literal parser (outside strings only)."""
    out = []
    for is_str, piece in _segments(text):
        if is_str:
            out.append(piece)
            continue
        piece = re.sub(r"//[^\n]*", "", piece)
        piece = re.sub(r"/\*.*?\*/", "", piece, flags=re.S)
        piece = re.sub(r"\btrue\b", "True", piece)
        piece = re.sub(r"\bfalse\b", "False", piece)
        piece = re.sub(r"\bnull\b", "None", piece)
        piece = re.sub(r"([}\]])\s*([{\[])", r"\1, \2", piece)  # missing comma between items
        # bare keys: {label: "x"} -> {"label": "x"}
        piece = re.sub(r"([{,]\s*)([A-Za-z_][A-Za-z0-9_\- ]*?)\s*:", r'\1"\2":', piece)
        out.append(piece)
    return "".join(out)


def _close_truncated(text: str) -> str | None:
    """Cut a truncated JSON text after its last complete element and close the brackets."""
    for cut in [m.end() for m in re.finditer(r"[}\]\"\d]|true|false|null", text)][::-1][:30]:
        head = text[:cut]
        stack: list[str] = []
        quote = ""
        k = 0
        while k < len(head):
            c = head[k]
            if quote:
                if c == "\\":
                    k += 1
                elif c == quote:
                    quote = ""
            elif c in "\"'":
                quote = c
            elif c in "{[":
                stack.append("}" if c == "{" else "]")
            elif c in "}]" and stack:
                stack.pop()
            k += 1
        if quote or not stack:
            continue
        candidate = head + "".join(reversed(stack))
        if _loads(candidate) is not None:
            return candidate
    return None


def _loads(text: str) -> Any:
    """json.loads, then the repaired Python-literal reading; None when neither works."""
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        pass
    fixed = text.translate(_SMART)
    fixed = re.sub(r",\s*([}\]])", r"\1", fixed)
    try:
        return json.loads(fixed)
    except (ValueError, RecursionError):
        pass
    try:
        value = ast.literal_eval(_repair(fixed))
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return None
    return value if isinstance(value, dict | list) else None


def iter_json(text: str) -> Iterator[Any]:
    """Every JSON object or array found in a model's answer, most likely first.

    Looks at the whole text, then inside Markdown code fences, then at each balanced
    ``{...}``/``[...]`` span; each candidate is read strictly, then leniently (trailing
    commas, comments, single quotes, Python literals, bare keys, smart quotes) and, if
    it was cut short, closed after its last complete element. Never raises.
    """
    if not isinstance(text, str) or not text.strip():
        return
    text = _THINK.sub(" ", text[:_MAX_TEXT])
    if "<think>" in text.lower() and "</think>" not in text.lower():
        text = text[text.lower().index("<think>") + 7:]
    seen: set[str] = set()
    candidates: list[str] = [text.strip()]
    candidates += [m.group(2).strip() for m in _FENCE.finditer(text)]
    for span_source in [text] + [m.group(2) for m in _FENCE.finditer(text)]:
        candidates += list(_balanced_spans(span_source))
    tried = 0
    for cand in candidates:
        if not cand or cand in seen:
            continue
        seen.add(cand)
        tried += 1
        if tried > _MAX_CANDIDATES:
            return
        if cand[0] not in "{[":
            continue
        value = _loads(cand)
        if value is None:
            closed = _close_truncated(cand)
            value = _loads(closed) if closed else None
        if value is not None:
            yield value


def extract_json(text: str, default: Any = None) -> Any:
    """The first JSON object/array in `text` (see `iter_json`), or `default`."""
    return next(iter_json(text), default)


# ----- HTTP helpers ---------------------------------------------------------------------

def parse_retry_after(headers: Any, now: float | None = None) -> float | None:
    """Seconds to wait from ``retry-after-ms`` or ``Retry-After`` (seconds or HTTP date)."""
    ms = headers.get("retry-after-ms")
    if ms:
        try:
            v = float(ms) / 1000.0
            if math.isfinite(v):
                return max(0.0, v)
        except ValueError:
            pass
    ra = headers.get("retry-after")
    if not ra:
        return None
    ra = ra.strip()
    try:
        v = float(ra)
        return max(0.0, v) if math.isfinite(v) else None
    except ValueError:
        pass
    import email.utils  # lazy, like concurrent.futures: only some calls need them

    try:
        when = email.utils.parsedate_to_datetime(ra)
    except (TypeError, ValueError, IndexError):
        return None
    if when is None:
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    now_ts = time.time() if now is None else now
    return max(0.0, when.timestamp() - now_ts)


def _error_info(body: Any, text: str) -> tuple[str, str]:
    """(message, type-or-code) from an error body of any of the common shapes."""
    msg, kind = "", ""
    if isinstance(body, dict):
        err = body.get("error", body)
        if isinstance(err, str):
            msg = err
        elif isinstance(err, dict):
            msg = str(err.get("message") or err.get("detail") or err.get("msg") or "")
            kind = str(err.get("type") or err.get("code") or "")
            code = err.get("code")
            if isinstance(code, str) and code:
                kind = code if kind in ("", "invalid_request_error", "error") else kind
            if not msg and isinstance(body.get("message"), str):
                msg = body["message"]
        detail = body.get("detail")
        if not msg and detail is not None:
            msg = detail if isinstance(detail, str) else json.dumps(detail)[:300]
    if not msg:
        msg = text.strip()
    return " ".join(msg.split())[:300], kind


_N_REFUSAL = re.compile(
    r"completion choice|only one choice|\bn\b\s*(?:must|should|has to|is|>|=|parameter|not)|"
    r"['\"`]n['\"`]|parameter n\b|\bn_choices\b|multiple (?:choices|completions)",
    re.I,
)
_TEMPERATURE_REFUSAL = re.compile(r"temperature.*(?:unsupported|not support|only the default)|"
                                  r"(?:unsupported|not support).*temperature", re.I)
_FORMAT_REFUSAL = re.compile(r"response_format|json_schema|json_object|schema|grammar|structured", re.I)


@dataclass
class Completion:
    """The answers to one prompt: raw texts (one per sample) and where they came from."""

    texts: list[str]
    from_cache: bool = False
    requests: int = 0
    complete: bool = True


class _Rejected(Exception):
    """The server refused a feature we asked for (``n`` or ``response_format``)."""

    def __init__(self, feature: str, status: int, message: str) -> None:
        super().__init__(message)
        self.feature = feature
        self.status = status
        self.message = message


@dataclass
class ClientStats:
    """Counters of what the client did (for logs, summaries and tests)."""

    requests: int = 0
    retries: int = 0
    cache_hits: int = 0
    cache_writes: int = 0
    fallbacks: list[str] = field(default_factory=list)


class VlmClient:
    """Chat-completions client with sampling, fallbacks, retries and a disk cache.

    ``base_url`` is the API root (``http://127.0.0.1:8000/v1``; a URL that already
    ends in ``/chat/completions`` is used as is). ``api_key_env`` names the environment
    variable holding the key (read with `signloc.config.secret`; sent as a Bearer token,
    never logged). ``cache_dir=None`` uses `default_cache_dir`; ``""`` turns the cache off.
    ``sleep`` and ``rng`` are injectable for tests.
    """

    def __init__(
        self,
        base_url: str,
        model: str,
        *,
        api_key_env: str | None = None,
        temperature: float = 0.7,
        max_tokens: int = 512,
        top_p: float | None = None,
        seed: int | None = None,
        timeout: float = 60.0,
        connect_timeout: float | None = None,
        deadline: float | None = 30.0,
        concurrency: int = 4,
        max_retries: int = 4,
        backoff: float = 1.0,
        max_backoff: float = 30.0,
        response_format: str = "json_schema",
        use_n: bool = True,
        cache_dir: str | os.PathLike[str] | None = None,
        extra_body: dict[str, Any] | None = None,
        sleep: Callable[[float], None] | None = None,
        rng: random.Random | None = None,
        transport: Any = None,
    ) -> None:
        if not isinstance(base_url, str) or not base_url.strip():
            raise ValueError("base_url is required, e.g. 'http://127.0.0.1:8000/v1'")
        parts = urlsplit(base_url.strip())
        if parts.scheme not in ("http", "https") or not parts.hostname:
            shown = parts._replace(netloc=parts.netloc.rpartition("@")[2]).geturl()  # no user:password
            raise ValueError(f"base_url must be an http(s) URL, got {shown!r}")
        if not isinstance(model, str) or not model.strip():
            raise ValueError("model is required (the name the server serves, e.g. 'Qwen/Qwen2.5-VL-7B-Instruct')")
        if response_format not in FORMAT_MODES:
            raise ValueError(f"response_format must be one of {', '.join(FORMAT_MODES)}, got {response_format!r}")
        for name, value, lo in (("timeout", timeout, 0.0), ("backoff", backoff, 0.0),
                                ("max_backoff", max_backoff, 0.0), ("temperature", temperature, 0.0)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < lo:
                raise ValueError(f"{name} must be a number >= {lo}, got {value!r}")
        if timeout <= 0:
            raise ValueError("timeout must be > 0 seconds")
        if deadline is not None and (isinstance(deadline, bool) or not isinstance(deadline, int | float)
                                     or not math.isfinite(deadline) or deadline <= 0):
            raise ValueError(f"deadline must be a number of seconds > 0 (or None for none), got {deadline!r}")
        for name, value, lo in (("concurrency", concurrency, 1), ("max_retries", max_retries, 0),
                                ("max_tokens", max_tokens, 1)):
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
        # checked here: a bad value would otherwise fail every request (seed) or be sent as is
        if top_p is not None and (isinstance(top_p, bool) or not isinstance(top_p, int | float)
                                  or not 0.0 <= top_p <= 1.0):
            raise ValueError(f"top_p must be a number in [0, 1], got {top_p!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | float)
                                 or not float(seed).is_integer()):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        if sleep is not None and not callable(sleep):
            raise ValueError("sleep must be callable")
        path = parts.path.rstrip("/")
        if not path.endswith("/chat/completions"):
            path += "/chat/completions"
        self.url = parts._replace(path=path, netloc=parts.hostname + (f":{parts.port}" if parts.port else "")).geturl()
        self.host = parts.hostname + (f":{parts.port}" if parts.port else "")
        self._userinfo = (parts.username, parts.password) if parts.username else None
        self.model = model.strip()
        self.api_key_env = api_key_env or None
        self._api_key = secret(self.api_key_env)
        if self.api_key_env and not self._api_key:
            log.warning("environment variable %s is not set; sending no API key", self.api_key_env)
        self.temperature = float(temperature)
        self.max_tokens = int(max_tokens)
        self.top_p = top_p
        self.seed = seed
        self.timeout = float(timeout)
        self.connect_timeout = float(connect_timeout) if connect_timeout else min(self.timeout, 10.0)
        self.deadline = float(deadline) if deadline is not None else None
        self.concurrency = int(concurrency)
        self.max_retries = int(max_retries)
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.requested_format = response_format
        self.format_mode = response_format
        self.use_n = bool(use_n)
        self._n_ok: bool | None = None if self.use_n else False
        self._tokens_param = "max_tokens"
        self._send_temperature = True
        if cache_dir is None:
            self.cache_dir: Path | None = default_cache_dir()
        elif str(cache_dir).strip() == "":
            self.cache_dir = None
        else:
            self.cache_dir = Path(cache_dir).expanduser()
        self.extra_body = dict(extra_body or {})
        self._sleep = sleep or time.sleep
        self._rng = rng or random.Random()
        self._transport = transport
        self._client = None
        self._lock = threading.Lock()
        self.stats = ClientStats()

    @classmethod
    def from_params(cls, params: dict[str, Any], *, table: str = "vlm",
                    source: str | os.PathLike[str] | None = None) -> VlmClient:
        """A client from a config table (``base_url``, ``model``, ``api_key_env``, ...).

        Unknown keys and bad values raise `SignlocError` naming ``table.key`` (and the
        config file, if given) — for steps that offer an optional VLM, e.g. map building.
        """
        import inspect

        params = dict(params)
        accepted = [p for p in inspect.signature(cls.__init__).parameters
                    if p not in ("self", "sleep", "rng", "transport")]
        for k in params:
            if k not in accepted:
                raise SignlocError(f"unknown key (accepted: {', '.join(accepted)})", path=source,
                                   key=f"{table}.{k}")
        for k in ("base_url", "model"):
            if k not in params:
                raise SignlocError("missing (the VLM server's API root and model name are needed)",
                                   path=source, key=f"{table}.{k}")
        try:
            return cls(params.pop("base_url"), params.pop("model"), **params)
        except (TypeError, ValueError) as exc:
            raise SignlocError(str(exc), path=source, key=table) from None

    # ----- presentation -------------------------------------------------------------
    def __repr__(self) -> str:
        key = f"{self.api_key_env}={_REDACTED}" if self._api_key else (self.api_key_env or "none")
        return (f"VlmClient(url={self.url!r}, model={self.model!r}, api_key={key}, "
                f"format={self.format_mode}, n={'auto' if self._n_ok is None else self._n_ok})")

    def _redact(self, text: str) -> str:
        if self._api_key and self._api_key in text:
            text = text.replace(self._api_key, _REDACTED)
        if self._userinfo:
            for part in self._userinfo:
                if part and part in text:
                    text = text.replace(part, _REDACTED)
        return text

    # ----- lifecycle ----------------------------------------------------------------
    def _http(self):
        import httpx

        with self._lock:
            if self._client is None:
                headers = {"Content-Type": "application/json", "Accept": "application/json"}
                if self._api_key:
                    headers["Authorization"] = f"Bearer {self._api_key}"
                auth = httpx.BasicAuth(*[p or "" for p in self._userinfo]) if self._userinfo and not self._api_key else None
                self._client = httpx.Client(
                    headers=headers,
                    auth=auth,
                    timeout=httpx.Timeout(self.timeout, connect=self.connect_timeout),
                    limits=httpx.Limits(max_connections=self.concurrency,
                                        max_keepalive_connections=self.concurrency),
                    transport=self._transport,
                    follow_redirects=False,
                    trust_env=False,
                )
            return self._client

    def close(self) -> None:
        """Close the connection pool."""
        with self._lock:
            if self._client is not None:
                self._client.close()
                self._client = None

    def __enter__(self) -> VlmClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- the public call ----------------------------------------------------------
    def complete(
        self,
        prompt: str,
        *,
        image: np.ndarray | bytes | None = None,
        image_mime: str = "image/png",
        image_format: str = "png",
        max_side: int = 1024,
        samples: int = 1,
        schema: dict[str, Any] | None = None,
        schema_name: str = "answer",
        system: str | None = None,
    ) -> Completion:
        """`samples` answers to `prompt` (with the image, if any), from the cache when possible.

        Returns the raw answer texts. Raises `VlmError` when no answer could be had;
        if only some samples could be fetched, returns those with ``complete=False``
        (and does not cache them).
        """
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        image_bytes = b""
        if image is not None:
            if isinstance(image, bytes | bytearray):
                image_bytes = bytes(image)
            else:
                image_bytes, image_mime = encode_image(image, fmt=image_format, max_side=max_side)
        if self.temperature == 0 and samples > 1:
            log.debug("temperature 0: %d samples would be identical, asking for 1", samples)
            samples = 1

        key = self.cache_key(image_bytes, prompt, samples=samples, schema=schema, system=system)
        cached = self._cache_get(key)
        if cached is not None:
            self.stats.cache_hits += 1
            log.debug("VLM cache hit %s (%d answers)", key[:12], len(cached))
            return Completion(cached, from_cache=True)

        # the request (with the image as a base64 data URL) is only built on a cache miss
        content: list[dict[str, Any]] = [{"type": "text", "text": prompt}]
        if image is not None:
            content.append({"type": "image_url", "image_url": {"url": data_url(image_bytes, image_mime)}})
        messages: list[dict[str, Any]] = []
        if system:
            messages.append({"role": "system", "content": system})
        messages.append({"role": "user", "content": content})
        ends = time.monotonic() + self.deadline if self.deadline is not None else math.inf
        texts, requests, complete = self._sample(messages, samples, schema, schema_name, ends)
        if complete:
            self._cache_put(key, texts, prompt)
        return Completion(texts, from_cache=False, requests=requests, complete=complete)

    # ----- cache --------------------------------------------------------------------
    def cache_key(self, image_bytes: bytes, prompt: str, *, samples: int,
                  schema: dict[str, Any] | None = None, system: str | None = None) -> str:
        """sha256 over the image bytes' hash, the prompt, the model and the sampling parameters."""
        ident = {
            "v": CACHE_VERSION,
            "image": hashlib.sha256(image_bytes).hexdigest(),
            "prompt": prompt,
            "system": system,
            "model": self.model,
            "samples": samples,
            "temperature": self.temperature,
            "top_p": self.top_p,
            "max_tokens": self.max_tokens,
            "seed": self.seed,
            "response_format": self.requested_format,
            "schema": schema,
            "extra": self.extra_body,
        }
        blob = json.dumps(ident, sort_keys=True, ensure_ascii=False, default=str)
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()

    def _cache_path(self, key: str) -> Path | None:
        return None if self.cache_dir is None else self.cache_dir / key[:2] / f"{key}.json"

    def _cache_get(self, key: str) -> list[str] | None:
        path = self._cache_path(key)
        if path is None or not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            texts = data["answers"]
            if data.get("version") != CACHE_VERSION or not isinstance(texts, list) or not all(
                isinstance(t, str) for t in texts
            ):
                raise ValueError("unexpected content")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("ignoring unreadable VLM cache file %s: %s", path, exc)
            return None
        return texts

    def _cache_put(self, key: str, texts: list[str], prompt: str) -> None:
        path = self._cache_path(key)
        if path is None:
            return
        record = {"version": CACHE_VERSION, "key": key, "model": self.model, "host": self.host,
                  "created": datetime.now(UTC).isoformat(timespec="seconds"),
                  "prompt_sha256": hashlib.sha256(prompt.encode("utf-8")).hexdigest(),
                  "answers": texts}
        from signloc.atomic import atomic_open

        try:
            with atomic_open(path, "w", what="VLM cache file") as fh:
                json.dump(record, fh, ensure_ascii=False)
            self.stats.cache_writes += 1
        except (OSError, SignlocError) as exc:
            log.warning("could not write VLM cache file %s: %s", path, exc)

    # ----- sampling -----------------------------------------------------------------
    def _sample(self, messages: list[dict[str, Any]], samples: int, schema: dict[str, Any] | None,
                schema_name: str, ends: float = math.inf) -> tuple[list[str], int, bool]:
        texts: list[str] = []
        requests = 0
        if samples > 1 and self._n_ok is not False:
            try:
                got, r = self._request(messages, samples, schema, schema_name, seed_offset=0, ends=ends)
                requests += r
                texts.extend(got[:samples])
                if len(got) < samples:
                    with self._lock:
                        if self._n_ok is not False:
                            self._n_ok = False
                            self.stats.fallbacks.append("n")
                            log.info("%s returned %d of %d choices (n ignored); fetching the rest by "
                                     "repeated requests", self.host, len(got), samples)
                else:
                    self._n_ok = True
            except _Rejected as exc:
                requests += 1
                with self._lock:
                    self._n_ok = False
                    self.stats.fallbacks.append("n")
                log.info("%s refuses n=%d (%s); using repeated requests", self.host, samples, exc.message)
        remaining = samples - len(texts)
        if remaining <= 0:
            return texts, requests, True

        offsets = list(range(len(texts), samples))
        errors: list[VlmError] = []
        # The first request goes alone: a fallback or a fatal error is learnt once.
        if not texts:
            got, r = self._request(messages, 1, schema, schema_name, seed_offset=offsets[0], ends=ends)
            requests += r
            texts.extend(got[:1])
            offsets = offsets[1:]
        if offsets:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=min(self.concurrency, len(offsets)),
                                    thread_name_prefix="signloc-vlm") as pool:
                futures = [pool.submit(self._request, messages, 1, schema, schema_name, off, ends)
                           for off in offsets]
                for fut in futures:
                    try:
                        got, r = fut.result()
                        requests += r
                        texts.extend(got[:1])
                    except VlmError as exc:
                        errors.append(exc)
        if errors and not texts:
            raise errors[0]
        if errors:
            log.warning("only %d of %d VLM samples arrived (%s); not caching", len(texts), samples,
                        errors[0].problem)
        return texts, requests, not errors

    def _body(self, messages: list[dict[str, Any]], n: int, schema: dict[str, Any] | None,
              schema_name: str, seed_offset: int) -> dict[str, Any]:
        body: dict[str, Any] = {"model": self.model, "messages": messages,
                                self._tokens_param: self.max_tokens}
        if self._send_temperature:
            body["temperature"] = self.temperature
        if n > 1:
            body["n"] = n
        if self.top_p is not None:
            body["top_p"] = self.top_p
        if self.seed is not None:
            body["seed"] = int(self.seed) + seed_offset
        mode = self.format_mode
        if mode == "json_schema" and schema is None:
            mode = "json_object"
        if mode == "json_schema":
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": schema_name, "schema": schema, "strict": True}}
        elif mode == "json_object":
            body["response_format"] = {"type": "json_object"}
        for k, v in self.extra_body.items():
            body.setdefault(k, v)
        return body

    def _request(self, messages: list[dict[str, Any]], n: int, schema: dict[str, Any] | None,
                 schema_name: str, seed_offset: int, ends: float = math.inf) -> tuple[list[str], int]:
        """One logical request (with format fallbacks); returns (answer texts, HTTP requests)."""
        sent = 0
        while True:
            body = self._body(messages, n, schema, schema_name, seed_offset)
            try:
                texts, r = self._post(body, ends)
                return texts, sent + r
            except _Rejected as exc:
                sent += 1
                if exc.feature == "n":
                    raise
                if exc.feature in ("max_tokens", "temperature"):
                    with self._lock:
                        if exc.feature == "max_tokens":
                            self._tokens_param = "max_completion_tokens"
                        else:
                            self._send_temperature = False
                        self.stats.fallbacks.append(exc.feature)
                    log.info("%s rejected %s (HTTP %d: %s); %s", self.host, exc.feature, exc.status,
                             exc.message, "sending max_completion_tokens instead"
                             if exc.feature == "max_tokens" else "using the model's default temperature")
                    continue
                with self._lock:
                    mode = self.format_mode
                    if "response_format" not in body:
                        raise self._fail(exc.status, exc.message, 1) from None
                    sent_mode = body["response_format"]["type"]
                    if mode == sent_mode:  # nobody else has downgraded meanwhile
                        nxt = FORMAT_MODES[FORMAT_MODES.index(sent_mode) + 1]
                        self.format_mode = nxt
                        self.stats.fallbacks.append(f"response_format:{nxt}")
                        log.info("%s rejected response_format %s (HTTP %d: %s); falling back to %s",
                                 self.host, sent_mode, exc.status, exc.message, nxt)

    def _fail(self, status: int | None, reason: str, attempts: int, what: str = "") -> VlmError:
        reason, what = self._redact(reason), self._redact(what)
        head = f"VLM request to {self.host} failed"
        if status is not None:
            head += f": HTTP {status}"
        detail = what or reason
        msg = f"{head}: {detail}" if detail else head
        if attempts > 1:
            msg += f" (after {attempts} attempts)"
        return VlmError(msg, host=self.host, status=status, reason=reason, attempts=attempts)

    def _deadline_failure(self, status: int | None, reason: str, attempts: int) -> VlmError:
        """The error when the call's `deadline` leaves no time for (another) attempt."""
        last = f"; last: {reason}" if reason else ""
        return self._fail(status, f"deadline of {self.deadline:g} s per call exceeded{last}", attempts)

    def _delay(self, attempt: int, retry_after: float | None) -> float:
        base = min(self.max_backoff, self.backoff * (2.0 ** attempt))
        delay = base * (0.5 + 0.5 * self._rng.random())  # "equal jitter"
        if retry_after is not None:
            delay = max(delay, retry_after)  # callers refuse waits beyond max_backoff
        return delay

    def _post(self, body: dict[str, Any], ends: float = math.inf) -> tuple[list[str], int]:
        """POST with retries until the monotonic time `ends` (the call's deadline);
        returns (texts, HTTP requests sent) or raises."""
        import httpx

        client = self._http()
        attempts = 0
        status: int | None = None
        reason = ""
        while True:
            left = ends - time.monotonic()
            if left <= 0:
                raise self._deadline_failure(status, reason, attempts)
            attempts += 1
            with self._lock:
                self.stats.requests += 1
            retry_after: float | None = None
            wait = min(self.timeout, left)
            try:
                resp = client.post(self.url, json=body,
                                   timeout=httpx.Timeout(wait, connect=min(self.connect_timeout, wait)))
            except httpx.TimeoutException as exc:
                if ends - time.monotonic() <= 0:
                    raise self._deadline_failure(None, f"timeout ({type(exc).__name__})", attempts) from None
                status, reason = None, f"timeout after {wait:g} s ({type(exc).__name__})"
            except httpx.TransportError as exc:
                status, reason = None, f"connection error ({type(exc).__name__}: {self._redact(str(exc))[:200]})"
            except httpx.HTTPError as exc:  # redirects, undecodable bodies: not transient
                raise self._fail(None, f"{type(exc).__name__}: {self._redact(str(exc))[:200]}", attempts) from None
            else:
                status = resp.status_code
                text = resp.text[:20_000]
                try:
                    payload = resp.json()
                except ValueError:
                    payload = None
                log.debug("POST %s -> HTTP %d (attempt %d)", self.host, status, attempts)
                if status == 200:
                    texts = _choice_texts(payload)
                    if texts is not None:
                        return texts, attempts
                    if payload is None:
                        ctype = resp.headers.get("content-type", "no content type")
                        shown = self._redact(text[:80]).encode("unicode_escape").decode("ascii")
                        reason = (f"the server answered 200 with a body that is not JSON ({ctype}, "
                                  f"{len(resp.content)} bytes: {shown!r}); is base_url an "
                                  "OpenAI-compatible API root?")
                        raise self._fail(status, reason, attempts)
                    message, _ = _error_info(payload, "")
                    reason = "the server answered 200 with no choices" + (
                        f" ({self._redact(message)})" if message else "")
                    raise self._fail(status, reason, attempts)
                message, kind = _error_info(payload, text)
                message = self._redact(message)
                if status in (400, 422, 500) and body.get("n", 1) > 1 and _N_REFUSAL.search(message):
                    raise _Rejected("n", status, message)
                if status in (400, 422) and "max_tokens" in body and "max_completion_tokens" in message:
                    raise _Rejected("max_tokens", status, message)
                if status in (400, 422) and "temperature" in body and _TEMPERATURE_REFUSAL.search(message):
                    raise _Rejected("temperature", status, message)
                if status in (400, 422) and "response_format" in body and (
                    _FORMAT_REFUSAL.search(message) or not message
                ):
                    raise _Rejected("response_format", status, message)
                if status == 429 and ("insufficient_quota" in (kind or "") or "insufficient_quota" in text):
                    raise self._fail(status, "insufficient_quota", attempts,
                                     f"insufficient_quota: {message}" if message else "insufficient_quota")
                if not (status in RETRY_STATUSES or status >= 500):
                    raise self._fail(status, message or resp.reason_phrase, attempts,
                                     f"{resp.reason_phrase}: {message}" if message else resp.reason_phrase)
                reason = f"{resp.reason_phrase}: {message}" if message else resp.reason_phrase
                retry_after = parse_retry_after(resp.headers)
            if attempts > self.max_retries:
                raise self._fail(status, reason, attempts)
            if retry_after is not None and retry_after > self.max_backoff:
                raise self._fail(status, reason, attempts,
                                 f"{reason}; the server asks to retry after {retry_after:g} s, "
                                 f"more than max_backoff {self.max_backoff:g} s")
            delay = self._delay(attempts - 1, retry_after)
            if time.monotonic() + delay >= ends:
                raise self._deadline_failure(status, reason, attempts)
            with self._lock:
                self.stats.retries += 1
            log.info("VLM request to %s failed (%s%s); retry %d/%d in %.2f s", self.host,
                     f"HTTP {status}: " if status else "", reason, attempts, self.max_retries, delay)
            self._sleep(delay)


def _choice_texts(payload: Any) -> list[str] | None:
    """The answer text of every choice of a chat-completions response (None if malformed)."""
    if not isinstance(payload, dict):
        return None
    choices = payload.get("choices")
    if not isinstance(choices, list) or not choices:
        return None
    out: list[str] = []
    for ch in choices:
        if not isinstance(ch, dict):
            continue
        msg = ch.get("message")
        text: Any = None
        if isinstance(msg, dict):
            text = msg.get("content")
            if isinstance(text, list):  # content parts
                text = "".join(p.get("text", "") for p in text if isinstance(p, dict))
            if not text:
                text = msg.get("reasoning_content") or msg.get("reasoning") or ""
        elif isinstance(ch.get("text"), str):
            text = ch["text"]
        out.append(text if isinstance(text, str) else "")
    return out or None
