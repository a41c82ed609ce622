"""pluggy hook specifications: how plugins register implementations for the slots.

Each hook receives a ``register(name, factory, description="")`` callable. A module
listed under the ``signloc`` entry-point group implements any of them::

    from signloc import hookimpl

    @hookimpl
    def register_map_sources(register):
        register("myformat", MyFormatSource, description="My made-up map format")
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pluggy

PROJECT = "signloc"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

Register = Callable[..., Any]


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


#: slot name → hook name
SLOT_HOOKS: dict[str, str] = {
    "map_source": "register_map_sources",
    "text_spotter": "register_text_spotters",
    "sign_detector": "register_sign_detectors",
    "sign_parser": "register_sign_parsers",
    "motion_model": "register_motion_models",
}
