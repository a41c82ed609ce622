"""Bad input found by trying the commands as a new user would (issue 11): unwritable
output paths, absurd odometry, out-of-range settings, bad plugin names. Each is exit 2
with one line, never a traceback, and never replaces a good output file."""

from __future__ import annotations

import json

import pytest

from signloc.cli import main

SIGN = {"type": "sign", "cues": [{"label": "Seminar Room 14", "directions": {"LEFT": 1.0}}]}


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "internal error" not in err, err
    for n in needles:
        assert n in err, err
    return err


@pytest.fixture
def blocker(tmp_path):
    """A plain file that output paths try to use as a folder."""
    f = tmp_path / "afile"
    f.write_text("not a folder")
    return f


@pytest.fixture
def seq(tmp_path):
    p = tmp_path / "seq.jsonl"
    p.write_text(json.dumps(SIGN) + "\n" + json.dumps({"type": "action", "moves": ["STRAIGHT"]})
                 + "\n" + json.dumps(SIGN) + "\n")
    return p


@pytest.mark.slow
def test_unwritable_outputs_are_bad_input(tmp_path, blocker, seq, capsys):
    bad = str(blocker / "out")
    cases = [
        ["localize", "--sequence", str(seq), "--out", f"{bad}/r.jsonl"],
        ["localize", "--sequence", str(seq), "--out", str(tmp_path)],  # a folder
        ["simulate", "--out", bad, "--n", "1", "--signs", "1"],
        ["simulate", "--out", str(blocker), "--n", "1", "--signs", "1"],  # a file, not a folder
        ["eval", "--sequences", str(tmp_path), "--results", str(tmp_path), "--json", f"{bad}/m.json"],
        ["eval-signs", "--images", str(tmp_path), "--annotations", str(seq), "--json", f"{bad}/m.json"],
        ["graph", "plot", "campus", "--out", f"{bad}/g.png"],
        ["graph", "plot", "campus", "--out", str(tmp_path / "g.txt")],
        ["demo", "--out", str(blocker), "--n", "1", "--signs", "1", "--no-plots"],
        ["build-map", str(tmp_path / "venue.toml"), "--out", f"{bad}/g.json"],
        ["render-plan", "--out", str(blocker)],
        ["render-signs", "--out", str(blocker), "--n", "1"],
    ]
    for argv in cases:
        assert main(argv) == 2, argv
        _one_line_error(capsys)
    assert blocker.read_text() == "not a folder"


@pytest.mark.slow
def test_a_bad_plugin_name_is_found_before_the_old_results_are_touched(tmp_path, seq, capsys):
    out = tmp_path / "res.jsonl"
    assert main(["localize", "--sequence", str(seq), "--out", str(out)]) == 0
    good = out.read_text()
    capsys.readouterr()
    assert main(["localize", "--sequence", str(seq), "--out", str(out),
                 "--set", "motion_model.plugin=nosuch"]) == 2
    _one_line_error(capsys, "nosuch", "topological")  # names the available ones
    assert out.read_text() == good
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".res.jsonl")]  # no temp left


@pytest.mark.parametrize("delta", [[1e200, 0, 0, 0], [0, 0, 0, 1e9], [0, 5000, 0, 0]])
def test_absurd_odometry_names_file_and_line(tmp_path, delta, capsys):
    p = tmp_path / "odo.jsonl"
    p.write_text(json.dumps(SIGN) + "\n" + json.dumps({"type": "odometry", "delta": delta}) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out)]) == 2
    _one_line_error(capsys, f"{p}:2", "not plausible")
    assert not out.exists()


@pytest.mark.parametrize("setting", ["filter.converged_mass=2", "filter.likelihood_floor=1.5",
                                     "filter.match_threshold=1.1", "filter.particles=-5",
                                     "filter.top_k=0", "filter.resample_ess=inf",
                                     "filter.angle_bins=1000", "motion_model.plugin=\"odometry\"",
                                     ])
def test_out_of_range_settings_are_refused_before_output(tmp_path, seq, setting, capsys):
    out = tmp_path / "r.jsonl"
    argv = ["localize", "--sequence", str(seq), "--out", str(out), "--set", setting]
    if setting.startswith("motion_model"):  # a good plugin with a bad parameter
        argv += ["--set", "motion_model.graph_sigma=-1"]
    assert main(argv) == 2
    _one_line_error(capsys)
    assert not out.exists()


def test_render_sizes_are_capped(tmp_path, capsys):
    assert main(["render-signs", "--out", str(tmp_path / "s"), "--size", "100000x100000"]) == 2
    _one_line_error(capsys, "at most")
    assert main(["render-plan", "--out", str(tmp_path / "p"), "--px-per-m", "5000"]) == 2
    _one_line_error(capsys, "at most")
    assert main(["eval-signs", "--images", str(tmp_path), "--annotations", "x.jsonl",
                 "--label-threshold", "5"]) == 2
    _one_line_error(capsys, "[0, 1]")


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--n", "1000000000"], "--n must be at most 100000"),
    (["simulate", "--signs", "100000000"], "--signs must be at most 10000"),
    (["simulate", "--n", "0"], "--n must be at least 1"),
    (["demo", "--n", "1000000000", "--no-plots"], "--n must be at most"),
    (["demo", "--signs", "0", "--no-plots"], "--signs must be at least 1"),
    (["render-signs", "--n", "1000000000"], "--n must be at most"),
    (["render-plan", "--n", "1000000000"], "--n must be at most"),
])
def test_counts_are_capped_before_any_output(tmp_path, argv, needle, capsys):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


@pytest.mark.parametrize("argv, needle", [
    (["localize", "--seed", "-1"], "--seed must be at least 0"),  # was "filter: expected ..."
    (["simulate", "--seed", "-1"], "--seed must be at least 0"),
    (["render-signs", "--seed", "-2"], "--seed must be at least 0"),
    (["render-plan", "--seed", "-2"], "--seed must be at least 0"),
    (["demo", "--seed", "x"], "--seed must be a whole number"),
    (["localize", "--particles", "100000000000"], "--particles must be at most"),  # MemoryError
    (["serve", "--port", "99999"], "--port must be at most 65535"),  # served on port 34463
    (["edit", "campus", "--port", "-1"], "--port must be at least 0"),
    (["localize", "--particles", "0"], "--particles must be at least 1"),
    (["eval", "--sequences", "s", "--results", "r", "--localize", "--particles", "-3"],
     "--particles must be at least 1"),
])
def test_seeds_and_particle_counts_are_checked_by_the_parser(tmp_path, seq, argv, needle, capsys):
    out = tmp_path / "out"
    if argv[0] == "localize":
        argv = [*argv, "--sequence", str(seq)]
    if argv[0] not in ("eval", "serve", "edit"):
        argv = [*argv, "--out", str(out)]
    assert main(argv) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


def test_result_lines_carry_floor_and_building(tmp_path, capsys):
    p = tmp_path / "s.jsonl"
    cue = {"label": "Seminar Room 14", "directions": {"LEFT": 1.0}}
    p.write_text("\n".join(json.dumps({"type": "sign", "cues": [cue]}) for _ in range(2)) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out)]) == 0
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert all("floor" in r and "building" in r for r in recs)  # indoor rooms
    from signloc.graph.load import load_graph

    g = load_graph("campus")
    for r in recs:
        d = g.node(r["node"] if r["node"] in g else int(r["node"]))
        if d.get("floor"):
            assert r["floor"] == d["floor"]
        assert all(isinstance(r[k], float) for k in ("x", "y", "z", "heading"))


def test_the_odometry_plugin_named_in_config_runs(tmp_path, capsys):
    p = tmp_path / "odo.jsonl"
    p.write_text(json.dumps(SIGN) + "\n" + json.dumps({"type": "odometry", "delta": [2, 0, 0, 0.5]})
                 + "\n" + json.dumps(SIGN) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out), "--set",
                 "motion_model.plugin=\"odometry\"", "--set", "motion_model.trans_noise=0.05",
                 "--set", "motion_model.step=0.5"]) == 0  # a parameter of the former model
    assert len(out.read_text().splitlines()) == 2


def test_a_misspelt_plugin_for_an_unused_slot_is_reported_too(tmp_path, capsys):
    p = tmp_path / "signs.jsonl"
    p.write_text(json.dumps(SIGN) + "\n")
    assert main(["localize", "--sequence", str(p), "--out", str(tmp_path / "r.jsonl"),
                 "--set", "sign_parser.plugin=mokc"]) == 2
    _one_line_error(capsys, "sign_parser.plugin", "mokc", "mock")


@pytest.mark.parametrize("line, needle", [
    ('{"type": "action", "moves": ["STRAIGHT"], "turn": 1e300}', "not plausible"),
    ('{"type": "sign", "cues": [{"label": "Seminar Room 14", '
     '"directions": {"LEFT": 1e308, "left": 1e308}}]}', "too large"),
])
def test_absurd_events_name_file_and_line(tmp_path, line, needle, capsys):
    p = tmp_path / "e.jsonl"
    p.write_text(json.dumps(SIGN) + "\n" + line + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out)]) == 2
    _one_line_error(capsys, f"{p}:2", needle)
    assert not out.exists()


def test_huge_direction_weights_are_normalized(tmp_path, capsys):
    p = tmp_path / "e.jsonl"
    big = {"type": "sign", "cues": [{"label": "Seminar Room 14",
                                     "directions": {"LEFT": 1e308, "RIGHT": 1e308}}]}
    p.write_text(json.dumps(big) + "\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(p), "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    rec = json.loads(out.read_text())
    assert all(isinstance(rec[k], float) and rec[k] == rec[k] for k in ("x", "y", "heading"))


@pytest.mark.parametrize("table, line, needle", [
    ("filter", "converged_mass = 2", "filter.converged_mass"),
    ("filter", "likelihood_floor = 1.5", "filter.likelihood_floor"),
    ("filter", "match_threshold = 1.1", "filter.match_threshold"),
    ("filter", "particles = -5", "filter.particles"),
    ("filter", "top_k = 0", "filter.top_k"),
    ("filter", "resample_ess = inf", "filter.resample_ess"),
    ("filter", "particls = 100", "unknown key"),
    ("motion_model", 'plugin = "odometry"\ngraph_sigma = -1', "motion_model.graph_sigma"),
    ("motion_model", 'plugin = "odometry"\nmax_edges = 0', "motion_model.max_edges"),
])
def test_out_of_range_values_in_a_config_file_name_its_line(tmp_path, seq, table, line, needle, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"# my settings\n\n[{table}]\n{line}\n")
    bad_line = 4 + line.count("\n")
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(seq), "--out", str(out), "--config", str(cfg)]) == 2
    _one_line_error(capsys, f"{cfg}:{bad_line}:", needle)
    assert not out.exists()


def test_a_misspelt_table_lists_the_real_ones(tmp_path, seq, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("\n[filtre]\nparticles = 100\n")
    assert main(["localize", "--sequence", str(seq), "--out", str(tmp_path / "r.jsonl"),
                 "--config", str(cfg)]) == 2
    err = _one_line_error(capsys, f"{cfg}:2:", "[filtre]")
    assert "filter" in err.split("known:")[1]


def test_eval_signs_label_threshold_below_zero(tmp_path, capsys):
    assert main(["eval-signs", "--images", str(tmp_path), "--annotations", "x.jsonl",
                 "--label-threshold", "-1"]) == 2
    _one_line_error(capsys, "[0, 1]")


def test_parse_signs_into_an_unwritable_path_is_named_before_any_work(tmp_path, blocker, capsys):
    (tmp_path / "imgs").mkdir()
    (tmp_path / "imgs" / "a.png").write_bytes(b"")
    assert main(["parse-signs", str(tmp_path / "imgs"), "--out", f"{blocker}/x.jsonl"]) == 2
    _one_line_error(capsys, "a parent of it is a file")  # not "unreadable run record"


@pytest.mark.parametrize("opt", [["--out-sequence", "s.jsonl"], ["--out-bag", "b.mcap"],
                                 ["--odom-topic", "/odom"], ["--gt", "gt.jsonl"],
                                 ["--image-topic", "/cam"], ["--gt-topic", "/pose"],
                                 ["--rate", "5"]])
def test_bag_options_without_a_bag_are_refused(tmp_path, seq, opt, capsys):
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(seq), "--out", str(out), *opt]) == 2
    _one_line_error(capsys, opt[0], "--bag")
    assert not out.exists()


def test_a_hanging_vlm_costs_well_under_a_minute_by_default():
    """The hanging-server behaviour itself is tested with a short deadline in
    test_vlm_http; here: the default bounds every call (retries included) well under the
    5 × 60 s a frame once cost."""
    from signloc.vlm.settings import VlmSettings

    s = VlmSettings.parse({"base_url": "http://127.0.0.1:1/v1", "model": "m"})
    assert s.deadline is not None and s.deadline <= 30.0


def test_long_odometry_increments_keep_weights_finite():
    """Increments near the plausibility bound (999 m, 99 rad) walk particles far past dead
    ends: the weight factors must neither overflow nor turn into NaN (which the filter would
    silently replace by uniform weights)."""
    import warnings

    import numpy as np

    from signloc.graph.load import load_graph
    from signloc.localization import ParticleFilter
    from signloc.registry import get_registry

    g = load_graph("campus")
    pf = ParticleFilter(g, seed=0)
    pf.init_global()
    pf.add_motion(get_registry().create("motion_model", "odometry", {}, graph=g))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for delta in ([999.0, 0, 0, 99.0], [999.0, 0, 0, 0], [0.5, 0, 0, 0], [999.0, 3, 0, -99.0]):
            model = pf.motion["odometry"]
            q = model.move(pf.particles, {"type": "odometry", "delta": delta}, pf.rng)
            assert np.all(np.isfinite(q.weight)) and np.all(q.weight >= 0)
            pf.move({"type": "odometry", "delta": delta})


@pytest.mark.parametrize("rate", ["nan", "-1"])
def test_a_bag_rate_that_is_not_a_rate_is_refused(tmp_path, rate, capsys):
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--bag", str(tmp_path / "run.bag"), "--image-topic", "/cam",
                 "--out", str(out), "--rate", rate]) == 2
    _one_line_error(capsys, "--rate")
    assert not out.exists()


def test_an_output_that_is_an_input_is_refused_and_the_input_kept(tmp_path, seq, capsys):
    """`--out` naming the sequence replaced it by its results; a results folder that is the
    sequences folder took every sequence as done; `eval-signs --out ANN --restart` deleted
    the annotations."""
    import shutil

    folder = tmp_path / "seqs"
    folder.mkdir()
    shutil.copy(seq, folder / "a.jsonl")
    ann = tmp_path / "ann.jsonl"
    ann.write_text('{"image": "a.png", "cues": []}\n')
    keep = {p: p.read_bytes() for p in (seq, folder / "a.jsonl", ann)}
    (tmp_path / "imgs").mkdir()
    (tmp_path / "imgs" / "a.png").write_bytes(b"")
    cases = [
        (["localize", "--sequence", str(seq), "--out", str(tmp_path / "x" / ".." / seq.name)],
         "--sequence names the same path"),
        (["localize", "--sequence", str(seq), "--out", str(tmp_path / "r.jsonl"),
          "--particles-out", str(tmp_path / "r.jsonl")], "--out names the same path"),
        (["localize", "--sequences", str(folder), "--out", f"{folder}/"], "sequences folder"),
        (["eval", "--localize", "--sequences", str(folder), "--results", str(folder)],
         "sequences folder"),
        (["eval-signs", "--images", str(tmp_path / "imgs"), "--annotations", str(ann), "--out",
          str(ann), "--restart"], "--annotations names the same path"),
        (["eval-signs", "--images", str(tmp_path / "imgs"), "--annotations", str(ann), "--json",
          str(ann)], "--annotations names the same path"),
        (["build-map", str(ann), "--out", str(tmp_path / "g.json"), "--summary", str(ann)],
         "the venue file names the same path"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        _one_line_error(capsys, needle)
    assert {p: p.read_bytes() for p in keep} == keep
    assert sorted(p.name for p in folder.iterdir()) == ["a.jsonl"]


def test_a_state_folder_that_is_a_file_is_named_so(blocker, capsys):
    assert main(["serve", "--state-dir", str(blocker)]) == 2
    _one_line_error(capsys, "a file exists where a folder is needed")
    assert blocker.read_text() == "not a folder"


def test_outputs_to_a_device_or_through_a_link_keep_the_node(tmp_path, seq, capsys):
    """Run as root, `--out /dev/full` renamed a plain file over the device."""
    import os
    import stat

    if os.path.exists("/dev/full"):
        assert main(["localize", "--sequence", str(seq), "--out", "/dev/full"]) == 2
        _one_line_error(capsys, "No space left on device")
        assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    fifo = tmp_path / "pipe.jsonl"
    os.mkfifo(fifo)
    (tmp_path / "imgs").mkdir()
    (tmp_path / "imgs" / "a.png").write_bytes(b"")
    assert main(["parse-signs", str(tmp_path / "imgs"), "--out", str(fifo)]) == 2  # not read
    _one_line_error(capsys, "must be a plain file")
    assert not (tmp_path / "pipe.jsonl.run.json").exists()
    real = tmp_path / "real.jsonl"
    real.write_text("old\n")
    link = tmp_path / "link.jsonl"
    link.symlink_to(real)
    assert main(["localize", "--sequence", str(seq), "--out", str(link)]) == 0
    assert link.is_symlink() and json.loads(real.read_text().splitlines()[0])["event"] == 0


def test_a_sequence_file_given_as_a_folder_says_so(seq, tmp_path, capsys):
    assert main(["localize", "--sequences", str(seq), "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "is a file", "--sequence")  # was "sequences folder not found"
    assert main(["eval", "--sequences", str(seq), "--results", str(tmp_path)]) == 2
    _one_line_error(capsys, "is a file")


def test_a_folder_that_is_no_ros2_bag_says_what_bag_takes(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    assert main(["localize", "--bag", str(tmp_path / "run"), "--odom-topic", "/odom",
                 "--out", str(tmp_path / "r.jsonl")]) == 2
    _one_line_error(capsys, "no metadata.yaml", "--bag takes")  # was rosbags' "metadata file"


def test_an_unwritable_out_sequence_is_found_before_the_bag_is_read(tmp_path, blocker, capsys):
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--bag", str(tmp_path / "run.bag"), "--odom-topic", "/odom",
                 "--out", str(out), "--out-sequence", f"{blocker}/s.jsonl"]) == 2
    _one_line_error(capsys, "cannot write sequence")  # it was found after the whole replay
    assert not out.exists()


def test_worker_counts_are_capped_before_anything_starts(tmp_path, seq, capsys):
    """`--workers 100000` started that many Dask worker processes; `serve --workers 1e8`
    ended in "can't start new thread" and a service that did not exit."""
    from signloc.batch.runner import OVERSUBSCRIBE, default_workers

    folder = tmp_path / "seqs"
    folder.mkdir()
    (folder / "a.jsonl").write_bytes(seq.read_bytes())
    too_many = str(OVERSUBSCRIBE * default_workers() + 1)
    assert main(["localize", "--sequences", str(folder), "--out", str(tmp_path / "r"),
                 "--workers", too_many]) == 2
    _one_line_error(capsys, "--workers must be at most", "per core")
    assert main(["serve", "--workers", "100000000"]) == 2
    _one_line_error(capsys, "--workers must be at most 64")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[service]\nworkers = 100000\n")
    assert main(["serve", "--config", str(cfg)]) == 2
    _one_line_error(capsys, "service.workers: must be at most 64")


def test_map_source_parameters_for_the_bundled_graph_are_refused(tmp_path, capsys):
    out = tmp_path / "g.json"
    assert main(["graph", "convert", "campus", str(out), "--px-per-m", "20"]) == 2
    _one_line_error(capsys, "campus", "no map-source parameters", "px_per_m")  # was ignored
    assert not out.exists()


def test_a_byte_order_mark_is_read_as_no_content(tmp_path, seq, capsys):
    """Files saved by Windows editors start with a BOM: it was 'Invalid statement' at 1:1
    in a config and 'Unexpected UTF-8 BOM' in a sequence (annotation files took it)."""
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b"\xef\xbb\xbf[filter]\nparticles = 500\n")
    bom = tmp_path / "bom.jsonl"
    bom.write_bytes(b"\xef\xbb\xbf" + seq.read_bytes())
    out = tmp_path / "r.jsonl"
    assert main(["localize", "--sequence", str(bom), "--out", str(out), "--config", str(cfg)]) == 0
    assert len(out.read_text().splitlines()) == 2
    assert "wrote 2 estimates" in capsys.readouterr().err  # status: stderr, not the output
    cfg.write_bytes(b"\xef\xbb\xbf[filter]\nparticles = -5\n")
    assert main(["localize", "--sequence", str(bom), "--out", str(out), "--config", str(cfg)]) == 2
    _one_line_error(capsys, "c.toml:2", "filter.particles")


def test_simulate_into_a_folder_with_older_sequences_says_so(tmp_path, capsys):
    out = tmp_path / "seqs"
    assert main(["simulate", "--out", str(out), "--n", "3", "--signs", "2"]) == 0
    assert "note:" not in capsys.readouterr().out
    assert main(["simulate", "--out", str(out), "--n", "1", "--signs", "2", "--seed", "4"]) == 0
    said = capsys.readouterr().out
    assert "also holds 2 other .jsonl file(s)" in said and "seq_001.jsonl" in said, said


def test_particles_arg_without_a_bound_in_the_model(monkeypatch):
    # the cap comes from FilterParams; should it disappear, --particles still parses
    # (no StopIteration traceback)
    from signloc.cli.common import particles_arg
    from signloc.localization.config import FilterParams

    assert particles_arg("100") == 100
    monkeypatch.setattr(FilterParams.model_fields["particles"], "metadata", [])
    assert particles_arg("10000000") == 10000000
