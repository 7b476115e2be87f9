"""The particle-noise floor and the accuracy of the engine's shear stress tau = mu sqrt(2 D':D') (issue 25, part 3).

Every tau here is the engine's own: the corrector's rates pass writes the Bonet-Lok corrected velocity gradient
and :func:`hemosph.run.diagnostics.accumulate_shear` turns it into tau (:func:`engine_tau` on a prescribed or
the current velocity field, or ``P.tau`` as the run left it).  Particles are disordered as in a real run: the
cavity's default (Fickian shifting, Adami walls) run for 0.5 s at Re = 100, or rings of particles in a disc.

* Rigid motion on the disordered set, prescribed (the operator's floor): translation gives tau = 0 exactly and
  rotation round-off only, since the corrected gradient reproduces every linear field (first-order
  consistency: L = A M for u = A r, so L M^-1 = A, whatever the disorder).
* Rigid motion as a run (the floor of a real run): fluid at rest on the disordered cavity set (translation: the
  momentum, continuity and shifting terms see only velocity differences and positions), and a disc of fluid
  in rigid rotation inside a rotating wall ring.  The exact tau is 0; what the engine reports is the noise.
  Its bound is the triangle inequality through the engine's own gradient: tau_a <= sqrt(2) mu ||M_a^-1||_2
  sum_b V_b |grad W_ab| |du_b - du_a| (du: the velocity minus the exact field), evaluated with numpy on the
  same state, so the floor is what the velocity noise implies and the operator adds nothing.
* Stokes' oscillating layer (tests/test_moving_walls.py's Stokes second problem): tau of every fluid particle
  against mu |du/dy| of the analytic profile at its height, the first row included.

The measured floors, in units of mu U / h (U: the flow's velocity scale, the one that sets c = c_factor U),
are in validation/shear_noise/summary.md (``python tests/test_shear_noise.py`` prints them) and are what
:data:`analysis.shear.NOISE_FLOOR` holds for the reports.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import hemosph
from hemosph.config.kinds import FLUID
from hemosph.physics.kernels import get as get_kernel

sys.path.insert(0, str(Path(__file__).parent))
from test_moving_walls import _rings, _stokes  # noqa: E402

CAVITY = {"numerics.dx": 0.025, "fluid.nu": 0.01, "tracking.select": "all", "numerics.threads": 1}
# the floors are per kernel, each with the numerics of the scenes that use it: the cavity's own (quartic) and the
# LV scenes' (geometries/lv_simplified.toml: Wendland C2, no background pressure, Sun's tensile control, the walls
# at the fluid's pressure, cfl 0.375; density diffusion, Fickian shifting, Adami walls and c = 20 U as the cavity)
NUMERICS = {"quartic": {"numerics.kernel": "quartic"},
            "wendland_c2": {"numerics.kernel": "wendland_c2", "numerics.background_pressure": 0.0,
                            "numerics.tensile_control": "sun2017", "numerics.wall_pressure": "extrapolated",
                            "numerics.cfl": 0.375}}
KERNELS = tuple(NUMERICS)
T_DISORDER = 0.5  # s of the lid-driven cavity (Re = 100, ~850 steps) before the particle set is used


def engine_tau(sim, u=None, v=None):
    """The engine's tau for the velocity (u, v) of every particle (default: the current one), on the current
    positions: the corrector's rates pass on a fresh neighbour list, then accumulate_shear with dt = 0."""
    P = sim.P
    if u is not None:
        P.u[:], P.v[:] = u, v
        P.uw[:], P.vw[:] = u, v
    sim._neighbors(force=True)
    sim._extrap_nl = None  # Adami's dummies: extrapolate their velocity afresh
    sim._pressure(sim.t)
    sim._eval_rates(sim.t, corrector=True)
    sim._shear(0.0)
    return P.tau.copy()


def _bulk(sim, inside):
    """Fluid particles whose kernel support (plus dx/2) lies wholly inside the fluid: ``inside(x, y, margin)``."""
    num = sim.scene.numerics
    margin = get_kernel(num.kernel).support(sim.h) + 0.5 * num.dx
    P = sim.P
    return (P.kind == FLUID) & inside(P.x, P.y, margin)


def _in_square(L):
    return lambda x, y, m: (x > m) & (x < L - m) & (y > m) & (y < L - m)


def tau_bound(sim, sel, du, dv):
    """sqrt(2) mu ||M_a^-1||_2 sum_b V_b |grad_a W_ab| |du_b - du_a| for the particles ``sel`` (every neighbour
    of theirs must be fluid: ``du`` of walls is not defined)."""
    P, h = sim.P, sim.h
    ker = get_kernel(sim.scene.numerics.kernel)
    tree = cKDTree(np.column_stack([P.x, P.y]))
    out = np.empty(np.count_nonzero(sel))
    V = P.m / P.rho
    for k, a in enumerate(np.flatnonzero(sel)):
        nb = np.array([b for b in tree.query_ball_point((P.x[a], P.y[a]), ker.support(h)) if b != a])
        assert np.all(P.kind[nb] == FLUID)
        rx, ry = P.x[nb] - P.x[a], P.y[nb] - P.y[a]
        r = np.hypot(rx, ry)
        dw = ker.dwdr(r, h)  # dW/dr <= 0; grad_a W_ab = dW/dr (r_a - r_b) / r
        gx, gy = -dw * rx / r, -dw * ry / r
        M = np.array([[np.sum(V[nb] * rx * gx), np.sum(V[nb] * rx * gy)],
                      [np.sum(V[nb] * ry * gx), np.sum(V[nb] * ry * gy)]])
        s = np.sum(V[nb] * np.abs(dw) * np.hypot(du[nb] - du[a], dv[nb] - dv[a]))
        out[k] = np.sqrt(2.0) * sim.rho0 * sim.nu * s / np.linalg.svd(M, compute_uv=False).min()
    return out


@pytest.fixture(scope="module")
def disordered(compiled):
    """The cavity's default run (shifting, Adami walls, quartic kernel) at Re = 100 for T_DISORDER: the particle
    set as a real run leaves it; (arrays, state) of its checkpoint, and the kernel."""
    return _disorder()


def _disorder(kernel="quartic"):
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {**CAVITY, **NUMERICS[kernel]}))
    sim.advance(T_DISORDER)
    arrays, state = sim.checkpoint_state()
    return {k: np.array(v) for k, v in arrays.items()}, state, kernel


def _restored(disordered, overrides=None):
    kernel = disordered[2]
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {**CAVITY, **NUMERICS[kernel], **(overrides or {})}))
    sim.restore(*disordered[:2])
    return sim


# --- rigid motion prescribed on the disordered set: the operator's floor --------------------------------
def test_rigid_translation_tau_is_zero_on_disordered_particles(disordered):
    sim = _restored(disordered)
    bulk = _bulk(sim, _in_square(sim.scene.geometry.length))
    tau = engine_tau(sim, np.full(sim.P.n, 1.0), np.zeros(sim.P.n))
    assert bulk.sum() > 500
    assert np.all(tau[bulk] == 0.0)  # velocity differences of equal numbers: exactly zero


def test_rigid_rotation_tau_is_roundoff_on_disordered_particles(disordered):
    """Bound 1e-12 mu Omega: the corrected gradient is exact for a linear field, so only round-off remains (a few
    dozen neighbour terms of relative error 1e-16 each, through a well-conditioned M); an operator without the
    correction errs by |M - I| ~ 1e-2 on this disorder.  Measured: p99 8e-16, max 1.2e-15 (relative)."""
    sim = _restored(disordered)
    L = sim.scene.geometry.length
    bulk = _bulk(sim, _in_square(L))
    P, Om = sim.P, 1.0
    tau = engine_tau(sim, -Om * (P.y - L / 2), Om * (P.x - L / 2))
    mu = sim.rho0 * sim.nu
    assert np.max(tau[bulk]) < 1e-12 * mu * Om, f"max tau = {np.max(tau[bulk]) / (mu * Om):.3g} mu Omega"
    # the same field's shear part alone (u = G y) is reproduced to round-off too: tau = mu G
    tau = engine_tau(sim, Om * (P.y - L / 2), np.zeros(P.n))
    assert np.max(np.abs(tau[bulk] / (mu * Om) - 1.0)) < 1e-12


# --- rigid motion as a run: the floor of a real run -----------------------------------------------------
def _traceless_tau(sim, sel):
    """mu sqrt(2 D':D') = mu sqrt((du/dx - dv/dy)^2 + (du/dy + dv/dx)^2), D' = D - (tr D / 2) I, from the gradient
    the engine's last rates pass wrote: what tau would read with the traceless strain rate (for the summary)."""
    a, b, c, d = (g[sel] for g in sim._L)
    return sim.rho0 * sim.nu * np.sqrt((a - d) ** 2 + (b + c) ** 2)


def _floor(samples, scale, kernel):
    """Statistics of tau / scale: median, mean, p99, max and the mean of (tau / scale)^(alpha/beta) (the dose's)."""
    from hemosph.run.diagnostics import GIERSIEPEN_EXPONENT

    t = np.concatenate(samples) / scale
    return {"median": float(np.median(t)), "mean": float(t.mean()), "p99": float(np.percentile(t, 99)),
            "max": float(t.max()), "dose_moment": float(np.mean(t**GIERSIEPEN_EXPONENT)), "n": t.size, "kernel": kernel}


def measure_at_rest(disordered):
    """Fluid at rest on the disordered cavity set (lid stopped, walls at rest, rho = rho0, c as before:
    numerics.u_max = 1 m/s), run 0.3 s; the engine's tau at 10 instants, with the bound of each particle."""
    sim = _restored(disordered, {"lid.u": 0.0, "numerics.u_max": 1.0})
    P = sim.P
    for a in (P.u, P.v, P.uw, P.vw):
        a[:] = 0.0
    P.rho[:] = sim.rho0
    sim._last_shift[:] = 0.0
    sim._pressure(sim.t)
    sim.rebuild_neighbors()
    L = sim.scene.geometry.length
    taus, ratios, traceless = [], [], []
    for k in range(10):
        sim.advance(sim.t + 0.03)
        bulk = _bulk(sim, _in_square(L))
        tau = engine_tau(sim)
        taus.append(tau[bulk])
        traceless.append(_traceless_tau(sim, bulk))
        if k % 3 == 2:
            ratios.append(tau[bulk] / tau_bound(sim, bulk, sim.P.u, sim.P.v))
    mu, U = sim.rho0 * sim.nu, 1.0
    kernel = sim.scene.numerics.kernel
    return (_floor(taus, mu * U / sim.h, kernel), np.concatenate(ratios), _floor(traceless, mu * U / sim.h, kernel))


#: at rest, only the cavity's numerics: with the LV scenes' (no background pressure) fluid at rho0 has p = 0
#: everywhere, so nothing moves and tau stays exactly 0 (no floor to measure; the rotating disc has its
#: centrifugal pressure field)
REST_KERNELS = ("quartic",)


@pytest.fixture(scope="module", params=REST_KERNELS)
def at_rest(request, disordered):
    return measure_at_rest(disordered if request.param == "quartic" else _disorder(request.param))


def test_noise_floor_of_fluid_at_rest_is_what_its_velocity_noise_implies(at_rest):
    floor, ratio, _ = at_rest
    assert np.all(ratio <= 1.0 + 1e-9), f"tau above its bound by {ratio.max():.4g}"
    assert floor["p99"] > 0  # the run does move: the floor is measured, not assumed


def _rotating_disc(R=1.0, n=16, nu=0.01, Om=1.0, kernel="quartic"):
    """A disc of n rings of fluid in rigid rotation (density at the centrifugal equilibrium p = rho0 Om^2 r^2/2)
    inside Adami dummy rings rotating with it (Rotation, no ramp)."""
    from hemosph.physics.motion import Rotation
    from hemosph.setup.builders import Layout
    from hemosph.setup.particles import Kind, Particles

    dx = R / n
    scene = hemosph.load_scene("cavity", {"numerics.dx": dx, "fluid.nu": nu, "numerics.u_max": Om * R,
                                          "numerics.threads": 1, "geometry.length": 2 * R, "lid.u": 0.0,
                                          "guards.penetration": False, "tracking.select": "all",
                                          **NUMERICS[kernel]})
    rho0, layers = scene.fluid.rho0, scene.numerics.wall_layers
    parts = []
    for (x, y, m), kind in ((_rings((np.arange(n) + 0.5) * dx, dx, rho0), Kind.fluid),
                            (_rings(R + (np.arange(layers + 1) + 0.5) * dx, dx, rho0), Kind.wall)):
        q = Particles.make(x, y, kind, rho0, 0.0)
        q.m[:] = m
        parts.append(q)
    P = Particles.concat(parts)
    f = P.kind == FLUID
    P.u[f], P.v[f] = -Om * P.y[f], Om * P.x[f]
    P.rho[f] = rho0 * (1.0 + Om**2 * (P.x[f] ** 2 + P.y[f] ** 2) / (2.0 * scene.c**2))  # the linear EOS
    lay = Layout(P, (-R, R, -R, R), 0.0, 0.0)
    lay.motions = [(P.id[~f].copy(), Rotation(0.0, 0.0, Om))]
    return hemosph.Simulation(scene, lay), R, Om


def measure_rotation(kernel="quartic"):
    """The rotating disc over its first period, the engine's tau sampled at 12 instants of [T/4, T]."""
    sim, R, Om = _rotating_disc(kernel=kernel)
    T = 2 * np.pi / Om

    def inside(x, y, m):
        return np.hypot(x, y) < R - m

    taus, ratios, verr, traceless = [], [], 0.0, []
    for k in range(12):
        sim.advance(T / 4 + (k + 1) * (3 * T / 4) / 12)
        bulk = _bulk(sim, inside)
        P = sim.P
        tau = engine_tau(sim)
        taus.append(tau[bulk])
        traceless.append(_traceless_tau(sim, bulk))
        du, dv = P.u + Om * P.y, P.v - Om * P.x
        verr = max(verr, float(np.max(np.hypot(du, dv)[P.kind == FLUID])) / (Om * R))
        if k % 4 == 3:
            ratios.append(tau[bulk] / tau_bound(sim, bulk, du, dv))
    scale = sim.rho0 * sim.nu * Om * R / sim.h
    kernel = sim.scene.numerics.kernel
    return _floor(taus, scale, kernel), np.concatenate(ratios), verr, _floor(traceless, scale, kernel)


@pytest.fixture(scope="module", params=KERNELS)
def rotating(request, compiled):
    return measure_rotation(request.param)


def test_noise_floor_of_rigid_rotation_is_what_its_velocity_noise_implies(rotating):
    floor, ratio, verr, _ = rotating
    assert np.all(ratio <= 1.0 + 1e-9), f"tau above its bound by {ratio.max():.4g}"
    assert floor["p99"] > 0 and verr < 0.1, (floor, verr)


def test_report_noise_floor_is_not_below_the_measured_floors(at_rest, rotating):
    """analysis.shear.NOISE_FLOOR (the reports' floor per kernel, in mu U / h) must not understate the measured
    ones (pytest pairs the two fixtures' kernels: every combination is checked against both)."""
    from analysis.shear import NOISE_FLOOR

    for floor, kernel in ((at_rest[0], at_rest[0]["kernel"]), (rotating[0], rotating[0]["kernel"])):
        nf = NOISE_FLOOR[kernel]
        for k in ("median", "mean", "p99", "dose_moment"):
            assert nf[k] >= floor[k], (kernel, k, nf, floor)


# --- Stokes' oscillating layer -----------------------------------------------------------------------------
def measure_stokes():
    """tests/test_moving_walls.py's Stokes second problem, tracked (tau computed): after 3 periods, the engine's
    tau against mu |du/dy| of the analytic profile at 20 instants of the fourth period."""
    from hemosph.config.kinds import GHOST, WALL
    from hemosph.physics.motion import Oscillation
    from hemosph.setup import builders

    H, dx, nu = 1e-3, 5e-5, 1e-6
    delta = H / 3
    omega = 2 * nu / delta**2
    a = 2 * dx
    U0 = a * omega
    scene = hemosph.load_scene("channel", {"numerics.wall": "adami", "fluid.body_force": [0.0, 0.0],
                                           "numerics.u_max": U0, "numerics.threads": 1, "tracking.select": "all"})
    lay = builders.build(scene)
    P = lay.particles
    bottom = np.flatnonzero(((P.kind == WALL) | (P.kind == GHOST)) & (P.y < 0))
    lay.motions = [(P.id[bottom].copy(), Oscillation(a, 0.0, omega))]
    sim = hemosph.Simulation(scene, lay)
    T = 2 * np.pi / omega
    sim.advance(3 * T)
    mu = sim.rho0 * nu
    eps = 1e-3 * delta
    rows = []
    for q in range(1, 21):
        sim.advance(3 * T + q * T / 20)
        f = sim.P.kind == FLUID
        y, tau = sim.P.y[f], sim.P.tau[f]
        dudy = (_stokes(H, delta, U0, omega, y + eps, sim.t) - _stokes(H, delta, U0, omega, y - eps, sim.t))
        rows.append((y, tau, mu * np.abs(dudy / (2 * eps))))
    tau_w = mu * U0 * np.sqrt(2) / delta  # the wall's shear-stress amplitude, |k| U0 mu
    return rows, tau_w, dx


@pytest.fixture(scope="module")
def stokes_tau(compiled):
    return measure_stokes()


def test_stokes_layer_tau_against_the_analytic_shear(stokes_tau):
    """Bound: 5 % of the wall's shear-stress amplitude mu U0 sqrt(2) / delta for every fluid particle, the first
    row (y = dx/2, next to the oscillating wall) included, at 20 instants of the fourth period; stated before the
    measurement from the velocity bound of tests/test_moving_walls.py (2 % of U0) over the grid scale.
    Measured: 4.6 % in the first row (tau there reads low: 0.886 of the amplitude against 0.929), 0.6 % in
    every other row."""
    rows, tau_w, dx = stokes_tau
    err = max(float(np.max(np.abs(t - want))) for _, t, want in rows) / tau_w
    first = max(float(np.max(np.abs(t - want)[y < dx])) for y, t, want in rows) / tau_w
    assert err < 0.05, f"max |tau - mu|du/dy|| = {err:.4f} of the wall amplitude (first row {first:.4f})"


# --- the report's stress statistics beside the floor --------------------------------------------------------
def test_report_shear_statistics_stand_beside_the_noise_floor(tmp_path):
    """The shear piece prints each statistic with the same statistic of the cohort's noise floors, and flags the
    figures at or below it; the floor is NOISE_FLOOR times the run's mu U / h."""
    import pandas as pd
    from test_resume import SET

    from analysis import report as R
    from analysis import shear

    run = tmp_path / "duct"  # a real run (its scene loads: the synthetic store's scene is too narrow to)
    hemosph.simulate(hemosph.load_scene("duct", SET), out=run, t_end=0.01, progress=False)
    fl = shear.noise_floor(run)
    sc = hemosph.load_scene(run / "scene.toml")
    assert fl["scale"] == pytest.approx(sc.fluid.rho0 * sc.fluid.nu * sc.u_max / sc.h, rel=1e-12)
    assert fl["tau_p99"] == pytest.approx(shear.NOISE_FLOOR[sc.numerics.kernel]["p99"] * fl["scale"], rel=1e-12)
    rep = R.make_report(run, tmp_path / "rep", progress=False, pieces=["shear"])
    st = pd.read_csv(rep.out / "shear_stats.csv", keep_default_na=False)
    assert {"floor median", "floor 95th percentile", "floor max", "below noise floor"} <= set(st.columns)
    assert len(st) > 0
    for r in st.to_dict("records"):
        if r["quantity"].startswith("residence"):
            assert r["below noise floor"] == ""  # no floor for a time
            continue
        flagged = set(r["below noise floor"].split(", ")) - {"none"}
        want = {k for k in ("median", "95th percentile", "max") if float(r[k]) <= float(r[f"floor {k}"])}
        assert flagged == want, r
    md = rep.summary.read_text()
    assert "Noise floor" in md and f"{fl['tau_p99']:.3g} Pa" in md
    # a store whose velocity scale cannot be told (the synthetic one's scene does not load, no c, h recorded)
    from hemosph.app.testing import write_synthetic_store

    syn = write_synthetic_store(tmp_path / "syn", "duct")
    rep = R.make_report(syn, tmp_path / "rep2", progress=False, pieces=["shear"])
    assert "Noise floor: not available" in rep.summary.read_text()


def test_floor_values_per_quantity():
    from analysis import shear

    fl = {"tau_mean": 0.02, "tau_p99": 0.05, "dose_rate": 1e-5}
    d = np.array([0.5, 2.0])
    assert np.allclose(shear.floor_values("sacc", fl, d), [0.01, 0.04])
    assert np.allclose(shear.floor_values("hi", fl, d), shear.hemolysis_index(1e-5 * d))
    assert np.allclose(shear.floor_values("tau_max", fl, d), 0.05)
    assert np.isnan(shear.floor_values("age", fl, d)).all()


def main():
    """Print the floors and errors (validation/shear_noise/summary.md)."""
    import time

    t0 = time.time()
    for kernel in KERNELS:
        cases = [(f"{kernel}, rigid rotation (disc)", measure_rotation, lambda k=kernel: k)]
        if kernel in REST_KERNELS:
            cases.insert(0, (f"{kernel}, at rest (disordered cavity set)", measure_at_rest,
                             lambda k=kernel: _disorder(k)))
        for name, fx, arg in cases:
            res = fx(arg())
            print(f"{name}: tau / (mu U / h): median {res[0]['median']:.3g}, mean {res[0]['mean']:.3g}, p99 "
                  f"{res[0]['p99']:.3g}, max {res[0]['max']:.3g}, mean of its power alpha/beta "
                  f"{res[0]['dose_moment']:.4g} over {res[0]['n']} samples; tau / bound max {res[1].max():.3g}, "
                  f"median {np.median(res[1]):.3g}"
                  + (f"; max |u - Omega x r| / (Omega R) {res[2]:.3g}" if len(res) > 3 else ""))
            tl = res[-1]
            print(f"  traceless D': median {tl['median']:.3g}, mean {tl['mean']:.3g}, p99 {tl['p99']:.3g}, "
                  f"max {tl['max']:.3g}; {time.time() - t0:.0f} s")
    rows, tau_w, dx = measure_stokes()
    err = max(float(np.max(np.abs(t - w))) for _, t, w in rows) / tau_w
    first = max(float(np.max(np.abs(t - w)[y < dx])) for y, t, w in rows) / tau_w
    print(f"Stokes layer: max |tau - mu |du/dy|| / tau_w = {err:.4f} (first row {first:.4f}); {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
