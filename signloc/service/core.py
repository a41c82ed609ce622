"""The service's state: graph, config, sessions, the frame pool, the store and metrics."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import secrets
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

from signloc.errors import SignlocError
from signloc.service.frames import FramePool
from signloc.service.metrics import Metrics
from signloc.service.persist import restore, snapshot
from signloc.service.refused import Refused
from signloc.service.session import Session
from signloc.service.settings import service_settings
from signloc.service.shared import SharedMotion
from signloc.service.spec import new_spec
from signloc.service.store import ID_RE, Store
from signloc.service.warm import template, warm

if TYPE_CHECKING:
    from signloc.config import Config
    from signloc.graph.model import NavGraph
    from signloc.localization.run import Localizer

log = logging.getLogger(__name__)


def freeze_heap() -> None:
    """Move every object alive now (graph, tables, caches, plugins: a long-lived heap of
    ~10^5 objects) out of the garbage collector's sight (`gc.freeze`), so that the collections
    the requests' garbage triggers scan only young objects: a full collection of the whole
    heap would otherwise stall every session for milliseconds at random events."""
    gc.collect()
    gc.freeze()


class Service:
    """Everything behind the HTTP API (no web framework here: `signloc.service.app` is)."""

    def __init__(self, graph: NavGraph, config: Config, state_dir: str | None = None,
                 workers: int | None = None) -> None:
        self.graph, self.config = graph, config
        self.settings = service_settings(config)
        if workers is not None:
            if workers < 1:
                raise SignlocError("--workers must be at least 1")
            self.settings["workers"] = workers
        from signloc.registry import get_registry

        self.plugins = SharedMotion(get_registry())  # motion models built once, copied per session
        self._check_plugins()
        folder = state_dir if state_dir is not None else self.settings["state_dir"]
        if folder and state_dir is None:
            folder = str(config.resolve_path(folder))
        self.store = Store(folder) if folder else None
        self.sessions: dict[str, Session] = {}
        # one thread writes every snapshot, in the order taken: an older snapshot of a session
        # never lands after a newer one
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="signloc-snapshot")
        self._saving: set[str] = set()
        self._stopped = False
        self._creating: set[str] = set()  # ids of sessions whose first snapshot is being written
        self._template: Localizer | None = None
        self.pool = FramePool(int(self.settings["workers"]), self._make_pipeline)
        self.metrics = Metrics(lambda: len(self.sessions), lambda: self.pool.busy,
                               lambda: self.pool.waiting)

    def _check_plugins(self) -> None:
        """A bad plugin name or parameter is reported at start, not at the first frame: the
        light plugins are created once here; the text spotter (model loading) only named."""
        from signloc.registry import get_registry

        reg = get_registry()
        for slot in ("text_spotter",):
            name, _ = self.config.plugin(slot)
            try:
                reg.info(slot, name)
            except SignlocError as exc:
                raise SignlocError(exc.problem, path=self.config.source, key=f"{slot}.plugin") from None
        for slot in ("sign_detector", "sign_parser", "motion_model"):
            self.config.create(slot, graph=self.graph)

    def template(self) -> Localizer:
        """The localizer whose filter caches every session shares (`signloc.service.warm`)."""
        if self._template is None:
            self._template = template(self.graph, self.config, self.plugins)
        return self._template

    def _make_pipeline(self) -> Any:
        from signloc.signs.pipeline import SignPipeline

        return SignPipeline(self.config, self.graph).prepare()

    # ----- lifecycle -------------------------------------------------------------------
    def start(self) -> None:
        """Warm the shared caches, start the frame pool, restore the saved sessions."""
        done = warm(self.template(), float(self.settings["warm_s"]))
        log.info("warmed up: routes toward %(routed)d of %(labels)d labels in %(seconds)s s", done)
        self.pool.start(asyncio.get_running_loop())
        if self.store is not None:
            for sid in self.store.saved():
                self._restore(sid)
        freeze_heap()

    def _restore(self, sid: str) -> None:
        assert self.store is not None
        try:
            meta, arrays, journal = self.store.load(sid)
            s = Session(self, meta["spec"])
            n = restore(s, meta, arrays, journal)
        except (SignlocError, KeyError, ValueError, TypeError, Refused) as exc:
            log.error("session %s not restored: %s", sid, exc)
            return
        self.sessions[sid] = s
        self.save(s)  # a fresh journal: a torn last line must not stay in the middle of one
        log.info("restored session %s (%d events, %d from the journal)", sid, s.applied, n)

    def stop(self) -> None:
        """Save every session and stop the pool (graceful shutdown)."""
        self._writer.shutdown(wait=True)  # the snapshots in flight land first
        self._stopped = True
        for s in list(self.sessions.values()):
            if self.store is not None:
                self.save(s)
            s.close()
        self.pool.stop()
        if self.store is not None:
            self.store.close()

    def save(self, s: Session) -> None:
        """Snapshot a session now, on this thread (creation, restore, shutdown)."""
        if self.store is not None:
            if self._stopped:  # the snapshot thread is done: nothing else writes any more
                self.store.save(s.id, *snapshot(s))
                return
            # behind the snapshots in flight, so none of theirs lands after this one
            self._write_snapshot(s).result()
            self.store.reset_journal(s.id)

    def _write_snapshot(self, s: Session) -> Future:
        """The session's state copied now, its file written by the snapshot thread."""
        assert self.store is not None
        meta, arrays = snapshot(s)
        return self._writer.submit(self.store.write_snapshot, s.id, meta, arrays)

    def save_later(self, s: Session) -> None:
        """Snapshot a session off the event loop: the state is copied and the journal sealed
        here, the file written by the snapshot thread, the sealed segments deleted once it is
        on disk (`signloc.service.store`). One snapshot in flight per session: a trigger
        meanwhile is skipped (the journal covers the events until the next one)."""
        if self.store is None or s.id in self._saving:
            return
        loop = asyncio.get_running_loop()
        sealed = self.store.seal_journal(s.id)  # no event is journaled in between: no await
        self._saving.add(s.id)
        job = self._write_snapshot(s)

        def done(f: Future) -> None:
            with contextlib.suppress(RuntimeError):  # the loop is closed: the service stopped
                loop.call_soon_threadsafe(self._saved, s, sealed, f)

        job.add_done_callback(done)

    def wait_snapshots(self, timeout: float | None = None) -> None:
        """Block until every snapshot taken so far is written (not on the event loop)."""
        if not self._stopped:
            self._writer.submit(lambda: None).result(timeout)

    def _saved(self, s: Session, sealed: list, job: Future) -> None:
        """A background snapshot finished (on the event loop)."""
        self._saving.discard(s.id)
        if self.store is None:
            return
        if job.exception() is not None:  # the older snapshot and the segments still hold all
            log.error("session %s: snapshot not written: %s", s.id, job.exception())
            return
        current = self.sessions.get(s.id)
        if current is None:  # deleted while it was written: it must not come back
            self.store.delete(s.id)
        elif current is s:
            self.store.drop_segments(sealed)

    # ----- sessions --------------------------------------------------------------------
    def create(self, body: Any) -> Session:
        """A new session, saved before it is returned (on this thread)."""
        s = self._new_session(body)
        self.sessions[s.id] = s
        self.save(s)
        return s

    async def create_async(self, body: Any) -> Session:
        """`create` for the event loop: the first snapshot (an fsync) is written by the
        snapshot thread meanwhile other sessions go on; the session is served once it is
        on disk (events posted to it before are refused 404, none is journaled unsaved)."""
        s = self._new_session(body)
        self._creating.add(s.id)
        try:
            if self.store is not None:
                await asyncio.wrap_future(self._write_snapshot(s))
                self.store.reset_journal(s.id)
        finally:
            self._creating.discard(s.id)
        self.sessions[s.id] = s
        return s

    def _new_session(self, body: Any) -> Session:
        if not isinstance(body, dict):
            raise Refused(400, "the session must be a JSON object")
        sid = body.get("id") or secrets.token_hex(6)
        if not isinstance(sid, str) or not ID_RE.match(sid):
            raise Refused(400, "id must be 1-64 letters, digits, '.', '_' or '-'")
        if sid in self.sessions or sid in self._creating:
            raise Refused(409, f"session {sid!r} exists")
        if len(self.sessions) + len(self._creating) >= int(self.settings["max_sessions"]):
            raise Refused(503, f"too many sessions (max_sessions = {self.settings['max_sessions']})")
        s = Session(self, new_spec(body, sid))
        s.initialize()
        return s

    def get(self, sid: str) -> Session:
        s = self.sessions.get(sid)
        if s is None:
            raise Refused(404, f"no session {sid!r}")
        return s

    def delete(self, sid: str) -> None:
        s = self.get(sid)
        s.close()
        del self.sessions[sid]
        if self.store is not None:
            self.store.delete(sid)
