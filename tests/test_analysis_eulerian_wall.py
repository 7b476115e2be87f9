"""analysis.residence_eulerian and analysis.wall_shear on flows with exact answers: the residence time of a plug
through-flow channel (T = x / U), the particles' ages of a synthetic plug-flow store against it, and the wall
shear stress of plane Poiseuille flow (tau_w = mu G H)."""

import numpy as np
import pandas as pd
import pytest

from analysis import residence_eulerian as RE
from analysis import wall_shear as WS
from analysis.ftle import GridVelocity


def plug(U=0.1, L=0.01, H=0.002, nx=51, ny=11, t1=1.0):
    x, y = np.linspace(0, L, nx), np.linspace(0, H, ny)
    shape = (2, ny, nx)
    return GridVelocity(x, y, np.array([0.0, t1]), np.full(shape, U), np.zeros(shape))


def test_eulerian_residence_time_of_plug_flow_is_x_over_u():
    U, L = 0.1, 0.01
    g = plug(U, L)
    res = RE.solve(g, 0.0, 2.0 * L / U, dt=0.25 * (L / 50) / U)
    np.testing.assert_allclose(res.T, res.X / U, rtol=0, atol=1e-9)


def test_eulerian_residence_time_grows_with_time_where_no_inflow_reached_yet():
    U, L = 0.1, 0.01
    g = plug(U, L)
    t = 0.4 * L / U
    res = RE.solve(g, 0.0, t, dt=0.5 * (L / 50) / U)
    # beyond the scheme's domain of dependence (one cell per step from the inlet) the inflow has not arrived,
    # and T = t to round-off (nearer, the front x = U t is smeared by the linear interpolation)
    far = res.X > res.steps * (L / 50) + 1e-12
    assert far.sum() > 10
    np.testing.assert_allclose(res.T[far], t, rtol=1e-12)


def test_particle_ages_of_a_plug_flow_store_match_the_eulerian_residence_time(tmp_path):
    import hemosph
    from hemosph import testing

    store = hemosph.open_store(testing.write_synthetic_store(tmp_path / "duct", "duct", n_samples=50))
    fr = store.frames()
    t0, t1 = float(fr["t"].iloc[0]), float(fr["t"].iloc[-1])
    g = GridVelocity.from_store(store, t0, t1, h=0.0005, nx=51, ny=11, bounds=(0.0, 0.01, 0.0, 0.002))
    first = store.samples(columns=["t", "age"])
    assert np.allclose(first[first["t"] == first["t"].min()]["age"], 0.0)  # every age starts at 0: T0 = 0
    res = RE.solve(g, t0, t1, dt=0.002)
    df, rms = RE.compare_ages(store, res)
    assert len(df) > 50 and df["age"].max() > 0.08  # plug flow at 0.1 m/s through 10 mm: ages up to 0.1 s
    # the interpolated field is masked in the first grid cell at the inlet (no fluid particles behind it), so
    # the Eulerian clock starts one cell (0.2 mm, 2 ms at 0.1 m/s) late; apart from that offset they agree
    cell = 0.01 / 50 / 0.1
    assert rms < 1.1 * cell, rms
    assert df["diff"].abs().max() < 2 * cell


def test_wall_shear_of_plane_poiseuille_flow():
    H, L, n = 0.002, 0.004, 40
    dx = H / n
    G = 50.0  # u = G y (H - y): tau_w = mu G H at y = 0
    xs = (np.arange(round(L / dx)) + 0.5) * dx
    ys = (np.arange(n) + 0.5) * dx
    Xp, Yp = np.meshgrid(xs, ys)
    rho0, mu = 1000.0, 1e-3
    snap = pd.DataFrame({"x": Xp.ravel(), "y": Yp.ravel(), "u": G * Yp.ravel() * (H - Yp.ravel()),
                         "v": 0.0, "m": rho0 * dx * dx, "rho": rho0, "kind": "fluid"})
    wall = np.array([[0.25 * L, 0.0], [0.75 * L, 0.0]])  # the bottom wall, fluid on its left (above)
    out = WS.wall_shear(snap, wall, mu, 1.25 * dx)
    assert len(out) > 10 and out["tau_w"].notna().all()
    np.testing.assert_allclose(out["tau_w"], mu * G * H, rtol=0.02)
    # the top wall walked right to left (fluid on its left): the flow runs against the polyline, tau_w < 0
    top = np.array([[0.75 * L, H], [0.25 * L, H]])
    np.testing.assert_allclose(WS.wall_shear(snap, top, mu, 1.25 * dx)["tau_w"], -mu * G * H, rtol=0.02)


def test_eulerian_residence_time_of_a_closed_rotating_disc_is_the_elapsed_time():
    """Solid-body rotation in a disc (u = -w y, v = w x, no fluid comes in): the residence time is t everywhere.
    Without an inflow mask the traces that graze the masked band at the rim read as fluid that came in and reset
    T there; with ``inflow`` = no node they keep it (the bilinear interpolation over the fluid corners)."""
    n, w, R = 41, 2.0, 0.9
    x = np.linspace(-1.0, 1.0, n)
    X, Y = np.meshgrid(x, x)
    disc = np.hypot(X, Y) <= R
    U = np.where(disc, -w * Y, np.nan)
    V = np.where(disc, w * X, np.nan)
    g = GridVelocity(x, x, np.array([0.0, 1.0]), np.array([U, U]), np.array([V, V]))
    t1 = 1.0
    closed = RE.solve(g, 0.0, t1, dt=0.01, inflow=np.zeros(X.shape, bool))
    np.testing.assert_allclose(closed.T[disc], t1, rtol=1e-12)
    assert np.isnan(closed.T[~disc]).all()
    default = RE.solve(g, 0.0, t1, dt=0.01)
    assert np.nanmin(default.T[disc]) < 0.5 * t1  # the rim taken for an inlet


def test_near_segments_is_the_distance_to_a_segment():
    x = np.linspace(0.0, 1.0, 11)
    X, Y = np.meshgrid(x, x)
    near = RE.near_segments(X, Y, [[[0.0, 0.0], [0.5, 0.0]]], 0.2 + 1e-12)
    d = np.where(X <= 0.5, Y, np.hypot(X - 0.5, Y))
    np.testing.assert_array_equal(near, d <= 0.2 + 1e-12)


def test_wall_shear_follows_a_wall_that_moved_into_the_fluid():
    """A wall that has moved a distance D normal to itself and slides at u_w along itself (the beating
    ventricle's walls do both) under u = u_w + G n + K n^2, n = y - D: tau_w = mu G.  The stations carried with
    the wall particles (moving_stations) read it to 2 %; the stations of the wall where it was at t = 0 probe
    D nearer the fluid's far side and miss it."""
    H, L, n = 0.002, 0.004, 40
    dx = H / n
    D, uw, G, K = 4 * dx, 0.05, 40.0, -8000.0
    xs = (np.arange(round(L / dx)) + 0.5) * dx
    ys = D + (np.arange(n) + 0.5) * dx
    Xp, Yp = np.meshgrid(xs, ys)
    nn = Yp.ravel() - D
    rho0, mu = 1000.0, 1e-3
    snap = pd.DataFrame({"x": Xp.ravel(), "y": Yp.ravel(), "u": uw + G * nn + K * nn * nn, "v": 0.0,
                         "m": rho0 * dx * dx, "rho": rho0, "kind": "fluid"})
    ids = np.arange(len(xs))
    ref = pd.DataFrame({"id": ids, "x": xs, "y": -0.5 * dx, "u": 0.0, "v": 0.0})
    cur = pd.DataFrame({"id": ids[::-1], "x": xs[::-1], "y": D - 0.5 * dx, "u": uw, "v": 0.0})  # any order
    wall = np.array([[0.25 * L, 0.0], [0.75 * L, 0.0]])
    s, pos, tan, nor = WS.stations(wall, dx)
    s2, moved, tan2, nor2, u_w = WS.moving_stations(s, pos, ref, cur, closed=False)
    np.testing.assert_allclose(moved[:, 1], D, atol=1e-15)
    np.testing.assert_allclose(moved[:, 0], pos[:, 0], atol=1e-15)
    np.testing.assert_allclose(u_w, uw)
    out = WS.wall_shear(snap, wall, mu, 1.25 * dx, at=(s2, moved, tan2, nor2), wall_velocity=u_w)
    assert len(out) > 10 and out["tau_w"].notna().all()
    np.testing.assert_allclose(out["tau_w"], mu * G, rtol=0.02)
    static = WS.wall_shear(snap, wall, mu, 1.25 * dx, wall_velocity=uw)["tau_w"].to_numpy()
    assert not np.any(np.abs(static - mu * G) < 0.1 * mu * G)  # where the wall was, the stress is not read


def test_moving_stations_use_the_wall_particles_both_frames_have():
    """A valve's wall particles go when it opens: the stations are carried by the particles that stay, and a
    frame with fewer than k of them is refused."""
    ref = pd.DataFrame({"id": [1, 2, 3, 4], "x": [0.0, 1.0, 2.0, 1.05], "y": 0.0, "u": 0.0, "v": 0.0})
    cur = ref[ref["id"] != 4].assign(y=0.5)  # particle 4, the nearest to the station, is gone
    pos = np.array([[1.0, 0.1], [1.5, 0.1]])
    _, moved, tan, _, _ = WS.moving_stations(np.array([0.5, 1.0]), pos, ref, cur, closed=False)
    np.testing.assert_allclose(moved, pos + [0.0, 0.5])
    np.testing.assert_allclose(tan, [[1.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="only 2 wall particles"):
        WS.moving_stations(np.array([0.5, 1.0]), pos, ref, cur[cur["id"] != 1], closed=False)
