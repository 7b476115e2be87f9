"""Tier 4: the realistic LV's suction opens no void (the other side of tests/test_wall_layer.py).

With the aortic outlet always open, the outflow plug coasts on as the E wave decelerates, and the
pressure that slows it falls below zero gauge (down to about -2000 Pa at 1 mm, -4800 Pa at 2 mm).  With
the symmetric pressure term m (p_i/rho_i^2 + p_j/rho_j^2) grad W, a total pressure p = c^2 (rho - rho0)
+ p_b below zero makes the pair force attractive: particles clump and a void opens, and the fixed chamber
holds fewer particles (its fluid mass falls).  A large background pressure kept p > 0 but locked the wall
layers; the scene's default since 2026-12-16 is p_b = 300 Pa with the tensile control of Sun et al.
(2017): a particle at p_i < 0 takes p_j - p_i in its pressure term.

Regression: the bug it guards is the void.  Measured at dx = 2 mm to t = 0.35 s (this test): with
p_b = 300 Pa and no tensile control the fluid mass falls to 0.971 of the start (t = 0.30-0.35 s, the
pressure minimum -4770 Pa); with the tensile control it stays at 1.000-1.016.  At 1 mm without it: 0.90 at
0.40 s and the density guard at 0.44 s; with it three cycles run through (mass 1.00-1.02).
"""

import pytest

import hemosph


def fluid_mass_range(overrides: dict, t_end: float = 0.35, every: float = 0.05):
    scene = hemosph.load_scene("lv_realistic", {"numerics.dx": 0.002, "output.progress": False, **overrides})
    sim = hemosph.Simulation(scene)
    m0 = sim.fluid_mass()
    ratios = []
    while sim.t < t_end - 1e-12:
        sim.advance(min(t_end, sim.t + every))
        ratios.append(sim.fluid_mass() / m0)
    return min(ratios), max(ratios)


def test_lv_realistic_suction_opens_no_void(compiled):
    lo, hi = fluid_mass_range({})
    assert lo > 0.99, f"fluid mass down to {lo:.4f} of the start: a void opened"
    assert hi < 1.03


@pytest.mark.slow
def test_lv_realistic_suction_void_without_tensile_control(compiled):
    """The check above can fail: the same run without the tensile control loses 3 % of its mass."""
    lo, _ = fluid_mass_range({"numerics.tensile_control": "none"})
    assert lo < 0.98
