"""Configuration: defaults, TOML loading, validation messages, overrides, secrets."""

from __future__ import annotations

import pytest

from signloc.config import DEFAULT_PLUGINS, load_config, register_section, secret
from signloc.errors import SignlocError
from signloc.registry import Registry


@pytest.fixture(autouse=True)
def _section():
    register_section("testsec", {"sigma": 0.5, "k": 3, "name": "x", "flag": False})


def test_defaults_need_nothing():
    cfg = load_config(None)
    assert cfg.plugin("sign_parser") == ("offline", {})  # users read signs; mock only when named
    assert cfg.plugin("motion_model") == ("topological", {})
    assert set(DEFAULT_PLUGINS) == {"map_source", "text_spotter", "sign_detector", "sign_parser",
                                    "motion_model"}
    assert cfg.section("testsec")["sigma"] == 0.5


def test_load_slots_and_sections(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[sign_parser]\nplugin = "vlm-http"\nmodel = "qwen"\napi_key_env = "MY_KEY"\n'
                 '[testsec]\nsigma = 1\nk = 7\n')
    cfg = load_config(p)
    assert cfg.plugin("sign_parser") == ("vlm-http", {"model": "qwen", "api_key_env": "MY_KEY"})
    sec = cfg.section("testsec")
    assert sec["sigma"] == 1 and sec["k"] == 7 and sec["name"] == "x"
    assert cfg.resolve_path("data/x.png") == tmp_path / "data" / "x.png"


@pytest.mark.parametrize("text, key, problem", [
    ("[testsec]\nsigmaa = 1\n", "testsec.sigmaa", "unknown key"),
    ("[testsec]\nk = 'three'\n", "testsec.k", "expected int, got str"),
    ("[testsec]\nk = 2.5\n", "testsec.k", "expected int, got float"),
    ("[testsec]\nflag = 1\n", "testsec.flag", "expected bool"),
    ("[nosuch]\na = 1\n", "nosuch", "unknown table [nosuch]"),
    ("[sign_parser]\nplugin = 3\n", "sign_parser.plugin", "must be a string"),
    ("sigma = 1\n", "sigma", "must be tables"),
])
def test_validation_names_key_and_file(tmp_path, text, key, problem):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(SignlocError) as exc:
        load_config(p)
    msg = str(exc.value)
    assert str(p) in msg and key in msg and problem in msg


def test_invalid_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[testsec]\nsigma = = 1\n")
    with pytest.raises(SignlocError) as exc:
        load_config(p)
    assert exc.value.line == 2 and "invalid TOML" in str(exc.value)
    with pytest.raises(SignlocError, match="config file not found"):
        load_config(tmp_path / "missing.toml")


def test_cli_overrides_and_validation():
    cfg = load_config(None)
    cfg.set("testsec.k", 9)
    cfg.set("sign_parser.plugin", "offline")
    assert cfg.section("testsec")["k"] == 9
    assert cfg.plugin("sign_parser")[0] == "offline"
    with pytest.raises(SignlocError, match="expected int"):
        cfg.set("testsec.k", "x")


def test_secrets_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("SIGNLOC_TEST_KEY", "s3cret")
    assert secret("SIGNLOC_TEST_KEY") == "s3cret"
    assert secret(None) is None and secret("SIGNLOC_UNSET_KEY_X") is None


def test_create_reports_unknown_plugin_with_config_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[text_spotter]\nplugin = "tesseract"\n')
    cfg = load_config(p)
    with pytest.raises(SignlocError) as exc:
        cfg.create("text_spotter", registry=Registry(load_entry_points=False))
    assert str(p) in str(exc.value) and "tesseract" in str(exc.value)


def test_set_overrides_from_the_command_line(tmp_path):
    import argparse

    from signloc.cli.common import add_config_options, config_from_args

    p = argparse.ArgumentParser()
    add_config_options(p)
    cfgfile = tmp_path / "c.toml"
    cfgfile.write_text("[testsec]\nk = 4\n")
    args = p.parse_args(["--config", str(cfgfile), "--set", "testsec.sigma=0.25",
                         "--set", "sign_parser.plugin=offline", "--set", 'testsec.name="y z"'])
    cfg = config_from_args(args)
    sec = cfg.section("testsec")
    assert sec == {"sigma": 0.25, "k": 4, "name": "y z", "flag": False}
    assert cfg.plugin("sign_parser")[0] == "offline"
    with pytest.raises(SignlocError, match="TABLE.KEY=VALUE"):
        config_from_args(p.parse_args(["--set", "nodot"]))


def test_plugin_paths_resolve_against_the_config_folder(tmp_path):
    cfgdir = tmp_path / "conf"
    cfgdir.mkdir()
    p = cfgdir / "c.toml"
    p.write_text('[sign_parser]\nplugin = "vlm-http"\nmodel = "m"\ncache_dir = "vlm-cache"\n')
    parser = load_config(p).create("sign_parser")
    assert parser.client.cache_dir == cfgdir / "vlm-cache"


@pytest.mark.slow
def test_tables_of_library_modules_are_known_in_a_fresh_process(tmp_path):
    import subprocess
    import sys

    p = tmp_path / "c.toml"
    p.write_text("[filter]\nsigma = 0.4\n")
    code = ("import sys; from signloc.config import load_config; "
            f"c = load_config({str(p)!r}); print(c.section('filter')['sigma'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0.4"


def test_settings_tables_are_models_with_ranges(tmp_path):
    """[filter] ranges and choices are checked when the file is loaded and by --set, naming
    file and key; a table declared by a dict of defaults gets a model too."""
    p = tmp_path / "f.toml"
    for text, key, problem in [("[filter]\nconverged_mass = 2\n", "filter.converged_mass", "<= 1"),
                               ("[filter]\ncombine = 'sum'\n", "filter.combine", "'geometric' or 'product'"),
                               ("[filter]\nangle_bins = 1000\n", "filter.angle_bins", "power of two"),
                               ("[filter]\nparticles = 2.0\n", "filter.particles", "expected int")]:
        p.write_text(text)
        with pytest.raises(SignlocError) as exc:
            load_config(p)
        assert f"{p}:2: {key}: " in str(exc.value) and problem in str(exc.value), str(exc.value)
    cfg = load_config(None)
    with pytest.raises(SignlocError, match=r"filter\.sigma: must be > 0, got -1"):
        cfg.set("filter.sigma", -1)
    cfg.set("filter.match_threshold", 0.9)  # cross-field checks wait for the whole table
    cfg.set("filter.match_full_score", 0.95)
    assert cfg.settings("filter").match_full_score == 0.95
    assert cfg.settings("testsec").k == 3


def test_filter_params_validate_like_the_config():
    from signloc.localization.config import FILTER_DEFAULTS, filter_params

    p = filter_params({"particles": 500, "sigma": 1})
    assert p["particles"] == 500 and p["sigma"] == 1.0 and set(p) == set(FILTER_DEFAULTS)
    assert p["prior_heading"] != p["prior_heading"]  # nan: unknown
    for bad, words in [({"resample_ess": float("inf")}, "filter.resample_ess: must be a finite"),
                       ({"prior_heading": float("-inf")}, "filter.prior_heading: must be finite"),
                       ({"top_k": 0}, "filter.top_k: must be >= 1"),
                       ({"nosuch": 1}, "filter.nosuch: unknown key"),
                       ({"match_threshold": 0.9}, "filter: match_full_score (0.8) must be 0")]:
        with pytest.raises(ValueError) as exc:
            filter_params(bad)
        assert words in str(exc.value), str(exc.value)


def test_toml_key_line_finds_keys_in_tables_and_arrays_of_tables(tmp_path):
    from signloc.validation import toml_key_line

    p = tmp_path / "v.toml"
    p.write_text("\n".join([
        'name = "top"',                 # 1
        "[venue]  # the venue",         # 2
        'osm = "a.osm"',                # 3
        "outline = [",                  # 4
        "  [0, 0],",                    # 5: a line of an array value, no header
        "  [1, 0],",                    # 6
        "]",                            # 7
        "origin = [1, 2]",              # 8
        "[[building]]",                 # 9
        'name = "A"',                   # 10
        "[[building]]",                 # 11
        '"name" = "B"',                 # 12
        "[other]",                      # 13
        "x = 1",                        # 14
        "[[building.floor]]",           # 15: the first floor of the latest building
        'image = "b.png"',              # 16
    ]) + "\n")
    want = {"name": 1, "venue": 2, "venue.osm": 3, "venue.origin": 8, "venue.origin[1]": 8,
            "venue.nosuch": 2, "building[0].name": 10, "building[1].name": 12,
            "building[1].floor[0].image": 16, "building[1].floor[0]": 15, "other.x": 14,
            "building[0].floor[0].image": 9, "nosuch.key": None}  # no floor: its building
    assert {k: toml_key_line(p, k) for k in want} == want
    assert toml_key_line(tmp_path / "missing.toml", "venue.osm") is None
