"""`Refused`: a request the service turns down, with its HTTP status and a one-line reason."""

from __future__ import annotations


class Refused(Exception):
    """A request the service turns down: HTTP status and a one-line reason."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
