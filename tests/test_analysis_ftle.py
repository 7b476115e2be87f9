"""analysis.ftle against flows whose answer is known: the linear saddle (exact exponent, forward and
backward), the steady double gyre (its repelling ridge is the separatrix x = 1), uniform translation from a
store's frames (sigma = 0)."""

import numpy as np
import pytest

from analysis import ftle


def saddle(a):
    return lambda x, y, t: (a * x, -a * y)


@pytest.mark.parametrize("T", [2.0, -2.0])
def test_ftle_of_a_linear_saddle_is_its_strain_rate(T):
    a = 0.7
    X0, Y0 = np.meshgrid(np.linspace(-1, 1, 21), np.linspace(-1, 1, 21))
    XT, YT, left = ftle.flow_map(saddle(a), X0, Y0, 0.0, T, dt=0.01)
    assert not left.any()
    sigma = ftle.ftle(X0, Y0, XT, YT, T)
    # the flow map is linear, so the central differences are exact; what is left is RK4's error in exp(a T)
    assert np.max(np.abs(sigma - a)) < 1e-8


def double_gyre(A=0.1):
    """psi = A sin(pi x) sin(pi y) on [0, 2] x [0, 1] (Shadden et al. 2005 with epsilon = 0)."""
    def vel(x, y, t):
        return -np.pi * A * np.sin(np.pi * x) * np.cos(np.pi * y), np.pi * A * np.cos(np.pi * x) * np.sin(np.pi * y)
    return vel


def test_forward_ftle_ridge_of_the_steady_double_gyre_is_the_separatrix():
    nx, ny = 201, 101
    X0, Y0 = np.meshgrid(np.linspace(0, 2, nx), np.linspace(0, 1, ny))
    T = 15.0
    XT, YT, _ = ftle.flow_map(double_gyre(), X0, Y0, 0.0, T, dt=0.05)
    sigma = ftle.ftle(X0, Y0, XT, YT, T)
    dx = 2.0 / (nx - 1)
    rows = (Y0[:, 0] > 0.2) & (Y0[:, 0] < 0.8)
    inner = (X0[0] > 0.5) & (X0[0] < 1.5)
    xmax = X0[0, inner][np.nanargmax(sigma[rows][:, inner], axis=1)]
    assert np.max(np.abs(xmax - 1.0)) <= dx + 1e-12
    mask = ftle.ridges(sigma, X0, Y0, quantile=0.9) & rows[:, None] & inner[None, :]
    found = mask[rows].any(axis=1)
    assert found.mean() > 0.8  # the ridge is found on most rows ...
    nearest = np.array([np.min(np.abs(X0[0, m] - 1.0)) for m in mask[rows][found]])
    assert np.max(nearest) <= dx + 1e-12  # ... on the separatrix
    assert np.max(np.abs(X0[mask] - 1.0)) <= 3 * dx + 1e-12  # and nothing away from it


def test_grid_velocity_interpolates_bilinearly_and_linearly_in_time():
    x, y, t = np.linspace(0, 1, 5), np.linspace(0, 2, 9), np.array([0.0, 1.0])
    Xg, Yg = np.meshgrid(x, y)
    U = np.array([2 * Xg + 3 * Yg, 2 * Xg + 3 * Yg + 1.0])
    V = np.array([Xg * 0, Xg * 0 - 2.0])
    g = ftle.GridVelocity(x, y, t, U, V)
    u, v = g(np.array([0.3, 0.9]), np.array([1.1, 0.1]), 0.25)
    np.testing.assert_allclose(u, [2 * 0.3 + 3 * 1.1 + 0.25, 2 * 0.9 + 3 * 0.1 + 0.25], rtol=1e-13)
    np.testing.assert_allclose(v, [-0.5, -0.5], rtol=1e-13)
    u, _ = g(np.array([1.5]), np.array([0.5]), 0.5)
    assert np.isnan(u[0])  # outside the grid


def test_seeds_that_leave_the_field_are_flagged_and_masked():
    x, y, t = np.linspace(0, 1, 11), np.linspace(0, 1, 11), np.array([0.0, 10.0])
    U = np.ones((2, 11, 11))
    g = ftle.GridVelocity(x, y, t, U, np.zeros_like(U))
    X0, Y0 = np.meshgrid(np.linspace(0.1, 0.9, 9), np.linspace(0.1, 0.9, 9))
    XT, YT, left = ftle.flow_map(g, X0, Y0, 0.0, 0.5, dt=0.01)
    assert left[:, X0[0] > 0.5 + 1e-9].all() and not left[:, X0[0] < 0.5 - 1e-9].any()
    sigma = ftle.ftle(X0, Y0, XT, YT, 0.5, left)
    assert np.isnan(sigma[:, -1]).all()
    np.testing.assert_allclose(sigma[:, :3], 0.0, atol=1e-12)  # uniform translation: no stretching


def test_ftle_from_a_stores_frames_of_plug_flow_is_zero(tmp_path):
    import hemosph
    from hemosph import testing

    run = testing.write_synthetic_store(tmp_path / "duct", "duct", n_samples=40)
    store = hemosph.open_store(run)
    fr = store.frames()
    t0, t1 = float(fr["t"].iloc[0]), float(fr["t"].iloc[-1])
    g = ftle.GridVelocity.from_store(store, t0, t1, h=0.0005, nx=41, ny=9, bounds=(0.0, 0.01, 0.0, 0.002))
    X0, Y0 = np.meshgrid(np.linspace(0.001, 0.004, 7), np.linspace(0.0006, 0.0014, 5))
    T = min(0.02, t1 - t0)
    XT, YT, left = ftle.flow_map(g, X0, Y0, t0, T, dt=T / 20)
    assert not left.any()
    np.testing.assert_allclose(XT - X0, 0.1 * T, rtol=1e-6)  # the synthetic duct's plug speed
    assert np.nanmax(np.abs(ftle.ftle(X0, Y0, XT, YT, T))) < 1e-6
