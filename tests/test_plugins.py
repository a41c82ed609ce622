"""The plugin framework: registry, names, parameters, and the extension story."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from signloc import hookimpl
from signloc.cli import main
from signloc.errors import PluginNotFound, SignlocError
from signloc.interfaces import SLOTS
from signloc.registry import Registry, get_registry
from tests.conftest import ROOT

EXAMPLE = ROOT / "docs" / "examples" / "signloc-textgraph"


class _Spotter:
    """A spotter for tests."""

    def __init__(self, threads: int = 1, *, graph=None) -> None:
        self.threads = threads
        self.graph = graph

    def spot(self, image):
        return []


class _Module:
    @staticmethod
    @hookimpl
    def register_text_spotters(register):
        register("fake", _Spotter)


def test_builtins_load_through_entry_points():
    reg = get_registry()
    assert {"json", "graphml", "reference_pickle"} <= set(reg.names("map_source"))
    info = reg.info("map_source", "json")
    assert info.dist == "signloc" and info.version


def test_programmatic_registration_and_params():
    reg = Registry(load_entry_points=False)
    reg.register_module(_Module, dist="tests")
    assert reg.names("text_spotter") == ["fake"]
    obj = reg.create("text_spotter", "fake", {"threads": 3}, graph="G", unused_context=1)
    assert obj.threads == 3 and obj.graph == "G"
    with pytest.raises(SignlocError, match="no parameter 'thread'.*accepts: threads"):
        reg.create("text_spotter", "fake", {"thread": 3})


def test_unknown_name_lists_available():
    reg = Registry(load_entry_points=False)
    reg.register_module(_Module, dist="tests")
    with pytest.raises(PluginNotFound) as exc:
        reg.create("text_spotter", "nope")
    assert "available: fake" in str(exc.value)
    with pytest.raises(PluginNotFound, match="none installed"):
        reg.create("sign_detector", "nope")
    with pytest.raises(SignlocError, match="unknown plugin slot"):
        reg.names("not_a_slot")


def test_plugins_command_lists_every_slot(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    for slot in SLOTS:
        assert slot.replace("_", " ") + ":" in out
    assert "reference_pickle" in out and "signloc" in out


def test_broken_plugin_does_not_take_signloc_down(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "brokenplug").mkdir(parents=True)
    (site / "brokenplug" / "__init__.py").write_text("raise RuntimeError('boom')\n")
    dist = site / "brokenplug-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: brokenplug\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[signloc]\nbroken = brokenplug\n")
    monkeypatch.syspath_prepend(str(site))
    reg = Registry()
    assert any("brokenplug" in e and "boom" in e for e in reg.load_errors)
    assert "json" in reg.names("map_source")
    monkeypatch.setenv("SIGNLOC_LOAD_PLUGINS", "")
    assert Registry().load_errors == []  # third-party distributions not loaded at all


@pytest.fixture(scope="module")
def installed_example(tmp_path_factory):
    """The example plugin distribution from docs/, built and installed into its own folder."""
    tmp = tmp_path_factory.mktemp("ext")
    src = tmp / "src"
    shutil.copytree(EXAMPLE, src)
    site = tmp / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--no-index", "--target", str(site), str(src)],
        check=True, capture_output=True, text=True,
    )
    assert (site / "signloc_textgraph").is_dir()
    return site


def _run(site: Path, *args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "signloc", *args], capture_output=True, text=True,
                          env=env, cwd=site.parent)


@pytest.mark.slow
def test_third_party_map_source_without_core_change(installed_example, tmp_path):
    f = tmp_path / "tiny.tgraph"
    f.write_text(
        "# a T junction\n"
        "node a intersection 0 0\n"
        "node b terminal 10 0\n"
        "node c terminal 0 10 Main Hall\n"
        "path a b\npath a c\n"
    )
    res = _run(installed_example, "graph", "info", str(f))
    assert res.returncode == 0, res.stderr
    assert "nodes: 3" in res.stdout and "edges: 4" in res.stdout
    assert "traversable: 3" in res.stdout and "labelled: 1" in res.stdout

    res = _run(installed_example, "plugins")
    assert "textgraph" in res.stdout and "signloc-textgraph 0.2.0" in res.stdout

    bad = tmp_path / "bad.tgraph"
    bad.write_text("node a intersection 0 0\nnode b intersection x 0\n")
    res = _run(installed_example, "graph", "info", str(bad))
    assert res.returncode == 2
    assert f"{bad}:2:" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_load_env_restricts_distributions(installed_example, tmp_path):
    f = tmp_path / "tiny.tgraph"
    f.write_text("node a intersection 0 0\n")
    res = _run(installed_example, "graph", "info", str(f), env_extra={"SIGNLOC_LOAD_PLUGINS": ""})
    assert res.returncode == 2 and "unknown graph format" in res.stderr
    res = _run(installed_example, "graph", "info", str(f),
               env_extra={"SIGNLOC_LOAD_PLUGINS": "signloc-textgraph"})
    assert res.returncode == 0, res.stderr


def test_context_parameters_are_not_config_keys():
    class _WithContext:
        def __init__(self, threads: int = 1, *, base_dir=None) -> None:
            self.base_dir = base_dir

        def spot(self, image):
            return []

    reg = Registry(load_entry_points=False)
    reg.register("text_spotter", "ctx", _WithContext)
    assert reg.create("text_spotter", "ctx", {}, base_dir="/x").base_dir == "/x"
    with pytest.raises(SignlocError, match="no parameter 'base_dir'.*accepts: threads"):
        reg.create("text_spotter", "ctx", {"base_dir": "/y"}, base_dir="/x")
