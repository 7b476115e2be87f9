"""Inputs that cannot crash, hang or escape (issue 26): every bad scene value is a SceneError naming its key
(a CLI exit 2), names are plain names, and a scene whose run would take absurdly many steps is refused
before it starts (hemosph.config.budget)."""

import contextlib
import io
import math
import os
import subprocess
import sys
import time
from collections import Counter
from dataclasses import fields
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hemosph
from hemosph.app import cli
from hemosph.app.sweep import SweepError, parse_sweep
from hemosph.config import budget
from hemosph.config.scene import SceneError, _table_classes, builtin_names, geometry_modules, load_scene

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(*args, cwd=None, timeout=120):
    """``python -m hemosph.app.cli ARGS`` in a fresh process."""
    return subprocess.run([sys.executable, "-m", "hemosph.app.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=ENV, timeout=timeout)


def _refused(name, overrides, key):
    with pytest.raises(SceneError) as e:
        load_scene(name, overrides)
    assert key in str(e.value), str(e.value)
    return str(e.value)


# --- issue 26 (1): tracebacks and silent acceptances ------------------------------------------------------
INT_KEYS = ["numerics.wall_layers", "numerics.reorder_every", "numerics.threads", "run.max_steps",
            "guards.check_every", "tracking.n", "tracking.seed"]


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 2.5, 10**30])
@pytest.mark.parametrize("key", INT_KEYS)
def test_integer_keys_refuse_inf_nan_and_non_integers(key, value):
    msg = _refused("cavity", {key: value}, key)
    assert "integer" in msg


def test_cli_integer_key_given_inf_exits_2_naming_the_key(tmp_path):
    r = _cli("run", "cavity", "--set", "numerics.wall_layers=inf", "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "numerics.wall_layers must be an integer, got inf" in r.stderr


@pytest.mark.parametrize("builder", ["nonexistent", "../lv_realistic", "os", "lv_realistic.toml", "__init__"])
def test_unknown_geometry_builder_is_refused(builder):
    msg = _refused("lv_realistic", {"geometry.builder": builder}, "geometry.builder")
    assert "lv_realistic" in msg  # the modules there are


def test_empty_opening_segment_of_an_outlined_vessel_is_refused():
    _refused("lv_simplified", {"inlet.segment": []}, "inlet.segment is required")
    _refused("lv_simplified", {"outlet.segment": []}, "outlet.segment is required")
    assert load_scene("lv_realistic", {"inlet.segment": []}).geometry.builder  # the builder gives them


def test_opening_segment_off_the_outline_is_refused():
    _refused("lv_simplified", {"inlet.segment": [[0.0, 0.0], [0.015, 0.0]]}, "is not an edge of geometry.outline")


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_outline_point_is_refused(bad):
    outline = [[0.0, -0.10], [0.05, -0.10], [0.05, 0.0], [0.03, bad], [0.02, 0.0], [0.0, 0.0]]
    _refused("lv_simplified", {"geometry.outline": outline}, "geometry.outline[3][1] must be finite")


def test_nan_shear_thresholds_are_refused():
    _refused("cavity", {"tracking.thresholds": [math.nan, 0.0]}, "tracking.thresholds[0] must be finite")


def test_nan_in_the_inflow_table_is_refused():
    _refused("lv_realistic", {"inlet.t_table": [0.0, math.nan]}, "inlet.t_table[1] must be finite")
    _refused("lv_realistic", {"inlet.u_table": [0.0, math.inf]}, "inlet.u_table[1] must be finite")


def test_nan_body_force_is_reported_as_itself():
    msg = _refused("channel", {"fluid.body_force": [math.nan, 0.0]}, "fluid.body_force[0] must be finite")
    assert "u_max" not in msg


def test_more_threads_than_numba_can_start_is_refused(tmp_path):
    from numba import config

    n = config.NUMBA_NUM_THREADS + 1
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main(["run", "cavity", "--set", "numerics.dx=0.1", "--set", "run.max_steps=1",
                       "--threads", str(n), "--out", str(tmp_path / "r"), "--no-progress"])
    assert rc == 2
    assert f"numerics.threads = {n}" in err.getvalue() and "NUMBA_NUM_THREADS" in err.getvalue()
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("t_end", ["inf", "nan", "-inf"])
def test_non_finite_t_end_is_refused(t_end, tmp_path, capsys):
    assert cli.main(["run", "cavity", "--set", "numerics.dx=0.1", f"--t-end={t_end}", "--out", str(tmp_path)]) == 2
    assert "--t-end must be > 0 and finite" in capsys.readouterr().err


def test_binary_scene_file_is_refused(tmp_path, capsys):
    f = tmp_path / "scene.toml"
    f.write_bytes(bytes(range(256)))
    with pytest.raises(SceneError, match="is not a text"):
        load_scene(f)
    assert cli.main(["show", str(f)]) == 2
    assert "is not a text (UTF-8 TOML) file" in capsys.readouterr().err


def test_directory_scene_file_is_refused(tmp_path, capsys):
    d = tmp_path / "scenes.toml"
    d.mkdir()
    assert cli.main(["run", str(d), "--out", str(tmp_path / "r")]) == 2
    assert "is a directory, not a TOML file" in capsys.readouterr().err
    assert cli.main(["show", str(tmp_path)]) == 2


def test_out_under_a_regular_file_is_refused(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    rc = cli.main(["run", "cavity", "--set", "numerics.dx=0.1", "--set", "run.max_steps=1",
                   "--out", str(tmp_path / "afile" / "sub"), "--no-progress"])
    assert rc == 2
    assert "afile is a file, not a directory" in capsys.readouterr().err
    rc = cli.main(["run", "cavity", "--set", "numerics.dx=0.1", "--set", "run.max_steps=1",
                   "--out", str(tmp_path / "afile"), "--no-progress"])
    assert rc == 2
    assert "exists and is not a directory" in capsys.readouterr().err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_out_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc = cli.main(["run", "cavity", "--set", "numerics.dx=0.1", "--set", "run.max_steps=1",
                       "--out", str(ro / "run"), "--no-progress"])
    finally:
        ro.chmod(0o755)
    assert rc == 2
    assert "cannot write the run directory" in capsys.readouterr().err


def test_override_into_a_table_that_is_not_one_is_an_error(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('numerics = 5\n[scene]\nname = "x"\n')
    with pytest.raises(SceneError, match="is not a table"):
        load_scene(f, {"numerics.dx": 0.1})


# --- issue 26 (3): scene and sweep names are plain names --------------------------------------------------
BAD_NAMES = ["../../escape_run", "/tmp/escape_run", "", " ", ".", "..", "a/b", "a\\b", "c:x", "tab\there", " x"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_scene_name_with_a_path_is_refused(name):
    _refused("cavity", {"scene.name": name}, "scene.name")


def test_cli_scene_name_cannot_escape_runs(tmp_path):
    """Without --out the store goes to runs/NAME: a name with a path would put it anywhere."""
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    r = _cli("run", "cavity", "--set", 'scene.name="../../escape_run"', "--set", "numerics.dx=0.1",
             "--set", "run.max_steps=2", "--no-progress", cwd=cwd)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "scene.name must be a plain name" in r.stderr
    assert not (tmp_path / "escape_run").exists() and not (cwd / "runs").exists()


@pytest.mark.parametrize("name", BAD_NAMES)
def test_sweep_name_with_a_path_is_refused(name):
    data = {"sweep": {"scene": "cavity", "name": name}, "tasks": [{"fluid.nu": 0.01}]}
    with pytest.raises(SweepError, match="sweep.name"):
        parse_sweep(data)


def test_plain_scene_and_sweep_names_pass():
    assert load_scene("cavity", {"scene.name": "cavity re=1000 (v2)"}).scene.name == "cavity re=1000 (v2)"
    sw = parse_sweep({"sweep": {"scene": "cavity", "name": "re1000_dx-0.0125"}, "tasks": [{"fluid.nu": 0.01}]})
    assert sw.name == "re1000_dx-0.0125"


# --- issue 26 (4): a step budget -----------------------------------------------------------------------------
@pytest.mark.parametrize("override,key,bound", [
    ("fluid.nu=1e300", "fluid.nu", "viscosity"),
    ("fluid.force_amplitude=1e300", "fluid.force_amplitude", "force"),
    ("numerics.background_pressure=1e300", "numerics.background_pressure", "force"),
    ("lid.u=1e6", "lid.u", "sound speed"),
])
def test_absurd_values_are_refused_quickly(override, key, bound, tmp_path):
    """As reported: these ran for minutes (lid.u = 1e6: over 70 minutes) without committing anything."""
    t0 = time.perf_counter()
    try:
        r = _cli("run", "cavity", "--set", "numerics.dx=0.05", "--set", override, "--t-end", "0.05",
                 "--out", str(tmp_path / "r"), "--no-progress", timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{override}: still running after 60 s")
    assert r.returncode == 2, r.stdout + r.stderr
    assert time.perf_counter() - t0 < 60
    assert "guards.max_steps_estimate" in r.stderr and key in r.stderr and f"bound by the {bound}" in r.stderr
    assert not (tmp_path / "r" / "manifest.json").exists()


def test_step_estimate_names_the_binding_constraint():
    f = budget.first_step(load_scene("cavity"))
    assert f.bound == "sound speed" and f.keys[0] == "lid.u"
    s = load_scene("cavity")
    assert f.dt == s.numerics.cfl * s.h / s.c
    assert budget.first_step(load_scene("channel")).bound == "viscosity"
    f = budget.first_step(load_scene("cavity", {"fluid.force_amplitude": 1e6, "fluid.force_frequency": 1.0}))
    assert f.bound == "force" and f.keys == ("fluid.force_amplitude",)
    a0 = 1e6 + s.numerics.background_pressure / (s.fluid.rho0 * s.h)  # the amplitude, and p_b over rho0 h
    assert f.dt == s.numerics.force_factor * math.sqrt(s.h / a0)


def test_step_estimate_counts_max_steps_and_the_limit_can_be_lifted():
    big = {"lid.u": 1e6}
    _refused("cavity", big, "guards.max_steps_estimate")
    s = load_scene("cavity", {**big, "run.max_steps": 1000})  # the run stops after 1000 steps
    assert budget.estimate_steps(s) == 1000
    assert load_scene("cavity", {**big, "guards.max_steps_estimate": 0}).lid.u == 1e6
    _refused("cavity", {**big, "guards.max_steps_estimate": -1}, "guards.max_steps_estimate must be >= 0")


def test_cli_t_end_sets_the_budget_and_the_stored_end_time(tmp_path, capsys, compiled):
    """A fast lid with a short --t-end is a short run: the estimate uses --t-end (run.t_end = 60 s would be
    2e7 steps), prints it, and the store's scene records the end time the run went to."""
    out = tmp_path / "r"
    rc = cli.main(["run", "cavity", "--set", "numerics.dx=0.1", "--set", "fluid.nu=0.01", "--set", "lid.u=100",
                   "--t-end", "0.002", "--out", str(out), "--no-progress"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    s = load_scene(out / "scene.toml")
    assert s.run.t_end == 0.002
    n = budget.estimate_steps(s)
    assert f"about {n:.3g} steps" in printed and "bound by the sound speed" in printed
    assert f"finished: {math.ceil(n - 1e-9)} steps" in printed


def test_huge_domain_is_refused_by_the_particle_estimate():
    _refused("cavity", {"geometry.length": 1e300}, "guards.max_particles_estimate")
    _refused("cavity", {"geometry.length": 100.0, "numerics.dx": 0.0025, "run.max_steps": 10}, "geometry.length")


@pytest.mark.slow
@pytest.mark.parametrize("name,ov", [
    ("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01}), ("channel", {"numerics.dx": 0.00005}),
    ("duct", {"numerics.dx": 0.0002}), ("lv_simplified", {"numerics.dx": 0.0025}),
    ("lv_realistic", {"numerics.dx": 0.0025}),
    ("cavity", {"numerics.dx": 0.1, "fluid.nu": 10.0}),  # viscosity binds
])
def test_first_step_estimate_equals_the_solvers_first_step(name, ov, compiled):
    s = load_scene(name, ov)
    sim = hemosph.Simulation(s)
    sim.step()
    assert sim.last_dt == budget.first_step(s).dt


# --- issue 26 (2): every key of every built-in scene, generated bad values --------------------------------
SCENES = builtin_names()
MODULES = set(geometry_modules())
COUNTS: Counter = Counter()
FINITE = st.floats(allow_nan=False, allow_infinity=False)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
# text that no TOML reading turns into a valid value (a string value is parsed as TOML, as from --set)
TEXT = st.text(alphabet="abcxyz_ ", max_size=5)
NOT_A_NUMBER = st.one_of(TEXT, st.booleans(), st.none(), st.just({}), st.just({"a": 1}))


def _keys():
    return [(t, f) for t, cls in _table_classes().items() for f in fields(cls)]


def _default(f):
    return f.default if not callable(f.default_factory) else f.default_factory()


def _out_of_range(m, ints: bool):
    """Values beyond the key's declared bounds (none when it has none)."""
    num = st.integers() if ints else FINITE
    parts = []
    lo = [(m[k], k) for k in ("gt", "ge") if m.get(k) is not None]
    hi = [(m[k], k) for k in ("lt", "le") if m.get(k) is not None]
    for b, k in lo:
        parts.append(num.filter(lambda v, b=b, k=k: v <= b if k == "gt" else v < b))
    for b, k in hi:
        parts.append(num.filter(lambda v, b=b, k=k: v >= b if k == "lt" else v > b))
    return parts


def _shape_bad():
    box = st.lists(FINITE, min_size=4, max_size=4)
    return st.one_of(
        NOT_A_NUMBER.filter(lambda v: v != {}), st.integers(), FINITE,
        box.map(lambda b: [b[0], b[0], b[2], b[3]]),  # xmin == xmax
        box.map(lambda b: b[:3]), st.tuples(NON_FINITE, FINITE, FINITE, FINITE).map(list),
        st.lists(st.lists(FINITE, min_size=2, max_size=2), min_size=1, max_size=2),  # a polygon of < 3 points
        st.lists(st.tuples(NON_FINITE, FINITE).map(list), min_size=3, max_size=4),
        st.sampled_from([[0.0, 10**400, 0.0, 1.0], [[0, 0], [10**400, 0], [0, 1]], [[True, 0], [1, 0], [0, 1]],
                         [[0, 0], [1, 0], "ab"]]))


def bad_values(tname, f, scene):
    """A strategy of values that ``tname.f`` must refuse in ``scene`` (a built-in scene's name)."""
    d, m = _default(f), f.metadata
    if isinstance(d, bool):
        return st.one_of(st.integers(), FINITE, NON_FINITE, TEXT, st.none(), st.just([True]))
    if isinstance(d, int):
        return st.one_of(NON_FINITE, FINITE.filter(lambda v: not v.is_integer()), NOT_A_NUMBER,
                         st.integers(min_value=2**63), st.integers(max_value=-2**63 - 1), st.just([1]),
                         *_out_of_range(m, ints=True))
    if isinstance(d, float):
        return st.one_of(NON_FINITE, NOT_A_NUMBER, st.just([1.0]), st.just(10**400), *_out_of_range(m, ints=False))
    if isinstance(d, str):
        not_str = st.one_of(st.integers(), FINITE, st.booleans(), st.none(), st.just(["a"]))
        if m.get("choices"):
            return st.one_of(not_str, st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", max_size=12).filter(
                lambda v: v not in m["choices"] and v not in ("true", "false", "inf", "nan")))
        if m.get("plain_name"):
            sep = st.sampled_from(["/", "\\", ":", "\x00", "\n"])
            return st.one_of(not_str, st.sampled_from(["", " ", ".", "..", "../../x", "/abs/x"]),
                             st.tuples(TEXT, sep, TEXT).map("".join))
        if m.get("module"):
            return st.one_of(not_str, st.sampled_from(["nonexistent", "../x", "os", "geometries.lv_realistic"]),
                             st.from_regex(r"[a-z_][a-z0-9_]{0,10}", fullmatch=True).filter(
                                 lambda v: v not in MODULES))
        return not_str
    if m.get("shape"):
        return _shape_bad()
    if m.get("shapes"):
        return st.one_of(st.integers(), TEXT.filter(bool), st.just([1, 2]),
                         _shape_bad().map(lambda s: {"r": s}),
                         st.just({"": [0.0, 1.0, 0.0, 1.0]}), st.just({"r": []}))
    if m.get("points"):
        opts = [NOT_A_NUMBER.filter(lambda v: v != {}), st.integers(), st.just([1.0, 2.0]),
                st.lists(st.tuples(NON_FINITE, FINITE).map(list), min_size=1, max_size=4),
                st.lists(st.lists(FINITE, min_size=3, max_size=3), min_size=1, max_size=3),
                st.lists(st.tuples(FINITE, TEXT).map(list), min_size=1, max_size=3),
                st.just([[0.0, 0.0], [10**400, 0.0], [0.0, 1.0]])]
        sc = load_scene(scene)
        if sc.scene.type == "vessel" and not sc.geometry.builder:  # required here: empty is bad
            opts.append(st.just([]))
        return st.one_of(*opts)
    # a list of numbers
    n = m.get("length")
    elems = st.lists(FINITE, min_size=n or 0, max_size=n or 3)
    opts = [st.integers(), FINITE, TEXT, st.none(),
            st.tuples(elems, NON_FINITE).map(lambda e: [*e[0][:-1], e[1]] if e[0] else [e[1]]),  # last one bad
            st.tuples(elems, st.sampled_from(["a", True, None, [1.0]])).map(  # first one not a number
                lambda e: [e[1], *e[0][1:]] if e[0] else [e[1]])]
    opts.append(st.just([10**400] * (n or 1)))
    if n:
        opts.append(st.lists(FINITE, max_size=5).filter(lambda v: len(v) != n))
    return st.one_of(*opts)


@pytest.fixture(scope="module", autouse=True)
def _report_counts(request):
    """At the end of the module, print how many generated values each kind of property test tried."""
    yield
    if not COUNTS:
        return
    by = Counter()
    for (_, kind), n in COUNTS.items():
        by[kind] += n
    line = (f"test_inputs property tests: {sum(COUNTS.values())} generated bad values over "
            f"{len({k for k, _ in COUNTS})} keys x {len(SCENES)} built-in scenes {dict(by)}")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    with capture.global_and_fixture_disabled() if capture else contextlib.nullcontext():
        print("\n" + line)


@pytest.mark.parametrize("tname,f", _keys(), ids=lambda v: v if isinstance(v, str) else v.name)
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_key_of_every_builtin_scene_refuses_bad_values(tname, f, data):
    """No traceback, no silent acceptance: a SceneError that names the key."""
    scene = data.draw(st.sampled_from(SCENES), label="scene")
    key = f"{tname}.{f.name}"
    value = data.draw(bad_values(tname, f, scene), label=key)
    with pytest.raises(SceneError) as e:
        load_scene(scene, {key: value})
    assert key in str(e.value)
    COUNTS[(key, "load_scene")] += 1


@settings(max_examples=60, deadline=None)
@given(scene=st.sampled_from(SCENES), table=st.sampled_from(sorted(_table_classes())),
       name=st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True))
def test_unknown_keys_are_refused(scene, table, name):
    if name in {f.name for f in fields(_table_classes()[table])}:
        return
    with pytest.raises(SceneError, match=f"unknown key {table}.{name}"):
        load_scene(scene, {f"{table}.{name}": 1})
    COUNTS[(f"{table}.*", "unknown key")] += 1


# physically absurd magnitudes: refused by the step or particle budget, naming the key that drives it
ABSURD = [("fluid.nu", 1e300, None), ("fluid.force_amplitude", 1e300, None), ("numerics.c_factor", 1e300, None),
          ("numerics.u_max", 1e300, None), ("numerics.dx", 1e-300, None), ("fluid.body_force", [1e300, 0.0], None),
          ("numerics.background_pressure", -1e300, None), ("lid.u", 1e300, ("cavity",)),
          ("walls.top_u", 1e300, ("channel",)), ("geometry.length", 1e300, ("cavity", "channel")),
          ("geometry.height", 1e300, ("channel",))]


@pytest.mark.parametrize("key,value,scenes", ABSURD, ids=[a[0] for a in ABSURD])
@settings(max_examples=10, deadline=None)
@given(data=st.data())
def test_absurd_magnitudes_are_refused_by_the_budget(key, value, scenes, data):
    scene = data.draw(st.sampled_from(scenes or SCENES), label="scene")
    scale = data.draw(st.sampled_from([1.0, 0.5, 1e-2]), label="scale")
    v = [value[0] * scale, value[1]] if isinstance(value, list) else (value / scale if value < 1 else value * scale)
    msg = _refused(scene, {key: v}, key)
    assert "_estimate" in msg
    COUNTS[(key, "budget")] += 1


# the same through the command line: exit code 2 and a message naming the key
def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in v) + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml_able(v):
    try:
        _toml(v)
    except TypeError:
        return False
    return not (isinstance(v, int) and not isinstance(v, bool) and abs(v) > 2**63 - 1)  # TOML's integers


CLI_KEYS = ["numerics.wall_layers", "numerics.dx", "fluid.body_force", "tracking.thresholds", "scene.name",
            "numerics.kernel", "geometry.builder", "tracking.region", "output.progress", "guards.check_every"]
_FIELDS = {f"{t}.{f.name}": (t, f) for t, f in _keys()}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_cli_run_refuses_bad_values_with_exit_2(data, tmp_path):
    scene = data.draw(st.sampled_from(SCENES), label="scene")
    key = data.draw(st.sampled_from(CLI_KEYS), label="key")
    value = data.draw(bad_values(*_FIELDS[key], scene).filter(_toml_able), label="value")
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = cli.main(["run", scene, "--set", f"{key}={_toml(value)}", "--out", str(tmp_path / "never"),
                       "--no-progress"])
    assert rc == 2, out.getvalue() + err.getvalue()
    assert key in err.getvalue() and "Traceback" not in err.getvalue()
    assert not (tmp_path / "never").exists()
    COUNTS[(key, "cli")] += 1
