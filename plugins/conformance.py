"""Static proof that the built-in plugins satisfy the core's protocols (`signloc.interfaces`).

Read by the type checker only (`make typecheck`): assigning each plugin class to
``type[Protocol]`` makes mypy compare its methods and attributes with the protocol's,
signatures included. Nothing here runs or is imported at run time; the registry checks
the same members dynamically when a plugin is created.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from signloc_plugins.detectors.onnx_detector import OnnxDetector
    from signloc_plugins.detectors.text_cluster import TextClusterDetector
    from signloc_plugins.maps.floorplan import FloorplanSource
    from signloc_plugins.maps.graphml import GraphMLSource
    from signloc_plugins.maps.json_graph import JsonGraphSource
    from signloc_plugins.maps.osm import OsmSource
    from signloc_plugins.maps.reference_pickle import ReferencePickleSource
    from signloc_plugins.motion.odometry import OdometryMotion
    from signloc_plugins.motion.topological import TopologicalMotion
    from signloc_plugins.parsers.mock import MockParser
    from signloc_plugins.parsers.offline import OfflineParser
    from signloc_plugins.parsers.vlm_http import VlmHttpParser
    from signloc_plugins.spotters.ppocr import PPOCRSpotter

    from signloc.interfaces import MapSource, MotionModel, SignDetector, SignParser, TextSpotter

    MAP_SOURCES: tuple[type[MapSource], ...] = (
        JsonGraphSource, GraphMLSource, ReferencePickleSource, OsmSource, FloorplanSource)
    TEXT_SPOTTERS: tuple[type[TextSpotter], ...] = (PPOCRSpotter,)
    SIGN_DETECTORS: tuple[type[SignDetector], ...] = (TextClusterDetector, OnnxDetector)
    SIGN_PARSERS: tuple[type[SignParser], ...] = (OfflineParser, MockParser, VlmHttpParser)
    MOTION_MODELS: tuple[type[MotionModel], ...] = (TopologicalMotion, OdometryMotion)
