"""Import of the SignLoc reference pickle: counts, preserved ids, label cleaning, safety."""

from __future__ import annotations

import pickle

import pytest

from signloc.cli import main
from signloc.errors import SignlocError
from signloc.graph.load import load_graph
from tests.conftest import CAMPUS_PICKLE


@pytest.fixture(scope="module")
def ref():
    return load_graph(CAMPUS_PICKLE)


def test_counts_match_the_source(ref):
    c = ref.counts()
    assert c["summary"]["nodes"] == 604
    assert ref.meta["source_counts"]["edges"] == 2143
    assert c["summary"]["traversable"] == 278
    assert c["nodes"]["intersection"] == 255 and c["nodes"]["terminal"] == 23
    assert c["nodes"]["place"] == 166 and c["nodes"]["portal"] == 119
    # buildings (32) + car parks (5) are hierarchy areas
    assert c["nodes"]["building"] == 37 and c["nodes"]["floor"] == 3 and c["nodes"]["world"] == 1
    assert c["edges"]["path"] == 807 and c["edges"]["access"] == 430
    # hierarchical edges are kept parent → child only (906 directed both ways → 453)
    assert c["edges"]["contains"] == 453


def test_node_ids_and_positions_are_preserved(ref):
    raw = _raw_graph()
    assert set(ref.g.nodes) == set(raw.nodes)
    for n in (0, 35, 98, 265, 455):
        assert ref.node(n)["pos"] == pytest.approx([float(v) for v in raw.nodes[n]["pos"]])
    assert ref.node(35)["label"] == "Seminar Room 14 01-23"
    assert ref.node(35)["aliases"] == ["Seminar Room 14", "01-23"]
    assert ref.node(42)["category"] == "stairs"
    assert ref.node(34)["kind"] == "floor" and ref.node(34)["label"] == "COM3_L1"


def test_labels_are_cleaned(ref):
    labels = [d.get("label") for _, d in ref.g.nodes(data=True)]
    assert "nan" not in labels and "" not in labels
    assert ref.node(265)["label"] == "COM 1"  # list ['COM 1']
    assert "label" not in ref.node(53)  # ['E']: one character, dropped
    assert "label" not in ref.node(558)  # 'nan'
    for label in filter(None, labels):
        assert not label.startswith("[") and len(label) > 1


def test_floors_and_buildings_are_assigned(ref):
    assert ref.node(35)["floor"] == "COM3_L1"
    assert ref.node(35)["building"] == "COM 3"
    assert ref.node(42)["floor"] == "COM3_L1"
    floors = {d.get("floor") for n, d in ref.g.nodes(data=True) if d["kind"] == "intersection"}
    assert {"COM2_L1", "COM3_L1", "COM3_B1", None} <= floors


def test_bundled_graph_equals_fresh_conversion(ref, campus):
    assert set(campus.g.nodes) == set(ref.g.nodes)
    assert set(campus.g.edges) == set(ref.g.edges)
    for n in (35, 98, 265):
        a, b = campus.node(n), ref.node(n)
        assert a["pos"] == pytest.approx(b["pos"]) and a.get("label") == b.get("label")
    assert campus.meta["crs"] == "EPSG:32648"


def test_hostile_pickle_is_refused(tmp_path):
    path = tmp_path / "evil.pickle"
    path.write_bytes(pickle.dumps(_Evil()))
    with pytest.raises(SignlocError, match="refusing to load"):
        load_graph(path)
    assert not (tmp_path / "pwned").exists()


def test_pickle_of_other_classes_exits_2(tmp_path, capsys):
    path = tmp_path / "other.pickle"
    path.write_bytes(pickle.dumps({"a": 1}))
    assert main(["graph", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "not a networkx graph" in err
    assert "Traceback" not in err


def test_truncated_pickle_exits_2(tmp_path, capsys):
    path = tmp_path / "cut.pickle"
    path.write_bytes(CAMPUS_PICKLE.read_bytes()[:5000])
    assert main(["graph", "info", str(path)]) == 2
    assert "cut.pickle" in capsys.readouterr().err


def test_graph_info_prints_source_counts(capsys):
    assert main(["graph", "info", str(CAMPUS_PICKLE)]) == 0
    out = capsys.readouterr().out
    assert "nodes: 604" in out and "traversable: 278" in out
    assert "edges 2143" in out
    assert "intersection 255" in out


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("touch pwned",))


def _raw_graph():
    from signloc_plugins.maps.reference_pickle import safe_load

    return safe_load(CAMPUS_PICKLE)
