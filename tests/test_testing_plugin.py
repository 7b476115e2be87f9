"""hemosph.app.testing: each assertion helper passes on a good synthetic store and fails, naming the particle and
step, on a broken copy; the helpers import without pytest; the plugin hemosph.app.pytest_plugin: its registration,
the hemosph_store fixture and its ini options (solver replaced by a fake)."""

import re
import subprocess
import sys
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import hemosph
from hemosph.app.testing import (
    DEFAULT_OVERRIDES,
    assert_age_rate,
    assert_exits_have_origins,
    assert_ids_unique,
    assert_mass_ledger,
    assert_no_wall_crossing,
    fluid_region,
    fluid_sample_mask,
    write_synthetic_store,
)
from hemosph.io.store import Recorder, open_store
from hemosph.setup.particles import KIND_NAMES

pytest_plugins = ["pytester"]

ALL = (assert_no_wall_crossing, assert_age_rate, assert_exits_have_origins, assert_ids_unique, assert_mass_ledger)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return open_store(write_synthetic_store(tmp_path_factory.mktemp("plugin") / "duct", "duct"))


@pytest.fixture(scope="module")
def cavity(tmp_path_factory):
    return open_store(write_synthetic_store(tmp_path_factory.mktemp("plugin") / "cavity", "cavity",
                                            n_particles=60, n_samples=12))


def tables(store):
    """Every table of a store as DataFrames (frames by step), to be edited and written again."""
    frames = {int(s): store.frame(int(s)).drop(columns=["step", "t"]) for s in store.frames()["step"]}
    return {"frames": frames, "frame_t": dict(store.manifest["frames"]), "samples": store.samples(),
            "events": store.events(), "particles": store.particles(), "globals": store.globals()}


def write(path, store, t):
    """A new store at ``path`` with the scene and units of ``store`` and the (edited) tables ``t``."""
    with Recorder(path, store.scene_text, units=store.manifest["units"]) as rec:
        for step, df in t["frames"].items():
            cols = {c: df[c].to_numpy() for c in df.columns}
            cols["kind"] = pd.Categorical(df["kind"].astype(str), categories=list(KIND_NAMES)).codes.astype(np.int8)
            rec.add_frame(step, t["frame_t"][step], cols)
        for row in t["globals"].to_dict("records"):
            rec.add_globals(row)
        for name in ("samples", "events", "particles"):
            df = t[name]
            if len(df):
                rec.add_rows(name, {c: df[c].to_numpy(dtype=object if df[c].dtype == object else None)
                                    for c in df.columns})
    return open_store(path)


def fluid_row(store, t, k=100):
    """Index (into t['samples']) of the k-th fluid sample that has a fluid sample before it."""
    s = t["samples"]
    fl = fluid_sample_mask(store, s)
    prev = np.r_[False, (s["id"].to_numpy()[1:] == s["id"].to_numpy()[:-1]) & fl[:-1]]
    return int(np.flatnonzero(fl & prev)[k])


def test_good_stores_pass(good, cavity):
    for check in ALL:
        check(good)
    for check in ALL:
        check(cavity)
    # the good duct store has buffer samples outside the fluid polygon: the fluid mask must exclude them
    s = good.samples(columns=["id", "step", "x", "y"])
    outside = (s["x"] < -1e-12) | (s["x"] > 0.01 + 1e-12)
    assert outside.any() and not fluid_sample_mask(good, s)[outside.to_numpy()].any()
    np.testing.assert_array_equal(fluid_region(good), [[0, 0], [0.01, 0], [0.01, 0.002], [0, 0.002]])
    np.testing.assert_array_equal(fluid_region(cavity), [[0, 0], [1, 0], [1, 1], [0, 1]])


def test_no_wall_crossing_fails_on_a_sample_through_the_wall(good, tmp_path):
    t = tables(good)
    k = fluid_row(good, t)
    i, s = int(t["samples"].at[k, "id"]), int(t["samples"].at[k, "step"])
    t["samples"].loc[k, "y"] = -1e-4
    bad = write(tmp_path / "bad", good, t)
    with pytest.raises(AssertionError, match=rf"1 of \d+ fluid samples .*particle {i} at step {s} .*-0\.0001"):
        assert_no_wall_crossing(bad)
    for check in ALL[1:]:
        check(bad)
    # a region given by the caller: the upper half of the duct is too small for the good store
    with pytest.raises(AssertionError, match="outside the fluid region"):
        assert_no_wall_crossing(good, region=[[0, 0.001], [0.01, 0.001], [0.01, 0.002], [0, 0.002]])


def test_no_wall_crossing_fails_on_a_frame_particle_through_the_wall(good, tmp_path):
    t = tables(good)
    step = sorted(t["frames"])[1]
    fr = t["frames"][step]
    j = int(np.flatnonzero(fr["kind"].astype(str) == "fluid")[3])
    i = int(fr["id"].iloc[j])
    fr.loc[fr.index[j], "y"] = 0.0025
    bad = write(tmp_path / "bad", good, t)
    with pytest.raises(AssertionError, match=rf"fluid particles of the frames .*particle {i} at step {step} "):
        assert_no_wall_crossing(bad)
    assert_no_wall_crossing(bad, frames=False)


def test_age_rate_fails_on_a_jump(good, tmp_path):
    t = tables(good)
    k = fluid_row(good, t, 50)
    i, s = int(t["samples"].at[k, "id"]), int(t["samples"].at[k, "step"])
    s0 = int(t["samples"].at[k - 1, "step"])
    t["samples"].loc[k, "age"] += 1e-6
    bad = write(tmp_path / "bad", good, t)
    with pytest.raises(AssertionError, match=rf"age does not grow .*particle {i}: .*from step {s0} to {s} "):
        assert_age_rate(bad)
    assert_age_rate(bad, rtol=1e-2)


def test_exits_have_origins_fails_without_created_event(good, tmp_path):
    t = tables(good)
    ev = t["events"]
    exited = set(ev.loc[ev["event"] == "exited", "id"])
    created = ev[(ev["event"] == "created") & ev["id"].isin(exited)]
    i = int(created["id"].iloc[0])
    step = int(ev.loc[(ev["id"] == i) & (ev["event"] == "exited"), "step"].iloc[0])
    t["events"] = ev[~((ev["id"] == i) & (ev["event"] == "created"))].reset_index(drop=True)
    bad = write(tmp_path / "bad", good, t)
    with pytest.raises(AssertionError, match=rf"particle {i} exited at step {step} \(t = "):
        assert_exits_have_origins(bad)


def test_ids_unique_fails_on_duplicates(good, tmp_path):
    t = tables(good)
    step = sorted(t["frames"])[2]
    fr = t["frames"][step]
    t["frames"][step] = pd.concat([fr, fr.iloc[[7]]], ignore_index=True)
    dup_frame = int(fr["id"].iloc[7])
    bad = write(tmp_path / "frame", good, t)
    with pytest.raises(AssertionError, match=rf"frame step {step}: id\(s\) {dup_frame}$"):
        assert_ids_unique(bad)

    t = tables(good)
    t["particles"] = pd.concat([t["particles"], t["particles"].iloc[[5]]], ignore_index=True)
    i = int(t["particles"]["id"].iloc[5])
    with pytest.raises(AssertionError, match=rf"particles table lists id\(s\) {i} more than once"):
        assert_ids_unique(write(tmp_path / "particles", good, t))

    t = tables(good)
    row = t["samples"].iloc[[40]]
    t["samples"] = pd.concat([t["samples"], row], ignore_index=True)
    with pytest.raises(AssertionError, match=rf"particle {int(row['id'].iloc[0])} at step {int(row['step'].iloc[0])}"):
        assert_ids_unique(write(tmp_path / "samples", good, t))


def test_mass_ledger_fails_on_an_error_of_a_particle_mass(good, cavity, tmp_path):
    t = tables(good)
    m = float(t["particles"]["m"].iloc[0])
    g = t["globals"]
    step = int(g["step"].iloc[17])
    g.loc[17, "ledger_error"] = 0.6 * m
    bad = write(tmp_path / "bad", good, t)
    with pytest.raises(AssertionError, match=rf"half a particle mass .* 1 of 40 globals rows: step {step} "):
        assert_mass_ledger(bad)
    assert_mass_ledger(bad, atol=m)
    # a scene with openings whose globals lack the ledger still fails
    t = tables(good)
    t["globals"] = t["globals"].drop(columns=["ledger_error"])
    with pytest.raises(AssertionError, match=r"no 'ledger_error' column, but the scene has 2 opening\(s\) \(inlet"):
        assert_mass_ledger(write(tmp_path / "noledger", good, t))


def test_mass_ledger_of_a_closed_scene_checks_the_mass_stays(cavity, tmp_path):
    """Regression (issue 24): assert_mass_ledger failed on every closed scene ('globals have no ledger_error
    column'), so the README's plugin example failed with hemosph_scene = cavity.  A scene without openings has no
    ledger; its fluid mass and particle count must stay what they were, and it has no boundary events."""
    assert cavity.openings() == [] and "ledger_error" not in cavity.globals().columns
    assert_mass_ledger(cavity)
    # one globals row counts a particle fewer
    t = tables(cavity)
    step = int(t["globals"]["step"].iloc[5])
    t["globals"].loc[5, "n_fluid"] -= 1
    with pytest.raises(AssertionError, match=rf"closed scene .*n_fluid changes from 60 .* 1 of 12 globals rows: "
                                             rf"step {step} .*n_fluid 59"):
        assert_mass_ledger(write(tmp_path / "count", cavity, t))
    # a fluid particle lost from the second frame (the globals left as they were)
    t = tables(cavity)
    step = sorted(t["frames"])[1]
    fr = t["frames"][step]
    t["frames"][step] = fr.drop(index=fr.index[np.flatnonzero(fr["kind"].astype(str) == "fluid")[0]])
    m = float(fr["m"].iloc[0])
    bad = write(tmp_path / "lost", cavity, t)
    with pytest.raises(AssertionError, match=rf"fluid mass of the frames .* 1 of 2 frames: step {step} .*59 fluid "
                                             rf"particles, mass -{m:.6g} kg/m"):
        assert_mass_ledger(bad)
    assert_mass_ledger(bad, atol=1.5 * m)
    # a particle deleted in a scene that has nowhere to delete it
    t = tables(cavity)
    i = int(t["samples"]["id"].iloc[0])
    t["events"] = pd.DataFrame({"id": np.array([i], np.int64), "step": np.array([20], np.int64),
                                "t": np.array([0.02]), "event": np.array(["deleted"], dtype=object),
                                "x": np.array([0.5]), "y": np.array([0.5]), "opening": np.array([-1], np.int16)})
    with pytest.raises(AssertionError, match=rf"1 boundary event\(s\) in a scene without openings: particle {i} "
                                             "deleted at step 20"):
        assert_mass_ledger(write(tmp_path / "deleted", cavity, t))


# ---------------------------------------------------------------------------------------- fixtures
PLUGIN = "hemosph.app.pytest_plugin"
ROOT = Path(__file__).resolve().parents[1]


def _plugin_args():
    """-p PLUGIN unless the installed package's entry point registers it (an install older than the plugin module
    registers hemosph.app.testing, which holds no fixtures now)."""
    registered = any(ep.value == PLUGIN for ep in entry_points(group="pytest11"))
    quiet = ["-W", "ignore::pytest.PytestAssertRewriteWarning"]
    return quiet if registered else [*quiet, "-p", PLUGIN]


def test_pyproject_registers_the_plugin_module():
    """The pytest11 entry point names the plugin module, which holds the fixtures; the helpers module holds none."""
    import hemosph.app.pytest_plugin as plugin
    import hemosph.app.testing as helpers

    eps = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["entry-points"]["pytest11"]
    assert eps == {"hemosph": PLUGIN}
    for name in ("pytest_addoption", "hemosph_scene", "hemosph_t_end", "hemosph_store"):
        assert hasattr(plugin, name) and not hasattr(helpers, name), name


NO_PYTEST = """
import sys
sys.modules["pytest"] = None  # any import of pytest now raises ImportError
sys.modules["_pytest"] = None
import hemosph
from hemosph import testing
import hemosph.app.mainjob, hemosph.app.cli, analysis.report  # the run-time callers of the helpers
store = hemosph.open_store(testing.write_synthetic_store(sys.argv[1], "duct", n_samples=6, flush_every=3))
for check in (testing.assert_no_wall_crossing, testing.assert_age_rate, testing.assert_exits_have_origins,
              testing.assert_ids_unique, testing.assert_mass_ledger):
    check(store)
assert testing.__name__ == "hemosph.app.testing"
print("ok")
"""


def test_testing_helpers_need_no_pytest(tmp_path):
    """Regression: hemosph.app.testing imported pytest at the top, and mainjob, the notebooks and the benchmarks
    import it at run time; with pytest unimportable the helpers, mainjob, the CLI and the report must load and
    the assertions run."""
    res = subprocess.run([sys.executable, "-c", NO_PYTEST, str(tmp_path / "duct")], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-3000:]
    # the check can fail: the same script, importing the plugin module, does
    bad = subprocess.run([sys.executable, "-c", NO_PYTEST.replace("from hemosph import testing",
                                                                  "import hemosph.app.pytest_plugin"),
                          str(tmp_path / "duct2")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert bad.returncode != 0 and "pytest" in bad.stderr


@pytest.fixture
def fake_simulate(monkeypatch):
    """hemosph.simulate replaced by a writer of a synthetic store; records what it was asked to run."""
    calls = []

    def fake(scene, out=None, t_end=None, progress=None, **kw):
        calls.append({"scene": scene, "out": out, "t_end": t_end, "progress": progress})
        write_synthetic_store(out, "duct", n_samples=6, flush_every=3)

    monkeypatch.setattr(hemosph, "simulate", fake)
    return calls


INNER = """
from hemosph.app.testing import assert_ids_unique, assert_mass_ledger

def test_one(hemosph_store):
    assert hemosph_store.status == "finished"
    assert_ids_unique(hemosph_store)
    assert_mass_ledger(hemosph_store)

def test_two(hemosph_store, hemosph_scene):
    assert hemosph_store.samples().shape[0] > 0
"""


def test_hemosph_store_fixture_runs_the_default_scene_once(pytester, fake_simulate):
    pytester.makepyfile(INNER)
    res = pytester.runpytest(*_plugin_args())
    res.assert_outcomes(passed=2)
    assert len(fake_simulate) == 1  # session scope: one run for both tests
    call = fake_simulate[0]
    sc = call["scene"]
    assert sc.scene.name == "duct" and sc.numerics.dx == DEFAULT_OVERRIDES["numerics.dx"]
    assert sc.tracking.select == "all" and sc.tracking.interval == 0.005
    assert call["t_end"] == 0.05 and call["progress"] is False


def test_hemosph_store_fixture_ini_options(pytester, fake_simulate):
    pytester.makeini("[pytest]\nhemosph_scene = cavity\nhemosph_overrides =\n    numerics.dx=0.1\n"
                     "    fluid.nu=0.01\nhemosph_t_end = 0.02\n")
    pytester.makepyfile(INNER)
    pytester.runpytest(*_plugin_args()).assert_outcomes(passed=2)
    sc = fake_simulate[0]["scene"]
    assert sc.scene.name == "cavity" and sc.numerics.dx == 0.1 and sc.fluid.nu == 0.01
    assert sc.tracking.select == "none"  # with hemosph_scene set, the default overrides do not apply
    assert fake_simulate[0]["t_end"] == 0.02


def test_hemosph_scene_fixture_can_be_overridden(pytester, fake_simulate):
    pytester.makeconftest("""
import hemosph
import pytest

@pytest.fixture(scope="session")
def hemosph_scene():
    return hemosph.load_scene("duct", {"numerics.dx": 0.00025})
""")
    pytester.makepyfile(INNER)
    pytester.runpytest(*_plugin_args()).assert_outcomes(passed=2)
    assert fake_simulate[0]["scene"].numerics.dx == 0.00025


def test_synthetic_store_scene_records_its_shear_thresholds(good, cavity):
    """Regression: the synthetic stores integrate t_above_1 / t_above_2 with 1 and 2 Pa but their scene.toml did
    not say so, and analysis.shear.store_thresholds reported the solver's defaults, 10 / 150 Pa."""
    from analysis.shear import store_thresholds
    from hemosph.app.testing import TAU_THRESHOLDS

    for store in (good, cavity):
        assert store.scene()["tracking"]["thresholds"] == list(TAU_THRESHOLDS)
        assert store_thresholds(store) == TAU_THRESHOLDS
        s = store.samples(columns=["tau", "age", "t_above_1", "t_above_2"])
        for col, thr in zip(("t_above_1", "t_above_2"), store_thresholds(store)):
            np.testing.assert_array_equal(s[col], np.where(s["tau"] > thr, s["age"], 0.0))


def test_synthetic_stores_record_their_geometry(good, cavity):
    """The synthetic stores write geometry.json as a run does (derived from their scene, source 'synthetic')."""
    rec = good.geometry()
    assert good.manifest["geometry"] == "geometry.json" and rec["source"] == "synthetic"
    inlet, outlet = good.openings()
    assert (inlet["kind"], inlet["normal"], outlet["kind"], outlet["normal"]) == ("inlet", [1.0, 0.0], "outlet",
                                                                                  [-1.0, 0.0])
    assert inlet["law"]["u_peak"] == 0.1 and inlet["width"] == 0.002
    assert cavity.geometry()["openings"] == [] and cavity.geometry()["source"] == "synthetic"


HEAVY = ("numba", "numpy", "pandas", "pyarrow", "scipy", "matplotlib", "hemosph.run", "hemosph.io", "hemosph.setup",
         "hemosph.physics", "hemosph.config", "hemosph.app.testing", "analysis")
LOADED = """
import sys
import pytest  # a pytest session has it already
{imports}
heavy = {heavy!r}
print(" ".join(sorted(m for m in sys.modules if m in heavy or m.startswith(tuple(h + "." for h in heavy)))))
"""


def loaded_by(imports: str) -> set[str]:
    res = subprocess.run([sys.executable, "-c", LOADED.format(imports=imports, heavy=HEAVY)], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    return {m.split(".")[0] if not m.startswith("hemosph.") else ".".join(m.split(".")[:2]) for m in
            res.stdout.split()}


def test_loading_the_plugin_imports_nothing_heavy():
    """Regression (issue 24): the plugin, which pytest loads in every session of an environment with hemosph
    installed, imported hemosph.app.testing and the store at load (numpy, pandas, pyarrow: about half a second
    on every session, used or not).  Loading it now adds nothing but the hemosph package."""
    assert loaded_by("import hemosph.app.pytest_plugin") == set()
    # the check can fail: the helpers module loads what the plugin must not
    assert {"numpy", "pandas", "pyarrow", "hemosph.io"} <= loaded_by("import hemosph.app.testing")


def readme_plugin_example() -> tuple[str, str]:
    """The README's pytest-plugin example: the python block and the ini block after 'Tests on histories'."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.find("Tests on histories")
    assert start >= 0, "README.md has no 'Tests on histories' paragraph (the plugin example)"
    blocks = {}
    for lang in ("python", "ini"):
        m = re.compile(rf"^```{lang}\n(.*?)^```", re.S | re.M).search(text, start)
        assert m, f"README.md: no ```{lang} block after 'Tests on histories'"
        blocks[lang] = m.group(1)
    assert "def test_" in blocks["python"] and "hemosph_scene" in blocks["ini"], blocks
    return blocks["python"], blocks["ini"]


def test_readme_plugin_example_runs_on_the_duct_and_on_a_closed_cavity(pytester, compiled):
    """Regression (issue 24): the README's plugin example failed on a closed scene (hemosph_scene = cavity:
    assert_mass_ledger).  The example as the README prints it, on the real solver: the default scene (the duct,
    with openings; to t = 0.02 s instead of 0.05 s, a third of the cost, particles already in and out), then with
    the README's ini (the cavity, closed), beside a test that checks the cavity ran and one that fails."""
    code, ini = readme_plugin_example()
    pytester.makepyfile(test_readme=code)
    pytester.runpytest(*_plugin_args(), "-o", "hemosph_t_end=0.02").assert_outcomes(passed=1)
    pytester.makeini(ini)
    # not test_scene.py: the suite's own tests/test_scene.py is imported by that name in this process
    pytester.makepyfile(test_plugin_cavity="def test_cavity(hemosph_store):\n"
                                   "    assert hemosph_store.scene()['scene']['name'] == 'cavity'\n"
                                   "    assert hemosph_store.openings() == [] and len(hemosph_store.samples()) > 0\n"
                                   "def test_not_duct(hemosph_store):\n"
                                   "    assert hemosph_store.scene()['scene']['name'] == 'duct'\n")
    res = pytester.runpytest(*_plugin_args(), "-v")
    res.assert_outcomes(passed=2, failed=1)
    res.stdout.fnmatch_lines(["*test_plugin_cavity.py::test_not_duct FAILED*",  # collected before test_readme.py
                              "*test_readme.py::test_my_store PASSED*"])
