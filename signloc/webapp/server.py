"""The NavGraphApp HTTP server: a Starlette app over an `EditSession` (docs/navgraphapp.md).

Every request needs the access token (``X-Signloc-Token`` header, ``token`` query
parameter, or the cookie the page sets). Files are only ever named by index (plans,
run images) or fixed (the opened graph, ``--out``): no request carries a path.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import threading
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from signloc.webapp.plans import Plan
from signloc.webapp.replay import Replay
from signloc.webapp.session import EditError, EditSession, SaveConflict, layer_of

log = logging.getLogger(__name__)

TOKEN_HEADER = "x-signloc-token"
COOKIE = "signloc_token"


@dataclass
class AppState:
    session: EditSession
    plans: list[Plan] = field(default_factory=list)
    replay: Replay | None = None
    token: str = field(default_factory=lambda: secrets.token_urlsafe(24))
    title: str = "NavGraphApp"
    notes: list[str] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)


def static_dir() -> Path:
    return Path(str(resources.files("signloc.webapp") / "static"))


def cookie_name(scope) -> str:
    """The token cookie, per port: cookies ignore ports, two servers on one host must not
    overwrite each other's."""
    server = scope.get("server") or ("", 0)
    return f"{COOKIE}_{server[1]}"


class TokenGuard:
    """ASGI middleware: refuse (403) any request without the right token."""

    def __init__(self, app, token: str) -> None:
        self.app, self.token = app, token

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        req = Request(scope)
        given = (req.headers.get(TOKEN_HEADER) or req.query_params.get("token")
                 or req.cookies.get(cookie_name(scope)) or "")
        if not secrets.compare_digest(given.encode(), self.token.encode()):
            resp = JSONResponse({"error": "missing or wrong access token (open the URL that "
                                 "signloc printed)"}, status_code=403)
            return await resp(scope, receive, send)
        return await self.app(scope, receive, send)


def _rings(wkt_text: Any) -> list[list[list[float]]] | None:
    if not isinstance(wkt_text, str) or not wkt_text:
        return None
    from shapely import wkt
    from shapely.errors import GEOSException

    try:
        geom = wkt.loads(wkt_text)
    except GEOSException as exc:
        log.warning("polygon not shown, not valid WKT (%s)", exc)
        return None
    out = []
    for g in getattr(geom, "geoms", [geom]):
        ext = getattr(g, "exterior", None)
        if ext is not None:
            out.append([[round(x, 3), round(y, 3)] for x, y, *_ in ext.coords])
    return out or None


def client_node(item: dict[str, Any]) -> dict[str, Any]:
    """A node for the page: its attributes, its layer and its polygon as rings."""
    if item.get("deleted"):
        return item
    out = {k: v for k, v in item.items() if k != "polygon"}
    out["layer"] = layer_of(item)
    rings = _rings(item.get("polygon"))
    if rings:
        out["rings"] = rings
    if item.get("polygon"):
        out["has_polygon"] = True
    return out


def _client_patch(p: dict[str, Any]) -> dict[str, Any]:
    return {**p, "nodes": [client_node(n) for n in p["nodes"]]}


def graph_payload(state: AppState) -> dict[str, Any]:
    from signloc.graph.io_json import to_dict
    from signloc.graph.model import EDGE_KINDS, NODE_KINDS

    s = state.session
    doc = to_dict(s.graph)
    nodes = [client_node(n) for n in doc["nodes"]]
    edges = [{k: v for k, v in e.items() if k in ("source", "target", "kind", "length")}
             for e in doc["edges"]]
    layers = sorted({n["layer"] for n in nodes} | {p.layer for p in state.plans if p.layer},
                    key=lambda x: (x != "outdoor", x))
    # floor/building of a new node on each layer: as its nodes have them, else its plan's
    layer_attrs = {p.layer: p.attrs for p in state.plans if p.layer}
    for n in nodes:
        if n["layer"] != "outdoor":
            layer_attrs.setdefault(n["layer"], {"floor": n.get("floor"),
                                                "building": n.get("building")})
    return {"rev": s.rev, "readonly": s.readonly, "title": state.title,
            "target": str(s.target) if s.target else None, "meta": doc["meta"],
            "nodes": nodes, "edges": edges, "layers": layers or ["outdoor"],
            "layer_attrs": layer_attrs,
            "plans": [p.to_json(i) for i, p in enumerate(state.plans)],
            "node_kinds": list(NODE_KINDS), "edge_kinds": list(EDGE_KINDS),
            "can_undo": bool(s._undo), "can_redo": bool(s._redo),
            "dirty": s.rev != s.saved_rev, "notes": state.notes,
            "replay": state.replay is not None}


def _error(exc: Exception, status: int) -> JSONResponse:
    return JSONResponse({"error": str(exc)}, status_code=status)


async def _body(request: Request) -> dict[str, Any]:
    try:
        body = await request.json()
    except ValueError:  # json.JSONDecodeError and UnicodeDecodeError
        raise EditError("the request body must be JSON") from None
    if not isinstance(body, dict):
        raise EditError("the request body must be a JSON object")
    return body


class _Api:
    """The HTTP handlers of one app: `state` shared, graph operations one at a time."""

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.s = state.session

    async def run(self, fn, *args):
        """Run a graph operation off the event loop, one at a time."""
        def locked():
            with self.state.lock:
                return fn(*args)
        try:
            return await asyncio.to_thread(locked)
        except SaveConflict as exc:
            return _error(exc, 409)
        except EditError as exc:
            return _error(exc, 400)

    def as_json(self, fn):
        async def handler(request: Request):
            out = await self.run(fn, request)
            return out if isinstance(out, Response) else JSONResponse(out)
        return handler

    async def index(self, request: Request):
        resp = FileResponse(static_dir() / "index.html", headers={"Cache-Control": "no-store"})
        resp.set_cookie(cookie_name(request.scope), self.state.token, httponly=True,
                        samesite="strict")
        return resp

    async def edit(self, request: Request):
        try:
            body = await _body(request)
        except EditError as exc:
            return _error(exc, 400)
        out = await self.run(lambda: self.s.apply(body.get("ops"), body.get("base_rev")))
        return out if isinstance(out, Response) else JSONResponse(_client_patch(out))

    async def undo(self, request: Request):
        out = await self.run(self.s.undo)
        return out if isinstance(out, Response) else JSONResponse(_client_patch(out))

    async def redo(self, request: Request):
        out = await self.run(self.s.redo)
        return out if isinstance(out, Response) else JSONResponse(_client_patch(out))

    def _wall_test(self):
        by_layer = {p.layer: p for p in self.state.plans if p.px_per_m}
        if not by_layer:
            return None

        def test(layer, xy):
            plan = by_layer.get(layer) or by_layer.get(None)
            return None if plan is None else plan.on_wall(xy)
        return test

    def validate(self, request: Request):
        from signloc.webapp.validate import validate as run_checks

        return run_checks(self.s.graph, self._wall_test())

    async def plan(self, request: Request):
        i = request.path_params["i"]
        if not 0 <= i < len(self.state.plans):
            return _error(EditError(f"no plan #{i}"), 404)
        p = self.state.plans[i]
        return FileResponse(p.path, media_type=p.media_type)

    def export(self, request: Request):
        import json

        from signloc.graph.io_geojson import to_geojson

        s = self.s
        name = (s.target or s.source or Path("graph")).name.split(".")[0] or "graph"
        return Response(json.dumps(to_geojson(s.graph)), media_type="application/geo+json",
                        headers={"Content-Disposition": f'attachment; filename="{name}.geojson"'})

    def run_info(self, request: Request):
        if self.state.replay is None:
            raise EditError("no run loaded (open with `signloc view`)")
        return self.state.replay.to_json()

    def run_particles(self, request: Request):
        k = request.path_params["k"]
        replay = self.state.replay
        if replay is None or k not in replay.particles:
            return {"frame": k, "nodes": [], "mass": [], "heading": [], "concentration": []}
        return replay.particles[k]

    async def run_image(self, request: Request):
        k = request.path_params["k"]
        img = self.state.replay.images.get(k) if self.state.replay else None
        if img is None or not img.is_file():
            return _error(EditError(f"no image for frame {k}"), 404)
        return FileResponse(img)


def create_app(state: AppState) -> TokenGuard:
    """The ASGI app (wrapped in the token guard)."""
    api, s = _Api(state), state.session
    routes = [
        Route("/", api.index),
        Route("/api/graph", api.as_json(lambda r: graph_payload(state))),
        Route("/api/edit", api.edit, methods=["POST"]),
        Route("/api/undo", api.undo, methods=["POST"]),
        Route("/api/redo", api.redo, methods=["POST"]),
        Route("/api/validate", api.as_json(api.validate)),
        Route("/api/save", api.as_json(lambda r: s.save()), methods=["POST"]),
        Route("/api/export.geojson", api.as_json(api.export)),
        Route("/api/plan/{i:int}", api.plan),
        Route("/api/run", api.as_json(api.run_info)),
        Route("/api/run/particles/{k:int}", api.as_json(api.run_particles)),
        Route("/api/run/image/{k:int}", api.run_image),
        Mount("/static", StaticFiles(directory=static_dir()), name="static"),
    ]
    return TokenGuard(Starlette(routes=routes), state.token)


def serve(state: AppState, host: str = "127.0.0.1", port: int = 0, open_browser: bool = False,
          ready=None) -> None:
    """Run the app with uvicorn until interrupted; prints the URL with the token.

    `port` 0 picks a free port. `ready(url)` (if given) is called once the server listens.
    """
    import uvicorn

    from signloc.service.server import bind  # the localization service's socket (TCP_NODELAY)

    sock = bind(host, port)
    port = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{port}/?token={state.token}"
    print(f"{state.title}: {url}", flush=True)
    print("press Ctrl+C to stop", flush=True)
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    config = uvicorn.Config(create_app(state), log_level="warning", lifespan="off")
    server = uvicorn.Server(config)
    if ready is not None:
        ready(url)
    server.run(sockets=[sock])
