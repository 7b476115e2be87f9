"""Tier 3, physics against analytic and published solutions: Poiseuille start-up (Morris et al.
1997), Couette flow (both with Morris' and with Adami's walls, same bounds), and the lid-driven cavity at
Re = 100 against Ghia et al. (1982)."""

import numpy as np
import pandas as pd
import pytest

import hemosph
from analysis import cavity as C


def poiseuille_series(y, t, F, nu, L, nterm=200):
    """Start-up of plane Poiseuille flow between walls at y = 0 and y = L driven by a body force F:

        u(y, t) = F/(2 nu) y (L - y) - sum_n 4 F L^2 / (nu pi^3 (2n+1)^3) sin((2n+1) pi y / L)
                                          exp(-(2n+1)^2 pi^2 nu t / L^2)

    (Morris, Fox & Zhu 1997, eq. 21, whose printed series has the opposite sign and gives -u.)
    """
    u = F / (2 * nu) * y * (L - y)
    for n in range(nterm):
        k = 2 * n + 1
        decay = np.exp(-(k**2) * np.pi**2 * nu * t / L**2)
        u -= 4 * F * L**2 / (nu * np.pi**3 * k**3) * np.sin(k * np.pi * y / L) * decay
    return u


def test_poiseuille_series_sign_and_limits():
    y = np.linspace(0, 1e-3, 11)
    assert np.allclose(poiseuille_series(y, 0.0, 1e-4, 1e-6, 1e-3), 0.0, atol=1e-9)
    assert poiseuille_series(np.array([5e-4]), 100.0, 1e-4, 1e-6, 1e-3)[0] == pytest.approx(1.25e-5, rel=1e-9)


WALLS = ["morris", "adami"]


@pytest.fixture(scope="module", params=WALLS)
def poiseuille(compiled, request):
    scene = hemosph.load_scene("channel", {"numerics.wall": request.param})
    sim = hemosph.Simulation(scene)
    F, nu, H = scene.fluid.body_force[0], scene.fluid.nu, scene.channel_height
    umax = F * H**2 / (8 * nu)
    out = {}
    for t in (0.0225, 0.225, 2.0):  # two transient times (Morris' Fig. 3) and steady state
        sim.advance(t)
        f = sim.fluid()
        out[t] = (sim.t, f["y"], f["u"], f["v"])
    return out, F, nu, H, umax


@pytest.mark.parametrize("t", [0.0225, 0.225, 2.0])
def test_poiseuille_startup_against_series(poiseuille, t):
    out, F, nu, H, umax = poiseuille
    t_sim, y, u, v = out[t]
    err = np.max(np.abs(u - poiseuille_series(y, t_sim, F, nu, H))) / umax
    assert err < 0.02, f"max error {err:.4f} of the peak velocity at t = {t_sim:.4g} s"
    assert np.max(np.abs(v)) < 1e-3 * umax


@pytest.mark.parametrize("wall", WALLS)
def test_couette_linear_profile(compiled, wall):
    U = 1.25e-5
    scene = hemosph.load_scene("channel", {"fluid.body_force": [0.0, 0.0], "walls.top_u": U, "numerics.wall": wall})
    sim = hemosph.Simulation(scene)
    sim.advance(3.0)  # ~3 viscous times H^2/nu
    f = sim.fluid()
    H = scene.channel_height
    err = np.max(np.abs(f["u"] - U * f["y"] / H)) / U
    assert err < 0.01, f"max deviation from the linear profile {err:.4f} U"


def test_cavity_re100_against_ghia(compiled):
    """Re = 100 at dx = L/40 run to t = 15 L/U (kinetic energy within ~3 % of its final level after
    t ~ 5 and the profile error no longer falling).  Bound: 0.03 U RMS and 0.06 U max at Ghia's
    points.  The measured figures are about 0.017 / 0.015 RMS (u / v) and 0.044 max; the remaining error
    is the particle noise of weakly compressible SPH at 40 particles across (the kinetic energy
    fluctuates by ~3 %), so a bound of about twice the measured RMS still fails on any real
    regression of the viscous or wall terms (a 1-layer wall or beta = 1 everywhere doubles it)."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1 / 40, "fluid.nu": 0.01})
    sim = hemosph.Simulation(scene)
    sim.advance(15.0)
    a = sim.fluid()
    snap = pd.DataFrame({k: a[k] for k in ("x", "y", "u", "v", "rho", "m")}).assign(kind="fluid")
    pu, pv = C.strip_profiles(snap, 1.0, 1.0, 1 / 40)
    e = C.errors_at_ghia(pu, pv, 100)
    assert e["rms_u"] < 0.03 and e["rms_v"] < 0.03, e
    assert e["max_u"] < 0.06 and e["max_v"] < 0.06, e
    assert sim.max_density_variation < 0.05
