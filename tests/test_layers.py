"""Layers (docs/architecture.md §1): the runtime and the plugins never import simulation
(`signloc.sim`) or evaluation (`signloc.eval`); only the CLI's sim/eval commands, tests and
benchmarks do."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import ROOT

OFFLINE = ("signloc.sim", "signloc.eval")
#: Packages and modules that may import them: the CLI (its simulate/render/eval/demo commands).
ALLOWED = ("signloc/sim", "signloc/eval", "signloc/cli")


def _imports(source: str, pkg: str) -> list[tuple[int, str]]:
    """Every module an import statement of `source` (a module of package `pkg`) names,
    made absolute, with its line."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names] + [(node.lineno, base)]
    return out


def _offending(source: str, pkg: str) -> list[str]:
    return [f"{line}: {mod}" for line, mod in _imports(source, pkg)
            if any(mod == o or mod.startswith(o + ".") for o in OFFLINE)]


def _package(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).parts[:-1])


def _runtime_files() -> list[Path]:
    files = [p for p in (ROOT / "signloc").rglob("*.py")
             if not str(p.relative_to(ROOT)).startswith(ALLOWED)]
    return files + list((ROOT / "plugins").rglob("*.py"))


def test_runtime_and_plugins_do_not_import_sim_or_eval():
    files = _runtime_files()
    names = {str(p.relative_to(ROOT)) for p in files}
    for part in ("graph", "localization", "mapping", "signs", "service"):
        assert any(n.startswith(f"signloc/{part}/") for n in names), part
    bad = {str(p.relative_to(ROOT)): found for p in files
           if (found := _offending(p.read_text(), _package(p)))}
    assert bad == {}


def test_the_scan_sees_offline_imports():
    source = ("import signloc.sim.simulate\nfrom signloc.eval.signs import score_image\n"
              "def f():\n    from ..sim import generate\n    from signloc import eval\n"
              "from signloc.signs import text\nimport signloc.simple\n")
    assert [line for line, _ in (x.split(": ") for x in _offending(source, "signloc.signs"))] == \
        ["1", "2", "2", "4", "4", "5"]
