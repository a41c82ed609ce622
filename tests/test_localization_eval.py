"""Evaluation metrics (docs/architecture.md §7) and the demo command."""

from __future__ import annotations

import json
import math

import pytest

from signloc.cli import main
from signloc.eval.localization import format_table, score_sequence, summarize


def _est(node, heading):
    return {"node": node, "heading": heading}


def test_localized_at_sign_i():
    gts = [(1, 0.0)] * 5
    s = score_sequence("s", gts, [_est(2, 0), _est(1, 0), _est(3, 0), _est(1, 0.1), _est(1, -0.2)])
    assert s.first == 4 and s.label == "4/5"
    s = score_sequence("s", gts, [_est(1, 0)] * 5)
    assert s.first == 1
    s = score_sequence("s", gts, [_est(1, 0)] * 4 + [_est(2, 0)])
    assert s.first is None and s.label == "-/5"
    # heading within pi/4 counts, beyond does not; a missing estimate is wrong
    s = score_sequence("s", [(1, 3.0), (1, 3.0)], [_est(1, -3.0), _est(1, 3.0 - math.pi / 4 - 0.01)])
    assert s.correct == [True, False]
    s = score_sequence("s", [(1, None), ("7", None)], [None, _est(7, 1.0)])
    assert s.correct == [False, True]


def test_summary_and_table():
    scores = [score_sequence(f"s{i}", [(1, 0.0)] * 3, [_est(1 if k >= i else 0, 0) for k in range(3)])
              for i in range(4)]  # localized at 1/3, 2/3, 3/3; s3 fails
    m = summarize(scores)
    assert m["localized_by_sign_1"] == pytest.approx(0.25)
    assert m["localized_by_sign_2"] == pytest.approx(0.5)
    assert m["success_rate"] == pytest.approx(0.75)
    assert m["per_sequence"] == {"s0": "1/3", "s1": "2/3", "s2": "3/3", "s3": "-/3"}
    table = format_table(scores)
    assert "-/3" in table and "by sign 2: 50%" in table and "success: 75%" in table


def test_eval_bad_input(tmp_path, capsys):
    (tmp_path / "seq").mkdir()
    (tmp_path / "res").mkdir()
    (tmp_path / "seq" / "a.jsonl").write_text(json.dumps({"type": "sign", "cues": [], "gt": {"node": 1}}) + "\n")
    assert main(["eval", "--sequences", str(tmp_path / "seq"), "--results", str(tmp_path / "res")]) == 2
    assert "no result file" in capsys.readouterr().err
    (tmp_path / "res" / "a.jsonl").write_text("{oops\n")
    assert main(["eval", "--sequences", str(tmp_path / "seq"), "--results", str(tmp_path / "res")]) == 2
    assert "a.jsonl:1" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_writes_table_results_and_figures(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--n", "2", "--signs", "3", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "seq_000" in text and "success" in text
    assert len(list((out / "figures").glob("*.png"))) == 2
    assert len(list((out / "results").glob("*.jsonl"))) == 2
    m = json.loads((out / "metrics.json").read_text())
    assert m["sequences"] == 2


def test_false_confidence_and_sequences_without_ground_truth():
    conf = lambda node, c: {"node": node, "heading": 0.0, "converged": c}  # noqa: E731
    good = score_sequence("good", [(1, 0.0)] * 2, [conf(2, True), conf(1, True)])
    shy = score_sequence("shy", [(1, 0.0)] * 2, [conf(2, False), conf(1, False)])
    nogt = score_sequence("nogt", [], [])
    m = summarize([good, shy, nogt])
    assert m["sequences"] == 2 and m["success_rate"] == pytest.approx(1.0)
    assert m["false_confidence_rate"] == pytest.approx(1 / 4)  # good's first sign
    assert m["without_ground_truth"] == ["nogt"] and "nogt" not in m["per_sequence"]
    table = format_table([good, shy, nogt])
    assert "false confidence: 25% of 4 signs" in table and "no ground truth): nogt" in table


def test_eval_reports_missing_and_extra_result_lines(tmp_path, capsys):
    seq, res = tmp_path / "seq", tmp_path / "res"
    seq.mkdir()
    res.mkdir()
    sign = {"type": "sign", "cues": [{"label": "A", "directions": {"LEFT": 1}}], "gt": {"node": 1}}
    (seq / "a.jsonl").write_text("\n".join(json.dumps(sign) for _ in range(3)) + "\n")
    (seq / "b.jsonl").write_text(json.dumps({**sign, "gt": None}) + "\n")  # no ground truth
    lines = [{"event": 0, "node": 1, "heading": 0.0, "converged": True},
             {"event": 7, "node": 1, "heading": 0.0, "converged": True}]
    (res / "a.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    (res / "b.jsonl").write_text(json.dumps(lines[0]) + "\n")
    (res / "c.jsonl").write_text(json.dumps(lines[0]) + "\n")  # results of no sequence
    out = tmp_path / "m.json"
    assert main(["eval", "--sequences", str(seq), "--results", str(res), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sign event(s) without a result line: a 2" in text
    assert "result line(s) for no sign event: a 1" in text
    assert "no ground truth): b" in text
    assert "result file(s) with no sequence (not rated): c.jsonl" in text
    m = json.loads(out.read_text())
    assert m["sequences"] == 1 and m["missing_results"] == {"a": 2} and m["extra_results"] == {"a": 1}
    assert m["unmatched_results"] == ["c.jsonl"]


def test_eval_json_to_an_unwritable_path_is_bad_input(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["eval", "--sequences", str(tmp_path), "--results", str(tmp_path),
                 "--json", str(tmp_path / "file" / "m.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot write metrics" in err and err.count("\n") == 1


def test_no_ground_truth_at_all_gives_no_rates():
    table = format_table([score_sequence("nogt", [], [])])
    assert "nothing to rate" in table and "success: 0%" not in table
