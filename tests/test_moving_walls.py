"""Moving walls (issue 21, part 1): the motion laws' analytic derivatives (tier 1), the moving wall set's
bookkeeping (ids followed through the cell reordering, restore), and three flows with analytic solutions
(tier 3): Stokes' second problem, a piston pushing fluid out of a channel, circular Couette flow.

Each flow runs a few thousand steps on a few thousand particles with the Adami treatment (the only one
that moving walls support; :mod:`hemosph.run.boundaries.moving`)."""

import numpy as np
import pytest

import hemosph
from hemosph.config.kinds import GHOST, INLET, WALL
from hemosph.physics.motion import Oscillation, Rotation, Translation, smooth_ramp
from hemosph.setup import builders
from hemosph.setup.builders import Layout
from hemosph.setup.particles import Kind, Particles

LAWS = [Oscillation(2e-4, -1e-4, 30.0), Translation(0.05, -0.02, t_ramp=0.04), Translation(0.05, 0.0),
        Rotation(1e-3, -2e-3, 40.0, t_ramp=0.05)]


@pytest.mark.parametrize("law", LAWS, ids=lambda m: type(m).__name__)
def test_motion_velocity_and_acceleration_are_the_derivatives_of_the_position(law):
    rng = np.random.default_rng(3)
    X, Y = rng.uniform(-1e-3, 1e-3, 20), rng.uniform(-1e-3, 1e-3, 20)
    e = 1e-6
    for t in (0.002, 0.013, 0.03, 0.07):  # inside and after the ramps: central differences, O(e^2)
        x, y, u, v, ax, ay, J = law.state(X, Y, t)
        xp, yp, up, vp = law.state(X, Y, t + e)[:4]
        xm, ym, um, vm = law.state(X, Y, t - e)[:4]
        h = 2 * e
        scale_v = max(np.max(np.abs(u)), np.max(np.abs(v)), 1e-3)
        scale_a = max(np.max(np.abs(ax)), np.max(np.abs(ay)), 1.0)
        assert np.allclose((xp - xm) / h, u, atol=1e-5 * scale_v)
        assert np.allclose((yp - ym) / h, v, atol=1e-5 * scale_v)
        assert np.allclose((up - um) / h, ax, atol=1e-4 * scale_a)
        assert np.allclose((vp - vm) / h, ay, atol=1e-4 * scale_a)
        assert np.all(J == 1.0)


def test_smooth_ramp_is_c1_and_its_integral_matches():
    tr = 0.04
    ts = np.linspace(0.0, 0.1, 2001)
    s = np.array([smooth_ramp(t, tr)[0] for t in ts])
    S = np.array([smooth_ramp(t, tr)[2] for t in ts])
    assert smooth_ramp(0.0, tr)[:2] == (0.0, 0.0) and smooth_ramp(tr, tr)[:2] == (1.0, 0.0)  # zero rate at both ends
    trap = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(ts))])
    assert np.max(np.abs(trap - S)) < 1e-7
    assert smooth_ramp(0.5, 0.0) == (1.0, 0.0, 0.5)  # no ramp: an impulsive start


def test_moving_walls_refuse_the_morris_treatment(compiled):
    scene = hemosph.load_scene("channel", {"numerics.wall": "morris"})
    lay = builders.build(scene)
    P = lay.particles
    lay.motions = [(P.id[P.kind == WALL][:3], Translation(1e-5, 0.0))]
    with pytest.raises(ValueError, match="adami"):
        hemosph.Simulation(scene, lay)


# --- Stokes' second problem ----------------------------------------------------------------------------
def _stokes(H, delta, U0, omega, y, t):
    """Plane channel, the wall y = 0 oscillating in its plane at u_w = U0 cos(omega t), the wall y = H at
    rest: the periodic solution u = Re[U0 e^{i omega t} sinh(k (H - y)) / sinh(k H)], k = (1 + i) / delta,
    delta = sqrt(2 nu / omega) (Stokes 1851; Landau & Lifshitz, Fluid Mechanics, sec. 24)."""
    k = (1 + 1j) / delta
    return np.real(U0 * np.exp(1j * omega * t) * np.sinh(k * (H - y)) / np.sinh(k * H))


@pytest.fixture(scope="module")
def stokes(compiled):
    H, dx, nu = 1e-3, 5e-5, 1e-6
    delta = H / 3  # 6.7 particles per penetration depth
    omega = 2 * nu / delta**2
    a = 2 * dx  # the wall travels +-2 dx
    U0 = a * omega
    scene = hemosph.load_scene("channel", {"numerics.wall": "adami", "fluid.body_force": [0.0, 0.0],
                                           "numerics.u_max": U0, "numerics.threads": 1})
    lay = builders.build(scene)
    P = lay.particles
    bottom = np.flatnonzero(((P.kind == WALL) | (P.kind == GHOST)) & (P.y < 0))
    ids, X0 = P.id[bottom].copy(), P.x[bottom].copy()
    lay.motions = [(ids, Oscillation(a, 0.0, omega))]
    sim = hemosph.Simulation(scene, lay)
    T = 2 * np.pi / omega
    sim.advance(3 * T)  # the start-up transient decays as exp(-pi^2 nu t / H^2): e^-8 after 3 periods
    errs, wall_err = [], 0.0
    for q in range(1, 21):
        sim.advance(3 * T + q * T / 20)
        f = sim.fluid()
        errs.append(np.max(np.abs(f["u"] - _stokes(H, delta, U0, omega, f["y"], sim.t))) / U0)
        P = sim.P
        order = np.argsort(P.id)
        slots = order[np.searchsorted(P.id, ids, sorter=order)]
        wall_err = max(wall_err, np.max(np.abs(P.x[slots] - (X0 + a * np.sin(omega * sim.t)))))
    return np.array(errs), wall_err, dx


def test_stokes_second_problem_profile_over_a_period(stokes):
    """Bound: 2 % of the wall's velocity amplitude at 20 instants of the fourth period.  Measured: 1.0 %
    at 6.7 particles per penetration depth delta (1.7 % at 5: second order in dx / delta)."""
    errs, _, _ = stokes
    assert errs.max() < 0.02, f"max error {errs.max():.4f} U0 over the period"


def test_stokes_wall_particles_follow_their_prescribed_path(stokes):
    _, wall_err, dx = stokes
    assert wall_err < 1e-12 * dx + 1e-15


# --- the piston -----------------------------------------------------------------------------------
def test_piston_outflow_equals_its_swept_volume(compiled):
    """The duct with its inlet replaced by a piston (the inlet's buffer particles made a wall block moving
    at V along the axis, C^1 ramp over t_r = 0.04 s, ~2 acoustic transits of the duct): the flux through
    the last 3 mm before the outlet, Q = sum_a V_a u_a / l over the fluid particles of that strip (the SPH
    estimate of the mean of int u dy over its cross-sections), averaged over t in [1.25, 3.25] t_r while
    the piston moves at V, against V times the piston's width (the 9 fluid rows it spans: the vessel layout
    puts wall particles on the outline, so fluid and Adami's no-slip planes lie dx/2 inside each side
    wall).  Measured: 1.0032 (1.0003 over the strip 6-9 mm).  Bound 1 %."""
    V, dx = 0.05, 0.0002
    scene = hemosph.load_scene("duct", {"numerics.wall": "adami", "numerics.threads": 1, "numerics.dx": dx,
                                         "numerics.u_max": 2 * V, "tracking.select": "none"})
    lay = builders.build(scene)
    P = lay.particles
    piston = np.flatnonzero(P.kind == INLET)
    rows = np.unique(np.round(P.y[piston] / dx)).size
    P.kind[piston] = WALL
    P.tag[piston] = -1
    lay.openings = [op for op in lay.openings if op.kind != INLET]
    t_r = 0.04
    lay.motions = [(P.id[piston], Translation(V, 0.0, t_ramp=t_r))]
    sim = hemosph.Simulation(scene, lay)
    sim.advance(1.25 * t_r)
    qs = []
    x_lo, x_hi = 0.007, 0.010
    while sim.t < 3.25 * t_r:
        sim.advance(sim.t + 0.002)
        Q = sim.P
        sel = (Q.kind == Kind.fluid) & (Q.x > x_lo) & (Q.x < x_hi)
        qs.append(np.sum(Q.m[sel] / Q.rho[sel] * Q.u[sel]) / (x_hi - x_lo))
    ratio = np.mean(qs) / (V * rows * dx)
    assert abs(ratio - 1.0) < 0.01, f"outflow / (V W) = {ratio:.4f}"
    assert sim.ledger.mass_out > 0.0


# --- circular Couette flow ------------------------------------------------------------------------
def _rings(radii, dx, rho0):
    xs, ys, ms = [], [], []
    for r in radii:
        n = int(round(2 * np.pi * r / dx))
        th = (np.arange(n) + 0.5) * 2 * np.pi / n
        xs.append(r * np.cos(th))
        ys.append(r * np.sin(th))
        ms.append(np.full(n, rho0 * dx * 2 * np.pi * r / n))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ms)


def _annulus(scene, r1, r2, dx):
    """Fluid on rings r1 + (k + 1/2) dx across the gap, Adami dummies on rings (k + 1/2) dx inside r1 and
    outside r2 (the wall surfaces half-way between the last fluid and the first dummy ring); each
    particle's mass rho0 dx (its ring's arc)."""
    rho0, layers = scene.fluid.rho0, scene.numerics.wall_layers
    n_gap = int(round((r2 - r1) / dx))
    parts = []
    for (x, y, m), kind in ((_rings(r1 + (np.arange(n_gap) + 0.5) * dx, dx, rho0), Kind.fluid),
                            (_rings(r1 - (np.arange(layers + 1) + 0.5) * dx, dx, rho0), Kind.wall),
                            (_rings(r2 + (np.arange(layers + 1) + 0.5) * dx, dx, rho0), Kind.wall)):
        q = Particles.make(x, y, kind, rho0, 0.0)
        q.m[:] = m
        parts.append(q)
    return Particles.concat(parts), parts


def test_circular_couette_flow(compiled):
    """Inner cylinder r1 rotating at Omega (C^1 ramp), outer r2 = 2 r1 at rest, Re = Omega r1 (r2 - r1) / nu
    = 1, 16 particles across the gap, run to one viscous time (r2 - r1)^2 / nu: u_theta against A r + B / r,
    A = -Omega r1^2 / (r2^2 - r1^2), B = Omega r1^2 r2^2 / (r2^2 - r1^2) (Landau & Lifshitz, sec. 18).
    Measured: max 0.43 %, RMS 0.13 % of Omega r1 (the same at 1.5 and 2 viscous times).  Bound 1 %.
    The dummies' no-slip velocity is the surface's (Omega r1 along the dummy's direction): with each
    dummy's own rigid-body velocity the whole profile came out 3.9 % low."""
    r1, r2, n_gap, nu = 0.5e-3, 1.0e-3, 16, 1e-6
    dx = (r2 - r1) / n_gap
    U = nu / (r2 - r1)  # Re = 1
    Om = U / r1
    scene = hemosph.load_scene("cavity", {"numerics.wall": "adami", "numerics.dx": dx, "fluid.nu": nu,
                                          "fluid.rho0": 1000.0, "numerics.background_pressure": 0.0,
                                          "numerics.u_max": U, "numerics.threads": 1, "geometry.length": 2 * r2,
                                          "lid.u": 0.0, "guards.penetration": False})
    P, (fluid, inner, _) = _annulus(scene, r1, r2, dx)
    lay = Layout(P, (-r2, r2, -r2, r2), 0.0, 0.0)
    t_visc = (r2 - r1) ** 2 / nu
    ri = np.hypot(inner.x, inner.y)
    inner_ids = P.id[fluid.n:fluid.n + inner.n].copy()  # the run reorders P in place
    lay.motions = [(inner_ids, Rotation(0.0, 0.0, Om, t_ramp=0.1 * t_visc),
                    (inner.x * r1 / ri, inner.y * r1 / ri))]
    sim = hemosph.Simulation(scene, lay)
    sim.advance(t_visc)
    f = sim.fluid()
    r = np.hypot(f["x"], f["y"])
    ut = (-f["y"] * f["u"] + f["x"] * f["v"]) / r
    A = -Om * r1**2 / (r2**2 - r1**2)
    B = Om * r1**2 * r2**2 / (r2**2 - r1**2)
    err = np.abs(ut - (A * r + B / r)) / U
    assert err.max() < 0.01, f"max |u_theta - (A r + B/r)| = {err.max():.4f} Omega r1"
    # the inner wall turned by theta = Omega (t - t_r / 2)
    Q = sim.P
    w = np.isin(Q.id, inner_ids)
    th = np.arctan2(Q.y[w], Q.x[w])
    order = np.argsort(Q.id[w])
    th0 = np.arctan2(inner.y, inner.x)
    turn = np.angle(np.exp(1j * (th[order] - th0)))
    expect = np.angle(np.exp(1j * Om * (sim.t - 0.05 * t_visc)))
    assert np.allclose(turn, expect, atol=1e-9)


def test_moving_wall_ids_survive_the_cell_reordering(compiled):
    """Regression: the group kept a view of P.id, which the solver's in-place cell reordering permuted, so
    the walls' motion was written into fluid slots after the first neighbour build."""
    scene = hemosph.load_scene("channel", {"numerics.wall": "adami", "fluid.body_force": [0.0, 0.0],
                                           "numerics.u_max": 1e-4, "numerics.threads": 1})
    lay = builders.build(scene)
    P = lay.particles
    bottom = np.flatnonzero(((P.kind == WALL) | (P.kind == GHOST)) & (P.y < 0))
    lay.motions = [(P.id[bottom], Translation(1e-4, 0.0))]  # a view, as a user would write it
    sim = hemosph.Simulation(scene, lay)
    for _ in range(3):
        sim.step()
    Q = sim.P
    moved = np.abs(Q.uw - 1e-4) < 1e-15
    assert np.all((Q.kind[moved] == WALL) | (Q.kind[moved] == GHOST))
    assert moved.sum() == bottom.size
