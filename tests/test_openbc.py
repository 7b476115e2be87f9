"""Open boundaries: the mass ledger, id uniqueness over creation and deletion, no wall crossing,
channel flow inlet to outlet, and reverse flow at an outlet."""

import numpy as np
import pytest

import hemosph
from hemosph.config.inflow import inlet_speed, inlet_volume
from hemosph.run.diagnostics import closest_fluid_pair
from hemosph.setup.particles import Kind


def test_inlet_waveforms():
    s = hemosph.load_scene("lv_simplified")
    assert inlet_speed(s.inlet, 0.0) == 0.0
    assert inlet_speed(s.inlet, 0.3) == pytest.approx(0.4)
    assert inlet_speed(s.inlet, 0.9) == pytest.approx(0.4)  # periodic
    assert inlet_speed(s.inlet, 0.15) == pytest.approx(0.4 * 0.75)
    # int_0^T U dt = 2/3 u_peak T for the parabolic pulse
    assert inlet_volume(s.inlet, 0.02, 0.0, 0.6) == pytest.approx(2 / 3 * 0.4 * 0.6 * 0.02, rel=1e-6)
    d = hemosph.load_scene("duct")
    assert inlet_speed(d.inlet, 0.0) == 0.0 and inlet_speed(d.inlet, 0.025) == pytest.approx(0.05)
    assert inlet_speed(d.inlet, 1.0) == pytest.approx(0.1)


@pytest.fixture(scope="module")
def duct(compiled):
    """The duct run to t = 0.6 s (six transit times L/U) with samples of the ledger."""
    scene = hemosph.load_scene("duct")
    sim = hemosph.Simulation(scene)
    seen_ids = set(sim.P.id.tolist())
    hist, slabs = [], []
    for t in np.arange(0.02, 0.6001, 0.02):
        sim.advance(t)
        P = sim.P
        if sim.t >= 0.4 - 1e-9:  # the developed flow: 11 instants 0.02 s apart
            f = (P.kind == Kind.fluid) & (P.x > 0.004) & (P.x < 0.009)
            slabs.append((P.y[f].copy(), P.u[f].copy()))
        assert P.id.size == np.unique(P.id).size  # ids unique at every moment
        seen_ids |= set(P.id.tolist())
        hist.append((sim.t, sim.ledger.mass_in, sim.ledger.mass_out, sim.fluid_mass(),
                     sim.ledger.error(sim.fluid_mass())))
    sim.slabs = slabs
    return scene, sim, np.array(hist), seen_ids


def test_mass_ledger_balances_exactly(duct):
    scene, sim, hist, _ = duct
    m = scene.fluid.rho0 * scene.numerics.dx**2
    assert np.all(np.abs(hist[:, 4]) < 1e-9 * m)  # to round-off, far below one particle mass
    assert sim.ledger.n_in > 100 and sim.ledger.n_out > 100  # fluid did go through


def test_ids_never_reused(duct):
    _, sim, _, seen = duct
    created = [e for e in sim.events if e[2] == "created"]
    ids = [e[0] for e in created]
    assert len(ids) == len(set(ids))
    assert sim.next_id == max(seen) + 1
    # fresh ids all come after the ids of the initial particles
    initial_max = sim.next_id - sim.ledger.created - 1
    assert len(ids) == sim.ledger.created and all(i > initial_max for i in ids)


def test_channel_flux_in_equals_flux_out(duct):
    scene, sim, hist, _ = duct
    # acoustic waves (c = 1.5 m/s over 10 mm) make the fluid mass breathe by ~1 %: compare over 0.4 s
    late = hist[hist[:, 0] >= 0.2 - 1e-9]
    q_in = (late[-1, 1] - late[0, 1]) / (late[-1, 0] - late[0, 0])
    q_out = (late[-1, 2] - late[0, 2]) / (late[-1, 0] - late[0, 0])
    assert q_out == pytest.approx(q_in, rel=0.01)
    # and the inflow is the prescribed one: U W rho0
    assert q_in == pytest.approx(0.1 * 0.002 * scene.fluid.rho0, rel=0.01)


def test_poiseuille_profile_develops(duct):
    """Downstream of the entrance the profile is the parabola u = 6 U y (H - y) / H^2.  Particle noise
    (RMS 3.5-6 % of the peak per particle at H = 10 dx) averages out over samples, so the test bounds
    the bias per tenth of the channel height, averaged over 11 instants (0.4-0.6 s).  The profile is
    slightly flat at this resolution: the two wall rows run above the parabola, the core below it
    (raising Morris' beta cap to 3 changes it by < 1 %).  Measured (2026-12-16, 11 instants): wall rows
    +7.2 % / +7.0 % of the peak (bottom / top), +8.3 % / +6.5 % after the pair loops' round-off changed
    (kernel scaled by 1/h instead of divided by h), single instants 5-12 %: the rows' mean moves by about
    1 % with round-off, so the wall rows are bounded as their average, at 10 %; rows inside, measured
    within 3.1 %, at 5 %.  Both bounds fail for a plug profile (+50 % at the walls) or a missing
    no-slip; the periodic Poiseuille test (H = 20 dx) holds the wall treatment to 2 %."""
    _, sim, _, _ = duct
    H, U = 0.002, 0.1
    dev = [[] for _ in range(10)]
    assert len(sim.slabs) == 11
    for y, u in sim.slabs:
        b = np.clip((y / H * 10).astype(int), 0, 9)
        for k in range(10):
            dev[k].extend(u[b == k] - 6 * U * y[b == k] * (H - y[b == k]) / H**2)
    bias = np.array([np.mean(d) for d in dev]) / (1.5 * U)
    assert np.all(np.abs(bias[1:9]) < 0.05), bias
    assert 0.0 < 0.5 * (bias[0] + bias[9]) < 0.10, bias
    assert bias[4] < 0  # core below, wall rows above: flat, not plug-like


def test_no_fluid_particle_crosses_a_wall(duct):
    scene, sim, _, _ = duct
    P = sim.P
    f = P.kind == Kind.fluid
    dx = scene.numerics.dx
    assert np.all(P.y[f] > -0.5 * dx) and np.all(P.y[f] < 0.002 + 0.5 * dx)
    assert np.all(P.x[f] > -0.5 * dx) and np.all(P.x[f] < 0.01 + 0.5 * dx)


@pytest.fixture(scope="module")
def lv_cycle(compiled):
    """The simplified LV at its default numerics (the stability map's cheapest safe setting) and a coarse
    spacing through one whole cycle, with the map's two measures recorded at every guard check."""
    scene = hemosph.load_scene("lv_simplified", {"numerics.dx": 0.0025})
    sim = hemosph.Simulation(scene)
    seen = {"drho": 0.0, "pair": np.inf}

    def watch(s):
        if s.step_count % 10 == 0 and s.nl is not None:  # (no list right after the openings resized the arrays)
            seen["drho"] = max(seen["drho"], s.max_density_variation)  # set by check_guards
            d, _, _ = closest_fluid_pair(s.P.x, s.P.y, s.P.kind, s.nl.offset, s.nl.index, s.period_x)
            seen["pair"] = min(seen["pair"], d / scene.numerics.dx)

    sim.advance(0.6, on_step=watch)
    return scene, sim, seen


def test_reverse_flow_at_the_outlet_keeps_the_ledger(lv_cycle):
    """The simplified LV at a coarse spacing through the deceleration: fluid comes back in through the
    outlet; nothing crashes, leaks or is invented."""
    scene, sim, _ = lv_cycle
    ev = [e for e in sim.events if e[5] == 1]
    assert any(e[2] == "entered" for e in ev), "expected reverse flow through the outlet"
    m = scene.fluid.rho0 * scene.numerics.dx**2
    assert abs(sim.ledger.error(sim.fluid_mass())) < 1e-9 * m
    assert np.unique(sim.P.id).size == sim.P.n


def test_lv_default_stays_on_the_safe_side_of_the_stability_map(lv_cycle):
    """validation/stability: c = 20 u_max, cfl = 0.375 keeps max |rho - rho0|/rho0 below 1 % and every
    fluid pair at least 0.5 dx apart over a whole cycle.  The map (to t = 0.45 s) for the default of
    2026-12-16 (p_b = 300 Pa with Fickian shifting): 0.55 % and 0.74 dx at 2.5 mm, 0.42 % and 0.73 dx at
    2 mm; measured over this whole cycle 0.55 % and 0.74 dx.  The default of 2026-12-17 (p_b = 0, the
    tensile control, the total pressure where fluid comes back in), over this whole cycle: 0.47 % and
    0.69 dx at 2.5 mm, 0.47 % and 0.68 dx at 2 mm; the same on Adami walls (the default since that
    evening): 0.56 % and 0.70 dx at 2.5 mm, 0.53 % and 0.71 dx at 2 mm.  The former default (p_b = 1000 Pa, no
    shifting) had a thin margin (0.51-0.54 dx, round-off sensitive); p_b = 100 Pa without shifting pairs
    particles (0.02 dx)."""
    _, _, seen = lv_cycle
    assert seen["drho"] < 0.01, f"max density variation {100 * seen['drho']:.2f} %"
    assert seen["pair"] >= 0.5, f"closest fluid pair {seen['pair']:.3f} dx"


@pytest.fixture(scope="module")
def lv_realistic_store(compiled, tmp_path_factory):
    """The realistic LV (its default numerics, particle shifting included) at a coarse 2.5 mm for 0.02 s of
    the E wave with every particle tracked."""
    scene = hemosph.load_scene("lv_realistic", {"numerics.dx": 0.0025, "tracking.select": "all",
                                                "tracking.interval": 0.002, "output.frame_interval": 0.005,
                                                "output.progress": False})
    assert scene.numerics.shifting == "fickian"
    out = tmp_path_factory.mktemp("lv_realistic") / "run"
    res = hemosph.simulate(scene, out=out, t_end=0.02)
    return res, hemosph.open_store(out)


def test_lv_realistic_runs_a_few_steps_into_a_store(lv_realistic_store):
    """End to end: the store opens and passes the history checks."""
    from hemosph.app import testing as T

    res, st = lv_realistic_store
    assert st.status == "finished" and res.steps > 100
    assert st.samples(columns=["step"]).step.nunique() >= 10
    assert st.globals()["mass_in"].iloc[-1] > 0  # the E wave has started filling
    T.assert_mass_ledger(st)
    T.assert_ids_unique(st)
    T.assert_no_wall_crossing(st)


def test_age_keeps_growing_through_an_outlet_excursion(lv_realistic_store):
    """Regression: particles next to the realistic LV's outlet flicker across its plane at start-up
    (fluid -> outlet buffer -> fluid, one step each, up to ~20 times in 2.5 ms at 2.5 mm) and their age
    stopped for every step in the buffer (6 of 9,008 sample pairs one dt short).  Age now grows in outlet
    buffers too, as analysis.residence counts a residence time from first entry to final exit."""
    from hemosph.app import testing as T

    res, st = lv_realistic_store
    ev = st.events()
    back = ev[(ev["event"] == "entered") & (ev["opening"] == 1)]
    assert len(back) > 0  # the excursions this test is about do happen
    T.assert_age_rate(st)


@pytest.mark.parametrize("inflow", ["static", "total"])
def test_outlet_buffer_holds_the_chosen_pressure(compiled, inflow):
    """outlet.inflow: a buffer column moving outwards holds p_out; one moving inwards (reverse flow) holds
    p_out with "static", the total pressure p_out (static p_out - rho0 u_n^2 / 2) with "total"."""
    scene = hemosph.load_scene("duct", {"outlet.inflow": inflow, "outlet.pressure": 50.0})
    sim = hemosph.Simulation(scene)
    op = [o for o in sim.openings if o.kind == Kind.outlet][0]
    sel = np.flatnonzero(sim.P.tag == op.index)
    un = np.where(np.arange(sel.size) % 2 == 0, 0.3, -0.2)  # inward (reverse flow) / outward
    sim.P.u[sel], sim.P.v[sel] = un * op.n[0], un * op.n[1]
    outlet = next(b for b in sim.open_boundaries if b.op is op)
    outlet.before_pressure(sim, sim.t)
    sim._pressure(sim.t)
    p_b = scene.numerics.background_pressure
    expect = 50.0 + p_b - (0.5 * scene.fluid.rho0 * np.maximum(un, 0.0) ** 2 if inflow == "total" else 0.0)
    assert np.allclose(sim.P.p[sel], expect, rtol=0, atol=1e-6)


def test_outlet_inflow_rejects_an_unknown_choice():
    with pytest.raises(hemosph.SceneError, match="inflow"):
        hemosph.load_scene("duct", {"outlet.inflow": "stagnation"})
