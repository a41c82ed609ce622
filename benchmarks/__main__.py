"""Run every benchmark module (`benchmarks/bench_*.py`) and write a report.

Each module has ``main(out_dir) -> dict``; the dicts go to ``OUT/report.json`` and a
readable ``OUT/report.md``. ``python -m benchmarks --only routing`` runs one.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import subprocess
import sys
import time
from pathlib import Path

import benchmarks


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--only", action="append", help="run only bench_NAME (repeatable)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name.startswith("bench_"))
    if args.only:
        names = [n for n in names if n.removeprefix("bench_") in args.only]
    report: dict[str, object] = {}
    failed = 0
    if args.child:
        mod = importlib.import_module(f"benchmarks.{args.child}")
        res = mod.main(out)
        (out / f"{args.child}.json").write_text(json.dumps(res, indent=2, default=str))
        return 0
    for name in names:
        # each benchmark in a fresh process, so peak memory and warm caches are its own
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, "-m", "benchmarks", "--out", str(out), "--child", name])
        try:
            report[name] = json.loads((out / f"{name}.json").read_text()) if rc == 0 else {
                "error": f"exit status {rc}"}
        except (OSError, json.JSONDecodeError) as exc:
            report[name] = {"error": str(exc)}
        failed += rc != 0
        print(f"   ({time.perf_counter() - t0:.1f} s)", flush=True)
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str))
    lines = ["# signloc benchmark report", ""]
    for name, res in report.items():
        lines += [f"## {name}", "", "```", json.dumps(res, indent=2, default=str), "```", ""]
    (out / "report.md").write_text("\n".join(lines))
    print(f"wrote {out / 'report.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
