"""Tests of analysis.cavity (Ghia validation) and analysis.plots."""

import numpy as np
import pandas as pd
import pytest

from analysis import cavity, plots

RHO = 1000.0


def lattice(dx, n, L=1.0):
    s = (np.arange(n) + 0.5) * dx
    X, Y = np.meshgrid(s, s)
    x, y = X.ravel(), Y.ravel()
    return pd.DataFrame(
        {
            "id": np.arange(x.size),
            "kind": "fluid",
            "x": x,
            "y": y,
            "u": 0.0,
            "v": 0.0,
            "rho": RHO,
            "p": 0.0,
            "m": RHO * dx * dx,
        }
    )


def test_ghia_tables():
    tu, tv = cavity.ghia(1000)
    assert len(tu) == 17 and len(tv) == 17
    assert list(tu.columns[:2]) == ["y", "u"] and list(tv.columns[:2]) == ["x", "v"]
    assert tu.loc[np.isclose(tu.y, 0.0547), "u"].item() == pytest.approx(-0.18109)
    assert tv.loc[np.isclose(tv.x, 0.0625), "v"].item() == pytest.approx(0.27485)
    assert tu.u.iloc[0] == 0.0 and tu.u.iloc[-1] == 1.0 and tv.v.iloc[-1] == 0.0
    assert not tu.misprint.any() and not tv.misprint.any()
    _, tv4 = cavity.ghia(400)
    bad = tv4[tv4.misprint]
    assert len(bad) == 1 and bad.x.item() == pytest.approx(0.9063) and bad.v.item() == pytest.approx(-0.23827)
    with pytest.raises(ValueError):
        cavity.ghia(200)
    assert set(cavity.GHIA_VORTEX_CENTRE) == {100, 400, 1000}


@pytest.mark.parametrize("re", [100, 400, 1000])
def test_errors_of_ghia_itself_are_zero(re):
    tu, tv = cavity.ghia(re)
    e = cavity.errors_at_ghia(tu, tv, re)
    for k in ("rms_u", "max_u", "rms_v", "max_v"):
        assert e[k] == 0.0
    assert e["n_u"] == 17 and e["n_v"] == (16 if re == 400 else 17)
    assert len(e["points"]) == 34


def test_errors_skip_misprint_and_close_with_walls():
    tu, tv = cavity.ghia(400)
    tv = tv.copy()
    tv.loc[tv.misprint, "v"] += 0.5  # a wrong value at the misprint does not count
    e = cavity.errors_at_ghia(tu, tv, 400)
    assert e["rms_v"] == 0.0
    # interior-only profiles are closed with the wall values
    e2 = cavity.errors_at_ghia(tu.iloc[1:-1], tv.iloc[1:-1], 1000)
    assert e2["n_u"] == 17 and np.isfinite(e2["rms_u"]) and e2["rms_u"] > 0.0
    p = e2["points"]
    assert p.loc[(p.profile == "u") & (p.coord == 1.0), "err"].item() == 0.0


def test_strip_profiles_picks_the_strip():
    dx = 0.05
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)
    df = pd.DataFrame(
        {
            "id": np.arange(400),
            "kind": np.where(np.arange(400) % 7 == 0, "wall", "fluid"),
            "x": x,
            "y": y,
            "u": 2.0 * x,
            "v": 2.0 * y,
            "rho": RHO,
            "p": 0.0,
            "m": 1.0,
        }
    )
    pu, pv = cavity.strip_profiles(df, L=1.0, U=2.0, dx=dx)
    fl = df.kind == "fluid"
    su = df[fl & (np.abs(df.x - 0.5) <= dx / 2)]
    sv = df[fl & (np.abs(df.y - 0.5) <= dx / 2)]
    np.testing.assert_array_equal(pu.y.to_numpy(), np.sort(su.y.to_numpy()))
    np.testing.assert_array_equal(pv.x.to_numpy(), np.sort(sv.x.to_numpy()))
    np.testing.assert_allclose(pu.u.to_numpy(), su.sort_values("y").x.to_numpy())  # u/U = x
    # lattice: the two columns either side of L/2 lie on the strip edges and are both kept
    lat = lattice(0.05, 20)
    pu2, _ = cavity.strip_profiles(lat, L=1.0, U=1.0, dx=0.05)
    assert len(pu2) == 40 and np.all(np.diff(pu2.y.to_numpy()) >= 0)


def test_averaged_profiles_average_the_closed_strips_of_the_frames():
    """Two frames with u = a y U, v = -a x U on the strip (a = 0.5, 1.5): the average is u = y U
    (a = 1), closed with u = 0 / U and v = 0 at the walls; the interpolated profile is averaged alike."""
    frames = []
    for a in (0.5, 1.5):
        lat = lattice(0.05, 20)
        lat["u"] = a * lat.y
        lat["v"] = -a * lat.x
        frames.append(lat)
    prof = cavity.averaged_profiles(iter(frames), 1.0, 1.0, 0.05, h=0.0625, kernel="quartic", n_grid=101)
    (su, sv), (iu, _) = prof["strip"], prof["interp"]
    inside = (su.y > 0.025) & (su.y < 0.975)  # between the outermost strip particles: linear in y
    np.testing.assert_allclose(su.u[inside], su.y[inside], atol=1e-12)
    np.testing.assert_allclose(sv.v[inside], -sv.x[inside], atol=1e-12)
    assert su.u.iloc[0] == 0.0 and su.u.iloc[-1] == 1.0 and sv.v.iloc[0] == 0.0 and sv.v.iloc[-1] == 0.0
    one = [cavity.interp_profiles(f, 1.0, 1.0, 0.0625, "quartic")[0] for f in frames]
    grid = iu.y.to_numpy()
    want = 0.5 * sum(np.interp(grid, o.y, o.u) for o in one)
    np.testing.assert_allclose(iu.u.to_numpy(), want, atol=1e-12)
    assert set(cavity.averaged_profiles(frames, 1.0, 1.0, 0.05)) == {"strip"}  # no h: strip only
    with pytest.raises(ValueError, match="no snapshots"):
        cavity.averaged_profiles([], 1.0, 1.0, 0.05)


def test_interp_profiles_couette():
    dx, L, U = 0.05, 1.0, 2.0
    df = lattice(dx, 20)
    df["u"] = U * df.y / L
    pu, pv = cavity.interp_profiles(df, L, U, 1.3 * dx, "quartic", n=21)
    assert pu.y.iloc[0] == 0.0 and pu.u.iloc[-1] == 1.0 and pv.v.iloc[0] == 0.0
    y, u = pu.y.to_numpy(), pu.u.to_numpy()
    far = (y > 2.5 * 1.3 * dx) & (y < 1.0 - 2.5 * 1.3 * dx)  # full kernel support
    np.testing.assert_allclose(u[far], y[far], atol=2e-3)
    np.testing.assert_allclose(u, y, atol=0.02)  # Shepard edge bias within h of the walls
    np.testing.assert_allclose(pv.v.to_numpy(), 0.0, atol=1e-12)


def test_primary_vortex_centre_analytic():
    # psi = -(x^a (1-x) y^b (1-y))^2, extremum at (a/(a+1), b/(b+1)) = (0.6, 0.75); u = dpsi/dy, v = -dpsi/dx
    dx, a, b, n = 0.02, 1.5, 3.0, 51
    df = lattice(dx, 50)
    x, y = df.x.to_numpy(), df.y.to_numpy()
    fx, fy = x**a * (1 - x), y**b * (1 - y)
    dfx, dfy = a * x ** (a - 1) * (1 - x) - x**a, b * y ** (b - 1) * (1 - y) - y**b
    df["u"] = -2.0 * (fx * fy) * fx * dfy
    df["v"] = 2.0 * (fx * fy) * dfx * fy
    xc, yc, pc = cavity.primary_vortex_centre(df, 1.0, 1.3 * dx, "quartic", n=n)
    cell = 1.0 / (n - 1)
    assert abs(xc - 0.6) < cell and abs(yc - 0.75) < cell
    psi_exact = -(((0.6**a * 0.4) * (0.75**b * 0.25)) ** 2)
    assert pc == pytest.approx(psi_exact, rel=0.05)
    # the symmetric case and units: scale lengths by L and velocities by U
    L, U = 0.1, 3.0
    g = x * (1 - x) * y * (1 - y)
    sym = df.assign(
        x=x * L, y=y * L, u=U * 2 * g * x * (1 - x) * (1 - 2 * y), v=-U * 2 * g * y * (1 - y) * (1 - 2 * x)
    )
    xc, yc, pc = cavity.primary_vortex_centre(sym, L, 1.3 * dx * L, n=n, U=U)
    assert abs(xc - 0.5) < cell and abs(yc - 0.5) < cell
    assert pc == pytest.approx(1.0 / 256.0, rel=0.05)


def _is_png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_plots_write_pngs(tmp_path):
    tu, tv = cavity.ghia(400)
    p = cavity.centreline_figure({"ghia": (tu, tv)}, 400, tmp_path / "sub" / "centre.png")
    assert p.stat().st_size > 0 and _is_png(p)
    df = lattice(0.1, 10)
    df["u"], df["v"] = -df.y, df.x
    outline = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float)
    q = plots.vector_map(df, tmp_path / "vec.png", stride=2, outline=outline, title="rotation")
    assert q.stat().st_size > 0 and _is_png(q)
