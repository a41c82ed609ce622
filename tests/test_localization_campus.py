"""End to end on the bundled campus graph: simulated sequences converge; CLI round trip."""

from __future__ import annotations

import json

from signloc.cli import main
from signloc.config import load_config
from signloc.evaluation import evaluate_dirs, summarize
from signloc.localization.run import Localizer, heading_ok
from signloc.sequence import read_results, read_sequence
from signloc.simulate import simulate_to_dir


def _run(campus, paths):
    cfg = load_config(None)
    firsts = []
    for p in paths:
        events = read_sequence(p, campus)
        signs = [e for e in events if e.type == "sign"]
        recs = list(Localizer(campus, cfg, seed=0).run(events, p))
        ok = [r["node"] == e.gt.node and heading_ok(r["heading"], e.gt.heading)
              for r, e in zip(recs, signs, strict=True)]
        firsts.append(next((i + 1 for i in range(len(ok)) if all(ok[i:])), None))
    return firsts


def test_realistic_action_sequences_converge(campus, tmp_path):
    paths = simulate_to_dir(campus, tmp_path, n=10, signs=5, noise="realistic", seed=11)
    firsts = _run(campus, paths)
    assert sum(f is not None for f in firsts) >= 9, firsts
    assert sum(f is not None and f <= 3 for f in firsts) >= 7, firsts


def test_odometry_sequences_converge(campus, tmp_path):
    paths = simulate_to_dir(campus, tmp_path, n=4, signs=5, noise="realistic", motion="odometry", seed=5)
    firsts = _run(campus, paths)
    assert sum(f is not None for f in firsts) >= 3, firsts


def test_cli_localize_and_eval(campus, tmp_path, capsys):
    seq, res = tmp_path / "seq", tmp_path / "res"
    assert main(["simulate", "--out", str(seq), "--n", "3", "--noise", "clean", "--seed", "2"]) == 0
    cfg = tmp_path / "c.toml"
    cfg.write_text('[filter]\nsigma = 0.5\ncombine = "geometric"\n[motion_model]\nplugin = "topological"\nslip = 0.05\n')
    for f in sorted(seq.glob("*.jsonl")):
        assert main(["localize", "--sequence", str(f), "--out", str(res / f.name),
                     "--config", str(cfg), "--seed", "1"]) == 0
        recs = read_results(res / f.name)
        assert [r["event"] for r in recs] == [e.index for e in read_sequence(f) if e.type == "sign"]
        assert {"node", "heading", "x", "y", "z", "confidence", "converged"} <= set(recs[0])
    capsys.readouterr()
    assert main(["eval", "--sequences", str(seq), "--results", str(res), "--json", str(tmp_path / "m.json")]) == 0
    out = capsys.readouterr().out
    assert "seq_000" in out and "success" in out
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["sequences"] == 3 and m["success_rate"] == summarize(evaluate_dirs(seq, res))["success_rate"]


def test_bad_config_and_ignored_signs(campus, tmp_path, capsys):
    p = tmp_path / "s.jsonl"
    p.write_text(json.dumps({"type": "sign", "cues": [{"label": "Qwxyzzy Plaza", "directions": {"LEFT": 1}}]}) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out)]) == 0
    rec = read_results(out)[0]
    assert rec["ignored"] is True and rec["unmatched"] == ["Qwxyzzy Plaza"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nsigmaa = 0.3\n")
    capsys.readouterr()
    assert main(["localize", "--sequence", str(p), "--out", str(out), "--config", str(bad)]) == 2
    assert "filter.sigmaa" in capsys.readouterr().err
    bad.write_text('[motion_model]\nplugin = "teleport"\n')
    p.write_text(json.dumps({"type": "action", "moves": ["LEFT"]}) + "\n")
    assert main(["localize", "--sequence", str(p), "--out", str(out), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "teleport" in err and "topological" in err
