"""The beating ventricle (issue 21): the cardiac cycle's contraction law, the LV kinematics, the valves'
schedule and scene checks (tiers 1 and 4), and a short coarse run of ``lv_beating`` through its first valve
switch with its volume ledger."""

import numpy as np
import pytest

import hemosph
from hemosph.config import cardiac
from hemosph.config.scene import SceneError, load_scene
from hemosph.physics.motion import LVContraction, taper_weight
from hemosph.setup.beating import mean_taper_weight
from hemosph.setup.polygons import polygon_area


@pytest.fixture(scope="module")
def cycle():
    return load_scene("lv_beating").motion


def test_contraction_is_c1_periodic_and_between_0_and_1(cycle):
    ts = np.linspace(0.0, 2 * cycle.period, 16001)
    c, dc, ddc = np.array([cardiac.contraction(cycle, t) for t in ts]).T
    assert c.min() >= -1e-15 and c.max() <= 1 + 1e-15
    assert np.allclose(np.gradient(c, ts), dc, atol=2e-3 * np.abs(dc).max())
    assert np.allclose(np.gradient(dc, ts), ddc, atol=2e-2 * np.abs(ddc).max())
    t_c = cardiac.cycle_start(cycle, 0)
    assert t_c == cycle.settle and np.all(c[ts < t_c] == 0.0)  # at rest while settling
    for name, t0, t1 in cardiac.phase_bounds(cycle):  # the rate vanishes at every phase boundary (C^1)
        for t in (t_c + t0, t_c + t1):
            for e in (1e-9, -1e-9):
                assert abs(cardiac.contraction(cycle, t + e)[1]) < 1e-6, (name, t)
    assert cardiac.contraction(cycle, t_c)[0] == 0.0  # end diastole at the cycle's start
    k = (ts >= t_c) & (ts + cycle.period <= ts[-1])
    assert np.allclose(c[k], np.interp(ts[k] + cycle.period, ts, c), atol=1e-9)  # periodic


def test_e_wave_carries_its_fraction_of_the_filling(cycle):
    b = {n: (t0, t1) for n, t0, t1 in cardiac.phase_bounds(cycle)}
    c = lambda t: cardiac.contraction(cycle, cycle.settle + t)[0]  # noqa: E731
    filled_e = c(b["e_wave"][0]) - c(b["e_wave"][1])
    filled_a = c(b["a_wave"][0]) - c(b["a_wave"][1] - 1e-12)
    assert filled_e == pytest.approx(cycle.e_fraction) and filled_e + filled_a == pytest.approx(1.0)


def test_valve_schedule(cycle):
    b = {n: cycle.settle + 0.5 * (t0 + t1) for n, t0, t1 in cardiac.phase_bounds(cycle)}
    expect = {"ivc": (False, False), "ejection": (False, True), "ivr": (False, False), "e_wave": (True, False),
              "diastasis": (True, False), "a_wave": (True, False)}
    for name, (mitral, aortic) in expect.items():
        for k in (0, 2):
            t = b[name] + k * cycle.period
            assert cardiac.valve_open(cycle, "mitral", t) == mitral and cardiac.valve_open(cycle, "aortic", t) == aortic
    assert not cardiac.valve_open(cycle, "mitral", 0.5 * cycle.settle)  # both shut while settling
    assert not cardiac.valve_open(cycle, "aortic", 0.5 * cycle.settle)
    sw = cardiac.switch_times(cycle, cycle.settle + cycle.period)
    assert [(v, o) for _, v, o in sw] == [("aortic", True), ("aortic", False), ("mitral", True), ("mitral", False)]


def test_mean_taper_weight_of_a_rectangle():
    """W over [-1, 1] x [-L, 0] with taper depth d: (1/L) (int_0^d sin^2(pi s / (2 d)) ds + L - d) = 1 - d/(2L)."""
    L, d = 0.08, 0.02
    rect = np.array([[1.0, 0.0], [-1.0, 0.0], [-1.0, -L], [1.0, -L]])
    assert mean_taper_weight(rect, 0.0, d) == pytest.approx(1 - d / (2 * L), rel=1e-6)
    assert taper_weight(np.array([0.0, 0.01, -d, -1.0]), 0.0, d).tolist() == [0.0, 0.0, 1.0, 1.0]


@pytest.fixture(scope="module")
def lv_motion(cycle):
    from geometries.lv_beating import build_outline

    g = build_outline()
    o = g["outline"]
    A = polygon_area(o)
    return LVContraction(cycle, cycle.axis_x, 0.0, A, mean_taper_weight(o, 0.0, cycle.taper)), o


def test_lv_kinematics_area_follows_the_cycle(lv_motion, cycle):
    """The mapped end-diastolic outline's area is A_ED (1 - EF c(t)) (within the outline's 0.5 mm
    discretisation of the mapped curve), and the short-axis shortening is in the healthy band."""
    motion, o = lv_motion
    assert 0.25 <= motion.k_s <= 0.45  # fractional shortening, Lang et al. 2015
    for t in cycle.settle + np.linspace(0.0, cycle.period, 17):
        x, y = motion.state(o[:, 0], o[:, 1], t)[:2]
        assert polygon_area(np.column_stack([x, y])) == pytest.approx(motion.area(t), rel=2e-5)
    es = cycle.settle + cardiac.phase_bounds(cycle)[1][2]
    assert motion.area(es) == pytest.approx(motion.area_ed * (1 - cycle.ejection_fraction))
    # the base stays where it is
    base = np.abs(o[:, 1]) < 1e-12
    x, y = motion.state(o[base, 0], o[base, 1], es)[:2]
    assert np.array_equal(x, o[base, 0]) and np.array_equal(y, o[base, 1])


def test_lv_kinematics_derivatives(lv_motion, cycle):
    motion, o = lv_motion
    X, Y = o[::7, 0], o[::7, 1]
    e = 1e-6
    for t in cycle.settle + np.array([0.07, 0.15, 0.45, 0.75]):  # ejection, E and A filling: the walls move
        _, _, u, v, ax, ay, J = motion.state(X, Y, t)
        xp, yp, up, vp = motion.state(X, Y, t + e)[:4]
        xm, ym, um, vm = motion.state(X, Y, t - e)[:4]
        sv, sa = max(np.abs(u).max(), np.abs(v).max()), max(np.abs(ax).max(), np.abs(ay).max())
        assert sv > 0 and sa > 0
        assert np.allclose((xp - xm) / (2 * e), u, atol=1e-6 * sv)
        assert np.allclose((yp - ym) / (2 * e), v, atol=1e-6 * sv)
        assert np.allclose((up - um) / (2 * e), ax, atol=1e-4 * sa)
        assert np.allclose((vp - vm) / (2 * e), ay, atol=1e-4 * sa)
    # the area rate from the kinematics equals the law's
    t = cycle.settle + 0.1
    a0, a1 = motion.area(t - e), motion.area(t + e)
    assert (a1 - a0) / (2 * e) == pytest.approx(motion.area_rate(t), rel=1e-6)


@pytest.mark.parametrize("over,match", [
    ({"motion.ejection": 0.3}, r"must add up to motion.period = 0.8"),
    ({"numerics.wall": "morris"}, r"needs numerics.wall = \"adami\""),
    ({"inlet.waveform": "table", "inlet.t_table": [0, 1], "inlet.u_table": [0, 1], "inlet.period": 0.8},
     r"sets the mitral inflow"),
    ({"motion.ejection_fraction": 1.5}, r"motion.ejection_fraction"),
    ({"motion.e_fraction": 0.0}, r"motion.e_fraction"),
])
def test_inconsistent_beating_scenes_are_refused(over, match):
    with pytest.raises(SceneError, match=match):
        load_scene("lv_beating", over)


def test_beating_needs_a_short_axis_shortening_in_range(compiled):
    scene = load_scene("lv_beating", {"motion.ejection_fraction": 0.75, "motion.long_axis": 0.0})
    with pytest.raises(ValueError, match="short-axis shortening"):
        hemosph.Simulation(scene)


@pytest.fixture(scope="module")
def beating_run(compiled, tmp_path_factory):
    """lv_beating at 2 mm to t = 0.12 s: a short settling (0.02 s; the fluid laid dx/2 from the walls starts
    at rest in equilibrium with p_b = 0), the isovolumic contraction and the first 0.06 s of the ejection."""
    out = tmp_path_factory.mktemp("beat") / "run"
    scene = load_scene("lv_beating", {"numerics.dx": 0.002, "numerics.threads": 1, "tracking.select": "all",
                                      "tracking.interval": 0.01, "output.frame_interval": 0.05,
                                      "output.globals_interval": 0.005, "motion.settle": 0.02})
    res = hemosph.simulate(scene, out=out, t_end=0.12, progress=False)
    return res, hemosph.open_store(out), scene


def test_beating_run_opens_the_aortic_valve_at_the_end_of_the_isovolumic_contraction(beating_run):
    res, st, scene = beating_run
    assert st.status == "finished"
    ev = st.events()
    valves = ev[ev.event.isin(["opened", "closed"])]
    assert list(valves.event) == ["opened"] and int(valves.opening.iloc[0]) == 1  # the outlet: aortic
    t_open = float(valves.t.iloc[0])
    m = scene.motion
    assert m.settle + m.ivc <= t_open < m.settle + m.ivc + 1e-3
    g = st.globals()
    assert g.mass_out.iloc[-1] > 0  # ejecting
    assert (g[g.t < t_open].mass_out == 0).all()
    assert np.abs(g.ledger_error).max() < 1e-9  # the mass ledger: exact


def test_beating_walls_rest_while_settling_and_follow_the_law_after(beating_run):
    _, st, scene = beating_run
    f0, f1 = st.frame(0), st.frames()
    last = st.frame(int(f1.step.iloc[-1]))
    w0 = f0[f0.kind.astype(str).isin(["wall", "ghost"])].set_index("id")
    w1 = last[last.kind.astype(str).isin(["wall", "ghost"])].set_index("id")
    moved = np.hypot(w1.x - w0.x.reindex(w1.index), w1.y - w0.y.reindex(w1.index))
    assert moved.max() > 0.5 * scene.numerics.dx * 0.1  # they moved (by ~0.1 s of ejection)
    g = st.globals()
    settle = g[g.t <= scene.motion.settle]
    assert np.ptp(settle.volume_chamber) == 0.0


def test_beating_volume_ledger(beating_run):
    """The fluid fills the chamber: V_f / A_c (``volume_fluid`` / ``volume_chamber``, the chamber inside its
    no-slip surface) stays near its start while the chamber contracts.  Measured at 2 mm over the first 0.06 s
    of the ejection: 0.988 -> 0.999 (+1.1 %: the fluid moves into the band along the walls as the pressure rises in the
    ejection; 0.8 % over the first cycle at 1 mm, validation/lv_beating).  Bound 1.5 % at 2 mm; a mitral or
    motion law off by its band correction or by the taper would be off by 3-10 %."""
    _, st, _ = beating_run
    g = st.globals()
    r = g.volume_fluid / g.volume_chamber
    assert np.ptp(r) < 0.015, f"V_f / A_c from {r.min():.4f} to {r.max():.4f}"
    assert g.volume_chamber.iloc[-1] < g.volume_chamber.iloc[0]
