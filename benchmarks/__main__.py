"""Run every benchmark module (`benchmarks/bench_*.py`) and write a report.

Each module has ``main(out_dir) -> dict``; the dicts go to ``OUT/report.json`` and a
readable ``OUT/report.md``. ``python -m benchmarks --only routing`` runs one.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
import time
import traceback
from pathlib import Path

import benchmarks


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--only", action="append", help="run only bench_NAME (repeatable)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name.startswith("bench_"))
    if args.only:
        names = [n for n in names if n.removeprefix("bench_") in args.only]
    report: dict[str, object] = {}
    failed = 0
    for name in names:
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        try:
            mod = importlib.import_module(f"benchmarks.{name}")
            report[name] = mod.main(out)
        except Exception as exc:
            traceback.print_exc()
            report[name] = {"error": f"{type(exc).__name__}: {exc}"}
            failed += 1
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
