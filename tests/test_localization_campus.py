"""End to end on the bundled campus graph: simulated sequences converge; CLI round trip."""

from __future__ import annotations

import json

import pytest

from signloc.cli import main
from signloc.config import load_config
from signloc.eval.localization import evaluate_dirs, heading_ok, summarize
from signloc.localization.run import Localizer
from signloc.sequence import read_results, read_sequence
from signloc.sim.simulate import simulate_to_dir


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


@pytest.mark.slow
def test_odometry_sequences_converge(campus, tmp_path):
    paths = simulate_to_dir(campus, tmp_path, n=4, signs=5, noise="realistic", motion="odometry", seed=5)
    firsts = _run(campus, paths)
    assert sum(f is not None for f in firsts) >= 3, firsts


def test_cli_localize_and_eval(campus, tmp_path, capsys):
    seq, res = tmp_path / "seq", tmp_path / "res"
    assert main(["simulate", "--out", str(seq), "--n", "3", "--noise", "clean", "--seed", "2"]) == 0
    capsys.readouterr()
    cfg = tmp_path / "c.toml"
    cfg.write_text('[filter]\nsigma = 0.5\ncombine = "geometric"\n[motion_model]\nplugin = "topological"\nslip = 0.05\n')
    for f in sorted(seq.glob("*.jsonl")):
        assert main(["localize", "--sequence", str(f), "--out", str(res / f.name),
                     "--config", str(cfg), "--seed", "1"]) == 0
        recs = read_results(res / f.name)
        assert [r["event"] for r in recs] == [e.index for e in read_sequence(f) if e.type == "sign"]
        assert {"node", "heading", "x", "y", "z", "confidence", "converged"} <= set(recs[0])
    # status lines go to stderr: `--out /dev/stdout` (docs/cli.md) must stay pure JSONL
    io = capsys.readouterr()
    assert io.out == "" and "estimates to" in io.err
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


def test_prior_from_config(campus, tmp_path, capsys):
    from signloc.localization.run import Localizer

    cfg_path = tmp_path / "prior.toml"
    cfg_path.write_text('[filter]\nprior_floor = "COM3_B1"\n')
    loc = Localizer(campus, load_config(cfg_path), seed=0)
    loc._init(False)
    a = campus.arrays()
    floors = {campus.node(a.ids[i]).get("floor") for i in set(loc.filter.particles.node.tolist())}
    assert floors == {"COM3_B1"}
    nid = a.ids[int(a.traversable.nonzero()[0][0])]
    cfg_path.write_text(f'[filter]\nprior_node = "{nid}"\nprior_sigma = 1.0\nprior_heading = 0.5\n')
    loc = Localizer(campus, load_config(cfg_path), seed=0)
    loc._init(False)
    est = loc.filter.estimate()
    assert est.node == nid and abs(est.heading - 0.5) < 0.3
    cfg_path.write_text('[filter]\nprior_node = "no-such-node"\n')
    p = tmp_path / "s.jsonl"
    p.write_text(json.dumps({"type": "sign", "cues": []}) + "\n")
    capsys.readouterr()
    assert main(["localize", "--sequence", str(p), "--out", str(tmp_path / "r.jsonl"),
                 "--config", str(cfg_path)]) == 2
    assert "prior_node" in capsys.readouterr().err


def test_image_events_use_the_sign_pipeline(campus, tmp_path, monkeypatch):
    """The localizer's side of the SignPipeline contract (SignPipeline(config, graph,
    registry=None).process(path) -> result with .cues and .skipped), with a stand-in
    pipeline that reads cues from a JSON file next to each image."""
    import sys
    import types

    from signloc.types import Cue

    class StandInPipeline:
        def __init__(self, config, graph, registry=None):
            self.graph = graph

        def process(self, image_path):
            data = json.loads(image_path.read_text())
            cues = [Cue(c["label"], c["directions"]) for c in data.get("cues", [])]
            return types.SimpleNamespace(cues=cues, skipped=data.get("skipped"))

    mod = types.ModuleType("signloc.signs.pipeline")
    mod.SignPipeline = StandInPipeline
    monkeypatch.setitem(sys.modules, "signloc.signs.pipeline", mod)
    seqs = simulate_to_dir(campus, tmp_path / "sim", n=1, signs=3, noise="clean", seed=3)
    lines = []
    for k, ev in enumerate(read_sequence(seqs[0], campus)):
        d = dict(ev.data)
        if ev.type == "sign":
            img = tmp_path / f"frame{k}.jpg"
            img.write_text(json.dumps({"cues": d.pop("cues")}))
            d = {"type": "image", "path": img.name, "gt": d["gt"]}
        lines.append(json.dumps(d))
    skipped = tmp_path / "skipped.jpg"
    skipped.write_text(json.dumps({"skipped": "no sign text"}))
    lines.append(json.dumps({"type": "image", "path": skipped.name}))
    seq = tmp_path / "img.jsonl"
    seq.write_text("\n".join(lines) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(seq), "--out", str(out)]) == 0
    recs = read_results(out)
    assert len(recs) == 4
    assert recs[-1]["ignored"] is True and recs[-1]["skipped"] == "no sign text"
    assert recs[-1]["node"] == recs[-2]["node"] and recs[-1]["confidence"] == recs[-2]["confidence"]
    (tmp_path / "frame0.jpg").unlink()
    assert main(["localize", "--sequence", str(seq), "--out", str(out)]) == 2


@pytest.mark.slow
def test_filter_table_is_known_in_a_fresh_process(tmp_path):
    """[filter] is registered by the localizer's module: `signloc localize --config` must
    import it before reading the config (a fresh interpreter has not imported it yet)."""
    import subprocess
    import sys

    seq = tmp_path / "s.jsonl"
    seq.write_text(json.dumps({"type": "sign", "cues": [{"label": "COM 3", "directions": {"LEFT": 1}}]}) + "\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[filter]\nsigma = 0.4\n")
    proc = subprocess.run([sys.executable, "-m", "signloc", "localize", "--sequence", str(seq),
                           "--out", str(tmp_path / "r.jsonl"), "--config", str(cfg)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
