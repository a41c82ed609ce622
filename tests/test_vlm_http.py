"""The vlm-http sign parser and the VLM client, end to end against a real HTTP server
on 127.0.0.1 that speaks the chat-completions API with scripted answers."""

from __future__ import annotations

import base64
import json
import logging
import socket
from datetime import UTC, datetime, timedelta
from email.utils import format_datetime

import cv2
import numpy as np
import pytest
from chat_server import ChatServer, Reply, completion
from conftest import SHARED
from signloc_plugins.parsers.vlm_http import (
    CUE_SCHEMA,
    VlmHttpParser,
    candidate_labels,
    parse_answer,
)

from signloc.config import load_config
from signloc.directions import ALL
from signloc.errors import SignlocError
from signloc.registry import get_registry
from signloc.types import TextBox
from signloc.vlm import VlmClient, VlmError, extract_json, parse_retry_after

KEY = "sk-test-7f3a9c1e5b2d4f60SECRET"
KEY_ENV = "SIGNLOC_TEST_VLM_KEY"
FRENCH = SHARED / "signs" / "easyocr_examples" / "french.jpg"

# The Paris finger-post of ../shared/data/signs/easyocr_examples (see its annotations.json).
LABELS = ["Mairie du Ier", "Palais du LOUVRE", "LES ARTS DÉCORATIFS", "Musée du LOUVRE",
          "Théâtre du PALAIS-ROYAL", "Central Library", "Lift Lobby"]


def answer(*cues: tuple[str, str]) -> str:
    return json.dumps({"cues": [{"label": lab, "direction": d} for lab, d in cues]}, ensure_ascii=False)


@pytest.fixture
def server():
    with ChatServer() as s:
        yield s


@pytest.fixture
def crop() -> np.ndarray:
    img = cv2.imread(str(FRENCH))
    assert img is not None, f"cannot read {FRENCH}"
    return img[100:700, 50:650].copy()


@pytest.fixture
def texts() -> list[TextBox]:
    def box(x, y, s):
        return TextBox(np.array([[x, y], [x + 200, y], [x + 200, y + 30], [x, y + 30]], float), s, 0.9)

    return [box(10, 200, "Musée du LOUVRE"), box(10, 20, "Mairie du Ier"), box(10, 120, "Palais du LOUVRE")]


@pytest.fixture
def sleeps() -> list[float]:
    return []


@pytest.fixture
def make(server, tmp_path, sleeps, monkeypatch):
    monkeypatch.setenv(KEY_ENV, KEY)

    def factory(**kw) -> VlmHttpParser:
        params = dict(base_url=server.url, model="test-vlm", api_key_env=KEY_ENV, samples=5,
                      cache_dir=str(tmp_path / "cache"), timeout=5.0, backoff=0.5, sleep=sleeps.append)
        params.update(kw)
        return VlmHttpParser(**params)

    return factory


def dist(cues, label):
    found = [c for c in cues if c.label == label]
    assert found, f"no cue {label!r} in {[c.label for c in cues]}"
    return found[0].directions


# ----- the happy path ---------------------------------------------------------------------

def test_samples_become_distributions_and_request_is_complete(server, make, crop, texts, caplog):
    caplog.set_level(logging.DEBUG)
    server.set_contents(
        [answer(("Mairie du Ier", "LEFT"), ("Musée du LOUVRE", "RIGHT"))] * 3
        + [answer(("MAIRIE DU IER", "STRAIGHT-LEFT"), ("Musee du Louvre", "RIGHT"), ("Tour Eiffel", "LEFT"))]
        + [answer(("Mairie du Ier", "LEFT"), ("Musée du LOUVRE", "STRAIGHT-RIGHT"))]
    )
    parser = make()
    cues = parser.parse(crop, texts, {"image_name": "french.jpg", "labels": LABELS})

    assert len(server.requests) == 1
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions"
    assert req["headers"]["authorization"] == f"Bearer {KEY}"
    body = req["body"]
    assert body["model"] == "test-vlm"
    assert body["n"] == 5
    assert body["temperature"] == pytest.approx(0.7)
    rf = body["response_format"]
    assert rf["type"] == "json_schema"
    assert rf["json_schema"]["schema"] == CUE_SCHEMA
    enum = rf["json_schema"]["schema"]["properties"]["cues"]["items"]["properties"]["direction"]["enum"]
    assert enum == list(ALL) and {"LOCATIONAL", "UP", "DOWN"} <= set(enum)
    (msg,) = body["messages"]
    assert msg["role"] == "user"
    text_part, image_part = msg["content"]
    url = image_part["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    sent = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(sent, crop)  # PNG is lossless: the server saw exactly the crop
    prompt = text_part["text"]
    assert "JSON" in prompt and "LOCATIONAL" in prompt and "STRAIGHT-LEFT" in prompt
    # OCR lines in reading order, then the candidate labels
    assert prompt.index("- Mairie du Ier") < prompt.index("- Palais du LOUVRE") < prompt.index("- Musée du LOUVRE")
    assert "Théâtre du PALAIS-ROYAL" in prompt

    # 4 of 5 samples say LEFT, one STRAIGHT-LEFT (label spelt differently but the same place)
    d = dist(cues, "Mairie du Ier")
    assert d == pytest.approx({"LEFT": 0.8, "STRAIGHT-LEFT": 0.2})
    d = dist(cues, "Musée du LOUVRE")
    assert d == pytest.approx({"RIGHT": 0.8, "STRAIGHT-RIGHT": 0.2})
    assert "Tour Eiffel" not in [c.label for c in cues]  # 1 of 5 samples: below min_support
    assert len(cues) == 2
    for c in cues:
        assert sum(c.directions.values()) == pytest.approx(1.0)
        assert set(c.directions) <= set(ALL)

    # the key is sent, but never logged nor shown
    assert KEY not in caplog.text
    assert KEY not in repr(parser) and KEY not in repr(parser.client)
    assert parser.last == {"image": "french.jpg", "samples": 5, "valid": 5, "requests": 1, "cached": False}


def test_label_not_on_the_map_is_kept(server, make, crop):
    server.set_contents([answer(("Palais Garnier", "STRAIGHT"), ("Mairie du Ier", "LEFT"))])
    cues = make(samples=3).parse(crop, [], {"image_name": "x.jpg", "labels": LABELS})
    assert dist(cues, "Palais Garnier") == {"STRAIGHT": 1.0}
    assert dist(cues, "Mairie du Ier") == {"LEFT": 1.0}
    assert all(c.place is None for c in cues)  # snapping is the pipeline's job


def test_tolerant_answers_and_malformed_samples(server, make, crop):
    server.set_contents([
        'Sure! The sign says:\n{"cues": [{"label": "Central Library", "direction": "LEFT"}]}\nAnything else?',
        '```json\n{"cues": [{"label": "Central Library", "direction": "left"},],}\n```',
        "{'cues': [{'label': 'Central Library', 'direction': 'STRAIGHT_LEFT'}]}",
        '<think>The arrow points left.</think>\n```\n[{"name": "central library", "arrow": "←"}]\n```',
        '{"cues": [{"label": "Central Library", "direction": "LE',  # cut short, nothing complete
    ])
    parser = make()
    cues = parser.parse(crop, [], {"image_name": "lib.jpg"})
    assert parser.last["valid"] == 4
    assert len(cues) == 1
    assert cues[0].label == "Central Library"
    assert cues[0].directions == pytest.approx({"LEFT": 0.75, "STRAIGHT-LEFT": 0.25})


def test_only_garbage_is_an_error_not_a_crash(server, make, crop):
    server.set_contents(["I cannot read this sign, sorry.", "{not json at all", ""])
    with pytest.raises(VlmError, match="no usable answer") as err:
        make(samples=3).parse(crop, [], {})
    assert isinstance(err.value, SignlocError)


def test_empty_answers_hint_at_max_tokens(server, make, crop):
    server.set_contents([""])
    with pytest.raises(VlmError, match="larger max_tokens"):
        make(samples=2).parse(crop, [], {})


def test_empty_cue_list_is_a_valid_answer(server, make, crop):
    server.set_contents(['{"cues": []}'])
    assert make(samples=2).parse(crop, [], {}) == []


# ----- retries ----------------------------------------------------------------------------

def test_429_retry_after_is_honoured(server, make, crop, sleeps):
    server.queue.append(Reply(429, {"error": {"message": "Rate limit reached", "type": "requests",
                                              "code": "rate_limit_exceeded"}}, {"Retry-After": "0.2"}))
    server.set_contents([answer(("Lift Lobby", "UP"))])
    cues = make(backoff=0.01).parse(crop, [], {})
    assert len(server.requests) == 2
    assert len(sleeps) == 1 and sleeps[0] >= 0.2
    assert dist(cues, "Lift Lobby") == {"UP": 1.0}


def test_500_then_success_with_exponential_backoff(server, make, crop, sleeps):
    server.queue += [Reply(500, {"error": {"message": "boom"}}), Reply(503, "upstream unavailable")]
    server.set_contents([answer(("Lift Lobby", "DOWN"))])
    cues = make(backoff=0.5).parse(crop, [], {})
    assert len(server.requests) == 3
    assert len(sleeps) == 2
    assert 0.25 <= sleeps[0] <= 0.5 and 0.5 <= sleeps[1] <= 1.0  # base * 2^k with equal jitter
    assert dist(cues, "Lift Lobby") == {"DOWN": 1.0}


def test_stall_past_timeout_is_retried(server, make, crop, sleeps):
    server.queue.append(Reply(200, completion(answer(("Lift Lobby", "LEFT"))), delay=6.0))
    server.set_contents([answer(("Lift Lobby", "RIGHT"))])
    cues = make(timeout=1.0).parse(crop[:64, :64].copy(), [], {})  # small: the retry is quick
    assert len(server.requests) == 2
    assert len(sleeps) == 1
    assert dist(cues, "Lift Lobby") == {"RIGHT": 1.0}


def test_stall_without_retries_fails_clearly(server, make, crop):
    server.queue.append(Reply(200, completion("{}"), delay=3.0))
    with pytest.raises(VlmError, match="timeout") as err:
        make(timeout=0.3, max_retries=0).parse(crop, [], {})
    assert err.value.status is None
    assert err.value.host == f"127.0.0.1:{server.port}"


def test_401_is_not_retried_and_key_is_redacted(server, make, crop, sleeps, caplog):
    caplog.set_level(logging.DEBUG)
    server.queue.append(Reply(401, {"error": {"message": f"Incorrect API key provided: {KEY}.",
                                              "type": "invalid_request_error", "code": "invalid_api_key"}}))
    with pytest.raises(VlmError) as err:
        make().parse(crop, [], {})
    assert len(server.requests) == 1 and sleeps == []
    e = err.value
    assert e.status == 401 and e.host == f"127.0.0.1:{server.port}"
    assert "401" in str(e) and "Incorrect API key" in str(e) and f"127.0.0.1:{server.port}" in str(e)
    assert KEY not in str(e) and KEY not in e.reason
    assert KEY not in caplog.text


def test_insufficient_quota_is_not_retried(server, make, crop, sleeps):
    server.queue.append(Reply(429, {"error": {
        "message": "You exceeded your current quota, please check your plan and billing details.",
        "type": "insufficient_quota", "param": None, "code": "insufficient_quota"}}, {"Retry-After": "1"}))
    with pytest.raises(VlmError, match="insufficient_quota") as err:
        make().parse(crop, [], {})
    assert len(server.requests) == 1 and sleeps == []
    assert err.value.status == 429 and err.value.reason == "insufficient_quota"


def test_404_model_not_found_is_not_retried(server, make, crop, sleeps):
    server.queue.append(Reply(404, {"object": "error", "message": "The model `nope` does not exist.",
                                    "type": "NotFoundError", "code": 404}))
    with pytest.raises(VlmError, match="does not exist"):
        make(samples=1).parse(crop, [], {})
    assert len(server.requests) == 1 and sleeps == []


def test_retries_exhausted(server, make, crop, sleeps):
    server.queue += [Reply(502, "bad gateway")] * 3
    with pytest.raises(VlmError, match=r"HTTP 502.*after 3 attempts") as err:
        make(max_retries=2).parse(crop, [], {})
    assert len(server.requests) == 3 and len(sleeps) == 2
    assert err.value.attempts == 3


def test_connection_refused_is_retried_then_reported(make, crop, sleeps):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    parser = make(base_url=f"http://127.0.0.1:{port}/v1", max_retries=2)
    with pytest.raises(VlmError, match="connection error") as err:
        parser.parse(crop, [], {})
    assert len(sleeps) == 2 and err.value.status is None


def test_retry_after_beyond_max_backoff_fails_fast(server, make, crop, sleeps):
    server.queue.append(Reply(503, {"error": {"message": "overloaded"}}, {"Retry-After": "120"}))
    with pytest.raises(VlmError, match="retry after 120 s"):
        make(max_backoff=10.0).parse(crop, [], {})
    assert sleeps == [] and len(server.requests) == 1


def test_parse_retry_after_forms():
    now = datetime(2026, 12, 12, 20, 0, 0, tzinfo=UTC)
    later = format_datetime(now + timedelta(seconds=7), usegmt=True)
    assert parse_retry_after({"retry-after": later}, now=now.timestamp()) == pytest.approx(7.0)
    assert parse_retry_after({"retry-after": "0.2"}) == pytest.approx(0.2)
    assert parse_retry_after({"retry-after-ms": "1500", "retry-after": "9"}) == pytest.approx(1.5)
    assert parse_retry_after({"retry-after": "soon"}) is None
    assert parse_retry_after({}) is None
    past = format_datetime(now - timedelta(seconds=30), usegmt=True)
    assert parse_retry_after({"retry-after": past}, now=now.timestamp()) == 0.0


# ----- server differences: n and response_format -------------------------------------------

@pytest.mark.parametrize("status,message", [
    (400, "Illegal param: only one completion choice is allowed"),  # llama.cpp, recent
    (500, "Only one completion choice is allowed"),                # llama.cpp, older
])
def test_server_refusing_n_falls_back_to_repeated_requests(server, make, crop, status, message):
    server.refuse_n = Reply(status, {"error": {"code": status, "message": message, "type": "server_error"}})
    server.set_contents([answer(("Lift Lobby", "UP"))] * 3 + [answer(("Lift Lobby", "DOWN"))])
    parser = make(samples=4, seed=100)
    cues = parser.parse(crop, [], {})
    bodies = server.bodies()
    assert len(bodies) == 5 and bodies[0]["n"] == 4
    assert all("n" not in b for b in bodies[1:])
    assert sorted(b["seed"] for b in bodies[1:]) == [100, 101, 102, 103]  # distinct samples
    assert dist(cues, "Lift Lobby") == pytest.approx({"UP": 0.75, "DOWN": 0.25})
    # remembered: the next sign goes straight to repeated requests
    parser.parse(crop[:300], [], {})
    assert len(server.requests) == 9 and all("n" not in b for b in server.bodies()[5:])


def test_server_ignoring_n_is_topped_up(server, make, crop):
    server.honour_n = False  # like Ollama: answers one choice whatever n says
    server.set_contents([answer(("Lift Lobby", "LEFT"))] * 4 + [answer(("Lift Lobby", "BACK-LEFT"))])
    parser = make(samples=5)
    cues = parser.parse(crop, [], {})
    assert len(server.requests) == 5
    assert server.bodies()[0]["n"] == 5
    assert dist(cues, "Lift Lobby") == pytest.approx({"LEFT": 0.8, "BACK-LEFT": 0.2})
    parser.parse(crop[:300], [], {})  # remembered: no n any more
    assert len(server.requests) == 10 and all("n" not in b for b in server.bodies()[5:])


@pytest.mark.slow
def test_repeated_requests_run_in_parallel_bounded(server, make, crop):
    server.refuse_n = Reply(400, {"error": {"message": "only one completion choice is allowed"}})
    server.delay = 0.3
    server.set_contents([answer(("Lift Lobby", "UP"))])
    make(samples=7, concurrency=3).parse(crop, [], {})
    assert len(server.requests) == 8
    assert 2 <= server.max_inflight <= 3


def test_json_schema_rejected_falls_back(server, make, crop):
    server.queue.append(Reply(400, {"error": {
        "message": "'response_format.type' must be 'json_object' or 'text'", "type": "invalid_request_error"}}))
    server.set_contents([answer(("Lift Lobby", "UP"))])
    parser = make(samples=2)
    cues = parser.parse(crop, [], {})
    b = server.bodies()
    assert len(b) == 2
    assert b[0]["response_format"]["type"] == "json_schema"
    assert b[1]["response_format"] == {"type": "json_object"}
    assert parser.client.format_mode == "json_object"
    assert dist(cues, "Lift Lobby") == {"UP": 1.0}
    # and once more down to no response_format at all
    server.queue.append(Reply(400, {"error": {"message": "json_object is not supported"}}))
    parser.parse(crop[:200], [], {})
    b = server.bodies()
    assert b[2]["response_format"] == {"type": "json_object"} and "response_format" not in b[3]


def test_response_format_none_sends_nothing(server, make, crop):
    server.set_contents([answer(("Lift Lobby", "UP"))])
    make(samples=1, response_format="none").parse(crop, [], {})
    assert "response_format" not in server.bodies()[0] and "n" not in server.bodies()[0]


def test_other_400_is_an_error(server, make, crop):
    server.queue.append(Reply(400, {"error": {"message": "messages: image too large"}}))
    with pytest.raises(VlmError, match="image too large"):
        make(samples=1, response_format="none").parse(crop, [], {})
    assert len(server.requests) == 1


# ----- cache ------------------------------------------------------------------------------

@pytest.mark.slow
def test_cache_makes_reruns_free(server, make, crop, tmp_path, texts):
    server.set_contents([answer(("Mairie du Ier", "LEFT"))] * 2 + [answer(("Mairie du Ier", "STRAIGHT-LEFT"))])
    ctx = {"image_name": "french.jpg", "labels": LABELS}
    first = make(samples=3).parse(crop, texts, ctx)
    assert len(server.requests) == 1
    files = list((tmp_path / "cache").rglob("*.json"))
    assert len(files) == 1
    record = json.loads(files[0].read_text())
    assert record["model"] == "test-vlm" and len(record["answers"]) == 3
    assert KEY not in files[0].read_text()

    again = make(samples=3)  # a new run: new parser, same cache folder
    second = again.parse(crop, texts, ctx)
    assert len(server.requests) == 1  # no new call
    assert again.last["cached"] is True
    assert [(c.label, c.directions) for c in second] == [(c.label, c.directions) for c in first]

    make(samples=3, temperature=0.9).parse(crop, texts, ctx)  # sampling changed: a new key
    assert len(server.requests) == 2
    make(samples=3).parse(crop[:, ::-1].copy(), texts, ctx)  # another image
    assert len(server.requests) == 3

    files[0].write_text("{broken")  # a damaged cache file is refetched, not fatal
    make(samples=3).parse(crop, texts, ctx)
    assert len(server.requests) == 4
    assert json.loads(files[0].read_text())["answers"]


def test_cache_can_be_disabled(server, make, crop, tmp_path):
    server.set_contents([answer(("Lift Lobby", "UP"))])
    p = make(samples=1, cache_dir="")
    p.parse(crop, [], {})
    p.parse(crop, [], {})
    assert len(server.requests) == 2
    assert not (tmp_path / "cache").exists()


def test_partial_samples_are_used_but_not_cached(server, make, crop, tmp_path):
    server.refuse_n = Reply(400, {"error": {"message": "only one completion choice is allowed"}})
    server.set_contents([answer(("Lift Lobby", "UP"))])
    # after the n refusal: sample 1 ok, then one sample fails for good (401 is final)
    server.queue += [Reply(400, {"error": {"message": "only one completion choice is allowed"}}),
                     Reply(200, completion(answer(("Lift Lobby", "UP")))),
                     Reply(401, {"error": {"message": "expired"}})]
    p = make(samples=3, concurrency=1)
    cues = p.parse(crop, [], {})
    assert dist(cues, "Lift Lobby") == {"UP": 1.0}
    assert p.last["samples"] == 2
    assert not list((tmp_path / "cache").rglob("*.json"))


# ----- configuration ----------------------------------------------------------------------

def test_created_through_registry_and_config(server, tmp_path, monkeypatch):
    monkeypatch.setenv(KEY_ENV, KEY)
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text(
        f'[sign_parser]\nplugin = "vlm-http"\nbase_url = "{server.url}"\nmodel = "qwen2.5-vl"\n'
        f'api_key_env = "{KEY_ENV}"\nsamples = 3\ntemperature = 0.5\ncache_dir = "{tmp_path / "c"}"\n'
    )
    parser = load_config(cfg_file).create("sign_parser")
    assert isinstance(parser, VlmHttpParser)
    assert parser.samples == 3 and parser.client.model == "qwen2.5-vl"

    cfg_file.write_text('[sign_parser]\nplugin = "vlm-http"\nmodel = "m"\nsampels = 3\n')
    with pytest.raises(SignlocError, match="sampels") as err:
        load_config(cfg_file).create("sign_parser")
    assert str(cfg_file) in str(err.value)


@pytest.mark.parametrize("params,match", [
    ({"samples": 0}, "samples"),
    ({"base_url": "ftp://example.org"}, "http"),
    ({"model": ""}, "model is required"),
    ({"response_format": "xml"}, "response_format"),
    ({"timeout": -1}, "timeout"),
    ({"concurrency": 0}, "concurrency"),
    ({"min_support": 1.5}, "min_support"),
])
def test_bad_parameters_are_reported(params, match):
    base = {"base_url": "http://127.0.0.1:9/v1", "model": "m", "cache_dir": ""}
    base.update(params)
    with pytest.raises(SignlocError, match=match):
        get_registry().create("sign_parser", "vlm-http", base)


def test_missing_key_env_sends_no_authorization(server, make, crop, monkeypatch, caplog):
    monkeypatch.delenv(KEY_ENV, raising=False)
    caplog.set_level(logging.WARNING)
    server.set_contents([answer(("Lift Lobby", "UP"))])
    make(samples=1).parse(crop, [], {})
    assert "authorization" not in server.requests[0]["headers"]
    assert KEY_ENV in caplog.text


def test_temperature_zero_asks_once(server, make, crop):
    server.set_contents([answer(("Lift Lobby", "UP"))])
    p = make(samples=5, temperature=0.0)
    cues = p.parse(crop, [], {})
    assert len(server.requests) == 1 and "n" not in server.bodies()[0]
    assert dist(cues, "Lift Lobby") == {"UP": 1.0}


def test_large_image_is_downscaled_and_jpeg_works(server, make):
    big = np.full((3000, 2000, 3), 200, np.uint8)
    cv2.putText(big, "LIBRARY", (100, 1500), cv2.FONT_HERSHEY_SIMPLEX, 10, (0, 0, 0), 20)
    server.set_contents([answer(("Library", "LEFT"))])
    make(samples=1, image_format="jpeg", max_side=800).parse(big, [], {})
    url = server.bodies()[0]["messages"][0]["content"][1]["image_url"]["url"]
    assert url.startswith("data:image/jpeg;base64,")
    sent = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    assert sent.shape == (800, 533, 3)


def test_candidate_labels_are_bounded_and_relevant():
    pool = [f"Seminar Room {i}" for i in range(200)] + ["Central Library"]
    picked = candidate_labels(pool, ["CENTRAL LIBRARY"], 10)
    assert len(picked) == 10 and picked[0] == "Central Library"
    assert candidate_labels(pool, [], 5) == pool[:5]
    assert candidate_labels(None, ["x"], 5) == []
    # a stray short OCR line ("2") does not pull in every label that contains a 2
    pool = ["STAIR 2", "COM 2", "BIZ 2", "Fire Command Centre", "Stair 5"]
    assert candidate_labels(pool, ["2", "Fire Command Centre", "Stair 5"], 2) == ["Fire Command Centre", "Stair 5"]


def test_prompt_lists_at_most_max_labels(make):
    pool = [f"Room {i:03d}" for i in range(300)]
    p = make(max_labels=12)
    prompt = p.prompt_for([], {"labels": pool})
    assert sum(line.startswith("- Room ") for line in prompt.splitlines()) == 12


def test_client_usable_alone_for_other_steps(server, tmp_path):
    """The core client is reusable (e.g. by map building): plain text prompt, no image."""
    server.set_contents(['Here you go: {"rooms": ["A", "B"]}'])
    with VlmClient(server.url, "m", cache_dir=str(tmp_path), sleep=lambda s: None) as client:
        res = client.complete("List the rooms as JSON.", samples=1)
    assert extract_json(res.texts[0]) == {"rooms": ["A", "B"]}
    body = server.bodies()[0]
    assert body["messages"][0]["content"] == [{"type": "text", "text": "List the rooms as JSON."}]
    assert body["response_format"] == {"type": "json_object"}  # no schema given


@pytest.mark.parametrize("text,expected", [
    ('{"cues": [{"label": "A B", "direction": "LEFT"}]}', [("A B", {"LEFT": 1.0})]),
    ('{"Central Library": "left", "Lift": "upstairs"}', [("Central Library", {"LEFT": 1.0}), ("Lift", {"UP": 1.0})]),
    ('{cues: [{label: "Hall", direction: "turn right"}]}', [("Hall", {"RIGHT": 1.0})]),
    ('{"cues": [{"label": "Hall", "direction": {"LEFT": 0.7, "STRAIGHT-LEFT": 0.3}}]}',
     [("Hall", {"LEFT": 0.7, "STRAIGHT-LEFT": 0.3})]),
    ('{"cues": [{"label": "R 13", "direction": "LEFT"} {"label": "R 14", "direction": "RIGHT"}]}',
     [("R 13", {"LEFT": 1.0}), ("R 14", {"RIGHT": 1.0})]),
    ('{"cues": [{"label": "A", "direction": "LEFT"}, {"label": "B", "dire', [("A", {"LEFT": 1.0})]),
    ("Central Library: LEFT\nLift Lobby -> UP", [("Central Library", {"LEFT": 1.0}), ("Lift Lobby", {"UP": 1.0})]),
    ('{"cues": [{"label": "LEFT", "direction": "LEFT"}]}', None),  # a direction word is no label
    ("nothing here", None),
    ("", None),
])
def test_parse_answer_shapes(text, expected):
    assert parse_answer(text) == expected


def test_parse_answer_never_raises_on_hostile_input():
    for text in ["[" * 5000, "{" * 3000 + "}" * 3000, '{"cues": ' * 1000, "'" * 10000,
                 "\x00\xff" * 100, '{"cues": [1, 2, null, {"label": 5}]}', "```json\n```"]:
        assert parse_answer(text) is None or isinstance(parse_answer(text), list)


def test_newer_openai_models_parameter_fallbacks(server, make, crop):
    """o-series / GPT-5 style refusals: max_tokens renamed, temperature fixed at the default."""
    server.queue += [
        Reply(400, {"error": {"message": "Unsupported parameter: 'max_tokens' is not supported with this "
                              "model. Use 'max_completion_tokens' instead.", "type": "invalid_request_error",
                              "param": "max_tokens", "code": "unsupported_parameter"}}),
        Reply(400, {"error": {"message": "Unsupported value: 'temperature' does not support 0.7 with this "
                              "model. Only the default (1) value is supported.", "param": "temperature",
                              "code": "unsupported_value"}}),
    ]
    server.set_contents([answer(("Lift Lobby", "UP"))])
    cues = make(samples=2).parse(crop, [], {})
    b = server.bodies()
    assert len(b) == 3
    assert "max_tokens" in b[0] and "max_completion_tokens" in b[1] and "max_tokens" not in b[1]
    assert "temperature" in b[1] and "temperature" not in b[2] and b[2]["max_completion_tokens"] == 512
    assert dist(cues, "Lift Lobby") == {"UP": 1.0}


@pytest.mark.parametrize("bad", [np.zeros((0, 10, 3), np.uint8), np.zeros((5, 5, 3), np.float32), "x"])
def test_bad_crop_is_a_clear_error(server, make, bad):
    with pytest.raises(SignlocError, match="cannot send the sign crop"):
        make().parse(bad, [], {"image_name": "f.jpg"})
    assert server.requests == []


def test_credentials_in_base_url_are_sent_as_basic_auth_and_hidden(server, crop, tmp_path):
    server.queue.append(Reply(403, {"error": {"message": "forbidden for user proxyuser"}}))
    url = server.url.replace("http://", "http://proxyuser:hunter2pass@")
    p = VlmHttpParser(base_url=url, model="m", samples=1, cache_dir="", sleep=lambda s: None)
    assert "hunter2pass" not in repr(p)
    with pytest.raises(VlmError) as err:
        p.parse(crop, [], {})
    auth = server.requests[0]["headers"]["authorization"]
    assert base64.b64decode(auth.split()[1]) == b"proxyuser:hunter2pass"
    assert "hunter2pass" not in str(err.value) and err.value.status == 403


def test_client_from_config_table(server, tmp_path):
    client = VlmClient.from_params({"base_url": server.url, "model": "m", "timeout": 3.0})
    assert client.timeout == 3.0 and client.url == f"{server.url}/chat/completions"
    with pytest.raises(SignlocError, match=r"vlm\.temprature: unknown key"):
        VlmClient.from_params({"base_url": server.url, "model": "m", "temprature": 1.0})
    with pytest.raises(SignlocError, match=r"vlm\.model: missing"):
        VlmClient.from_params({"base_url": server.url})
    with pytest.raises(SignlocError, match="concurrency") as err:
        VlmClient.from_params({"base_url": server.url, "model": "m", "concurrency": 0}, source="venue.toml")
    assert err.value.path == "venue.toml"


def test_answer_shapes_of_other_servers(server, make, crop):
    """Content as a list of parts, or only in reasoning_content, is still read."""
    lib = answer(("Central Library", "LEFT"))
    server.queue.append(Reply(200, {"choices": [
        {"index": 0, "message": {"role": "assistant", "content": [{"type": "text", "text": lib}]}},
        {"index": 1, "message": {"role": "assistant", "content": None, "reasoning_content": lib}},
    ]}))
    cues = make(samples=2).parse(crop, [], {})
    assert dist(cues, "Central Library") == {"LEFT": 1.0}


def test_hanging_server_costs_at_most_the_deadline(server, make, crop):
    """A server that never answers in time: all attempts of one frame share the deadline,
    instead of timeout × (max_retries + 1) plus the waits."""
    import time

    server.delay = 4.0  # every answer stalls
    parser = make(samples=1, timeout=2.0, max_retries=4, deadline=1.2, sleep=None, backoff=0.05)
    t = time.monotonic()
    with pytest.raises(VlmError, match="deadline of 1.2 s per call exceeded") as err:
        parser.parse(crop[:64, :64].copy(), [], {})
    assert time.monotonic() - t < 2.0
    assert err.value.status is None and "timeout" in str(err.value)
    with pytest.raises(ValueError, match="deadline"):
        make(deadline=0)


def test_200_with_non_json_body_says_not_json(server, make, crop):
    server.queue.append(Reply(200, "<html>captive portal</html>"))
    with pytest.raises(VlmError, match="200 with a body that is not JSON") as err:
        make(samples=1).parse(crop, [], {})
    assert "captive portal" in str(err.value) and "no choices" not in str(err.value)


def test_200_without_choices_is_reported(server, make, crop):
    server.queue.append(Reply(200, {"id": "x", "object": "chat.completion"}))
    with pytest.raises(VlmError, match="200 with no choices"):
        make(samples=1).parse(crop, [], {})
    server.queue.append(Reply(200, {"error": {"message": "upstream model crashed"}}))
    with pytest.raises(VlmError, match="upstream model crashed"):
        make(samples=1).parse(crop[:50], [], {})


def _prompt(server, k=-1):
    return next(p["text"] for p in server.requests[k]["body"]["messages"][-1]["content"] if p["type"] == "text")


def test_ocr_lines_go_into_the_prompt_with_their_boxes(server, make, crop, texts):
    server.set_contents([answer(("Mairie du Ier", "LEFT"))])
    make(samples=1, max_side=300).parse(crop, texts, {})  # the 600 px crop is sent at 300 px: boxes halve
    prompt = _prompt(server)
    assert "pixels of the 300x300 image" in prompt
    assert '- "Mairie du Ier" [5, 10, 105, 25]' in prompt  # box (10, 20, 210, 50) at half scale
    assert prompt.index('"Mairie du Ier"') < prompt.index('"Palais du LOUVRE"') < prompt.index('"Musée du LOUVRE"')
    make(samples=1, ocr_boxes=False, cache_dir="").parse(crop, texts, {})
    assert "- Mairie du Ier" in _prompt(server) and "[5, 10" not in _prompt(server)


@pytest.mark.slow
def test_hybrid_mode_checks_the_offline_cues_and_falls_back_to_them(server, make, shared_data, caplog):
    """Hybrid: the offline parser reads the real Paris finger-post first; the VLM sees its
    cues in the prompt and its answer is the result. A VLM that fails leaves the frame
    with the offline cues (and a warning), not with none."""
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None)
    img = cv2.imread(str(FRENCH))
    spotted = pipe.plugin("text_spotter").spot(img)
    server.set_contents([answer(("Mairie du Ier", "LEFT"), ("Musée du LOUVRE", "RIGHT"))])
    parser = make(samples=1, mode="hybrid")
    cues = parser.parse(img, spotted, {"image_name": "french.jpg"})
    prompt = _prompt(server)
    assert "An offline reader" in prompt and "- Palais du LOUVRE: RIGHT" in prompt
    assert sorted(c.label for c in cues) == ["Mairie du Ier", "Musée du LOUVRE"]
    server.queue.append(Reply(500, {"error": {"message": "model crashed"}}))
    caplog.set_level(logging.WARNING)
    fallback = make(samples=1, mode="hybrid", max_retries=0, cache_dir="").parse(img, spotted, {"image_name": "f"})
    assert {c.label: max(c.directions, key=c.directions.get) for c in fallback}["Palais du LOUVRE"] == "RIGHT"
    assert "using the offline cues" in caplog.text
    with pytest.raises(ValueError, match="mode"):
        make(mode="best")
