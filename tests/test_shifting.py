"""Fickian particle shifting (hemosph.physics.shifting, numerics.shifting = "fickian"): the compiled sums against
tests/naive.py, a regular lattice is left alone, a close pair is pushed apart, and the volume correction
keeps the mean density of a closed cavity (the drift that the first version without it had)."""

from __future__ import annotations

import numpy as np
import pytest
from naive import shifting_sums
from states import disturbed_cavity

import hemosph
from hemosph.physics import kernels, neighbors
from hemosph.physics.rates import make_rates
from hemosph.physics.shifting import shift
from hemosph.run.diagnostics import closest_fluid_pair
from hemosph.setup import builders
from hemosph.setup.particles import Kind


def _sums(scene, P, last):
    h = scene.h
    kern = kernels.get(scene.numerics.kernel)
    nl = neighbors.build("cell_list", P.x, P.y, kern.support(h) * 1.1)
    w_dx = float(kern.w(np.array([scene.numerics.dx]), h)[0])
    sums = np.full((5, P.n), np.nan)
    drho, ax, ay = np.zeros(P.n), np.zeros(P.n), np.zeros(P.n)
    grad = [np.full(P.n, np.nan) for _ in range(4)]
    make_rates(scene.numerics.kernel, "morris", "none", shifting=True)(
        P.x, P.y, P.u, P.v, P.rho, P.p, P.m, P.kind, P.uw, P.vw, P.nx, P.ny, P.dwall, nl.offset, nl.index,
        h, 0.01, 1.5, 0.0, 0.0, 0.0, 0.0, scene.c, 1.0, 0.1, drho, ax, ay, *grad, w_dx, last, sums)
    assert all(np.isnan(g).all() for g in grad)  # the shifting variant leaves the gradient arrays alone
    return sums, w_dx


@pytest.mark.parametrize("kernel", ["quartic", "wendland_c2"])
def test_shifting_sums_match_naive(compiled, kernel):
    scene, P = disturbed_cavity(kernel, seed=3)
    rng = np.random.default_rng(4)
    last = np.where(P.kind == Kind.fluid, rng.normal(0, 1e-3, (2, P.n)), 0.0)
    sums, w_dx = _sums(scene, P, last)
    want = np.array(shifting_sums(P.arrays(), scene.h, kernel, w_dx, last.tolist()))
    scale = np.abs(want).max(axis=1, keepdims=True)
    assert np.all(np.abs(sums - want) <= 1e-11 * scale)
    assert np.all(sums[:, P.kind != Kind.fluid] == 0.0)


def test_regular_lattice_is_not_shifted(compiled):
    """On the cavity's initial lattice (walls and ghosts on the same lattice) grad C vanishes away from the
    lid corners, so nothing moves."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05})
    P = builders.build(scene).particles
    P.u[P.kind == Kind.fluid] = 1.0
    sums, _ = _sums(scene, P, np.zeros((2, P.n)))
    f = P.kind == Kind.fluid
    assert np.abs(sums[0:2, f]).max() < 1e-10 / scene.numerics.dx
    x0, y0 = P.x.copy(), P.y.copy()
    shift(P.x, P.y, P.u, P.v, P.rho, P.kind, sums, np.zeros((2, P.n)), scene.h, 1e-3, 2.0, 0.1 * scene.numerics.dx)
    assert np.abs(P.x - x0).max() < 1e-12 and np.abs(P.y - y0).max() < 1e-12


def test_shift_pushes_a_close_pair_apart(compiled):
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05})
    P = builders.build(scene).particles
    f = np.flatnonzero(P.kind == Kind.fluid)
    a = f[np.argmin((P.x[f] - 0.5) ** 2 + (P.y[f] - 0.5) ** 2)]
    b = f[np.argmin((P.x[f] - P.x[a] - 0.05) ** 2 + (P.y[f] - P.y[a]) ** 2)]
    P.x[b] = P.x[a] + 0.3 * 0.05  # the pair at 0.3 dx
    P.u[f] = 1.0
    sums, _ = _sums(scene, P, np.zeros((2, P.n)))
    d0 = P.x[b] - P.x[a]
    dmax = shift(P.x, P.y, P.u, P.v, P.rho, P.kind, sums, np.zeros((2, P.n)), scene.h, 2e-3, 2.0,
                 0.1 * scene.numerics.dx)
    assert P.x[b] - P.x[a] > d0
    assert 0 < dmax <= 0.1 * scene.numerics.dx + 1e-15


def test_shifting_mean_density_drift(compiled):
    """Regression: without the volume correction (rho *= 1 - div d) the mean density of the closed cavity
    rose by 0.65 % in 2 L/U at dx = 1/30 (0.1 % in 4 L/U with Morris walls): the shifts pushed fluid towards
    the walls, which the continuity equation never saw.  With it the mean stays within 0.1 %."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1 / 20, "numerics.wall": "adami",
                                          "numerics.density_diffusion": "molteni",
                                          "numerics.background_pressure": 1.0, "numerics.shifting": "fickian",
                                          "numerics.c_factor": 20.0, "numerics.cfl": 0.375,
                                          "guards.min_pair_distance": 0.0})
    sim = hemosph.Simulation(scene)
    sim.advance(2.0)
    f = sim.P.kind == Kind.fluid
    assert sim.max_shift > 0
    assert abs(np.mean(sim.P.rho[f]) - 1.0) < 1e-3


def test_cavity_default_stays_on_the_safe_side_of_the_stability_map(compiled):
    """validation/stability: the cavity's default (Adami + Molteni + shifting, c = 20 U, cfl = 0.375) keeps
    max |rho - rho0|/rho0 below 1 % and every fluid pair at least 0.5 dx apart (the map, to t = 4 L/U: 0.22 %
    and 0.558 dx at 1/20); here at 1/20 over twice the map's run, t = 8 L/U.  Without shifting the closest pair
    falls to 0.004-0.13 dx by t = 4."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1 / 20, "guards.min_pair_distance": 0.0})
    sim = hemosph.Simulation(scene)
    seen = {"drho": 0.0, "pair": np.inf}

    def watch(s):
        if s.step_count % 10 == 0:
            seen["drho"] = max(seen["drho"], s.max_density_variation)  # set by the guard check of this step
            d, _, _ = closest_fluid_pair(s.P.x, s.P.y, s.P.kind, s.nl.offset, s.nl.index, s.period_x)
            seen["pair"] = min(seen["pair"], d / scene.numerics.dx)

    sim.advance(8.0, on_step=watch)
    assert seen["drho"] < 0.01, f"max density variation {100 * seen['drho']:.2f} %"
    assert seen["pair"] >= 0.5, f"closest fluid pair {seen['pair']:.3f} dx"


# --- numerics.shift_velocity = "taylor": v_a += (d_a . grad) v_a after the shift (issue 23) ---------------------

def _linear(x, y):
    """A linear velocity field (u, v) = u0 + B r, B = [[0.3, -1.1], [0.7, -0.3]] (divergence-free)."""
    return 0.2 + 0.3 * x - 1.1 * y, -0.1 + 0.7 * x - 0.3 * y


@pytest.mark.parametrize("pairing", ["gather", "symmetric"])
def test_taylor_velocity_is_exact_for_a_linear_field(compiled, pairing):
    """On a jittered cavity carrying a linear velocity field (the Adami dummies too: their viscous velocity is the
    field at their place), the corrected gradient of the corrector's pass (gradient + shifting variant, as the
    solver compiles it for shift_velocity = taylor) is the field's, and the shifted particles' corrected velocity is
    the field at their new positions, to round-off; without the correction it is off by B d."""
    from hemosph.physics.rates_args import RatesConstants, pack
    from hemosph.physics.rates_symmetric import n_blocks
    from hemosph.physics.shifting import correct_velocity

    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "guards.min_pair_distance": 0.0})
    P = builders.build(scene).particles
    rng = np.random.default_rng(7)
    f = P.kind == Kind.fluid
    dx = scene.numerics.dx
    P.x[f] += rng.uniform(-0.15, 0.15, f.sum()) * dx
    P.y[f] += rng.uniform(-0.15, 0.15, f.sum()) * dx
    P.u[:], P.v[:] = _linear(P.x, P.y)
    P.uw[:], P.vw[:] = P.u, P.v  # the viscous (dummy) velocity of the walls: the same field
    kern = kernels.get("quartic")
    nl = neighbors.build("cell_list", P.x, P.y, kern.support(scene.h) * 1.1)
    half = pairing == "symmetric"
    if half:
        neighbors.halve(nl, n_blocks(P.n))
    w_dx = float(kern.w(np.array([dx]), scene.h)[0])
    out = [np.zeros(P.n) for _ in range(3)]
    grad = [np.full(P.n, np.nan) for _ in range(4)]
    sums = np.zeros((5, P.n))
    last = np.zeros((2, P.n))
    k = RatesConstants(scene.h, 0.01, scene.c, 1.0, delta=0.1, w_dx=w_dx)
    make_rates("quartic", "adami", "molteni", gradient=True, shifting=True, periodic=False, pairing=pairing)(
        *pack(P, nl, k, (0.0, 0.0), *out, gradient=grad, last_shift=last, shift_sums=sums, half=half))
    B = np.array([[0.3, -1.1], [0.7, -0.3]])
    for g, want in zip(grad, B.ravel()):
        assert np.abs(g[f] - want).max() < 1e-10
    dmax = shift(P.x, P.y, P.u, P.v, P.rho, P.kind, sums, last, scene.h, 5e-3, 2.0, 0.1 * dx)
    assert dmax > 1e-4 * dx  # the jittered particles did move
    wu, wv = _linear(P.x, P.y)
    off = np.hypot(P.u - wu, P.v - wv)[f].max()
    assert off > 1e-6  # ... so without the correction their velocity is that of the old place
    dv = correct_velocity(P.u, P.v, P.kind, last, *grad)
    assert abs(dv - off) < 1e-9
    assert np.abs(P.u - wu)[f].max() < 1e-12 and np.abs(P.v - wv)[f].max() < 1e-12
    assert np.all(P.u[~f] == P.uw[~f])  # walls untouched


def test_taylor_velocity_in_the_solver_step(compiled):
    """The solver applies v += (d . grad) v with the corrector's gradient right after the shift, and only with
    shift_velocity = taylor."""
    from hemosph.run.solver import Simulation

    class Recording(Simulation):
        def _shift(self, dt):
            self.u_pre, self.v_pre = self.P.u.copy(), self.P.v.copy()
            return super()._shift(dt)

    over = {"numerics.dx": 1 / 20, "guards.min_pair_distance": 0.0}
    for mode in ("none", "taylor"):
        sim = Recording(hemosph.load_scene("cavity", {**over, "numerics.shift_velocity": mode}))
        sim.advance(0.3)
        sim.step()
        f = sim.P.kind == Kind.fluid
        d = sim._last_shift
        assert np.abs(d[:, f]).max() > 0
        du = d[0] * sim._L[0] + d[1] * sim._L[1]
        dv = d[0] * sim._L[2] + d[1] * sim._L[3]
        if mode == "none":
            assert np.all(sim.P.u == sim.u_pre) and np.all(sim.P.v == sim.v_pre)
            continue
        assert np.abs(du[f]).max() > 0
        assert np.abs(sim.P.u - sim.u_pre - du)[f].max() < 1e-15
        assert np.abs(sim.P.v - sim.v_pre - dv)[f].max() < 1e-15


def test_taylor_velocity_needs_shifting():
    from hemosph.config.scene import SceneError

    with pytest.raises(SceneError, match="shift_velocity"):
        hemosph.load_scene("cavity", {"numerics.shifting": "none", "numerics.shift_velocity": "taylor"})
    assert hemosph.load_scene("cavity", {"numerics.shift_velocity": "taylor"}).numerics.shift_velocity == "taylor"
