"""Batch on Dask benchmark (issue 14): `eval-signs` on rendered frames with 1 worker (in this
process, as the serial command) and with a local cluster of 2 worker processes (target:
≥ 1.8× faster on a 2-core machine), and the overhead per task of the runner on that
cluster, from no-op units (target ≤ 20 ms).

Both the whole command (cluster start included) and the units alone (cluster already up,
workers warm) are timed; the speed-up target is about the units. The CPU seconds of the
thread that ran each frame are reported too: on a machine shared with other work (Linux
autogroup gives each session one share, however many processes it runs) wall times say
little, while equal task CPU on the workers and in-process shows the work is not slower there.

Run: ``python -m benchmarks.bench_batch OUT_DIR [--frames N] [--noop N] [--commands]``.

The machine's ceiling is measured beside it: the same frames in 1 vs 2 plain processes (no
Dask, one thread each) and two one-thread kernels (600×600 float32 matmul; an interpreter
loop) in 1 vs 2 processes; ``dask_efficiency_vs_plain`` = Dask's speed-up / the plain one.

Measured 2026-12-15 on the quiet 2-vCPU KVM development machine (load 0.5-1.9), 200 frames,
units alone: 1 worker 119.1 s, 2 workers 60.6 s: 1.96x (cluster start included 1.84x), task
thread CPU 0.575 / 0.580 s. 120 frames, units alone: 1 worker 0.529 s/frame, 2 workers 0.284 s/frame: 1.86x (cluster start included
1.73x); task thread CPU 0.520 s in-process, 0.535 s on the workers. Before the workers went
without Dask's MALLOC_TRIM_THRESHOLD_ (runner.QUIET_WORKERS) their task CPU was 0.655 s
(1.56x); plain processes (no Dask) gave 1.95x, the matmul kernel 1.96x. No-op tasks 3.9 ms
each on the 2-worker cluster (target <= 20 ms), 0.001 ms in-process. On a shared machine
(load 7-11, Linux autogroup: one session gets one share) the same run showed 0.84x: wall
times there measure the share, not the runner.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def _noop(arg: Any, shared: Any) -> Any:
    return arg


def _timed_read(arg: Any, shared: Any) -> tuple[float, float]:
    """`read_cues` of one frame; returns the CPU seconds of the thread that ran it and of the
    process's other threads meanwhile (a Dask worker's event loop: heartbeats, monitors)."""
    from signloc.batch.tasks import read_cues

    t, p = time.thread_time(), time.process_time()
    read_cues(arg, shared)
    task = time.thread_time() - t
    return task, time.process_time() - p - task


def _worker_state(dask_worker: Any) -> dict[str, int]:
    """On a worker (`Client.run`): sign pipelines built, tasks' inputs fetched from other
    workers."""
    from signloc.batch.cache import BUILT

    return {"pipelines_built": BUILT["sign-pipeline"],
            "inputs_fetched": dask_worker.state.transfer_incoming_count_total}


def _units_s(batch: Any, units: list, fn: Any, shared: Any) -> tuple[float, list[Any]]:
    """Wall seconds of running `units` and their values."""
    from signloc.batch.runner import run_units

    t0 = time.perf_counter()
    outs = list(run_units(units, fn, batch=batch, shared=shared))
    dt = time.perf_counter() - t0
    bad = [o for o in outs if not o.ok]
    if bad:
        raise RuntimeError(f"{len(bad)} units failed, e.g. {bad[0].key}: {bad[0].error}")
    return dt, [o.value for o in outs]


def _sign_config() -> Any:
    from signloc.config import load_config

    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    return cfg


def _frames_s(folder: Path, workers: int, quiet_workers: bool = True) -> dict[str, float]:
    """Whole-run s, units-only s, median task CPU s and median other-thread CPU s per task
    of reading every frame with `workers` workers."""
    from signloc.batch.runner import Batch, Unit
    from signloc.batch.tasks import read_cues, share_signs
    from signloc.signs.pipeline import SignPipeline

    units = [Unit(p.name, str(p)) for p in sorted(folder.glob("*.jpg"))]
    t0 = time.perf_counter()
    with Batch(workers, quiet=True, quiet_workers=quiet_workers) as b:
        shared = share_signs(b, SignPipeline(_sign_config(), None).prepare())
        # warm every worker (its OCR engine), then time the units alone
        _units_s(b, units[: 2 * workers], read_cues, shared)
        units_s, cpu = _units_s(b, units, _timed_read, shared)
        # per worker: one pipeline (OCR engine) built, no input fetched (the frames are read
        # by the worker from their paths; the config is there from the broadcast)
        state = list(b.client.run(_worker_state).values()) if b.client is not None else []
    return {"workers": state,"units_s": round(units_s, 2), "with_start_s": round(time.perf_counter() - t0, 2),
            "s_per_frame": round(units_s / len(units), 3),
            "task_cpu_s_median": round(statistics.median(c for c, _ in cpu), 3),
            "other_threads_cpu_s_median": round(statistics.median(o for _, o in cpu), 3)}


# ----- the machine's ceiling: the same work in plain processes, and a compute kernel -------
def _plain_proc(files: list[str], start: Any, out: Any) -> None:
    """A plain process (no Dask) reading `files` as a worker does: one thread, its own
    pipeline built and warmed first; reports (start, end, thread CPU) of the timed part."""
    import cv2

    from signloc.signs.pipeline import SignPipeline

    cv2.setNumThreads(1)
    pipe = SignPipeline(_sign_config(), None).prepare()
    pipe.process(files[0])
    start.wait()
    t0, c0 = time.monotonic(), time.thread_time()
    for f in files:
        pipe.process(f)
    out.put((t0, time.monotonic(), time.thread_time() - c0))


def _kernel_proc(kind: str, reps: int, start: Any, out: Any) -> None:
    """A plain process running a compute kernel on one thread: "matmul" (600×600 float32
    matrices, SIMD-bound) or "python" (an interpreter loop, scalar integer work)."""
    import numpy as np

    a = np.random.default_rng(0).random((600, 600), dtype=np.float32)

    def step() -> None:
        if kind == "matmul":
            a @ a
        else:
            sum(i * i for i in range(20_000))

    step()
    start.wait()
    t0, c0 = time.monotonic(), time.thread_time()
    for _ in range(reps):
        step()
    out.put((t0, time.monotonic(), time.thread_time() - c0))


def _in_procs(target: Any, args: list[tuple], cpu_per: int = 1) -> tuple[float, float]:
    """Run one spawned process per `args` at once (released together once all are ready);
    (wall s from the release to the last end, median thread CPU s per process / `cpu_per`)."""
    import multiprocessing as mp
    import os

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # as the Dask nanny sets for its workers
    os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)  # an earlier nanny's; workers go without it
    ctx = mp.get_context("spawn")
    start, out = ctx.Barrier(len(args) + 1), ctx.Queue()
    procs = [ctx.Process(target=target, args=(*a, start, out)) for a in args]
    for p in procs:
        p.start()
    start.wait(timeout=600)
    res = [out.get(timeout=1800) for _ in procs]
    for p in procs:
        p.join()
    return (max(e for _, e, _ in res) - min(s for s, _, _ in res),
            statistics.median(c / cpu_per for _, _, c in res))


KERNEL_REPS = {"matmul": 300, "python": 1500}


def ceiling(files: list[str]) -> dict[str, Any]:
    """What this machine allows two processes: the frames read in 1 vs 2 plain processes
    (no Dask), and compute kernels in 1 vs 2 processes (each doing the same work)."""
    out: dict[str, Any] = {}
    for kind, reps in KERNEL_REPS.items():
        k1, c1 = _in_procs(_kernel_proc, [(kind, reps)])
        k2, c2 = _in_procs(_kernel_proc, [(kind, reps)] * 2)
        out[f"kernel_{kind}"] = {"one_s": round(k1, 2), "two_s": round(k2, 2),
                                 "cpu_s_one": round(c1, 2), "cpu_s_two": round(c2, 2),
                                 "speedup": round(2 * k1 / k2, 2)}
    p1, c1 = _in_procs(_plain_proc, [(files,)], cpu_per=len(files))
    p2, c2 = _in_procs(_plain_proc, [(files[0::2],), (files[1::2],)], cpu_per=len(files) // 2)
    out["plain_processes"] = {"one_s": round(p1, 2), "two_s": round(p2, 2),
                              "frame_cpu_s_one": round(c1, 3), "frame_cpu_s_two": round(c2, 3),
                              "speedup": round(p1 / p2, 2)}
    return out


def _command_s(folder: Path, workers: int) -> float:
    cmd = [sys.executable, "-m", "signloc", "eval-signs", "--images", str(folder), "--annotations",
           str(folder / "annotations.jsonl"), "--no-graph", "--no-progress", "--workers", str(workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def _overhead_ms(n: int, repeat: int = 3) -> dict[str, float]:
    """Per-task cost of no-op units: in this process and on a 2-worker local cluster."""
    from signloc.batch.runner import Batch, Unit

    units = [Unit(f"u{i}", i) for i in range(n)]
    out: dict[str, float] = {}
    for name, workers in (("in_process", 1), ("cluster_2", 2)):
        with Batch(workers, quiet=True) as b:
            shared = b.share(b"x" * 1000)
            _units_s(b, units[:50], _noop, shared)
            times = [_units_s(b, units, _noop, shared)[0] / n * 1e3 for _ in range(repeat)]
        out[f"{name}_ms_per_task_median"] = round(statistics.median(times), 3)
    return out


def main(out_dir: Path, frames: int = 200, noop: int = 1000, commands: bool = False,
         machine_ceiling: bool = True, dask_defaults: bool = False) -> dict[str, Any]:
    import cloudpickle

    from signloc.sim.render_signs import render_dataset

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import benchmarks

    folder = Path(out_dir) / "batch_frames"
    if not (folder / "annotations.jsonl").exists() or len(list(folder.glob("*.jpg"))) != frames:
        render_dataset(folder, frames, seed=14)
    import os

    res: dict[str, Any] = {"frames": frames, "load_avg_start": os.getloadavg()[0]}
    runs = [("workers_1", 1, True), ("workers_2", 2, True)]
    if dask_defaults:  # the same cluster with Dask's own worker settings (before issue 14's tuning)
        runs.append(("workers_2_dask_defaults", 2, False))
    for name, w, quiet in runs:
        res[name] = _frames_s(folder, w, quiet)
        print(f"{name}: {res[name]}", flush=True)
    res["speedup_units"] = round(res["workers_1"]["units_s"] / res["workers_2"]["units_s"], 2)
    if dask_defaults:
        res["speedup_units_dask_defaults"] = round(
            res["workers_1"]["units_s"] / res["workers_2_dask_defaults"]["units_s"], 2)
    if machine_ceiling:
        res["ceiling"] = ceiling([str(p) for p in sorted(folder.glob("*.jpg"))])
        print(f"ceiling: {res['ceiling']}", flush=True)
        plain = res["ceiling"]["plain_processes"]["speedup"]
        res["dask_efficiency_vs_plain"] = round(res["speedup_units"] / plain, 2)
    res["load_avg_end"] = os.getloadavg()[0]
    if commands:  # the whole `signloc eval-signs` process too (doubles the bench's time)
        res["command_s"] = {f"workers_{w}": round(_command_s(folder, w), 2) for w in (1, 2)}
        res["speedup_command"] = round(res["command_s"]["workers_1"] / res["command_s"]["workers_2"], 2)
    res["overhead"] = _overhead_ms(noop)
    res["targets"] = {"speedup_units >= 1.8": res["speedup_units"] >= 1.8,
                      "cluster overhead <= 20 ms": res["overhead"]["cluster_2_ms_per_task_median"] <= 20}
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--noop", type=int, default=1000)
    ap.add_argument("--commands", action="store_true", help="also time the eval-signs command")
    ap.add_argument("--no-ceiling", action="store_true",
                    help="skip the machine ceiling (the frames in plain processes, a kernel)")
    ap.add_argument("--dask-defaults", action="store_true",
                    help="also run 2 workers with Dask's own worker settings (before/after)")
    a = ap.parse_args()
    main(a.out, a.frames, a.noop, a.commands, not a.no_ceiling, a.dask_defaults)
