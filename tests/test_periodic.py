"""The periodic-state criterion (issue 25, hemosph.run.periodic): its metrics and noise floors on synthetic
frames whose answer is known (tier 1), the scene's checks, and a coarse beating-LV run that stops at its
periodic cycle, records the criterion in its store and resumes to the same rows (tier 4)."""

import shutil

import numpy as np
import pandas as pd
import pytest

import hemosph
from hemosph.config.scene import SceneError, load_scene
from hemosph.run.periodic import COLUMNS, PeriodicMonitor

N = 4000


def _feed(scene, amp, noise, cycles, seed=0, wobble=1e-4):
    """Frames of a solid-body-like rotation in the chamber's box whose amplitude follows amp(k) per cycle and
    whose particle velocities carry white noise of standard deviation ``noise`` (m/s)."""
    m = PeriodicMonitor(scene)
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-0.02, 0.02, N)
    y0 = rng.uniform(-0.08, 0.0, N)
    rows = []
    for k in range(cycles):
        for j in range(m.M):
            t = m.t0 + k * m.T + j * m.fi
            s = amp(k) * np.sin(2 * np.pi * j / m.M) / 0.04
            x, y = x0 + rng.normal(0, wobble, N), y0 + rng.normal(0, wobble, N)
            arr = {"id": np.arange(N), "kind": np.zeros(N, np.int8), "x": x, "y": y, "m": np.full(N, 4e-3),
                   "u": -s * (y + 0.04) + rng.normal(0, noise, N), "v": s * x + rng.normal(0, noise, N)}
            r = m.observe(k * m.M + j, t, arr)
            if r is not None:
                rows.append(r)
    return m, pd.DataFrame(rows)


@pytest.fixture(scope="module")
def scene():
    return load_scene("lv_beating", {"periodic.max_cycles": 6, "numerics.dx": 0.002})


def test_identical_noise_free_cycles_are_periodic_at_min_cycles(scene):
    m, df = _feed(scene, lambda k: 0.2, 0.0, 4, wobble=0.0)
    assert list(df.columns) == list(COLUMNS) and list(df["cycle"]) == [0, 1, 2, 3]
    assert df["field_diff"].iloc[1:].max() < 1e-12 and df["ke_change"].iloc[1:].max() < 1e-12
    assert df["centre_shift"].iloc[1:].max() < 1e-12
    # min_cycles = 3 (the default): cycle 1 passes every test but the state is declared at cycle 2
    assert df["passes"].iloc[1] == "ke,gamma_pos,gamma_neg,centre,field" and not df["converged"].iloc[1]
    assert m.converged_cycle == 2 and m.stop_time(np.inf) == pytest.approx(m.t0 + 3 * m.T)


def test_a_decaying_transient_is_measured_and_holds_the_run(scene):
    m, df = _feed(scene, lambda k: 0.2 * (1 + 0.3 * np.exp(-k)), 0.0, 6, wobble=0.0)
    g = [1 + 0.3 * np.exp(-k) for k in range(6)]
    expect = [abs(g[k] ** 2 - g[k - 1] ** 2) / g[k] ** 2 for k in range(1, 6)]
    assert np.allclose(df["ke_change"].iloc[1:], expect, rtol=1e-9)  # KE ~ amplitude^2, exactly
    assert np.allclose(df["field_diff"].iloc[1:], [abs(g[k] - g[k - 1]) / g[k] for k in range(1, 6)], rtol=1e-9)
    first = next(k for k in range(1, 6) if expect[k - 1] <= scene.periodic.integral_tol)
    assert m.converged_cycle == max(first, 2)  # not before the kinetic energy settles within its tolerance


def test_the_noise_floor_matches_the_particle_noise_and_excuses_only_it(scene):
    sigma = 0.01
    m, df = _feed(scene, lambda k: 0.2, sigma, 4)
    # analytic: a cell mean of n particles has variance sigma^2 / n per component; two cycles' difference
    # twice that, over both components -> floor^2 = sum_cells 4 sigma^2 / n / sum |u|^2 (over the frames)
    c = m.cell
    cells = m.cycles[3][5][0].count
    n_mean = np.mean(cells[cells > 0])
    ratio = df["field_floor"].iloc[1:] / df["field_diff"].iloc[1:]
    assert ratio.between(0.8, 1.25).all()  # identical cycles: the difference is the noise, and the floor says so
    assert df["converged"].iloc[2] and m.converged_cycle == 2
    assert n_mean == pytest.approx(N / (0.04 * 0.08) * c * c, rel=0.25)
    # a real change of 10 % of the flow stands out of a floor of 4 %: not excused, neither in the field nor
    # in the kinetic energy (21 %)
    m2, df2 = _feed(scene, lambda k: 0.2 * (1.1 if k % 2 else 1.0), sigma, 4)
    assert (df2["field_diff"].iloc[1:] > scene.periodic.noise_factor * df2["field_floor"].iloc[1:]).all()
    assert not any("field" in p or "ke" in p for p in df2["passes"].iloc[1:])
    assert m2.converged_cycle is None


def test_scene_checks_of_the_criterion():
    with pytest.raises(SceneError, match="periodic.max_cycles > 0 needs a cyclic scene"):
        load_scene("cavity", {"periodic.max_cycles": 3})
    with pytest.raises(SceneError, match="output.frame_interval = 0.03 s must divide motion.period"):
        load_scene("lv_beating", {"periodic.max_cycles": 3, "output.frame_interval": 0.03})
    with pytest.raises(SceneError, match=r"periodic.max_cycles = 3 must be >= periodic.min_cycles = 4"):
        load_scene("lv_beating", {"periodic.max_cycles": 3, "periodic.min_cycles": 4})
    with pytest.raises(SceneError, match="periodic.min_cycles must be >= 2"):
        load_scene("lv_beating", {"periodic.min_cycles": 1})
    s = load_scene("lv_beating", {"periodic.max_cycles": 5})
    assert s.end_time == pytest.approx(s.motion.settle + 5 * s.motion.period)
    assert load_scene("lv_beating").end_time == load_scene("lv_beating").run.t_end  # off: run.t_end
    assert load_scene("lv_realistic", {"periodic.max_cycles": 4}).end_time == pytest.approx(3.2)


def test_simulate_without_a_store_refuses_the_criterion():
    s = load_scene("lv_beating", {"numerics.dx": 0.003, "periodic.max_cycles": 2, "periodic.min_cycles": 2})
    with pytest.raises(ValueError, match="periodic.max_cycles > 0 compares the frames a store records"):
        hemosph.simulate(s, progress=False)


@pytest.fixture(scope="module")
def periodic_run(tmp_path_factory):
    """lv_beating at 3 mm, a short settling, tolerances loose enough that cycle 1 is periodic."""
    out = tmp_path_factory.mktemp("periodic") / "run"
    s = load_scene("lv_beating", {"numerics.dx": 0.003, "motion.settle": 0.02, "periodic.max_cycles": 3,
                                  "periodic.min_cycles": 2, "periodic.field_tol": 0.9, "periodic.integral_tol": 0.9,
                                  "periodic.centre_tol": 100.0, "output.checkpoint_interval": 0.3,
                                  "output.progress": False})
    res = hemosph.simulate(s, out=out, progress=False)
    return s, out, res


def test_a_periodic_run_stops_at_the_end_of_its_periodic_cycle(periodic_run):
    s, out, res = periodic_run
    assert res.status == "finished" and res.periodic_cycle == 1
    t_stop = s.motion.settle + 2 * s.motion.period
    assert t_stop - 1e-9 <= res.t < t_stop + 0.01 and s.end_time == pytest.approx(s.motion.settle + 3 * s.motion.period)
    st = hemosph.open_store(out)
    tab = st.table("periodic")
    assert list(tab["cycle"]) == [0, 1] and list(tab["converged"]) == [False, True]
    assert tab["frames"].tolist() == [40, 40] and np.isfinite(tab["field_floor"].iloc[1])
    log = (out / "run.log").read_text()
    assert "periodic state: cycle 1 against 0" in log and "the run stops at t = 1.62 s" in log


def test_a_resumed_periodic_run_records_the_same_criterion(periodic_run, tmp_path):
    s, out, _ = periodic_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "writer.lock").unlink(missing_ok=True)
    res = hemosph.simulate(s, out=copy, resume=True, progress=False)
    assert res.resumed_from is not None and res.periodic_cycle == 1
    a = hemosph.open_store(out).table("periodic")
    b = hemosph.open_store(copy).table("periodic")
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


def test_the_report_plots_the_criterion_and_names_the_periodic_cycle(periodic_run, tmp_path):
    from analysis.report import make_report

    _, out, _ = periodic_run
    rep = make_report(out, tmp_path / "rep", pieces=["periodic_state"], progress=False)
    piece = rep.pieces[0]
    assert piece.status == "done", piece.reason
    assert (tmp_path / "rep" / "periodic_state.png").stat().st_size > 1000
    tab = pd.read_csv(tmp_path / "rep" / "periodic_state.csv")
    assert {"field_diff_threshold", "centre_shift_threshold"} <= set(tab.columns)
    assert tab["field_diff_threshold"].iloc[1] == pytest.approx(max(0.9, 2.0 * tab["field_floor"].iloc[1]))
    assert "periodic from cycle 1" in piece.markdown and "analyse cycle 1" in piece.markdown
