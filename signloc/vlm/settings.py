"""The settings of a VLM client: one pydantic model, checked once.

`VlmSettings` holds what a config table may set (``base_url``, ``model``,
``api_key_env``, sampling, timeouts, retries, cache); plugins that wrap the client
extend it with their own keys (see ``signloc_plugins.parsers.vlm_http``). `parse`
turns pydantic's errors into one line per key, `from_table` into `SignlocError`
naming ``table.key`` and the config file.
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Any, Literal, Self
from urllib.parse import urlsplit

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from signloc.errors import SignlocError

#: Response-format modes, from the most to the least constrained (the fallback order).
FORMAT_MODES: tuple[str, ...] = ("json_schema", "json_object", "none")


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/signloc/vlm`` (``~/.cache/signloc/vlm``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "signloc" / "vlm"


class SettingsError(ValueError):
    """Invalid settings; ``errors`` lists (key, kind, message) per bad key."""

    def __init__(self, errors: list[tuple[str, str, str]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{key}: {msg}" if key else msg for key, _, msg in errors))


def _message(err: Any) -> str:
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] in ("value_error", "missing", "extra_forbidden"):
        return msg  # our own messages say what was wrong (and never echo a URL's password)
    shown = repr(err.get("input"))
    return f"{msg[:1].lower()}{msg[1:]}, got {shown[:80]}"


class VlmSettings(BaseModel):
    """What a VLM client can be told; every field is a config key of the same name."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)

    base_url: str = Field(description="API root of an OpenAI-compatible server, e.g. http://127.0.0.1:8000/v1")
    model: str = Field(description="model name the server serves", validate_default=True)
    api_key_env: str | None = Field(None, description="environment variable holding the API key")
    temperature: float = Field(0.7, ge=0.0)
    max_tokens: int = Field(512, ge=1)
    top_p: float | None = Field(None, ge=0.0, le=1.0)
    seed: int | None = None
    timeout: float = Field(60.0, gt=0.0, description="seconds per HTTP attempt")
    connect_timeout: float | None = Field(None, gt=0.0, description="seconds to connect (default min(timeout, 10))")
    deadline: float | None = Field(30.0, gt=0.0, description="seconds for all attempts of one call (None: none)")
    concurrency: int = Field(4, ge=1, description="parallel requests when samples are fetched one by one")
    max_retries: int = Field(4, ge=0)
    backoff: float = Field(1.0, ge=0.0, description="first retry wait, doubled per retry")
    max_backoff: float = Field(30.0, ge=0.0, description="longest wait; a longer Retry-After fails at once")
    response_format: Literal["json_schema", "json_object", "none"] = "json_schema"
    use_n: bool = Field(True, description="ask for several samples with n where the server honours it")
    cache_dir: str | None = Field(None, description="response cache folder (None: the user cache, '': off)")
    extra_body: dict[str, Any] = Field(default_factory=dict, description="extra request fields, sent as is")

    @field_validator("base_url", mode="before")
    @classmethod
    def _url(cls, value: Any) -> Any:
        if not isinstance(value, str) or not value.strip():
            raise ValueError("base_url is required, e.g. 'http://127.0.0.1:8000/v1'")
        parts = urlsplit(value.strip())
        if parts.scheme not in ("http", "https") or not parts.hostname:
            shown = parts._replace(netloc=parts.netloc.rpartition("@")[2]).geturl()  # no user:password
            raise ValueError(f"base_url must be an http(s) URL, got {shown!r}")
        return value.strip()

    @field_validator("model", mode="before")
    @classmethod
    def _model(cls, value: Any) -> Any:
        if not isinstance(value, str) or not value.strip():
            raise ValueError("model is required (the name the server serves, e.g. 'Qwen/Qwen2.5-VL-7B-Instruct')")
        return value.strip()

    @field_validator("cache_dir", mode="before")
    @classmethod
    def _folder(cls, value: Any) -> Any:
        return os.fspath(value) if isinstance(value, os.PathLike) else value

    @field_validator("api_key_env", mode="before")
    @classmethod
    def _key_env(cls, value: Any) -> Any:
        return value or None  # "" (the config's way to say none) is no variable

    @classmethod
    def parse(cls, params: dict[str, Any]) -> Self:
        """Validated settings from a mapping; raises `SettingsError` (a ValueError)."""
        try:
            return cls.model_validate(params)
        except ValidationError as exc:
            raise SettingsError([(".".join(map(str, e["loc"])), e["type"], _message(e))
                                 for e in exc.errors()]) from None

    @classmethod
    def from_table(cls, params: dict[str, Any], *, table: str = "vlm",
                   source: str | os.PathLike[str] | None = None) -> Self:
        """Settings from a config table; a bad key raises `SignlocError` naming ``table.key``."""
        try:
            return cls.parse(params)
        except SettingsError as exc:
            key, kind, msg = exc.errors[0]
            if kind == "extra_forbidden":
                msg = f"unknown key (accepted: {', '.join(cls.model_fields)})"
            elif kind == "missing":
                msg = "missing (the VLM server's API root and model name are needed)"
            raise SignlocError(msg, path=source, key=f"{table}.{key}" if key else table) from None

    def cache_path(self) -> Path | None:
        """The cache folder (`default_cache_dir` when unset), or None when turned off."""
        if self.cache_dir is None:
            return default_cache_dir()
        return Path(self.cache_dir).expanduser() if self.cache_dir.strip() else None

    def resolved(self, base_dir: str | os.PathLike[str] | None) -> Self:
        """These settings with a relative ``cache_dir`` taken relative to `base_dir`
        (the config file's folder)."""
        if not self.cache_dir or base_dir is None or Path(self.cache_dir).expanduser().is_absolute():
            return self
        return self.model_copy(update={"cache_dir": str(Path(base_dir) / self.cache_dir)})


def model_signature(model: type[BaseModel], **context: Any) -> inspect.Signature:
    """A call signature listing `model`'s fields (with defaults) then keyword-only
    `context` parameters, for factories that take ``**params`` validated by `model`:
    the registry reads config keys from it (unknown keys are reported with the accepted ones)."""
    params = [inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                default=inspect.Parameter.empty if f.is_required() else f.get_default(
                                    call_default_factory=True),
                                annotation=f.annotation)
              for name, f in model.model_fields.items()]
    params += [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default)
               for name, default in context.items()]
    return inspect.Signature(params)
