"""signloc: global robot localization with navigational signs and public maps.

The core is deliberately light to import: heavy libraries (osmnx, onnxruntime,
rapidocr, matplotlib) are imported only by the code paths that need them.
"""

from signloc.hookspecs import hookimpl

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
