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


def test_two_labels_in_one_box_give_one_lift() -> None:
    """Labelled boxes are checked against the crossed boxes and against each other."""
    from signloc.mapping.floorplan.lifts import LiftBox, add_new_boxes

    crossed = [LiftBox(0, 0, 10, 10)]
    labelled = [LiftBox(50, 50, 70, 70), LiftBox(51, 50, 70, 71), LiftBox(5, 5, 12, 12),
                LiftBox(100, 0, 120, 20)]
    assert add_new_boxes(crossed, labelled) == [crossed[0], labelled[0], labelled[3]]
    assert crossed == [LiftBox(0, 0, 10, 10)]  # the input list is left as it was


def test_place_off_ink_stays_in_its_own_room() -> None:
    """A room's point on its thin south wall, its door beyond the wall in the corridor:
    the point moves off the wall into the room (its polygon), not to the corridor side
    where the line to the door would cross no ink."""
    from shapely.geometry import box

    from signloc.mapping.floorplan.graph_build import FloorGraph, Frame

    walls = np.zeros((100, 100), bool)
    strokes = walls.copy()
    strokes[50:52, :] = True  # a thin wall at y = -5.0 … -5.2 m (10 px/m)
    fg = FloorGraph(Frame(10.0), "F0", walls=walls, strokes=strokes)
    room = fg.add_place((5.0, -5.05), box(0.0, -5.1, 10.0, 0.0), "Office", "room")
    door = fg.add_node("d", "portal", (3.0, -8.0), category="door")  # across the wall
    for a, b in ((room, door), (door, room)):
        fg.graph.add_edge(a, b, "access")
    assert fg.drop_wall_crossings()["moved"] == 1
    x, y = fg.graph.node(room)["pos"][:2]
    assert not strokes[int(round(-y * 10)), int(round(x * 10))]
    assert -5.1 < y < 0.0  # still in the office
