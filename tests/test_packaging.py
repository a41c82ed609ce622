"""Packaging: every package is installed, signloc starts without heavy imports."""

from __future__ import annotations

import subprocess
import sys
import tomllib

from tests.conftest import ROOT


def test_every_package_is_listed_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapping = {v: k for k, v in cfg.get("package-dir", {}).items()}
    found = set()
    for top in ("signloc", "plugins"):
        for init in (ROOT / top).rglob("__init__.py"):
            parts = list(init.parent.relative_to(ROOT).parts)
            parts[0] = mapping.get(parts[0], parts[0])
            found.add(".".join(parts))
    assert found == listed


def test_entry_points_resolve_to_listed_modules():
    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["signloc"]
    for name, target in eps.items():
        mod = target.split(":")[0]
        assert mod.startswith("signloc_plugins."), name
        rel = mod.removeprefix("signloc_plugins.").replace(".", "/")
        assert (ROOT / "plugins" / f"{rel}.py").exists() or (ROOT / "plugins" / rel / "__init__.py").exists(), name


def test_import_signloc_and_cli_stay_light():
    code = (
        "import sys, signloc, signloc.cli, signloc.graph.load, signloc.registry; "
        "signloc.cli.build_parser(); "
        "heavy = [m for m in ('osmnx', 'rapidocr', 'matplotlib', 'onnxruntime', 'cv2', 'httpx', "
        "'geopandas', 'skimage', 'starlette', 'uvicorn') if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
