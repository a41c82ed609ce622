"""pluggy hook specifications: how plugins register implementations for the slots.

Each hook receives a ``register`` callable (`Register`). A module listed under the
``signloc`` entry-point group implements any of them, marked with `signloc.hookimpl`
(an unmarked function of the same name is not a hook and is never called)::

    from signloc import hookimpl
    from signloc.plugin_params import PluginParams

    class MyFormatParams(PluginParams):
        scale: float = 1.0

    @hookimpl
    def register_map_sources(register):
        register("myformat", MyFormatSource, description="My made-up map format",
                 params=MyFormatParams)

The hook of each slot is named in `signloc.interfaces.SLOT_TABLE`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import pluggy

if TYPE_CHECKING:
    from signloc.plugin_params import PluginParams

PROJECT = "signloc"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class Register(Protocol):
    """The callable a registration hook receives.

    ``name``: the plugin's name in config files (unique per slot); ``factory``: a class or
    function making the slot's object; ``description``: one line for ``signloc plugins``
    (default: the first line of the factory's docstring); ``params``: the plugin's
    parameter model, a `PluginParams` subclass (without one, the factory's signature is
    used, untyped).
    """

    def __call__(self, name: str, factory: Callable[..., Any], description: str = "",
                 params: type[PluginParams] | None = None) -> None: ...


@hookspec
def register_map_sources(register: Register) -> None:
    """Register `signloc.interfaces.MapSource` factories."""


@hookspec
def register_text_spotters(register: Register) -> None:
    """Register `signloc.interfaces.TextSpotter` factories."""


@hookspec
def register_sign_detectors(register: Register) -> None:
    """Register `signloc.interfaces.SignDetector` factories."""


@hookspec
def register_sign_parsers(register: Register) -> None:
    """Register `signloc.interfaces.SignParser` factories."""


@hookspec
def register_motion_models(register: Register) -> None:
    """Register `signloc.interfaces.MotionModel` factories."""
