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

Measured 2026-12-15 on the 2-vCPU KVM development machine shared with other sessions
(load 4-10), 20 frames: 1 worker 2.81 s/frame, 2 workers 2.05 s/frame (1.37x; target 1.8x
not met there); the CPU seconds of one frame's thread rose from 0.74 to 1.05 s when two
workers ran at once, so the two vCPUs do not give two cores' worth of work there. No-op
tasks: 8.0 ms each on the 2-worker cluster (target <= 20 ms), 0.001 ms in-process.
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


def _timed_read(arg: Any, shared: Any) -> float:
    """`read_cues` of one frame; returns the CPU seconds of the thread that ran it."""
    from signloc.batch.tasks import read_cues

    t = time.thread_time()
    read_cues(arg, shared)
    return time.thread_time() - t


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


def _frames_s(folder: Path, workers: int) -> tuple[float, float, float]:
    """(whole-run s, units-only s, median task CPU s) of reading every frame with `workers`
    workers."""
    from signloc.batch.runner import Batch, Unit
    from signloc.batch.tasks import read_cues, share_signs
    from signloc.config import load_config
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    units = [Unit(p.name, str(p)) for p in sorted(folder.glob("*.jpg"))]
    t0 = time.perf_counter()
    with Batch(workers, quiet=True) as b:
        shared = share_signs(b, SignPipeline(cfg, None).prepare())
        # warm every worker (its OCR engine), then time the units alone
        _units_s(b, units[: 2 * workers], read_cues, shared)
        units_s, cpu = _units_s(b, units, _timed_read, shared)
    return time.perf_counter() - t0, units_s, statistics.median(cpu)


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


def main(out_dir: Path, frames: int = 200, noop: int = 1000, commands: bool = False) -> dict[str, Any]:
    import cloudpickle

    from signloc.sim.render_signs import render_dataset

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import benchmarks

    folder = Path(out_dir) / "batch_frames"
    if not (folder / "annotations.jsonl").exists() or len(list(folder.glob("*.jpg"))) != frames:
        render_dataset(folder, frames, seed=14)
    res: dict[str, Any] = {"frames": frames}
    for w in (1, 2):
        whole, units, cpu = _frames_s(folder, w)
        res[f"workers_{w}"] = {"units_s": round(units, 2), "with_start_s": round(whole, 2),
                               "s_per_frame": round(units / frames, 3),
                               "task_cpu_s_median": round(cpu, 3)}
        print(f"workers {w}: {res[f'workers_{w}']}", flush=True)
    res["speedup_units"] = round(res["workers_1"]["units_s"] / res["workers_2"]["units_s"], 2)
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
    a = ap.parse_args()
    main(a.out, a.frames, a.noop, a.commands)
