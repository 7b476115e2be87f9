"""Scenes: loading, overrides, round trip through TOML, and clear errors on bad input."""

import subprocess
import sys

import pytest

import hemosph
from hemosph.config.scene import SceneError, dump_scene, load_scene


def test_builtin_cavity_has_the_papers_values():
    """The paper's case (geometry, Re, dx, kernel, h) with the stability map's cheapest safe numerics."""
    s = load_scene("cavity")
    assert s.geometry.length == 1.0 and s.lid.u == 1.0 and s.fluid.rho0 == 1.0
    assert s.fluid.nu == pytest.approx(1e-3) and s.numerics.dx == pytest.approx(1 / 80)
    assert s.numerics.kernel == "quartic" and s.numerics.h_factor == 1.25 and s.h == pytest.approx(1.25 / 80)
    # validation/stability: Adami + Molteni + shifting at c/U = 20, f = 1.5
    assert s.numerics.c_factor == 20 and s.numerics.cfl == 0.375 and s.c == pytest.approx(20.0)
    assert (s.numerics.wall, s.numerics.density_diffusion, s.numerics.shifting) == ("adami", "molteni", "fickian")


def test_overrides_and_round_trip(tmp_path):
    s = load_scene("cavity", {"numerics.dx": "0.025", "fluid.nu": 0.01}, numerics__kernel="wendland_c2")
    assert s.numerics.dx == 0.025 and s.fluid.nu == 0.01 and s.numerics.kernel == "wendland_c2"
    p = tmp_path / "s.toml"
    p.write_text(dump_scene(s))
    assert load_scene(p) == s
    assert s.replace(**{"numerics.cfl": 0.1}).numerics.cfl == 0.1


@pytest.mark.parametrize("key,value,message", [
    ("numerics.dx", -0.01, "numerics.dx must be > 0, got -0.01"),
    ("numerics.dx", 0, "numerics.dx must be > 0, got 0"),
    ("fluid.nu", -1e-3, "fluid.nu must be >= 0, got -0.001"),
    ("numerics.c_factor", 0, "numerics.c_factor must be > 0, got 0"),
    ("numerics.c_factor", -2, "numerics.c_factor must be > 0, got -2"),
    ("numerics.kernel", "gauss", "numerics.kernel must be one of quartic, wendland_c2, cubic_spline"),
    ("numerics.colour", 1, "unknown key numerics.colour"),
    ("nonsense.key", 1, "unknown table [nonsense]"),
    ("numerics.dx", "abc", "numerics.dx must be a number, got 'abc'"),
    ("geometry.length", 0.05, "smaller than two kernel supports"),
    ("numerics.dx", 0.03, "must divide the domain size"),
])
def test_bad_values_name_the_dotted_key(key, value, message):
    with pytest.raises(SceneError) as e:
        load_scene("cavity", {key: value})
    assert message in str(e.value)


def test_all_problems_reported_together():
    with pytest.raises(SceneError) as e:
        load_scene("cavity", {"numerics.dx": -1, "fluid.nu": -1})
    assert "numerics.dx" in str(e.value) and "fluid.nu" in str(e.value)


def test_unknown_scene_and_missing_file():
    with pytest.raises(SceneError, match="unknown scene 'nope'"):
        load_scene("nope")
    with pytest.raises(SceneError, match="does not exist"):
        load_scene("missing.toml")


@pytest.mark.parametrize("args,needle", [
    (["--set", "numerics.dx=-0.01"], "numerics.dx must be > 0, got -0.01"),
    (["--set", "fluid.nu=-1"], "fluid.nu must be >= 0"),
    (["--set", "numerics.c_factor=0"], "numerics.c_factor must be > 0"),
    (["--set", "numerics.bogus=1"], "unknown key numerics.bogus"),
    (["--set", "numerics.dx"], "--set expects KEY=VALUE"),
    (["--t-end", "-1"], "--t-end must be > 0"),
])
def test_cli_bad_input_exits_nonzero_with_message(args, needle, tmp_path):
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "run", "cavity", "--out", str(tmp_path / "r"), *args],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert needle in r.stderr


def test_public_api_names():
    for name in ("load_scene", "simulate", "open_store", "Scene", "SceneError", "Unstable"):
        assert hasattr(hemosph, name)


def test_dotted_override_with_double_underscore_in_its_key_is_not_rewritten():
    """Regression: ``{"fluid.a__": 1}`` was read as ``fluid.a.`` (the keyword spelling's ``__`` applied to
    a dotted key), so the error named a key the user never wrote."""
    with pytest.raises(SceneError, match=r"unknown key fluid\.a__;"):
        load_scene("cavity", {"fluid.a__": 1})
    assert load_scene("cavity").replace(numerics__cfl=0.1).numerics.cfl == 0.1
