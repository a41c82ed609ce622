"""A small client for OpenAI-compatible chat-completions servers that see images.

Used by the ``vlm-http`` sign parser and by any other step that wants a VLM (e.g. an
optional map-building step). It speaks the common subset of the API that vLLM, Ollama,
llama.cpp's ``llama-server`` and hosted APIs share, and papers over where they differ.
One module per job:

* `settings` — `VlmSettings`, the one validated model of what a config may set;
* `transport` — httpx with retries (tenacity): backoff, Retry-After, deadline, clear failures;
* `client` — `VlmClient`: samples (``n`` or repeated requests), fallbacks, the cache;
* `cache` — the on-disk response cache (JSON files, written atomically);
* `jsonparse` — JSON out of a model's prose (`iter_json`, `extract_json`; json-repair);
* `images` — image encoding for data URLs.

httpx, tenacity and json_repair are imported only when a request is sent or an answer
repaired, so importing this package stays light.
"""

from __future__ import annotations

from signloc.vlm.cache import CACHE_VERSION, ResponseCache
from signloc.vlm.client import Completion, VlmClient
from signloc.vlm.errors import VlmError
from signloc.vlm.images import data_url, encode_image
from signloc.vlm.jsonparse import extract_json, iter_json
from signloc.vlm.settings import FORMAT_MODES, SettingsError, VlmSettings, default_cache_dir
from signloc.vlm.transport import RETRY_STATUSES, ClientStats, parse_retry_after

__all__ = [
    "CACHE_VERSION", "FORMAT_MODES", "RETRY_STATUSES", "ClientStats", "Completion", "ResponseCache",
    "SettingsError", "VlmClient", "VlmError", "VlmSettings", "data_url", "default_cache_dir",
    "encode_image", "extract_json", "iter_json", "parse_retry_after",
]
