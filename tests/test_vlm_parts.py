"""The parts of signloc.vlm on their own: tolerant JSON, settings, cache and the retry
policy's edges (against the real chat server on 127.0.0.1 of chat_server.py)."""

from __future__ import annotations

import inspect
import logging

import numpy as np
import pytest
from chat_server import ChatServer, Reply, completion
from signloc_plugins.parsers.vlm_http import VlmHttpParser, VlmParserSettings

from signloc.errors import SignlocError
from signloc.registry import get_registry
from signloc.vlm import VlmClient, VlmError, VlmSettings, extract_json, iter_json


@pytest.fixture
def server():
    with ChatServer() as s:
        yield s


# ----- tolerant JSON ------------------------------------------------------------------------

def test_every_object_of_a_chatty_answer_is_found_in_order():
    text = 'First {"a": 1}, then, after some thought, {"b": 2,} and finally ```json\n{"c": 3}\n```'
    values = list(iter_json(text))
    assert {"a": 1} in values and {"b": 2} in values and {"c": 3} in values
    assert values.index({"a": 1}) < values.index({"b": 2})


def test_brackets_in_the_prose_do_not_hide_the_answer():
    text = 'The sign [photo 3] shows: {"cues": [{"label": "Hall", "direction": "LEFT"}]}'
    assert {"cues": [{"label": "Hall", "direction": "LEFT"}]} in list(iter_json(text))


def test_repairs_python_literals_comments_and_smart_quotes():
    assert extract_json("{'ok': True, 'x': None}") == {"ok": True, "x": None}
    assert extract_json('{"a": 1, // one\n "b": 2}') == {"a": 1, "b": 2}
    assert extract_json("{\u201ca\u201d: \u201cx\u201d}") == {"a": "x"}


def test_noise_is_no_json():
    for text in ["[", "{", "just words", "```json\n```", "<think>{\"a\": 1", None, 42]:
        value = extract_json(text)
        assert value in (None, {"a": 1}), (text, value)  # an unclosed think block: its content
    assert extract_json("[") is None  # not an empty (valid) answer
    assert extract_json("[]") == [] and extract_json('{"cues": []}') == {"cues": []}


def test_deep_nesting_is_refused_not_recursed():
    assert extract_json("[" * 100 + "1") is None  # broken and deep: not repaired
    assert extract_json("[" * 100 + "1" + "]" * 100) is not None  # valid JSON is read strictly
    assert extract_json("{" * 50_000) is None


# ----- settings -----------------------------------------------------------------------------

def test_settings_messages_name_the_key_and_hide_the_password():
    with pytest.raises(ValueError, match=r"^max_retries: input should be greater than or equal to 0, got -1$"):
        VlmSettings.parse({"base_url": "http://x/v1", "model": "m", "max_retries": -1})
    with pytest.raises(ValueError, match="temperature: .*valid number") as err:
        VlmSettings.parse({"base_url": "http://u:pw123@x/v1", "model": "m", "temperature": "hot"})
    assert "pw123" not in str(err.value)
    with pytest.raises(ValueError, match="base_url must be an http") as err:
        VlmSettings.parse({"base_url": "ftp://u:pw123@x", "model": "m"})
    assert "pw123" not in str(err.value)
    with pytest.raises(ValueError, match="seed"):  # bools are not numbers here
        VlmSettings.parse({"base_url": "http://x", "model": "m", "seed": True})
    s = VlmSettings.parse({"base_url": " http://x/v1 ", "model": " m ", "api_key_env": "", "timeout": 5})
    assert (s.base_url, s.model, s.api_key_env, s.timeout) == ("http://x/v1", "m", None, 5.0)


def test_config_table_errors_name_table_key_and_file():
    with pytest.raises(SignlocError, match=r"^venue.toml: vlm\.timeout: input should be greater than 0"):
        VlmClient.from_params({"base_url": "http://x", "model": "m", "timeout": 0}, source="venue.toml")


def test_parser_keys_come_from_one_model():
    sig = inspect.signature(VlmHttpParser)
    keys = [p for p, v in sig.parameters.items() if v.kind is v.POSITIONAL_OR_KEYWORD]
    assert keys == list(VlmParserSettings.model_fields)
    assert {"samples", "mode", "base_url", "cache_dir", "deadline"} <= set(keys)
    assert sig.parameters["samples"].default == 5 and sig.parameters["extra_body"].default == {}
    with pytest.raises(SignlocError, match=r"no parameter 'sampels'; it accepts: .*samples"):
        get_registry().create("sign_parser", "vlm-http", {"model": "m", "sampels": 3})


def test_parser_from_a_settings_object(server, tmp_path):
    server.set_contents(['{"cues": [{"label": "Hall", "direction": "RIGHT"}]}'])
    settings = VlmParserSettings(base_url=server.url, model="m", samples=2, cache_dir="vlm-cache")
    p = VlmHttpParser(settings, base_dir=tmp_path, sleep=lambda s: None)
    assert VlmClient(server.url, "m", cache_dir=tmp_path).cache_dir == tmp_path  # a Path is a folder too
    assert p.client.cache_dir == tmp_path / "vlm-cache"  # relative to the config's folder
    cues = p.parse(np.zeros((20, 20, 3), np.uint8), [], {})
    assert [(c.label, c.directions) for c in cues] == [("Hall", {"RIGHT": 1.0})]
    with pytest.raises(TypeError, match="not both"):
        VlmHttpParser(settings, samples=3)


# ----- cache and retries --------------------------------------------------------------------

def test_a_cache_that_cannot_be_written_is_only_a_warning(server, tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    server.set_contents(['{"x": 1}'])
    caplog.set_level(logging.WARNING)
    with VlmClient(server.url, "m", cache_dir=str(blocker / "cache"), sleep=lambda s: None) as client:
        res = client.complete("q")
        assert res.texts == ['{"x": 1}'] and client.stats.cache_writes == 0
    assert "could not write VLM cache file" in caplog.text


def test_retry_after_ms_is_honoured(server):
    sleeps: list[float] = []
    server.queue.append(Reply(429, {"error": {"message": "slow down"}}, {"retry-after-ms": "700"}))
    server.queue.append(Reply(200, completion("ok")))
    with VlmClient(server.url, "m", cache_dir="", backoff=0.01, sleep=sleeps.append) as client:
        assert client.complete("q").texts == ["ok"]
    assert len(sleeps) == 1 and sleeps[0] >= 0.7 and client.stats.retries == 1


def test_a_wait_past_the_deadline_fails_at_once(server):
    sleeps: list[float] = []
    server.queue.append(Reply(503, {"error": {"message": "overloaded"}}, {"Retry-After": "5"}))
    with VlmClient(server.url, "m", cache_dir="", deadline=1.0, max_backoff=10.0, sleep=sleeps.append) as client:
        with pytest.raises(VlmError, match=r"deadline of 1 s per call exceeded; last: .*overloaded") as err:
            client.complete("q")
    assert sleeps == [] and err.value.status == 503 and len(server.requests) == 1


def test_importing_the_client_and_plugin_loads_no_http_retry_or_repair_library():
    import subprocess
    import sys

    code = ("import sys, signloc.vlm, signloc_plugins.parsers.vlm_http; "
            "print(','.join(m for m in ('httpx', 'tenacity', 'json_repair', 'cv2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
