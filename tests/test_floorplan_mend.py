"""Review findings in the floor-plan extractor, each pinned by a test."""
from __future__ import annotations

import numpy as np
import pytest

from signloc.mapping.floorplan.preprocess import _parallel


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8])
def test_parallel_fills_the_gap_and_nothing_past_it(n: int) -> None:
    """A strip of gaps of one width down a column: all of it filled, no pixel beyond it
    (with the default centre anchor an even window shifted the fill one pixel along)."""
    gaps = np.zeros((40, 5), np.int32)
    gaps[10:30, 2] = 6
    out = _parallel(gaps, n, 1.5)
    assert not (out & (gaps == 0)).any()
    assert out[10:30, 2].all()


@pytest.mark.parametrize("label,cat", [
    ("Aufzug", "lift"), ("Aufzug 2", "lift"), ("Personenaufzug", "lift"),
    ("Lastenaufzug", "lift"), ("Aufzüge", "lift"), ("Aufzuege", "lift"), ("Fahrstuhl", "lift"),
    ("Aufzugsvorraum", None), ("Aufzugsmaschinenraum", None), ("Lift lobby", "lift"),
])
def test_lift_words_must_end(label: str, cat: str | None) -> None:
    """A compound that goes on past "Aufzug" names a room beside the lift, not a lift."""
    from signloc.mapping.floorplan.portals import category_from_label

    assert category_from_label(label) == cat