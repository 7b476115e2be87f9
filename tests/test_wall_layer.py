"""Tier 3: the wall layer of the left-ventricle scenes' numerics against Stokes' first problem.

A periodic channel whose fluid slides at U past walls at rest (u = U at t = 0) grows a Rayleigh layer,

    u(y, t) = U erf(y / (2 sqrt(nu t))) erf((H - y) / (2 sqrt(nu t)))      (Stokes 1851; Rayleigh 1911)

(the product of the two walls' layers; exact to 1e-9 U here, the layers being far thinner than H).  It is
run with each LV scene's numerics (kernel, walls, density diffusion, shifting, background pressure, c,
cfl) at the LV's velocity, viscosity and a 0.25 mm spacing, so that the sliding speed and the layer's
thickness (1-2 dx) are those of the wall layer under the mitral jet.

Regression: the bug it guards is the background pressure locking the particle lattice.  With p_b = 1000
Pa (the LV scenes' setting until 2026-12-16, 0.37 % of c^2 rho0 but 6 rho U^2) the pressure term
m (p_i/rho_i^2 + p_j/rho_j^2) grad W of the sliding rows gives the lattice a shear rigidity: the rows
above the first move as one block, the whole velocity jump sits between the first row and the wall
(second row 0.95 U where the layer has 0.57 U at t = 0.06 s), and in the simplified LV the jet's wall
layer is missing (validation/lv_simplified).  Measured with the simplified LV's numerics without shifting and
p_b = 0 / 100 / 300 / 1000 Pa: the largest deviation over the first eight rows at t = 0.06 s is 0.02 / 0.02 /
0.03 / 0.38 U; its default of 2026-12-16 (p_b = 300 Pa with Fickian shifting) 0.028 U at t = 0.03 s and
0.027 U at 0.06 s, p_b = 0 with shifting and the tensile control 0.019 U and 0.013 U, its default since
2026-12-17 (the same on Adami wall particles, whose first fluid row lies dx/2 from the wall) 0.037 U and
0.020 U.  The realistic LV's numerics with p_b = 1000 Pa and shifting (its default until 2026-12-16):
up to 0.22 U (without shifting 0.06 U); its default since, p_b = 300 Pa with the Sun et al. (2017) tensile
control that keeps its diastolic suction from opening a void, 0.019 U.
"""

import numpy as np
import pytest
from scipy.special import erf

import hemosph

KEYS = ("kernel", "h_factor", "wall", "wall_pressure", "density_diffusion", "shifting", "background_pressure",
        "c_factor", "cfl", "u_max", "tensile_control")


def rayleigh_layer(scene_name: str, times=(0.03, 0.06)):
    lv = hemosph.load_scene(scene_name)
    num = {f"numerics.{k}": getattr(lv.numerics, k) for k in KEYS}
    dx, H = 0.00025, 0.005
    scene = hemosph.load_scene("channel", {
        **num, "numerics.dx": dx, "geometry.length": 16 * dx, "geometry.height": H,
        "fluid.rho0": lv.fluid.rho0, "fluid.nu": lv.fluid.nu, "fluid.body_force": [0.0, 0.0]})
    sim = hemosph.Simulation(scene)
    U = 0.5 * lv.numerics.u_max  # the jet's speed (u_max carries a margin for reverse flow)
    sim.P.u[sim.P.kind == 0] = U
    f0 = sim.fluid()
    d_first = float(np.min(np.minimum(f0["y"], H - f0["y"])))  # the first row: dx (Morris ghosts) or dx/2 (Adami)
    out = []
    for t in times:
        sim.advance(t)
        f = sim.fluid()
        s = 2.0 * np.sqrt(lv.fluid.nu * sim.t)
        exact = U * erf(f["y"] / s) * erf((H - f["y"]) / s)
        # row 1 = next to either wall, rows binned about the lattice's rows (d_first + (k - 1) dx)
        rows = 1 + np.rint((np.minimum(f["y"], H - f["y"]) - d_first) / dx).astype(int)
        dev = [abs(np.mean(f["u"][rows == k] - exact[rows == k])) / U for k in range(1, 9)]
        out.append((sim.t, np.array(dev), sim.max_density_variation))
    return out


@pytest.mark.parametrize("scene_name", ["lv_simplified", "lv_realistic"])
def test_lv_wall_layer_not_locked_by_background_pressure(compiled, scene_name):
    for t, dev, drho in rayleigh_layer(scene_name):
        assert np.all(dev < 0.06), f"t = {t:.3f} s: row deviations {np.round(dev, 3)} of U"
        assert drho < 0.01
