"""The registry through pluggy: only @hookimpl hooks, bad plugins skipped and reported,
duplicate names refused, protocols checked, typed parameters with file/line/key errors."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from signloc import hookimpl, hookspecs
from signloc.cli import main
from signloc.config import DEFAULT_PLUGINS, load_config
from signloc.errors import SignlocError
from signloc.interfaces import CONTEXT, SLOT_TABLE, TextSpotter
from signloc.plugin_params import PluginParams
from signloc.registry import Registry, get_registry, reset_registry
from tests.test_plugins import _run, installed_example  # noqa: F401 (a fixture)


class _Spotter:
    def spot(self, image):
        return []


def _module(name: str, **functions) -> types.ModuleType:
    mod = types.ModuleType(name)
    for key, fn in functions.items():
        setattr(mod, key, fn)
    return mod


def _fake_dist(site: Path, dist: str, module: str, source: str) -> None:
    """A distribution `dist` with a ``signloc`` entry point to `module` (source code)."""
    (site / module).mkdir(parents=True)
    (site / module / "__init__.py").write_text(source)
    info = site / f"{dist}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[signloc]\n{module} = {module}\n")


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A folder on sys.path for fake distributions; the process registry is rebuilt."""
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    reset_registry()
    yield folder
    reset_registry()


def test_a_function_without_hookimpl_is_not_called():
    called = []

    def register_text_spotters(register):  # right name, no @hookimpl: not a hook
        called.append(True)
        register("unmarked", _Spotter)

    reg = Registry(load_entry_points=False)
    assert reg.register_module(_module("plain", register_text_spotters=register_text_spotters))
    assert called == [] and reg.names("text_spotter") == []


def test_a_plugin_that_cannot_register_is_skipped_and_listed(site, capsys):
    _fake_dist(site, "badsig", "badsig_plugin",
               "from signloc import hookimpl\n\n@hookimpl\n"
               "def register_text_spotters(register, unknown_argument):\n    pass\n")
    _fake_dist(site, "typoplug", "typo_plugin",
               "from signloc import hookimpl\n\n@hookimpl\n"
               "def register_text_spoters(register):\n    pass\n")
    _fake_dist(site, "raiser", "raiser_plugin",
               "from signloc import hookimpl\n\nclass S:\n    def spot(self, image):\n        return []\n\n"
               "@hookimpl\ndef register_text_spotters(register):\n"
               "    register('half', S)\n    raise RuntimeError('hook exploded')\n")
    reg = get_registry()
    errors = "\n".join(reg.load_errors)
    assert "badsig" in errors and "unknown_argument" in errors
    assert "typoplug" in errors and "register_text_spoters" in errors
    assert "raiser" in errors and "hook exploded" in errors
    assert "half" not in reg.names("text_spotter")  # a failed plugin registers nothing
    assert "json" in reg.names("map_source")
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "reference_pickle" in out
    assert sum(line.startswith("warning: ") for line in out.splitlines()) == 3
    assert "badsig" in out and "typoplug" in out and "hook exploded" in out


def test_a_third_party_plugin_cannot_take_a_builtin_name(site):
    _fake_dist(site, "impostor", "impostor_plugin",
               "from signloc import hookimpl\n\nclass Fake:\n    suffixes = ('.json',)\n"
               "    def sniff(self, path):\n        return True\n"
               "    def load(self, path):\n        raise RuntimeError('not me')\n\n"
               "@hookimpl\ndef register_map_sources(register):\n    register('json', Fake)\n")
    reg = get_registry()
    assert reg.info("map_source", "json").dist == "signloc"
    refused = [e for e in reg.load_errors if "refused" in e]
    assert len(refused) == 1
    assert "'json'" in refused[0] and "impostor 1.0" in refused[0] and "signloc 0.1.0" in refused[0]
    with pytest.raises(SignlocError, match=r"'json' from tests .*taken by signloc"):
        reg.register("map_source", "json", _Spotter, dist="tests")


def test_the_created_object_is_checked_against_the_slot_protocol():
    class _NoLoad:
        suffixes = (".x",)

        def sniff(self, path):
            return True

    reg = Registry(load_entry_points=False)
    reg.register("text_spotter", "plain", object, dist="tests")
    reg.register("map_source", "noload", _NoLoad, dist="tests")
    with pytest.raises(SignlocError) as err:
        reg.create("text_spotter", "plain")
    msg = str(err.value)
    assert "'plain'" in msg and "tests" in msg and "TextSpotter" in msg and "lacks spot" in msg
    with pytest.raises(SignlocError, match="not a MapSource: it lacks load"):
        reg.create("map_source", "noload")


class _TurnParams(PluginParams):
    turn_noise: float = 0.1
    mode: str = "fast"


class _Turner:
    events = ("action",)

    def __init__(self, *, graph=None, turn_noise: float = 0.1, mode: str = "fast") -> None:
        self.turn_noise, self.mode, self.graph = turn_noise, mode, graph

    def move(self, particles, event, rng):
        return particles


def test_keyword_only_parameters_are_parameters_not_context():
    reg = Registry(load_entry_points=False)
    reg.register("motion_model", "derived", _Turner, dist="tests")  # no model: signature
    m = reg.create("motion_model", "derived", {"turn_noise": 0.3}, graph="G")
    assert m.turn_noise == 0.3 and m.graph == "G"
    with pytest.raises(SignlocError, match="no parameter 'turn_nois'; it accepts: turn_noise, mode"):
        reg.create("motion_model", "derived", {"turn_nois": 0.3}, graph="G")


def test_bad_parameters_name_file_line_and_key(tmp_path):
    reg = Registry(load_entry_points=False)
    reg.register("motion_model", "turner", _Turner, dist="tests", params=_TurnParams)
    cfg = tmp_path / "robot.toml"
    cfg.write_text('[filter]\n\n[motion_model]\nplugin = "turner"\n# noise\nturn_noise = "high"\n')
    with pytest.raises(SignlocError) as err:
        load_config(cfg).create("motion_model", registry=reg, graph="G")
    e = err.value
    assert (e.path, e.line, e.key) == (str(cfg), 6, "motion_model.turn_noise")
    assert str(e).startswith(f"{cfg}:6: motion_model.turn_noise: ")
    assert "valid number" in str(e) and "'high'" in str(e)
    cfg.write_text('[motion_model]\nplugin = "turner"\nmode = "fast"\n  turn_nose = 0.2\n')
    with pytest.raises(SignlocError) as err:
        load_config(cfg).create("motion_model", registry=reg, graph="G")
    assert (err.value.line, err.value.key) == (4, "motion_model.turn_nose")
    assert "accepts: turn_noise, mode" in str(err.value)
    cfg.write_text('[motion_model]\nplugin = "turner"\nturn_noise = 1\n')  # an int is a float
    assert load_config(cfg).create("motion_model", registry=reg, graph="G").turn_noise == 1


def test_builtin_parameters_are_typed_strictly(tmp_path):
    reg = get_registry()
    for params in ({"slip": True}, {"slip": "0.2"}, {"slip": 1.5}):
        with pytest.raises(SignlocError, match="motion_model.slip"):
            reg.create("motion_model", "topological", params, graph=None)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[sign_parser]\nplugin = "vlm-http"\nmodel = "m"\nsamples = 2.5\n')
    with pytest.raises(SignlocError) as err:
        load_config(cfg).create("sign_parser")
    assert (err.value.line, err.value.key) == (4, "sign_parser.samples")


def test_declared_models_match_their_factories():
    """Config and direct construction agree: every model field is a keyword of the factory
    with the same default, and every config keyword of the factory is in the model."""
    reg = get_registry()
    for info in reg.all():
        if info.params is None or not issubclass(info.params, PluginParams):
            continue
        sig = inspect.signature(info.factory)
        taken = {n: p for n, p in sig.parameters.items()
                 if n not in CONTEXT and n != "sleep" and p.kind is not p.VAR_KEYWORD}
        assert set(info.params.model_fields) == set(taken), info.name
        for name, f in info.params.model_fields.items():
            assert f.default == taken[name].default, (info.name, name)


def test_plugins_params_prints_the_model(capsys):
    assert main(["plugins", "--params", "topological"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.strip().startswith("slip "))
    assert "float" in line and "≥ 0, ≤ 1" in line and "0.05" in line and "next-best edge" in line
    assert main(["plugins", "--params", "mock"]) == 0
    out = capsys.readouterr().out
    assert "annotations" in out and "path | none" in out and "unset" in out
    assert main(["plugins", "--params", "vlm-http", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)[0]["params"]}
    assert rows["samples"]["type"] == "int" and rows["samples"]["default"] == 5
    assert rows["samples"]["range"] == "≥ 1" and rows["samples"]["description"]
    assert main(["plugins", "--params", "no-such-plugin"]) == 2
    assert "available: " in capsys.readouterr().err


def test_one_slot_table():
    specs = {n for n in dir(hookspecs) if n.startswith("register_")}
    assert {s.hook for s in SLOT_TABLE} == specs
    assert DEFAULT_PLUGINS == {s.name: s.default for s in SLOT_TABLE}
    assert next(s for s in SLOT_TABLE if s.name == "text_spotter").protocol is TextSpotter
    reg = get_registry()
    for s in SLOT_TABLE:
        if s.default != "auto":
            assert s.default in reg.names(s.name)


def test_hooks_are_called_through_pluggy():
    @hookimpl
    def register_text_spotters(register):
        register("marked", _Spotter, description="marked spotter")

    reg = Registry(load_entry_points=False)
    mod = _module("marked_mod", register_text_spotters=register_text_spotters)
    assert reg.register_module(mod, dist="tests")
    assert reg.pm.is_registered(mod)
    assert reg.info("text_spotter", "marked").description == "marked spotter"
    assert not reg.register_module(mod, dist="tests")  # the same module twice: refused, reported
    assert "already registered" in reg.load_errors[-1]


@pytest.mark.slow
def test_a_third_party_distribution_declares_its_parameters(installed_example, tmp_path):  # noqa: F811
    res = _run(installed_example, "plugins", "--params", "textgraph")
    assert res.returncode == 0, res.stderr
    assert "signloc-textgraph 0.2.0" in res.stdout
    line = next(x for x in res.stdout.splitlines() if x.strip().startswith("default_z"))
    assert "float" in line and "0.0" in line and "without z" in line
    cfg = tmp_path / "c.toml"
    cfg.write_text('[map_source]\nplugin = "textgraph"\ndefault_z = "ground"\n')
    code = ("import sys; from signloc.config import load_config\n"
            "try:\n    load_config(sys.argv[1]).create('map_source')\n"
            "except Exception as e:\n    print(e)\n")
    res = subprocess.run([sys.executable, "-c", code, str(cfg)], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(installed_example)})
    assert f"{cfg}:3: map_source.default_z:" in res.stdout, res.stdout + res.stderr
