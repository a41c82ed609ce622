"""Running the service on uvicorn: bind (port 0 picks a free one), announce, serve until
SIGINT/SIGTERM, then shut down gracefully (finish requests, save sessions)."""

from __future__ import annotations

import contextlib
import signal
import socket
import sys
import threading
from collections.abc import Callable

from signloc.errors import SignlocError
from signloc.service.core import Service


def bind(host: str, port: int) -> socket.socket:
    """A listening socket; an address in use or not available is bad input."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise SignlocError(f"cannot resolve --host {host!r}: {exc.strerror}") from None
    family, _, _, _, addr = infos[0]
    # proto must be IPPROTO_TCP: asyncio only sets TCP_NODELAY on such sockets (else each
    # answer waits ~40 ms for Nagle's algorithm and the client's delayed ACK)
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        raise SignlocError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def serve(service: Service, host: str = "127.0.0.1", port: int = 8765,
          announce: Callable[[str], None] | None = None) -> None:
    """Serve until interrupted; `announce` gets the base URL once listening."""
    import uvicorn

    from signloc.service.app import create_app

    sock = bind(host, port)
    bound = sock.getsockname()
    h = f"[{bound[0]}]" if ":" in bound[0] else bound[0]
    url = f"http://{h}:{bound[1]}"
    app = create_app(service)
    # no proxy-header rewriting (it listens on loopback; a reverse proxy in front says who
    # the client is itself) and no Server header: two fewer steps on every request
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on",
                            timeout_graceful_shutdown=10, ws_max_size=1024 * 1024,
                            proxy_headers=False, server_header=False)

    class Server(uvicorn.Server):
        async def startup(self, sockets=None) -> None:
            await super().startup(sockets=sockets)
            (announce or _print)(url)

        @contextlib.contextmanager
        def capture_signals(self):
            """SIGINT/SIGTERM start the graceful shutdown; the command then exits 0."""
            if threading.current_thread() is not threading.main_thread():
                yield
                return
            sigs = (signal.SIGINT, signal.SIGTERM)
            previous = {s: signal.signal(s, self.handle_exit) for s in sigs}
            try:
                yield
            finally:
                for s, h in previous.items():
                    signal.signal(s, h)

    Server(config).run(sockets=[sock])


def _print(url: str) -> None:
    print(f"signloc serve: listening on {url}", flush=True)
    sys.stdout.flush()
