"""Tier 3: pulsatile channel flow against Womersley's analytic solution.

A periodic plane channel (walls at y = 0 and y = H) driven by an oscillating body force
g(t) = A cos(omega t) (``fluid.force_amplitude``, ``fluid.force_frequency``).  Once the start-up
transient has decayed, the velocity is (Womersley 1955, for the plane channel)

    u(y, t) = Re[ A / (i omega) (1 - cosh(k (y - H/2)) / cosh(k H / 2)) e^{i omega t} ],
    k = sqrt(i omega / nu),   Womersley number  Wo = (H / 2) sqrt(omega / nu).

Wo = 16 is the case of the paper's 2012 follow-up (Shahriari et al.); Wo = 4 has a profile close to
quasi-steady Poiseuille.  The runs go four periods (the slowest transient decays as
exp(-pi^2 nu t / H^2), below 1e-3 after them) and the fourth is compared: amplitude and phase of the
centreline velocity (least-squares fit of a cos + b sin) and the largest profile error at any sample.
Measured on this machine (Morris walls, quartic kernel): Wo = 4 at H = 20 dx: amplitude -0.78 %,
phase 0.10 deg, profile 1.8 % of the amplitude; Wo = 16 at H = 80 dx: +0.06 %, 0.02 deg, 2.0 %.
The bounds (1.5 %, 1 deg, 3 %) leave that margin and no more; the profile error is set by the wall
rows, where the Morris ghost extrapolation gives a first-order slip.
"""

import numpy as np
import pytest

import hemosph

H = 1e-3  # m, the channel scene's height
NU = 1e-6  # m^2/s


def womersley(y, t, A, omega, nu=NU, height=H):
    """Plane Womersley profile u(y, t) for g = A cos(omega t) (module docstring)."""
    k = np.sqrt(1j * omega / nu)
    shape = 1.0 - np.cosh(k * (y - 0.5 * height)) / np.cosh(0.5 * k * height)
    return np.real(A / (1j * omega) * shape * np.exp(1j * omega * t))


def test_womersley_limits():
    """Low frequency: quasi-steady Poiseuille with the instantaneous force; high: plug flow A/omega."""
    y = np.linspace(0, H, 21)
    omega = 1e-3 * NU / H**2
    u = womersley(y, 0.0, 1.0, omega)
    assert np.allclose(u, y * (H - y) / (2 * NU), rtol=1e-3)
    omega = 1e5 * NU / H**2
    assert womersley(np.array([0.5 * H]), np.pi / (2 * omega), 1.0, omega)[0] == pytest.approx(1.0 / omega, rel=1e-6)


def _fit(ts, u, omega):
    a, b = np.linalg.lstsq(np.c_[np.cos(omega * ts), np.sin(omega * ts)], u, rcond=None)[0]
    return np.hypot(a, b), np.arctan2(b, a)


@pytest.mark.parametrize("wo, n", [(4.0, 20), (16.0, 80)])
def test_pulsatile_channel_matches_womersley(compiled, wo, n):
    omega = wo**2 * NU / (0.5 * H) ** 2
    period = 2 * np.pi / omega
    A = 1e-5 * omega  # core amplitude about A / omega = 1e-5 m/s
    dx = H / n
    scene = hemosph.load_scene("channel", {"fluid.body_force": [0.0, 0.0], "fluid.force_amplitude": A,
                                           "fluid.force_frequency": 1 / period, "numerics.dx": dx,
                                           "numerics.u_max": 1.2e-5, "geometry.length": 8 * dx})
    sim = hemosph.Simulation(scene)
    ts, uc, uc_exact, prof = [], [], [], []
    while sim.t < 4 * period:
        sim.advance(sim.t + period / 40)
        if sim.t > 3 * period:
            f = sim.fluid()
            centre = np.abs(f["y"] - 0.5 * H) < 0.6 * dx
            ts.append(sim.t)
            uc.append(f["u"][centre].mean())
            uc_exact.append(womersley(np.array([0.5 * H]), sim.t, A, omega)[0])
            prof.append(np.max(np.abs(f["u"] - womersley(f["y"], sim.t, A, omega))))
    amp, ph = _fit(np.array(ts), np.array(uc), omega)
    amp_e, ph_e = _fit(np.array(ts), np.array(uc_exact), omega)
    assert abs(amp / amp_e - 1) < 0.015, f"Wo = {wo}: centreline amplitude off by {100 * (amp / amp_e - 1):.2f} %"
    dph = np.degrees(np.angle(np.exp(1j * (ph - ph_e))))
    assert abs(dph) < 1.0, f"Wo = {wo}: phase off by {dph:.2f} deg"
    assert max(prof) / amp_e < 0.03, f"Wo = {wo}: profile error {100 * max(prof) / amp_e:.2f} % of the amplitude"
