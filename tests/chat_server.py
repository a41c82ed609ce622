"""A real chat-completions HTTP server on 127.0.0.1 with scripted answers, for tests.

It speaks enough of the OpenAI API (``POST /v1/chat/completions``) for the VLM client:
it records every request (path, headers, parsed body), answers from a queue of
scripted `Reply` objects and, when the queue is empty, with ``n`` choices drawn in
turn from ``contents`` (or one choice, when ``honour_n`` is False — like Ollama), or
refuses ``n > 1`` with llama.cpp's error when ``refuse_n`` is set.
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclass
class Reply:
    """One scripted HTTP answer; ``delay`` stalls before answering (timeouts)."""

    status: int = 200
    body: Any = None
    headers: dict[str, str] = field(default_factory=dict)
    delay: float = 0.0


def completion(*contents: str, model: str = "test-vlm") -> dict[str, Any]:
    """A chat-completions response body with one choice per content."""
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": 0,
        "model": model,
        "choices": [
            {"index": i, "finish_reason": "stop", "message": {"role": "assistant", "content": c}}
            for i, c in enumerate(contents)
        ],
        "usage": {"prompt_tokens": 10, "completion_tokens": 10, "total_tokens": 20},
    }


class ChatServer:
    """The scripted server; use as a context manager (it serves on a thread)."""

    def __init__(self) -> None:
        self.requests: list[dict[str, Any]] = []
        self.queue: list[Reply] = []
        self.contents: list[str] = ['{"cues": []}']
        self.honour_n = True
        self.refuse_n: Reply | None = None
        self.delay = 0.0
        self.inflight = 0
        self.max_inflight = 0
        self._lock = threading.Lock()
        self._cycle = None
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:  # quiet
                pass

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length)
                try:
                    body = json.loads(raw)
                except ValueError:
                    body = None
                reply = server._reply(self.path, dict(self.headers.items()), body)
                with server._lock:
                    server.inflight += 1
                    server.max_inflight = max(server.max_inflight, server.inflight)
                try:
                    if reply.delay:
                        time.sleep(reply.delay)
                    payload = reply.body
                    data = payload.encode() if isinstance(payload, str) else json.dumps(payload).encode()
                    self.send_response(reply.status)
                    ctype = "text/plain" if isinstance(payload, str) else "application/json"
                    self.send_header("Content-Type", ctype)
                    self.send_header("Content-Length", str(len(data)))
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test)
                finally:
                    with server._lock:
                        server.inflight -= 1

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/v1"
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)

    def _reply(self, path: str, headers: dict[str, str], body: Any) -> Reply:
        with self._lock:
            self.requests.append({"path": path, "headers": {k.lower(): v for k, v in headers.items()},
                                  "body": body})
            if self.queue:
                return self.queue.pop(0)
            n = int((body or {}).get("n", 1) or 1)
            if n > 1 and self.refuse_n is not None:
                return self.refuse_n
            if self._cycle is None:
                self._cycle = itertools.cycle(list(self.contents))
            k = n if self.honour_n else 1
            return Reply(200, completion(*[next(self._cycle) for _ in range(k)]), delay=self.delay)

    def set_contents(self, contents: list[str]) -> None:
        with self._lock:
            self.contents = list(contents)
            self._cycle = None

    def bodies(self) -> list[dict[str, Any]]:
        return [r["body"] for r in self.requests]

    def __enter__(self) -> ChatServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
