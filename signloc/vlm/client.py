"""`VlmClient`: samples, server-difference fallbacks and the cache around `Transport`.

* **Several samples** per prompt: the ``n`` parameter where the server honours it;
  servers that refuse it (llama.cpp answers "only one completion choice is allowed")
  or silently ignore it (Ollama returns one choice) are detected, and the missing
  samples are fetched by repeated requests, in parallel up to ``concurrency``.
* **Structured output**: ``response_format`` ``json_schema`` (OpenAI, vLLM, Ollama,
  recent llama.cpp); a server that rejects it with 400/422 is asked again with
  ``json_object``, then with no ``response_format`` at all, and the client remembers.
  Likewise ``max_tokens`` → ``max_completion_tokens`` and a fixed temperature.
* **A deadline per call** (``deadline``, seconds): all attempts, waits and samples of
  one `complete` call share it.
* **A response cache** on disk (`signloc.vlm.cache`).
"""

from __future__ import annotations

import hashlib
import logging
import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from signloc.vlm.cache import ResponseCache, cache_key
from signloc.vlm.errors import REDACTED, VlmError
from signloc.vlm.images import data_url, encode_image
from signloc.vlm.settings import FORMAT_MODES, VlmSettings
from signloc.vlm.transport import ClientStats, Rejected, Transport

log = logging.getLogger("signloc.vlm")


@dataclass
class Completion:
    """The answers to one prompt: raw texts (one per sample) and where they came from."""

    texts: list[str]
    from_cache: bool = False
    requests: int = 0
    complete: bool = True


class VlmClient:
    """Chat-completions client with sampling, fallbacks, retries and a disk cache.

    Give it `VlmSettings`, or ``base_url``, ``model`` and other settings as keywords.
    ``base_url`` is the API root (``http://127.0.0.1:8000/v1``; a URL that already ends
    in ``/chat/completions`` is used as is). ``api_key_env`` names the environment
    variable holding the key (sent as a Bearer token, never logged). ``cache_dir=None``
    uses `default_cache_dir`; ``""`` turns the cache off. ``sleep``, ``rng`` and
    ``transport`` (an httpx transport) are injectable for tests. Raises ValueError
    (`SettingsError`) on bad settings.
    """

    def __init__(self, settings: VlmSettings | str, model: str | None = None, *,
                 sleep: Callable[[float], None] | None = None, rng: random.Random | None = None,
                 transport: Any = None, **params: Any) -> None:
        if not isinstance(settings, VlmSettings):
            settings = VlmSettings.parse({"base_url": settings, "model": model, **params})
        elif model is not None or params:
            raise TypeError("give either VlmSettings or base_url, model and keywords, not both")
        if sleep is not None and not callable(sleep):
            raise ValueError("sleep must be callable")
        self.settings = settings
        self.stats = ClientStats()
        self.transport = Transport(settings, stats=self.stats, sleep=sleep, rng=rng, transport=transport)
        self.cache = ResponseCache(settings.cache_path())
        self.format_mode = settings.response_format
        self._n_ok: bool | None = None if settings.use_n else False
        self._tokens_param = "max_tokens"
        self._send_temperature = True
        self._lock = threading.Lock()

    @classmethod
    def from_params(cls, params: dict[str, Any], *, table: str = "vlm",
                    source: str | Path | None = None) -> VlmClient:
        """A client from a config table; bad keys raise `SignlocError` naming ``table.key``
        (and the config file) — for steps that offer an optional VLM, e.g. map building."""
        return cls(VlmSettings.from_table(params, table=table, source=source))

    # ----- what callers read ----------------------------------------------------------
    @property
    def url(self) -> str:
        return self.transport.url

    @property
    def host(self) -> str:
        return self.transport.host

    @property
    def model(self) -> str:
        return self.settings.model

    @property
    def timeout(self) -> float:
        return self.settings.timeout

    @property
    def deadline(self) -> float | None:
        return self.settings.deadline

    @property
    def cache_dir(self) -> Path | None:
        return self.cache.folder

    def __repr__(self) -> str:
        env = self.settings.api_key_env
        key = f"{env}={REDACTED}" if self.transport.api_key else (env or "none")
        return (f"VlmClient(url={self.url!r}, model={self.model!r}, api_key={key}, "
                f"format={self.format_mode}, n={'auto' if self._n_ok is None else self._n_ok})")

    def close(self) -> None:
        """Close the connection pool."""
        self.transport.close()

    def __enter__(self) -> VlmClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- the public call ----------------------------------------------------------
    def complete(self, prompt: str, *, image: np.ndarray | bytes | None = None, image_mime: str = "image/png",
                 image_format: str = "png", max_side: int = 1024, samples: int = 1,
                 schema: dict[str, Any] | None = None, schema_name: str = "answer",
                 system: str | None = None) -> Completion:
        """`samples` answers to `prompt` (with the image, if any), from the cache when possible.

        Returns the raw answer texts. Raises `VlmError` when no answer could be had;
        if only some samples could be fetched, returns those with ``complete=False``
        (and does not cache them).
        """
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        image_bytes = b""
        if isinstance(image, bytes | bytearray):
            image_bytes = bytes(image)
        elif image is not None:
            image_bytes, image_mime = encode_image(image, fmt=image_format, max_side=max_side)
        if self.settings.temperature == 0 and samples > 1:
            log.debug("temperature 0: %d samples would be identical, asking for 1", samples)
            samples = 1

        key = self.cache_key(image_bytes, prompt, samples=samples, schema=schema, system=system)
        cached = self.cache.get(key)
        if cached is not None:
            self.stats.cache_hits += 1
            log.debug("VLM cache hit %s (%d answers)", key[:12], len(cached))
            return Completion(cached, from_cache=True)

        messages = _messages(prompt, data_url(image_bytes, image_mime) if image is not None else None, system)
        ends = time.monotonic() + self.deadline if self.deadline is not None else math.inf
        texts, requests, complete = self._sample(messages, samples, schema, schema_name, ends)
        if complete and self.cache.put(key, texts, prompt=prompt, model=self.model, host=self.host):
            self.stats.cache_writes += 1
        return Completion(texts, from_cache=False, requests=requests, complete=complete)

    def cache_key(self, image_bytes: bytes, prompt: str, *, samples: int,
                  schema: dict[str, Any] | None = None, system: str | None = None) -> str:
        """sha256 over the image bytes' hash, the prompt, the model and the sampling parameters."""
        s = self.settings
        return cache_key({
            "image": hashlib.sha256(image_bytes).hexdigest(), "prompt": prompt, "system": system,
            "model": s.model, "samples": samples, "temperature": s.temperature, "top_p": s.top_p,
            "max_tokens": s.max_tokens, "seed": s.seed, "response_format": s.response_format,
            "schema": schema, "extra": s.extra_body,
        })

    # ----- sampling -----------------------------------------------------------------
    def _sample(self, messages: list[dict[str, Any]], samples: int, schema: dict[str, Any] | None,
                schema_name: str, ends: float = math.inf) -> tuple[list[str], int, bool]:
        """(texts, HTTP requests, complete): with ``n`` when it works, else one by one."""
        texts: list[str] = []
        requests = 0
        if samples > 1 and self._n_ok is not False:
            got, requests = self._sample_with_n(messages, samples, schema, schema_name, ends)
            texts.extend(got)
        offsets = list(range(len(texts), samples))
        if not offsets:
            return texts, requests, True
        # The first request goes alone: a fallback or a fatal error is learnt once.
        if not texts:
            got, r = self._request(messages, 1, schema, schema_name, offsets.pop(0), ends)
            requests += r
            texts.extend(got[:1])
        got, r, errors = self._parallel(messages, offsets, schema, schema_name, ends)
        texts.extend(got)
        requests += r
        if errors and not texts:
            raise errors[0]
        if errors:
            log.warning("only %d of %d VLM samples arrived (%s); not caching", len(texts), samples,
                        errors[0].problem)
        return texts, requests, not errors

    def _sample_with_n(self, messages: list[dict[str, Any]], samples: int, schema: dict[str, Any] | None,
                       schema_name: str, ends: float) -> tuple[list[str], int]:
        """One request with ``n``; learns whether the server refuses or ignores it."""
        try:
            got, requests = self._request(messages, samples, schema, schema_name, 0, ends)
        except Rejected as exc:
            self._no_n()
            log.info("%s refuses n=%d (%s); using repeated requests", self.host, samples, exc.message)
            return [], 1
        if len(got) < samples:
            if self._no_n():
                log.info("%s returned %d of %d choices (n ignored); fetching the rest by repeated "
                         "requests", self.host, len(got), samples)
        else:
            self._n_ok = True
        return got[:samples], requests

    def _no_n(self) -> bool:
        """Remember that ``n`` does not work here; True the first time."""
        with self._lock:
            first = self._n_ok is not False
            self._n_ok = False
            if first:
                self.stats.fallbacks.append("n")
            return first

    def _parallel(self, messages: list[dict[str, Any]], offsets: list[int], schema: dict[str, Any] | None,
                  schema_name: str, ends: float) -> tuple[list[str], int, list[VlmError]]:
        """One request per seed offset, up to ``concurrency`` at a time."""
        texts: list[str] = []
        requests = 0
        errors: list[VlmError] = []
        if not offsets:
            return texts, requests, errors
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(self.settings.concurrency, len(offsets)),
                                thread_name_prefix="signloc-vlm") as pool:
            futures = [pool.submit(self._request, messages, 1, schema, schema_name, off, ends) for off in offsets]
            for fut in futures:
                try:
                    got, r = fut.result()
                except VlmError as exc:
                    errors.append(exc)
                    continue
                requests += r
                texts.extend(got[:1])
        return texts, requests, errors

    def _body(self, messages: list[dict[str, Any]], n: int, schema: dict[str, Any] | None,
              schema_name: str, seed_offset: int) -> dict[str, Any]:
        s = self.settings
        body: dict[str, Any] = {"model": s.model, "messages": messages, self._tokens_param: s.max_tokens}
        if self._send_temperature:
            body["temperature"] = s.temperature
        if n > 1:
            body["n"] = n
        if s.top_p is not None:
            body["top_p"] = s.top_p
        if s.seed is not None:
            body["seed"] = s.seed + seed_offset
        mode = self.format_mode
        if mode == "json_schema" and schema is None:
            mode = "json_object"
        if mode == "json_schema":
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": schema_name, "schema": schema, "strict": True}}
        elif mode == "json_object":
            body["response_format"] = {"type": "json_object"}
        for k, v in s.extra_body.items():
            body.setdefault(k, v)
        return body

    def _request(self, messages: list[dict[str, Any]], n: int, schema: dict[str, Any] | None,
                 schema_name: str, seed_offset: int, ends: float = math.inf) -> tuple[list[str], int]:
        """One logical request (with parameter fallbacks); returns (answer texts, HTTP requests)."""
        sent = 0
        while True:
            body = self._body(messages, n, schema, schema_name, seed_offset)
            try:
                texts, r = self.transport.post(body, ends)
                return texts, sent + r
            except Rejected as exc:
                sent += 1
                if exc.feature == "n":
                    raise
                self._fall_back(exc, body)

    def _fall_back(self, exc: Rejected, body: dict[str, Any]) -> None:
        """Stop sending what the server rejected (or fail when nothing is left to drop)."""
        with self._lock:
            if exc.feature == "max_tokens":
                self._tokens_param = "max_completion_tokens"
                done = "sending max_completion_tokens instead"
            elif exc.feature == "temperature":
                self._send_temperature = False
                done = "using the model's default temperature"
            else:
                if "response_format" not in body:
                    raise self.transport.fail(exc.status, exc.message, 1) from None
                sent_mode = body["response_format"]["type"]
                if self.format_mode != sent_mode:  # another thread has downgraded meanwhile
                    return
                self.format_mode = FORMAT_MODES[FORMAT_MODES.index(sent_mode) + 1]  # type: ignore[assignment]  # FORMAT_MODES lists the Literal's values
                done = f"falling back to {self.format_mode}"
                exc.feature = f"response_format:{self.format_mode}"
            self.stats.fallbacks.append(exc.feature)
        log.info("%s rejected %s (HTTP %d: %s); %s", self.host, exc.feature.split(":")[0], exc.status,
                 exc.message, done)


def _messages(prompt: str, image_url: str | None, system: str | None) -> list[dict[str, Any]]:
    """Chat messages: the optional system prompt, then the user's text and image."""
    content: list[dict[str, Any]] = [{"type": "text", "text": prompt}]
    if image_url is not None:
        content.append({"type": "image_url", "image_url": {"url": image_url}})
    messages: list[dict[str, Any]] = [{"role": "system", "content": system}] if system else []
    return messages + [{"role": "user", "content": content}]
