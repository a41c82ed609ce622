"""The HTTP API (version 1) and WebSocket stream of the service, on Starlette.

    GET    /v1/health                      status, version, sessions
    GET    /metrics                        Prometheus text format
    GET    /v1/sessions                    list
    POST   /v1/sessions                    create: {"id"?, "prior"?, "odometry"?, "particles"?, "seed"?}
    GET    /v1/sessions/{id}               one session
    DELETE /v1/sessions/{id}               delete (and its saved files)
    GET    /v1/sessions/{id}/pose          the estimate now
    POST   /v1/sessions/{id}/events        a sign, action or odometry event (JSON, as in a sequence)
    POST   /v1/sessions/{id}/images?t=&name=&wait=   JPEG/PNG bytes
    WS     /v1/sessions/{id}/stream        every new estimate, as JSON text

Errors are JSON ``{"error": "one line"}`` with a 4xx/5xx status.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from typing import Any

from starlette.applications import Starlette
from starlette.requests import ClientDisconnect, Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from signloc import __version__
from signloc.sequence import _jsonable
from signloc.service.core import Service
from signloc.service.metrics import CONTENT_TYPE
from signloc.service.refused import Refused
from signloc.service.session import Session
from signloc.service.timing import Timing
from signloc.signs.image_bytes import safe_name

IMAGE_TYPES = ("image/jpeg", "image/png", "application/octet-stream")


def _json(obj: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(_jsonable(obj), status_code=status)


async def read_body(request: Request, limit: int, what: str) -> bytes:
    """The request body, refused (413) as soon as it is known to exceed `limit` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise Refused(413, f"{what} too large ({declared} bytes > {limit})")
    chunks, n = [], 0
    try:
        async for chunk in request.stream():
            n += len(chunk)
            if n > limit:
                raise Refused(413, f"{what} too large (> {limit} bytes)")
            chunks.append(chunk)
    except ClientDisconnect:
        raise Refused(400, "the client disconnected during the upload") from None
    return b"".join(chunks)


async def read_json(request: Request, limit: int) -> Any:
    body = await read_body(request, limit, "event")
    try:
        return json.loads(body) if body.strip() else {}
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise Refused(400, f"not JSON: {getattr(exc, 'msg', exc)}") from None


def _flag(value: str | None) -> bool:
    return (value or "").lower() in ("1", "true", "yes")


def _svc(conn: Request | WebSocket) -> Service:
    return conn.app.state.service


def _limit(request: Request, key: str) -> int:
    return int(_svc(request).settings[key])


async def health(request: Request) -> Response:
    service = _svc(request)
    return _json({"status": "ok", "version": __version__, "api": 1,
                  "sessions": len(service.sessions),
                  "uptime_s": round(time.time() - request.app.state.started, 1),
                  "frames": {"workers": service.pool.workers, "busy": service.pool.busy,
                             "waiting": service.pool.waiting}})


async def metrics(request: Request) -> Response:
    return Response(_svc(request).metrics.render(), media_type=CONTENT_TYPE)


async def sessions(request: Request) -> Response:
    service = _svc(request)
    if request.method == "POST":
        s = await service.create_async(await read_json(request, _limit(request, "max_event_bytes")))
        return _json(s.info(), 201)
    return _json({"sessions": [s.info() for s in service.sessions.values()]})


async def session(request: Request) -> Response:
    sid = request.path_params["sid"]
    if request.method == "DELETE":
        _svc(request).delete(sid)
        return Response(status_code=204)
    return _json(_svc(request).get(sid).info())


async def pose(request: Request) -> Response:
    return _json(_svc(request).get(request.path_params["sid"]).pose())


async def events(request: Request) -> Response:
    service = _svc(request)
    s = service.get(request.path_params["sid"])
    obj = await read_json(request, _limit(request, "max_event_bytes"))
    if isinstance(obj, dict) and obj.get("type") == "image":
        raise Refused(400, "post image bytes to /images (an image path is not read by the service)")
    try:
        item = s.accept(obj)
    except Refused:
        service.metrics.events.labels(str(obj.get("type") if isinstance(obj, dict) else "?"),
                                      "refused").inc()
        raise
    return _json(await asyncio.shield(item.future))


def _image_event(request: Request) -> dict[str, Any]:
    """The image event of an upload's query (``t``, ``name``), validated."""
    ctype = request.headers.get("content-type", "application/octet-stream").split(";")[0].strip()
    if ctype not in IMAGE_TYPES:
        raise Refused(415, f"content type {ctype!r} is not an image (send {', '.join(IMAGE_TYPES[:2])})")
    q = request.query_params
    obj: dict[str, Any] = {"type": "image", "path": safe_name(q.get("name"))}
    if q.get("t") is not None:
        try:
            obj["t"] = float(q["t"])
        except ValueError:
            raise Refused(400, f"t must be a number, got {q['t']!r}") from None
        if not math.isfinite(obj["t"]):
            raise Refused(400, "t must be finite")
    return obj


async def images(request: Request) -> Response:
    s = _svc(request).get(request.path_params["sid"])
    obj = _image_event(request)
    data = await read_body(request, _limit(request, "max_image_bytes"), "image")
    if not data:
        raise Refused(400, "empty image")
    item = s.accept(obj, data=data, name=obj["path"])
    if _flag(request.query_params.get("wait")):
        return _json(await asyncio.shield(item.future))
    if item.future.done() and item.future.exception() is None:
        return _json(item.future.result())
    return _json({"event": item.ev.index, "queued": True, "session": s.id,
                  "frames_dropped": s.counts["frames_dropped"] + s.counts["frames_timed_out"]}, 202)


async def stream(ws: WebSocket) -> None:
    """Every new estimate of a session as JSON text, until it closes or the client goes."""
    s = _svc(ws).sessions.get(ws.path_params["sid"])
    await ws.accept()
    if s is None:
        await ws.close(code=4404, reason="no such session")
        return
    q: asyncio.Queue = asyncio.Queue(maxsize=int(_svc(ws).settings["stream_queue"]))
    s.subscribers.add(q)
    receiver = asyncio.create_task(_drain(ws))
    try:
        await _forward(ws, s, q, receiver)
    except (WebSocketDisconnect, RuntimeError):
        return
    finally:
        s.subscribers.discard(q)
        receiver.cancel()
        with contextlib.suppress(RuntimeError, OSError, WebSocketDisconnect):
            await ws.close()  # already closed (RuntimeError) or the client is gone (OSError)


async def _forward(ws: WebSocket, s: Session, q: asyncio.Queue, receiver: asyncio.Task) -> None:
    while not s.closed:
        getter = asyncio.create_task(q.get())
        done, _ = await asyncio.wait({getter, receiver}, return_when=asyncio.FIRST_COMPLETED)
        if receiver in done:
            getter.cancel()
            return
        msg = getter.result()
        if msg is None:  # the session was deleted or the service stops
            await ws.close(code=1001, reason="session closed")
            return
        await ws.send_text(json.dumps(_jsonable(msg)))


async def refused(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, Refused)
    return _json({"error": exc.reason}, exc.status)


@contextlib.asynccontextmanager
async def lifespan(app: Starlette):
    app.state.service.start()
    try:
        yield
    finally:
        app.state.service.stop()


ROUTES = [
    Route("/v1/health", health),
    Route("/metrics", metrics),
    Route("/v1/sessions", sessions, methods=["GET", "POST"]),
    Route("/v1/sessions/{sid}", session, methods=["GET", "DELETE"]),
    Route("/v1/sessions/{sid}/pose", pose),
    Route("/v1/sessions/{sid}/events", events, methods=["POST"]),
    Route("/v1/sessions/{sid}/images", images, methods=["POST"]),
    WebSocketRoute("/v1/sessions/{sid}/stream", stream),
]


def create_app(service: Service) -> Timing:
    """The ASGI app serving `service` (started and stopped with the app's lifespan), each
    answer timed (`signloc.service.timing`)."""
    app = Starlette(routes=ROUTES, exception_handlers={Refused: refused}, lifespan=lifespan)
    app.state.service = service
    app.state.started = time.time()
    return Timing(app, service.metrics.request)


async def _drain(ws: WebSocket) -> None:
    """Read (and ignore) what the client sends, until it goes."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
