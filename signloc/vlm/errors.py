"""The one error of the VLM client, and the redaction that keeps secrets out of it."""

from __future__ import annotations

from collections.abc import Iterable

from signloc.errors import SignlocError

REDACTED = "***"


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


class Redactor:
    """Replaces secrets (the API key, a password in the URL) by ``***`` in any text."""

    def __init__(self, secrets: Iterable[str | None]) -> None:
        self._secrets = [s for s in secrets if s]

    def __call__(self, text: str) -> str:
        for s in self._secrets:
            if s in text:
                text = text.replace(s, REDACTED)
        return text
