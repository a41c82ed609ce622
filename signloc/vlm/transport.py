"""HTTP for the VLM client: one pooled `httpx.Client`, retries through `tenacity`.

Connection errors, timeouts and HTTP 408/409/425/429/5xx are retried with capped
exponential backoff and "equal jitter", at least as long as the server's
``Retry-After`` (seconds or an HTTP date) or ``retry-after-ms`` asks; never other 4xx
nor a 429 whose body says ``insufficient_quota`` (billing, not load). A Retry-After
beyond ``max_backoff``, the last retry, or a wait that would pass the call's deadline
ends in one `VlmError` naming host, status and reason — never the API key.
A 400/422 that refuses a feature we sent (``n``, ``response_format``, ``max_tokens``,
``temperature``) is raised as `Rejected` for the client to fall back.
"""

from __future__ import annotations

import json
import logging
import math
import random
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC
from typing import Any
from urllib.parse import urlsplit

from signloc.config import secret
from signloc.vlm.errors import Redactor, VlmError
from signloc.vlm.settings import VlmSettings

log = logging.getLogger("signloc.vlm")

#: HTTP statuses worth retrying (besides every 5xx).
RETRY_STATUSES = frozenset({408, 409, 425, 429})

_N_REFUSAL = re.compile(
    r"completion choice|only one choice|\bn\b\s*(?:must|should|has to|is|>|=|parameter|not)|"
    r"['\"`]n['\"`]|parameter n\b|\bn_choices\b|multiple (?:choices|completions)",
    re.I,
)
_TEMPERATURE_REFUSAL = re.compile(r"temperature.*(?:unsupported|not support|only the default)|"
                                  r"(?:unsupported|not support).*temperature", re.I)
_FORMAT_REFUSAL = re.compile(r"response_format|json_schema|json_object|schema|grammar|structured", re.I)


@dataclass
class ClientStats:
    """Counters of what the client did (for logs, summaries and tests)."""

    requests: int = 0
    retries: int = 0
    cache_hits: int = 0
    cache_writes: int = 0
    fallbacks: list[str] = field(default_factory=list)


class Rejected(Exception):
    """The server refused a feature we asked for (``n``, ``response_format``, ...)."""

    def __init__(self, feature: str, status: int, message: str) -> None:
        super().__init__(message)
        self.feature = feature
        self.status = status
        self.message = message


class _Transient(Exception):
    """An attempt that failed in a way worth retrying."""


@dataclass
class _Call:
    """The state of one POST and its retries."""

    body: dict[str, Any]
    ends: float
    attempts: int = 0
    status: int | None = None
    reason: str = ""
    retry_after: float | None = None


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
    ra = (headers.get("retry-after") or "").strip()
    if not ra:
        return None
    try:
        v = float(ra)
        return max(0.0, v) if math.isfinite(v) else None
    except ValueError:
        pass
    import email.utils

    try:
        when = email.utils.parsedate_to_datetime(ra)
    except (TypeError, ValueError, IndexError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max(0.0, when.timestamp() - (time.time() if now is None else now))


def error_info(body: Any, text: str) -> tuple[str, str]:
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


def choice_texts(payload: Any) -> list[str] | None:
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


def _refusal(status: int, body: dict[str, Any], message: str) -> str | None:
    """The feature of `body` that a 4xx/500 `message` refuses, if any."""
    if status in (400, 422, 500) and body.get("n", 1) > 1 and _N_REFUSAL.search(message):
        return "n"
    if status not in (400, 422):
        return None
    if "max_tokens" in body and "max_completion_tokens" in message:
        return "max_tokens"
    if "temperature" in body and _TEMPERATURE_REFUSAL.search(message):
        return "temperature"
    if "response_format" in body and (_FORMAT_REFUSAL.search(message) or not message):
        return "response_format"
    return None


class Transport:
    """POSTs chat-completions requests to one server, with retries and a deadline."""

    def __init__(self, settings: VlmSettings, *, stats: ClientStats, sleep: Callable[[float], None] | None = None,
                 rng: random.Random | None = None, transport: Any = None) -> None:
        self.settings = s = settings
        parts = urlsplit(s.base_url)
        self.host = (parts.hostname or "") + (f":{parts.port}" if parts.port else "")
        path = parts.path.rstrip("/")
        if not path.endswith("/chat/completions"):
            path += "/chat/completions"
        self.url = parts._replace(path=path, netloc=self.host).geturl()
        self._userinfo = (parts.username, parts.password) if parts.username else None
        self.api_key = secret(s.api_key_env)
        if s.api_key_env and not self.api_key:
            log.warning("environment variable %s is not set; sending no API key", s.api_key_env)
        self.redact = Redactor([self.api_key, *(self._userinfo or ())])
        self.connect_timeout = s.connect_timeout or min(s.timeout, 10.0)
        self.stats = stats
        self._sleep = sleep or time.sleep
        self._rng = rng or random.Random()
        self._transport = transport
        self._client: Any = None
        self._lock = threading.Lock()

    def http(self) -> Any:
        """The pooled `httpx.Client` (created on first use)."""
        import httpx

        with self._lock:
            if self._client is None:
                headers = {"Content-Type": "application/json", "Accept": "application/json"}
                if self.api_key:
                    headers["Authorization"] = f"Bearer {self.api_key}"
                user = self._userinfo if self._userinfo and not self.api_key else None
                n = self.settings.concurrency
                self._client = httpx.Client(
                    headers=headers, auth=httpx.BasicAuth(*[p or "" for p in user]) if user else None,
                    timeout=httpx.Timeout(self.settings.timeout, connect=self.connect_timeout),
                    limits=httpx.Limits(max_connections=n, max_keepalive_connections=n),
                    transport=self._transport, follow_redirects=False, trust_env=False,
                )
            return self._client

    def close(self) -> None:
        """Close the connection pool."""
        with self._lock:
            if self._client is not None:
                self._client.close()
                self._client = None

    # ----- errors -----------------------------------------------------------------
    def fail(self, status: int | None, reason: str, attempts: int, what: str = "") -> VlmError:
        """The `VlmError` of a request that failed for good (secrets redacted)."""
        reason, what = self.redact(reason), self.redact(what)
        head = f"VLM request to {self.host} failed" + (f": HTTP {status}" if status is not None else "")
        detail = what or reason
        msg = f"{head}: {detail}" if detail else head
        if attempts > 1:
            msg += f" (after {attempts} attempts)"
        return VlmError(msg, host=self.host, status=status, reason=reason, attempts=attempts)

    def _deadline_failure(self, call: _Call, reason: str | None = None) -> VlmError:
        reason = call.reason if reason is None else reason
        last = f"; last: {reason}" if reason else ""
        return self.fail(call.status, f"deadline of {self.settings.deadline:g} s per call exceeded{last}",
                         call.attempts)

    # ----- the retried POST ---------------------------------------------------------
    def post(self, body: dict[str, Any], ends: float = math.inf) -> tuple[list[str], int]:
        """POST `body` with retries until the monotonic time `ends` (the call's deadline);
        returns (answer texts, HTTP requests sent). Raises `VlmError` or `Rejected`."""
        import tenacity

        call = _Call(body, ends)
        retrying = tenacity.Retrying(
            retry=tenacity.retry_if_exception_type(_Transient),
            wait=lambda rs: self._delay(call.attempts - 1, call.retry_after),
            stop=lambda rs: self._stop(call, rs.upcoming_sleep),
            sleep=self._sleep,
            before_sleep=lambda rs: self._log_retry(call, rs.upcoming_sleep),
            retry_error_callback=lambda rs: self._give_up(call, rs.upcoming_sleep),
        )
        return retrying(self._attempt, call), call.attempts

    def _delay(self, attempt: int, retry_after: float | None) -> float:
        s = self.settings
        delay = min(s.max_backoff, s.backoff * (2.0 ** attempt)) * (0.5 + 0.5 * self._rng.random())
        return delay if retry_after is None else max(delay, retry_after)  # _stop refuses > max_backoff

    def _stop(self, call: _Call, delay: float) -> bool:
        s = self.settings
        return (call.attempts > s.max_retries or (call.retry_after or 0.0) > s.max_backoff
                or time.monotonic() + delay >= call.ends)

    def _give_up(self, call: _Call, delay: float) -> Any:
        s = self.settings
        if call.attempts > s.max_retries:
            raise self.fail(call.status, call.reason, call.attempts)
        if (call.retry_after or 0.0) > s.max_backoff:
            raise self.fail(call.status, call.reason, call.attempts,
                            f"{call.reason}; the server asks to retry after {call.retry_after:g} s, "
                            f"more than max_backoff {s.max_backoff:g} s")
        raise self._deadline_failure(call)

    def _log_retry(self, call: _Call, delay: float) -> None:
        with self._lock:
            self.stats.retries += 1
        log.info("VLM request to %s failed (%s%s); retry %d/%d in %.2f s", self.host,
                 f"HTTP {call.status}: " if call.status else "", call.reason, call.attempts,
                 self.settings.max_retries, delay)

    def _attempt(self, call: _Call) -> list[str]:
        """One HTTP request: the answer texts, or `_Transient` to retry, or a final error."""
        import httpx

        left = call.ends - time.monotonic()
        if left <= 0:
            raise self._deadline_failure(call)
        call.attempts += 1
        call.retry_after = None
        with self._lock:
            self.stats.requests += 1
        wait = min(self.settings.timeout, left)
        try:
            resp = self.http().post(self.url, json=call.body,
                                    timeout=httpx.Timeout(wait, connect=min(self.connect_timeout, wait)))
        except httpx.TimeoutException as exc:
            call.status = None
            if call.ends - time.monotonic() <= 0:
                raise self._deadline_failure(call, f"timeout ({type(exc).__name__})") from None
            call.reason = f"timeout after {wait:g} s ({type(exc).__name__})"
            raise _Transient from None
        except httpx.TransportError as exc:
            call.status = None
            call.reason = f"connection error ({type(exc).__name__}: {self.redact(str(exc))[:200]})"
            raise _Transient from None
        except httpx.HTTPError as exc:  # redirects, undecodable bodies: not transient
            raise self.fail(None, f"{type(exc).__name__}: {self.redact(str(exc))[:200]}", call.attempts) from None
        log.debug("POST %s -> HTTP %d (attempt %d)", self.host, resp.status_code, call.attempts)
        return self._read(resp, call)

    def _read(self, resp: Any, call: _Call) -> list[str]:
        """The texts of a response, or the error it stands for."""
        status = call.status = resp.status_code
        text = resp.text[:20_000]
        try:
            payload = resp.json()
        except ValueError:
            payload = None
        if status == 200:
            return self._answers(resp, payload, text, call.attempts)
        message, kind = error_info(payload, text)
        message = self.redact(message)
        feature = _refusal(status, call.body, message)
        if feature:
            raise Rejected(feature, status, message)
        phrase = resp.reason_phrase
        if status == 429 and ("insufficient_quota" in kind or "insufficient_quota" in text):
            raise self.fail(status, "insufficient_quota", call.attempts,
                            f"insufficient_quota: {message}" if message else "insufficient_quota")
        if not (status in RETRY_STATUSES or status >= 500):
            raise self.fail(status, message or phrase, call.attempts, f"{phrase}: {message}" if message else phrase)
        call.reason = f"{phrase}: {message}" if message else phrase
        call.retry_after = parse_retry_after(resp.headers)
        raise _Transient

    def _answers(self, resp: Any, payload: Any, text: str, attempts: int) -> list[str]:
        texts = choice_texts(payload)
        if texts is not None:
            return texts
        if payload is None:
            ctype = resp.headers.get("content-type", "no content type")
            shown = self.redact(text[:80]).encode("unicode_escape").decode("ascii")
            raise self.fail(200, f"the server answered 200 with a body that is not JSON ({ctype}, "
                                 f"{len(resp.content)} bytes: {shown!r}); is base_url an OpenAI-compatible "
                                 "API root?", attempts)
        message, _ = error_info(payload, "")
        raise self.fail(200, "the server answered 200 with no choices"
                        + (f" ({self.redact(message)})" if message else ""), attempts)
