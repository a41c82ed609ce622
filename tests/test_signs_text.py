"""Text rules of sign lines (no map): translations, distances, notices, "you are here",
two-row names; and the error kinds of the sign evaluation."""

from __future__ import annotations

from signloc.eval.signs import score_image
from signloc.signs.text import (
    continues,
    is_here_marker,
    label_forms,
    latin_part,
    not_a_destination,
    place_here,
    strip_measures,
)
from signloc.types import Cue


def test_translations_give_way_to_the_latin_form():
    assert latin_part("서울 Seoul") == "Seoul"
    assert latin_part("Hall A / 展览馆A") == "Hall A"
    assert latin_part("Devil's Door 休闲酒吧") == "Devil's Door"
    assert latin_part("Mairie du Iºr") == "Mairie du Iºr"  # º is no other script
    assert latin_part("Église St Éloi") == "Église St Éloi"
    assert latin_part("เพชรบุรี") == "เพชรบุรี"  # a sign in one other script keeps it


def test_distances_and_times_are_cut_and_kept():
    assert strip_measures("Seoul 56Km") == ("Seoul", ["56Km"])
    assert strip_measures("30 min Gare du Nord") == ("Gare du Nord", ["30 min"])
    assert strip_measures("port ostréicole 0.2") == ("port ostréicole", ["0.2"])
    assert strip_measures("Room 101") == ("Room 101", [])  # no unit: part of the name
    assert strip_measures("2 km") == ("", ["2 km"])


def test_what_is_not_a_destination():
    for text in ("30% 0FF", "07-05", "1F", "50 40", "SEASON OFF", "TAKE OUT", "SPEED LIMIT", "Twinned with",
                 "You are here", "€ 4,50", "AD", "ROUTE 7", "ROUTE7", "Level 2"):
        assert not_a_destination(text), text
    for text in ("Central Library", "Hall A", "WC", "gare SNCF", "COM 3", "Gallery BIEN", "Stair 5",
                 "Open Space Lab"):
        assert not_a_destination(text) is None, text


def test_you_are_here_and_you_are_in():
    assert place_here("You are in ZONE F") == "ZONE F"
    assert place_here("Vous êtes à la Gare") == "Gare"
    assert place_here("Zone F") is None
    assert is_here_marker("YOU ARE HERE") and is_here_marker("Vous êtes ici") and not is_here_marker("Here Cafe")


def test_second_rows_that_continue_a_name():
    assert continues("Théâtre", "du PALAIS-ROYAL")
    assert continues("Conference Room (South)", "401, 402, 403")
    assert continues("Museum of", "Modern Art")
    assert continues("Hall", "C2")
    assert not continues("Palais du LOUVRE", "LES ARTS DÉCORATIFS")  # two blades, two names
    assert not continues("Lift", "Car Park")


def test_label_forms_compare_translations_and_distances():
    assert "Seoul" in label_forms("서울 Seoul 56Km")
    assert "Pyeongyang" in label_forms("평양 Pyeongyang 205Km")


def cue(label, d):
    return Cue(label, {d: 1.0})


def test_error_kinds():
    truth = [("Central Library", "LEFT"), ("Theatre du Palais-Royal", "RIGHT"), ("COM 3", "STRAIGHT"),
             ("Lift Lobby", "LEFT"), ("Stair 5", "UP"), ("Car Park", "LEFT")]
    parsed = [cue("Central Library", "LEFT"),                      # correct
              cue("Theatre", "RIGHT"), cue("du Palais-Royal", "RIGHT"),  # split
              cue("COM 3", "LEFT"),                                # direction wrong
              cue("Lint Labs", "LEFT"),                            # label wrong (misread), direction right
              cue("Stair 5 Car Park", "LEFT"),                     # merged
              cue("SEASON OFF", "BACK")]                           # spurious
    s = score_image("x.jpg", parsed, truth)
    assert s.correct == 1 and not s.exact
    assert dict(s.kinds) == {"split": 1, "direction wrong": 1, "label wrong": 1, "merged": 2, "spurious": 1}
    s = score_image("y.jpg", [], [("Hall A", "LEFT")])
    assert dict(s.kinds) == {"label not read": 1}
    s = score_image("k.png", [cue("Seoul", "LEFT")], [("서울 Seoul 56Km", "LEFT")])
    assert s.exact
