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
