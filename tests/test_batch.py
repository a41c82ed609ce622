"""Batch commands, serial and on a real Dask cluster (docs/batch.md): parse-signs, eval-signs,
localize --sequences, eval --localize and build-map give the serial run's output on a
LocalCluster of 2 worker processes; failed units are named and counted (exit 2); a
worker dying mid-task does not lose its unit; an interrupted run resumes to the same file."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from signloc.batch.output import JsonlOutput
from signloc.batch.runner import Batch, Unit, run_units
from signloc.cli import main

SIGNS = Path(__file__).resolve().parent / "data" / "signs"
N_IMAGES = 4


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> Path:
    """4 rendered sign photos, one file that is not an image, and their annotations."""
    d = tmp_path_factory.mktemp("batch_images")
    lines = (SIGNS / "annotations.jsonl").read_text().splitlines()[:N_IMAGES]
    for rec in map(json.loads, lines):
        shutil.copy(SIGNS / rec["image"], d / rec["image"])
    (d / "broken.jpg").write_text("no image here")
    lines.append(json.dumps({"image": "broken.jpg", "cues": [{"label": "COM 3", "direction": "LEFT"}]}))
    (d / "notes.txt").write_text("not listed: not an image suffix")
    (tmp_path_factory.getbasetemp() / "batch_annotations.jsonl").write_text("\n".join(lines) + "\n")
    return d


@pytest.fixture(scope="module")
def serial_parse(images, tmp_path_factory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("serial") / "parsed.jsonl"
    return out, main(["parse-signs", str(images), "--out", str(out), "--graph", "campus"])


@pytest.fixture(scope="module")
def sequences(tmp_path_factory, campus) -> Path:
    """3 simulated campus sequences with ground truth and one malformed sequence."""
    from signloc.sim.simulate import simulate_to_dir

    d = tmp_path_factory.mktemp("batch_seqs")
    simulate_to_dir(campus, d, n=3, signs=4, seed=11)
    first = (d / "seq_000.jsonl").read_text().splitlines()[0]
    (d / "seq_bad.jsonl").write_text(first + "\n{oops\n")  # line 2 is not JSON
    return d


@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster of 2 single-threaded worker processes."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as c:
        yield c.scheduler_address


def _lines(p: Path) -> list[dict]:
    return [json.loads(x) for x in p.read_text().splitlines()]


# ----- in-process (serial) --------------------------------------------------------------------
def test_parse_signs_names_and_counts_a_bad_image(serial_parse, capsys):
    out, rc = serial_parse
    recs = _lines(out)
    assert rc == 2
    assert [r["image"] for r in recs] == ["broken.jpg"] + [f"sign_000{i}.jpg" for i in range(N_IMAGES)]
    assert "not an image" in recs[0]["error"] and not any(r.get("error") for r in recs[1:])
    assert all(r["signs"] for r in recs[1:])  # the others were read


def test_parse_signs_lines_are_parse_sign_objects(serial_parse, images, capsys):
    out, _ = serial_parse
    assert main(["parse-sign", str(images / "sign_0001.jpg"), "--graph", "campus"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert _lines(out)[2] == single


def test_output_drops_a_torn_line_and_redoes_failures(tmp_path):
    p = tmp_path / "o.jsonl"
    p.write_text('{"k": "b", "v": 2}\n{"k": "a", "error": "boom"}\n{"k": "c", "v"')
    out = JsonlOutput(p, key_field="k")
    assert out.done() == {"b"}
    out.append({"k": "a", "v": 1})
    out.append({"k": "c", "v": 3})
    out.finish(["a", "b", "c"])
    assert _lines(p) == [{"k": "a", "v": 1}, {"k": "b", "v": 2}, {"k": "c", "v": 3}]
    p.write_text("not json\n")
    with pytest.raises(Exception, match="o.jsonl:1"):
        JsonlOutput(p, key_field="k")


def test_localize_sequences_serial_matches_single_runs_and_counts_the_bad_one(sequences, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["localize", "--sequences", str(sequences), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "1 of 4 sequences failed" in err and "seq_bad.jsonl" in err and "seq_bad.jsonl:2" in err
    assert sorted(p.name for p in out.glob("*.jsonl")) == ["seq_000.jsonl", "seq_001.jsonl", "seq_002.jsonl"]
    single = tmp_path / "one.jsonl"
    assert main(["localize", "--sequence", str(sequences / "seq_001.jsonl"), "--out", str(single)]) == 0
    assert single.read_text() == (out / "seq_001.jsonl").read_text()
    # rerun with the same --out: the done ones are skipped, the bad one is tried again
    assert main(["localize", "--sequences", str(sequences), "--out", str(out)]) == 2
    assert "3 sequences already had one" in capsys.readouterr().out


def test_run_units_in_process_reports_failures_in_order():
    def fn(x):
        if x == 2:
            raise ValueError("two is bad")
        return x * 10

    with Batch(1) as b:
        outs = list(run_units([Unit(f"u{i}", i) for i in range(4)], fn, batch=b))
    assert [o.key for o in outs] == ["u0", "u1", "u2", "u3"]
    assert [o.value for o in outs if o.ok] == [0, 10, 30]
    assert outs[2].error == "ValueError: two is bad"


# ----- on a real cluster ----------------------------------------------------------------------
@pytest.mark.slow
def test_parse_signs_on_cluster_same_as_serial(serial_parse, images, cluster, tmp_path, monkeypatch, capsys):
    out = tmp_path / "p.jsonl"
    monkeypatch.setenv("SIGNLOC_SCHEDULER", cluster)  # the environment variable names the cluster
    assert main(["parse-signs", str(images), "--out", str(out), "--graph", "campus"]) == 2
    err = capsys.readouterr().err
    assert f"connected to {cluster}" in err and "1 of 5 images failed" in err and "broken.jpg" in err
    assert out.read_text() == serial_parse[0].read_text()


@pytest.mark.slow
def test_eval_signs_on_cluster_same_as_serial(images, cluster, tmp_path, capsys):
    ann = images.parent / "batch_annotations.jsonl"
    runs = {}
    for mode, extra in (("serial", []), ("cluster", ["--scheduler", cluster])):
        js = tmp_path / f"{mode}.json"
        rc = main(["eval-signs", "--images", str(images), "--annotations", str(ann), "--graph",
                   "campus", "--json", str(js), "--details", *extra])
        cap = capsys.readouterr()
        runs[mode] = (rc, cap.out.replace(str(js), "J"), js.read_text())
        assert "broken.jpg" in cap.err
    assert runs["serial"] == runs["cluster"]
    assert runs["serial"][0] == 2 and "failed frames: 1" in runs["serial"][1]


@pytest.mark.slow
def test_localize_and_eval_on_cluster_same_as_serial(sequences, cluster, tmp_path, capsys):
    ser, par = tmp_path / "ser", tmp_path / "par"
    assert main(["localize", "--sequences", str(sequences), "--out", str(ser)]) == 2
    assert main(["localize", "--sequences", str(sequences), "--out", str(par),
                 "--scheduler", cluster]) == 2
    names = sorted(p.name for p in ser.glob("*.jsonl"))
    assert names == sorted(p.name for p in par.glob("*.jsonl")) and len(names) == 3
    assert all((ser / n).read_text() == (par / n).read_text() for n in names)
    capsys.readouterr()
    # eval --localize: localizes what has no result yet (nothing here), scores the rest
    tables = []
    for d, extra in ((ser, []), (tmp_path / "fresh", ["--scheduler", cluster])):
        assert main(["eval", "--sequences", str(sequences), "--results", str(d), "--localize",
                     *extra]) == 2
        cap = capsys.readouterr()
        assert "seq_bad.jsonl" in cap.err
        tables.append(cap.out)
    assert tables[0] == tables[1] and "seq_000" in tables[0]


@pytest.mark.slow
def test_build_map_on_cluster_same_as_serial(cluster, tmp_path, capsys):
    from test_venue import GOOD, NU_OSM  # the manifest of the venue tests

    if not NU_OSM.exists():
        pytest.skip("shared OSM data not present")
    from mapping_helpers import make_floor, nu_graph
    from shapely import wkt

    from signloc.graph.load import save_graph

    g = nu_graph()
    fisk = next(n for n in g.nodes("building") if g.node(n).get("label") == "Fisk Hall")
    poly = wkt.loads(g.node(fisk)["polygon"])
    save_graph(make_floor(poly, name="L0"), tmp_path / "fisk_l0.json")
    save_graph(make_floor(poly, entrance=False, name="L1"), tmp_path / "fisk_l1.json")
    save_graph(make_floor(poly, name="G"), tmp_path / "norris_g.json")
    (tmp_path / "norris_g.json").write_text("{broken")  # one floor fails, the rest is built
    venue = tmp_path / "venue.toml"
    venue.write_text(GOOD.replace("@OSM@", str(NU_OSM)))
    outs = []
    for name, extra in (("s", []), ("c", ["--scheduler", cluster])):
        out = tmp_path / f"{name}.json"
        assert main(["build-map", str(venue), "--out", str(out), "--summary", str(tmp_path / f"{name}.sum"),
                     "--no-progress", *extra]) == 0
        summary = json.loads((tmp_path / f"{name}.sum").read_text())
        summary.pop("timings_s")
        outs.append((out.read_text(), summary))
    assert outs[0] == outs[1]
    assert [f["ok"] for f in outs[0][1]["floors"]] == [True, True, False]


def _die_once(arg, shared):
    """A unit that kills its worker process the first time it runs (a marker file)."""
    marker, i = arg
    if i == 3 and not Path(marker).exists():
        Path(marker).write_text("died")
        os._exit(1)
    time.sleep(0.05)
    return i * i + len(shared.value)


@pytest.mark.slow
def test_worker_killed_mid_task_is_retried_elsewhere(cluster, tmp_path, monkeypatch):
    import cloudpickle

    import signloc.batch.runner as runner

    monkeypatch.setattr(runner, "WINDOW_MIN", 3)  # 3 tasks in flight: the window slides
    monkeypatch.setattr(runner, "WINDOW_PER_THREAD", 1)
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    marker = tmp_path / "marker"
    units = [Unit(f"u{i}", (str(marker), i)) for i in range(8)]
    with Batch(scheduler=cluster, quiet=True) as b:
        outs = list(run_units(units, _die_once, batch=b, shared=b.share("abc")))
    assert marker.exists()  # a worker did die
    assert [o.error for o in outs] == [None] * 8
    assert [o.value for o in outs] == [i * i + 3 for i in range(8)]


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_same_file(serial_parse, images, tmp_path):
    out = tmp_path / "r.jsonl"
    cmd = [sys.executable, "-m", "signloc", "parse-signs", str(images), "--out", str(out),
           "--graph", "campus"]
    # a SIGINT ignored by the test process would be inherited (Python then installs no
    # KeyboardInterrupt handler): the child gets the default, whatever ran before
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and out.read_text().count("\n") >= 2:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.05)
    proc.wait(60)
    assert proc.returncode == 130, proc.stderr.read()
    kept = out.read_text().count("\n")
    assert 2 <= kept < N_IMAGES + 1
    r = subprocess.run(cmd + ["--workers", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "dashboard http://127.0.0.1:" in r.stderr  # --workers starts a local cluster
    assert "already there" in r.stdout
    assert out.read_text() == serial_parse[0].read_text()


# ----- resume: eval-signs --out, and what made the output ----------------------------------
def _eval_signs(images, out, *extra):
    ann = images.parent / "batch_annotations.jsonl"
    return main(["eval-signs", "--images", str(images), "--annotations", str(ann), "--graph",
                 "campus", "--out", str(out), "--no-progress", *extra])


@pytest.fixture(scope="module")
def serial_eval(images, tmp_path_factory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("serial_eval") / "cues.jsonl"
    return out, _eval_signs(images, out)


def _table(text: str) -> str:
    return "\n".join(x for x in text.splitlines() if not x.startswith("wrote "))


@pytest.mark.slow
def test_eval_signs_out_resumes_on_cluster_to_the_same_file_and_table(serial_eval, images, cluster,
                                                                     tmp_path, capsys):
    ref, rc = serial_eval
    assert rc == 2  # broken.jpg
    capsys.readouterr()
    assert _eval_signs(images, tmp_path / "again.jsonl") == 2
    table = _table(capsys.readouterr().out)
    lines = ref.read_text().splitlines(keepends=True)
    assert len(lines) == N_IMAGES + 1 and "error" in json.loads(lines[-1])  # annotation order
    # a run stopped after two images and in the middle of the third line
    out = tmp_path / "cues.jsonl"
    out.write_text("".join(lines[:2]) + lines[2][:25])
    shutil.copy(ref.with_name(ref.name + ".run.json"), out.with_name(out.name + ".run.json"))
    assert _eval_signs(images, out, "--scheduler", cluster) == 2
    cap = capsys.readouterr()
    assert f"wrote {out}: {N_IMAGES + 1} images (3 read now, 2 already there)" in cap.out
    assert _table(cap.out) == table and "broken.jpg" in cap.err
    assert out.read_text() == ref.read_text()


@pytest.mark.slow
def test_resume_refuses_an_output_of_another_setup_and_redoes_changed_images(serial_eval, images,
                                                                            tmp_path, capsys):
    ref, _ = serial_eval
    out = tmp_path / "cues.jsonl"
    shutil.copy(ref, out)
    shutil.copy(ref.with_name(ref.name + ".run.json"), out.with_name(out.name + ".run.json"))
    before = out.read_text()
    capsys.readouterr()
    assert _eval_signs(images, out, "--parser", "mock") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different config and parser" in err[0] and "--restart" in err[0]
    assert out.read_text() == before  # untouched
    main_ann = images.parent / "batch_annotations.jsonl"
    assert main(["parse-signs", str(images), "--out", str(out), "--graph", "campus"]) == 2
    assert "different command" in capsys.readouterr().err  # eval-signs' file is not parse-signs'
    no_record = tmp_path / "old.jsonl"
    shutil.copy(ref, no_record)
    assert _eval_signs(images, no_record) == 2
    assert "has no record of what produced it" in capsys.readouterr().err
    # an image rewritten since is read again (as is the failed one, always)
    img = images / "sign_0001.jpg"
    st = img.stat()
    os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    try:
        assert _eval_signs(images, out) == 2
        assert "(2 read now, 3 already there)" in capsys.readouterr().out
        assert out.read_text() == before
    finally:
        os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns))
    # --restart starts over with the other parser
    assert _eval_signs(images, out, "--parser", "mock", "--restart") == 2
    assert "(5 read now, 0 already there)" in capsys.readouterr().out
    assert out.read_text() != before and main_ann.exists()


@pytest.mark.slow
def test_build_map_floors_leave_their_extraction_on_the_worker(cluster, tmp_path):
    """A floor built on a worker comes back as its graph and summary: the map source object
    holding the plan's extraction (masks, polygons) is not sent to the client."""
    pytest.importorskip("signloc_plugins.maps.floorplan")
    from signloc.batch.tasks import floor_map
    from signloc.mapping.venue import build_venue, load_venue
    from signloc.sim.render_plan import write_plan

    plan = write_plan(tmp_path, 3, "lines")
    venue = tmp_path / "venue.toml"
    venue.write_text(f'[venue]\nname = "plan"\n[[building]]\nname = "B"\n[[building.floor]]\n'
                     f'name = "F0"\nimage = "{plan["image"]}"\nregister = false\n'
                     'origin = [0.0, 0.0]\nscale = 20.0\n[building.floor.params]\nocr = false\n')
    with Batch(scheduler=cluster, quiet=True) as b:
        whole = build_venue(load_venue(venue), map_fn=b.map)
        lean = build_venue(load_venue(venue), map_fn=floor_map(b))
    assert whole.floors[0].ok and whole.floors[0].source_obj is not None  # what map_fn=b.map ships
    fr = lean.floors[0]
    assert fr.ok and fr.source_obj is None and fr.graph is not None
    assert fr.nodes == whole.floors[0].nodes
    assert lean.graph.counts() == whole.graph.counts()


def test_localize_sequences_refuses_a_folder_of_another_setup(sequences, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "1"]) == 2
    kept = (out / "seq_000.jsonl").read_text()
    capsys.readouterr()
    assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different seed" in err[0] and str(out) in err[0]
    assert (out / "seq_000.jsonl").read_text() == kept
    # a sequence file rewritten since its result: localized again, the others skipped
    seq = sequences / "seq_000.jsonl"
    st = seq.stat()
    os.utime(seq, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    try:
        assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "1"]) == 2
        assert "2 sequences already had one" in capsys.readouterr().out
    finally:
        os.utime(seq, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert (out / "seq_000.jsonl").read_text() == kept


def test_localize_sequences_restart_starts_over_with_the_new_setup(sequences, tmp_path, capsys):
    out, fresh = tmp_path / "res", tmp_path / "fresh"
    assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "1"]) == 2
    (out / "notes.txt").write_text("mine")
    seed1 = {p.name: p.read_text() for p in out.glob("*.jsonl")}
    assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "2"]) == 2
    assert "rerun with --restart" in capsys.readouterr().err
    assert main(["localize", "--sequences", str(sequences), "--out", str(out), "--seed", "2",
                 "--restart"]) == 2  # the malformed sequence still counts
    assert main(["localize", "--sequences", str(sequences), "--out", str(fresh), "--seed", "2"]) == 2
    names = sorted(p.name for p in fresh.glob("*.jsonl"))
    assert names and names == sorted(p.name for p in out.glob("*.jsonl"))
    assert all((out / n).read_text() == (fresh / n).read_text() for n in names)
    assert any(seed1[n] != (fresh / n).read_text() for n in names)  # the seed does matter
    assert (out / "notes.txt").read_text() == "mine"  # only the sequences' results go
    capsys.readouterr()
    assert main(["localize", "--sequence", str(sequences / names[0]), "--out",
                 str(tmp_path / "one.jsonl"), "--restart"]) == 2
    assert "--restart is for --sequences" in capsys.readouterr().err
    assert main(["eval", "--sequences", str(sequences), "--results", str(out), "--restart"]) == 2
    assert "--restart is for --localize" in capsys.readouterr().err


@pytest.mark.slow
def test_local_cluster_workers_run_one_thread_and_poll_less(cluster):
    import dask

    def state():
        import cv2

        return (cv2.getNumThreads(), dask.config.get("distributed.worker.profile.enabled"),
                dask.config.get("distributed.admin.tick.interval"), os.environ["OMP_NUM_THREADS"],
                os.environ.get("MALLOC_TRIM_THRESHOLD_"))

    # the `cluster` fixture's nannies (Dask's defaults) left MALLOC_TRIM_THRESHOLD_ in this
    # process's environment: the local cluster's workers must not inherit it
    assert os.environ.get("MALLOC_TRIM_THRESHOLD_") == "65536"
    with dask.config.set({"distributed.admin.tick.interval": "50ms"}):  # the user's own setting
        with Batch(2, quiet=True) as b:
            mine = set(b.client.run(state).values())
    assert mine == {(1, False, "50ms", "1", None)}
    with Batch(scheduler=cluster, quiet=True) as b:  # a running cluster gets the one-thread plugin
        assert {v[0] for v in b.client.run(state).values()} == {1}


def test_workers_zero_is_refused_and_bare_workers_is_one_per_core():
    import argparse

    from signloc.batch.options import add_batch_options, batch_from_args
    from signloc.batch.runner import default_workers
    from signloc.errors import SignlocError

    p = argparse.ArgumentParser()
    add_batch_options(p)
    with pytest.raises(SignlocError, match="at least 1"):
        batch_from_args(p.parse_args(["--workers", "0"]))
    assert batch_from_args(p.parse_args(["--workers"])).workers == default_workers()
    assert batch_from_args(p.parse_args(["--workers", "2"])).workers == 2
    assert batch_from_args(p.parse_args([])).workers == 1
