"""The live localization service as a real process on 127.0.0.1, driven by `signloc.client`."""

from __future__ import annotations

import json
import socket
import threading
import time
from urllib.parse import urlparse

import pytest
from runs import OFFLINE_CONFIG, campus_run, localize_reference, same

from signloc.client import Client, ServiceError
from signloc.service.process import MAIN, ServiceProcess

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory, campus):
    """Two campus runs (odometry, actions) with photos, their config and `localize` results."""
    d = tmp_path_factory.mktemp("service-runs")
    cfg = d / "c.toml"
    cfg.write_text(OFFLINE_CONFIG)
    out = {}
    for motion, seed in (("odometry", 5), ("actions", 8)):
        events, seq = campus_run(campus, d / motion, motion=motion, seed=seed)
        ref = localize_reference(seq, cfg, d / f"{motion}-ref.jsonl")
        out[motion] = (events, seq, ref)
    return d, cfg, out


def test_client_drives_campus_runs_and_gets_the_estimates_of_localize(runs):
    d, cfg, seqs = runs
    with ServiceProcess("--config", str(cfg)) as svc, Client(svc.url) as c:
        assert c.health()["status"] == "ok"
        ids = {m: c.create_session(id=f"robot-{m}", odometry=(m == "odometry"))["id"] for m in seqs}
        assert sorted(s["id"] for s in c.sessions()) == sorted(ids.values())
        streamed: list[dict] = []
        n_signs = len(seqs["odometry"][2])

        def listen() -> None:
            for est in Client(svc.url).stream(ids["odometry"]):
                streamed.append(est)
                if len(streamed) == n_signs:
                    return

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        time.sleep(0.5)  # the stream is open before the first event
        got: dict[str, list] = {}

        def drive(m: str) -> None:
            with Client(svc.url) as own:
                got[m] = own.run_sequence(ids[m], seqs[m][1])

        threads = [threading.Thread(target=drive, args=(m,)) for m in seqs]  # several robots at once
        for t in threads:
            t.start()
        for t in threads:
            t.join(300)
        for m, (events, _, ref) in seqs.items():
            assert len(got[m]) == len(ref) == sum(e["type"] in ("sign", "image") for e in events)
            for a, b in zip(got[m], ref, strict=True):
                assert not same(a, b), (m, same(a, b))
            last = got[m][-1]
            assert {"floor", "building", "covariance", "lost", "t"} <= set(last)
            cov = last["covariance"]
            assert len(cov) == 3 and all(cov[i][i] >= 0 for i in range(3))
            assert cov[0][1] == cov[1][0]
        listener.join(30)
        assert [e["event"] for e in streamed] == [r["event"] for r in seqs["odometry"][2]]
        pose = c.pose(ids["odometry"])
        assert pose["event"] == seqs["odometry"][2][-1]["event"]
        assert pose["node"] == got["odometry"][-1]["node"]
        # the service's own time and CPU time on the request, from its Server-Timing header
        assert c.last_server_ms is not None and c.last_server_cpu_ms is not None
        assert 0 < c.last_server_cpu_ms <= c.last_server_ms + 1.0
        info = c.session(ids["odometry"])
        assert info["frames_read"] == sum(e["type"] == "image" for e in seqs["odometry"][0])
        assert info["frames_dropped"] == 0
        metrics = c.metrics()
        assert 'signloc_events_total{outcome="applied",type="odometry"}' in metrics
        assert 'signloc_update_latency_seconds{quantile="0.99",type="sign"}' in metrics
        assert "signloc_sessions 2.0" in metrics
        assert 'signloc_request_seconds_count{route="events"}' in metrics
        ended = threading.Event()
        waiter = threading.Thread(target=lambda: (list(Client(svc.url).stream(ids["actions"])), ended.set()),
                                  daemon=True)
        waiter.start()
        time.sleep(0.5)
        c.delete_session(ids["actions"])
        assert ended.wait(10)  # deleting a session ends its streams
        assert [s["id"] for s in c.sessions()] == [ids["odometry"]]
        with pytest.raises(ServiceError) as e:
            c.pose(ids["actions"])
        assert e.value.status == 404


def _raw(url: str, head: bytes, body: bytes = b"", close_early: bool = False) -> bytes:
    """A hand-made HTTP request; with `close_early` the client goes away mid-body."""
    u = urlparse(url)
    with socket.create_connection((u.hostname, u.port), timeout=30) as s:
        s.sendall(head + body)
        if close_early:
            return b""
        s.shutdown(socket.SHUT_WR) if not body else None
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
        return b"".join(chunks)


def test_bad_input_is_refused_with_one_line_and_the_session_is_unharmed(runs, tmp_path):
    d, cfg, seqs = runs
    with ServiceProcess("--config", str(cfg)) as svc, Client(svc.url) as c:
        sid = c.create_session(id="r1")["id"]
        good = {"type": "sign", "cues": [{"label": "Central Library", "directions": {"LEFT": 1.0}}], "t": 1.0}
        first = c.event(sid, good)
        before = c.session(sid)
        bad = [
            ({"type": "teleport"}, 400, "unknown event type"),
            ({"type": "sign", "cues": [{"label": "X", "directions": {"SIDEWAYS": 1}}]}, 400, "SIDEWAYS"),
            ({"type": "sign", "cues": [{"label": "X", "directions": {"LEFT": 0}}]}, 400, None),
            ({"type": "odometry", "delta": [1, 2]}, 400, "forward, sideways"),
            ({"type": "action", "moves": ["JUMP"]}, 400, "unknown move"),
            ({"type": "sign", "cues": [], "gt": {"node": "no-such-node"}}, 400, "not in the graph"),
            ({"type": "image", "path": "/etc/passwd"}, 400, "image bytes"),
            ({"type": "sign", "cues": [], "t": 0.5}, 409, "older than the last applied"),
            ([1, 2], 400, "JSON object"),
        ]
        for obj, status, words in bad:
            with pytest.raises(ServiceError) as e:
                c.event(sid, obj)
            assert e.value.status == status, obj
            assert "\n" not in e.value.reason and (words is None or words in e.value.reason), e.value.reason
        r = c.request("POST", f"/v1/sessions/{sid}/events", b"{not json")
        assert r.status == 400 and json.loads(r.data)["error"].startswith("not JSON")
        r = c.request("POST", f"/v1/sessions/{sid}/images", b"x", {"content-type": "text/plain"})
        assert r.status == 415
        r = c.request("POST", f"/v1/sessions/{sid}/images?t=nan", b"x", {"content-type": "image/jpeg"})
        assert r.status == 400
        with pytest.raises(ServiceError) as e:
            c.create_session(prior={"floor": "no such floor"})
        assert e.value.status == 400 and "no traversable node" in e.value.reason
        with pytest.raises(ServiceError) as e:
            c.create_session(id="r1")
        assert e.value.status == 409
        # 50 MB upload: refused from its header, before the body is read
        host = urlparse(svc.url).netloc
        head = (f"POST /v1/sessions/{sid}/images?t=2 HTTP/1.1\r\nHost: {host}\r\n"
                f"Content-Type: image/jpeg\r\nContent-Length: {50 * 1024 * 1024}\r\n\r\n").encode()
        reply = _raw(svc.url, head, b"\xff" * 65536)
        assert reply.startswith(b"HTTP/1.1 413") and b"image too large" in reply
        # a client that goes away mid-upload
        head = (f"POST /v1/sessions/{sid}/images?t=2 HTTP/1.1\r\nHost: {host}\r\n"
                f"Content-Type: image/jpeg\r\nContent-Length: 1000000\r\n\r\n").encode()
        for _ in range(3):
            _raw(svc.url, head, b"\xff" * 20000, close_early=True)
        time.sleep(0.3)
        after = c.session(sid)
        assert (after["events"], after["applied"], after["last"]) == (before["events"], before["applied"], before["last"])
        assert after["frames_received"] == 0
        again = c.event(sid, {**good, "t": 3.0})  # still serving, same filter
        assert again["event"] == first["event"] + 1
        assert c.health()["status"] == "ok"
        assert 'signloc_events_total{outcome="refused",type="sign"}' in c.metrics()


def test_a_hanging_vlm_drops_frames_and_everything_else_goes_on(runs, tmp_path):
    from chat_server import ChatServer

    d, _, seqs = runs
    frames = [(d / "odometry" / e["path"]).read_bytes() for e in seqs["odometry"][0] if e["type"] == "image"]
    with ChatServer() as vlm:
        vlm.delay = 30.0  # never answers in time
        cfg = tmp_path / "vlm.toml"
        cfg.write_text(f'[sign_parser]\nplugin = "vlm-http"\nbase_url = "{vlm.url}"\nmodel = "test-vlm"\n'
                       f'samples = 1\n[service]\nworkers = 1\nframe_timeout = 3.0\n')
        with ServiceProcess("--config", str(cfg)) as svc, Client(svc.url) as c:
            a = c.create_session(id="camera")["id"]
            b = c.create_session(id="other")["id"]
            sign = {"type": "sign", "cues": [{"label": "Central Library", "directions": {"LEFT": 1.0}}]}
            answers = []
            for k in range(8):  # frames keep coming, faster than they can be read
                answers.append(c.image(a, frames[k % len(frames)], t=10 + k * 0.1, name=f"f{k}.jpg"))
                t0 = time.perf_counter()
                c.event(b, {**sign, "t": float(k)})  # the other robot is served at once
                assert time.perf_counter() - t0 < 1.0
            assert all(r.get("queued") or r.get("dropped") for r in answers)
            t0 = time.perf_counter()
            early = c.event(a, {**sign, "t": 9.0})  # older than the frames: goes before them
            assert time.perf_counter() - t0 < 1.0 and early["event"] == 8
            assert c.session(a)["pending"] >= 1  # the frames are still there
            t0 = time.perf_counter()
            res = c.event(a, {**sign, "t": 15.0})  # waits for the frames before it, at most frame_timeout
            assert time.perf_counter() - t0 < 3.0 * 2 + 2
            assert res["event"] == 9 and "node" in res
            info = c.session(a)
            assert info["frames_received"] == 8
            assert info["frames_dropped"] >= 5, json.dumps([info, res, answers])  # keep the newest: nothing piles up
            assert info["frames_dropped"] + info["frames_timed_out"] == 8
            assert info["pending"] == 0
            assert len(vlm.requests) <= 2  # one worker: at most the frames it started
            m = c.metrics()
            assert 'signloc_frames_total{outcome="dropped"}' in m and 'signloc_frames_total{outcome="timed_out"}' in m
            assert c.health()["status"] == "ok"


def test_kill_and_restart_loses_no_acknowledged_event(runs, tmp_path):
    d, cfg, seqs = runs
    events, seq, ref = seqs["odometry"]
    state = tmp_path / "state"
    half = len(events) // 2
    first = seq.parent / "first-half.jsonl"  # beside the frames they name
    rest = seq.parent / "second-half.jsonl"
    for path, part in ((first, events[:half]), (rest, events[half:])):
        path.write_text("".join(json.dumps(e) + "\n" for e in part))
    svc = ServiceProcess("--config", str(cfg), "--state-dir", str(state)).start()
    with Client(svc.url) as c:
        c.create_session(id="robot", odometry=True)
        c.create_session(id="bystander")
        got = c.run_sequence("robot", first)
    svc.kill()  # no graceful shutdown: only the journal tells what was acknowledged
    with ServiceProcess("--config", str(cfg), "--state-dir", str(state)) as svc2, Client(svc2.url) as c:
        assert sorted(s["id"] for s in c.sessions()) == ["bystander", "robot"]
        assert c.session("robot")["applied"] == half
        with pytest.raises(ServiceError) as e:  # time order survives the restart too
            c.odometry("robot", [0.0, 0.0, 0.0, 0.1], t=events[half - 1]["t"] - 0.1)
        assert e.value.status == 409
        got += c.run_sequence("robot", rest)
        assert c.event("bystander", {"type": "action", "moves": ["STRAIGHT"]})["applied"]
        code = svc2.stop()
    assert code == 0
    assert (state / "robot.journal.jsonl").read_text() == ""  # graceful: all in the snapshot
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert not same(a, b), same(a, b)


def test_serve_refuses_a_bad_config_or_a_busy_port_with_one_line(tmp_path):
    import subprocess
    import sys

    cfg = tmp_path / "bad.toml"
    cfg.write_text('[sign_parser]\nplugin = "nosuch"\n')
    r = subprocess.run([sys.executable, "-c", MAIN, "serve", "--config", str(cfg), "--port", "0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "nosuch" in r.stderr and "available" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, "-c", MAIN, "serve", "--port", str(port)],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and f"cannot listen on 127.0.0.1:{port}" in r.stderr
