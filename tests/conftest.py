"""Shared fixtures: paths to the real data in ../shared/data and the bundled graph."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks.heldout: the independent sequence generator
    sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "data"
CAMPUS_PICKLE = SHARED / "campus" / "NUS_navgraph.pickle"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED.is_dir():
        pytest.fail(f"shared data not found at {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def campus():
    """The bundled campus graph (do not mutate; copy first)."""
    from signloc.graph.load import load_graph

    return load_graph("campus")
