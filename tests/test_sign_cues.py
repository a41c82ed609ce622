"""Direction names as models write them, spreading, and samples → distributions."""

from __future__ import annotations

import pytest

from signloc.directions import ALL
from signloc.signs.cues import direction_name, empirical_cues, same_label, smooth, spread


@pytest.mark.parametrize("text,expected", [
    ("LEFT", "LEFT"), ("left", "LEFT"), ("straight_left", "STRAIGHT-LEFT"), ("Straight Left", "STRAIGHT-LEFT"),
    ("turn right", "RIGHT"), ("up-left", "STRAIGHT-LEFT"), ("down right", "BACK-RIGHT"),
    ("upstairs", "UP"), ("Downstairs", "DOWN"), ("you are here", "LOCATIONAL"), ("ahead", "STRAIGHT"),
    ("←", "LEFT"), ("↗", "STRAIGHT-RIGHT"), ("↓", "BACK"), ("go straight", "STRAIGHT"),
    ("left arrow", "LEFT"), ("sideways", None), ("", None), (None, None), (3, None), ("x" * 100, None),
])
def test_direction_name(text, expected):
    assert direction_name(text) == expected


def test_spread_and_smooth():
    assert spread("BACK", 0.2) == pytest.approx({"BACK": 0.8, "BACK-LEFT": 0.1, "BACK-RIGHT": 0.1})
    assert spread("STRAIGHT-RIGHT", 0.4) == pytest.approx({"STRAIGHT-RIGHT": 0.6, "STRAIGHT": 0.2, "RIGHT": 0.2})
    assert spread("LOCATIONAL", 0.5) == {"LOCATIONAL": 1.0}
    with pytest.raises(ValueError):
        spread("NORTH")
    with pytest.raises(ValueError):
        spread("LEFT", 1.0)
    s = smooth({"LEFT": 0.5, "UP": 0.5}, 0.2)
    assert s == pytest.approx({"LEFT": 0.4, "STRAIGHT-LEFT": 0.05, "BACK-LEFT": 0.05, "UP": 0.5})


def test_same_label_keeps_numbered_and_lettered_places_apart():
    assert same_label("Central Library", "CENTRAL LIBRARY", 0.85)
    assert same_label("Central Library", "Central Libary", 0.85)
    assert same_label("Musée du LOUVRE", "Musee du Louvre", 0.85)
    assert not same_label("Seminar Room 13", "Seminar Room 14", 0.85)
    assert not same_label("Lift Lobby A", "Lift Lobby B", 0.85)
    assert not same_label("Central Library", "Science Library", 0.85)


def test_empirical_distribution_support_and_order():
    samples = [
        [("Canteen", {"LEFT": 1.0}), ("Lift", {"UP": 1.0})],
        [("canteen", {"LEFT": 1.0}), ("Lift", {"UP": 1.0}), ("Ghost", {"RIGHT": 1.0})],
        [("Canteen", {"STRAIGHT-LEFT": 1.0})],
        None,  # unparseable: not counted
        [("Canteen", {"LEFT": 0.5, "BACK": 0.5})],
    ]
    cues = empirical_cues(samples, min_support=0.5)
    assert [c.label for c in cues] == ["Canteen", "Lift"]  # by support, Ghost (1/4) dropped
    assert cues[0].directions == pytest.approx({"LEFT": 0.625, "STRAIGHT-LEFT": 0.25, "BACK": 0.125})
    assert cues[1].directions == {"UP": 1.0}
    assert all(set(c.directions) <= set(ALL) for c in cues)
    assert empirical_cues(samples, min_support=0.0)[-1].label == "Ghost"
    assert [c.label for c in empirical_cues(samples, min_support=0.75)] == ["Canteen"]


def test_two_labels_of_one_sample_stay_two_cues():
    samples = [[("Room 1A", {"LEFT": 1.0}), ("Room 1A.", {"RIGHT": 1.0}), ("Lab", {"UP": 1.0})]] * 3
    cues = empirical_cues(samples)
    # "Room 1A" and "Room 1A." normalize equal: one place, the sample's two votes split
    assert [c.label for c in cues] == ["Room 1A", "Lab"]
    assert cues[0].directions == pytest.approx({"LEFT": 0.5, "RIGHT": 0.5})
    near = [[("Hall East", {"LEFT": 1.0}), ("Hall Eest", {"RIGHT": 1.0})]] * 2
    assert len(empirical_cues(near)) == 2  # similar, but both on one sign: two cues


def test_nothing_valid_gives_no_cues():
    assert empirical_cues([None, None]) == []
    assert empirical_cues([]) == []
    assert empirical_cues([[], []]) == []


@pytest.mark.parametrize("line", ["AUTHORISED PERSONNEL ONLY", "FIRE EXTINGUISHER", "CAUTION WET FLOOR",
                                  "CCTV IN OPERATION", "Fire door keep shut", "PRIVATE", "Do not enter",
                                  "Mon-Fri 9-17", "Sat 10-16", "Priority seating", "Keep clear", "Mind the gap"])
def test_prohibitions_and_door_lettering_are_not_destinations(line):
    """Seen beside rendered signs (a notice read as a LOCATIONAL cue) and on the doors and
    walls real photos show: no map needed to tell them from a place."""
    from signloc.signs.text import not_a_destination

    assert not_a_destination(line) is not None


@pytest.mark.parametrize("name", ["Staff Room", "Staff Entrance", "Fire Station", "Emergency", "Exit", "Door 4",
                                  "Devil's Door", "Sun Plaza", "Main Entrance", "WC", "Gap", "Sun"])
def test_names_made_of_notice_words_stay_destinations(name):
    from signloc.signs.text import not_a_destination

    assert not_a_destination(name) is None


@pytest.mark.parametrize("line,label", [("Lac Blanc 1 h 30", "Lac Blanc"), ("Lac 2 h 30 minutes", "Lac"),
                                        ("Refuge 1 h 30 mins", "Refuge"), ("Le Tour 2h15", "Le Tour")])
def test_hiking_times_are_cut_whole(line, label):
    """The unit after a hiking time goes with it ("2 h 30 minutes"), not into the label."""
    from signloc.signs.text import strip_measures

    assert strip_measures(line)[0] == label
