"""A small Python client of the live localization service (``signloc serve``).

    from signloc.client import Client
    with Client("http://127.0.0.1:8765") as c:
        sid = c.create_session(odometry=True, prior={"floor": "1"})["id"]
        c.odometry(sid, [0.5, 0.0, 0.0, 0.02], t=12.3)
        est = c.image(sid, jpeg_bytes, t=12.4, wait=True)
        for pose in c.stream(sid):   # every new estimate
            ...

Connection failures are retried with backoff (urllib3's `Retry`: only failures to
connect, never a request that may have reached the service); a refused request raises
`ServiceError` with the service's one-line reason. urllib3, not httpx: a robot posts many
small events, and urllib3 spends about half of httpx's CPU time on each.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlencode, urlsplit

import urllib3

from signloc.errors import SignlocError


class ServiceError(SignlocError):
    """The service refused a request (``status``: its HTTP status)."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(f"service answered {status}: {reason}")
        self.status = status
        self.reason = reason


class Client:
    """Blocking client; one per thread (it keeps one connection open)."""

    def __init__(self, base_url: str = "http://127.0.0.1:8765", timeout: float = 60.0,
                 retries: int = 3) -> None:
        self.base_url = base_url.rstrip("/")
        u = urlsplit(self.base_url)
        if u.scheme not in ("http", "https") or not u.hostname:
            raise SignlocError(f"not an http(s) URL of the service: {base_url!r}")
        self._prefix = u.path
        retry = urllib3.Retry(total=retries, connect=retries, read=0, redirect=0, status=0,
                              other=0, backoff_factor=0.2, raise_on_status=False)
        self.http = urllib3.connection_from_url(self.base_url, maxsize=1, retries=retry,
                                                timeout=urllib3.Timeout(total=timeout))
        #: The service's own time on the latest request and its CPU time on it (ms, from its
        #: ``Server-Timing`` header; None when it sent none): the rest of a request's time is
        #: the client's and the wire's.
        self.last_server_ms: float | None = None
        self.last_server_cpu_ms: float | None = None

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def request(self, method: str, path: str, body: bytes | None = None,
                headers: dict[str, str] | None = None,
                params: dict[str, Any] | None = None) -> urllib3.BaseHTTPResponse:
        """The raw answer to one request (any status); SignlocError when unreachable."""
        url = self._prefix + path + (f"?{urlencode(params)}" if params else "")
        try:
            r = self.http.urlopen(method, url, body=body, headers=headers or {})
        except urllib3.exceptions.HTTPError as exc:
            raise SignlocError(f"cannot reach the service at {self.base_url}: {exc}") from None
        timing = _server_timing(r.headers.get("server-timing"))
        self.last_server_ms, self.last_server_cpu_ms = timing.get("app"), timing.get("cpu")
        return r

    def _call(self, method: str, path: str, json_body: Any = None, body: bytes | None = None,
              content_type: str | None = None, params: dict[str, Any] | None = None) -> Any:
        if json_body is not None:
            body, content_type = json.dumps(json_body).encode(), "application/json"
        r = self.request(method, path, body, {"content-type": content_type} if content_type else None, params)
        if r.status >= 400:
            raise ServiceError(r.status, _reason(r))
        return None if r.status == 204 else json.loads(r.data)

    # ----- service and sessions ----------------------------------------------------------
    def health(self) -> dict[str, Any]:
        return self._call("GET", "/v1/health")

    def metrics(self) -> str:
        return self.request("GET", "/metrics").data.decode("utf-8")

    def sessions(self) -> list[dict[str, Any]]:
        return self._call("GET", "/v1/sessions")["sessions"]

    def create_session(self, id: str | None = None, prior: dict[str, Any] | None = None,
                       odometry: bool = False, particles: int | None = None,
                       seed: int | None = None) -> dict[str, Any]:
        """A new session; ``odometry=True`` when odometry events will come (topometric)."""
        body: dict[str, Any] = {"odometry": odometry}
        for k, v in (("id", id), ("prior", prior), ("particles", particles), ("seed", seed)):
            if v is not None:
                body[k] = v
        return self._call("POST", "/v1/sessions", body)

    def session(self, sid: str) -> dict[str, Any]:
        return self._call("GET", f"/v1/sessions/{sid}")

    def delete_session(self, sid: str) -> None:
        self._call("DELETE", f"/v1/sessions/{sid}")

    def pose(self, sid: str) -> dict[str, Any]:
        return self._call("GET", f"/v1/sessions/{sid}/pose")

    # ----- events --------------------------------------------------------------------------
    def event(self, sid: str, event: dict[str, Any]) -> dict[str, Any]:
        """Post a sign, action or odometry event (a sequence line); a sign answers the estimate."""
        return self._call("POST", f"/v1/sessions/{sid}/events", event)

    def sign(self, sid: str, cues: list[dict[str, Any]], t: float | None = None) -> dict[str, Any]:
        return self.event(sid, _with_t({"type": "sign", "cues": cues}, t))

    def action(self, sid: str, moves: list[str], turn: float = 0.0, t: float | None = None) -> dict[str, Any]:
        return self.event(sid, _with_t({"type": "action", "moves": moves, "turn": turn}, t))

    def odometry(self, sid: str, delta: list[float], t: float | None = None) -> dict[str, Any]:
        """A robot-frame increment [forward, sideways, up, rotation] (m, rad)."""
        return self.event(sid, _with_t({"type": "odometry", "delta": list(delta)}, t))

    def image(self, sid: str, data: bytes, t: float | None = None, name: str | None = None,
              wait: bool = False, content_type: str = "image/jpeg") -> dict[str, Any]:
        """Upload a frame. Without `wait` it is queued (the service may drop it for a newer
        one); with `wait` the answer is the estimate after it (or ``dropped``)."""
        params: dict[str, Any] = {"wait": "1" if wait else "0"}
        if t is not None:
            params["t"] = repr(float(t))
        if name:
            params["name"] = name
        return self._call("POST", f"/v1/sessions/{sid}/images", body=data,
                          content_type=content_type, params=params)

    def stream(self, sid: str, open_timeout: float = 10.0) -> Iterator[dict[str, Any]]:
        """Every new estimate of a session, as it comes (a WebSocket)."""
        from websockets.sync.client import connect

        url = "ws" + self.base_url[4:] + f"/v1/sessions/{sid}/stream"
        with connect(url, open_timeout=open_timeout) as ws:
            for msg in ws:
                yield json.loads(msg)

    def run_sequence(self, sid: str, path: str | Path) -> list[dict[str, Any]]:
        """Post every event of a sequence file (images uploaded, waited for); returns the
        estimates, one per sign or image event, as `signloc localize` writes them."""
        from signloc.sequence import iter_json_lines

        path = Path(path)
        out = []
        for _, obj in iter_json_lines(path, "sequence"):
            if isinstance(obj, dict) and obj.get("type") == "image":
                img = Path(obj.get("path", ""))
                img = img if img.is_absolute() else path.parent / img
                ctype = "image/png" if img.suffix.lower() == ".png" else "image/jpeg"
                out.append(self.image(sid, img.read_bytes(), t=obj.get("t"), name=img.name,
                                      wait=True, content_type=ctype))
            else:
                res = self.event(sid, obj)
                if isinstance(obj, dict) and obj.get("type") == "sign":
                    out.append(res)
        return out


def _with_t(event: dict[str, Any], t: float | None) -> dict[str, Any]:
    if t is not None:
        event["t"] = t
    return event


def _server_timing(header: str | None) -> dict[str, float]:
    """The durations of a ``Server-Timing: NAME;dur=MS, ...`` header, by name."""
    out: dict[str, float] = {}
    for metric in (header or "").split(","):
        name, *params = (p.strip() for p in metric.split(";"))
        for p in params:
            if p.startswith("dur="):
                try:
                    out[name] = float(p[4:])
                except ValueError:
                    pass
    return out


def _reason(r: urllib3.BaseHTTPResponse) -> str:
    """The one-line reason of a refusal (``{"error": ...}``, else the body or status text)."""
    text = r.data.decode("utf-8", "replace")
    try:
        doc = json.loads(text)
    except ValueError:
        return text.strip() or (r.reason or str(r.status))
    return doc.get("error", text) if isinstance(doc, dict) else text
