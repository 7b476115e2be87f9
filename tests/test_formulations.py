"""Formulations of issue 7: delta-SPH density diffusion (Molteni & Colagrossi 2009, Fourtakas et al.
2019) and the Adami, Hu & Adams (2012) wall treatment, each against the slow reference in naive.py,
plus their properties (sign, conservation, hydrostatic consistency) and the scene checks."""

import numpy as np
import pytest
from naive import rates as naive_rates
from naive import velocity_gradient as naive_gradient
from naive import wall_extrapolation as naive_extrapolation
from states import disturbed_cavity

import hemosph
from hemosph.config import formulations as F
from hemosph.config.scene import SceneError
from hemosph.physics import eos, kernels, neighbors
from hemosph.physics.rates import make_rates
from hemosph.physics.rates_args import RatesConstants, pack, pack_extrapolation
from hemosph.physics.walls import make_wall_extrapolation, visc_velocity_source
from hemosph.setup import builders
from hemosph.setup.particles import Kind, Particles

G = (0.1, -0.2)
C = 1.0
RHO0 = 1.0
DELTA = 0.1
NU = 0.01
BETA_MAX = 1.5


def _disturbed_cavity(kernel="quartic", seed=0):
    return disturbed_cavity(kernel, seed, c=C, nu=NU, rho0=RHO0)


def _K(h):
    """The constants of the compiled passes in these tests."""
    return RatesConstants(h, NU, C, RHO0, beta_max=BETA_MAX, delta=DELTA)


def _nl(P, kernel, h, period_x=0.0):
    return neighbors.build("cell_list", P.x, P.y, kernels.get(kernel).support(h) * 1.1, period_x)


def _rates(P, kernel, wall, diffusion, h, nl, uw=None, vw=None, g=G, delta=DELTA, c=C, gradient=False):
    """drho, ax, ay (and with ``gradient`` the four velocity-gradient components) of the compiled rates."""
    drho, ax, ay = np.zeros(P.n), np.zeros(P.n), np.zeros(P.n)
    grad = [np.full(P.n, np.nan) for _ in range(4)]
    k = RatesConstants(h, NU, c, RHO0, beta_max=BETA_MAX, delta=delta)
    make_rates(kernel, wall, diffusion, gradient)(*pack(P, nl, k, g, drho, ax, ay, uw=uw, vw=vw, gradient=grad))
    if gradient:
        return drho, ax, ay, grad
    assert all(np.isnan(a).all() for a in grad)  # the variant without the gradient never writes it
    return drho, ax, ay


def _close(got, want, rel=1e-11):
    want = np.asarray(want, float)
    assert np.max(np.abs(np.asarray(got) - want)) <= rel * max(1.0, np.abs(want).max())


@pytest.mark.parametrize("kernel", ["quartic", "wendland_c2"])
@pytest.mark.parametrize("wall", ["morris", "adami"])
@pytest.mark.parametrize("diffusion", ["none", "molteni", "fourtakas"])
def test_compiled_variants_match_naive_reference(kernel, wall, diffusion):
    scene, P = _disturbed_cavity(kernel)
    h = scene.h
    nl = _nl(P, kernel, h)
    arr = P.arrays()
    uw, vw = P.uw, P.vw
    if wall == "adami":  # any dummy velocity will do for the comparison; take the real extrapolation
        ug, vg = P.uw.copy(), P.vw.copy()
        aw = np.zeros(P.n)
        make_wall_extrapolation(kernel, velocity=True)(*pack_extrapolation(P, nl, _K(h), G, 0.0, aw, aw, ug, vg))
        arr = dict(P.arrays(), ug=ug, vg=vg)
        uw, vw = ug, vg
    got = _rates(P, kernel, wall, diffusion, h, nl, uw, vw)
    want = naive_rates(arr, h, NU, kernel, BETA_MAX, G, wall=wall, diffusion=diffusion, delta=DELTA, c=C, rho0=RHO0)
    for a, b in zip(got, want):
        _close(a, b)
    if diffusion == "molteni":  # the fused velocity gradient (one diffusion variant is enough: it is independent)
        *same, grad = _rates(P, kernel, wall, diffusion, h, nl, uw, vw, gradient=True)
        for a, b in zip(same, got):  # the gradient code leaves drho, ax, ay bit for bit unchanged
            assert np.array_equal(a, b)
        for a, b in zip(grad, naive_gradient(arr, h, kernel, BETA_MAX, wall=wall)):
            _close(a, b)


def _cloud(n_side=12, seed=3, rho_noise=0.01, jitter=0.02):
    """A block of fluid with no walls, random positions, velocities and densities."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) + 0.5) * 0.1
    X, Y = np.meshgrid(g, g)
    P = Particles.make(X.ravel() + rng.uniform(-jitter, jitter, X.size),
                       Y.ravel() + rng.uniform(-jitter, jitter, X.size), Kind.fluid, RHO0, 0.01)
    P.u[:] = rng.normal(0, 0.2, P.n)
    P.v[:] = rng.normal(0, 0.2, P.n)
    P.rho[:] = RHO0 * (1.0 + rng.uniform(-rho_noise, rho_noise, P.n))
    P.m[:] = 0.01 * (1.0 + rng.uniform(-0.1, 0.1, P.n))  # unequal masses: the weights matter
    eos.pressure("relative")(P.rho, P.p, C, RHO0, 0.0, P.n)
    return P


@pytest.mark.parametrize("diffusion", ["molteni", "fourtakas"])
def test_diffusion_conserves_the_volume_integral_of_density(diffusion):
    """D_a = delta h c sum_b psi_ab . grad W_ab V_b with V_b = m_b/rho_b: the pair term times V_a is
    antisymmetric, so sum_a V_a D_a = 0 to round-off (diffusion moves density, it creates none).  The
    mass-weighted sum sum_a m_a D_a is *not* zero with these weights (it is only for equal densities)."""
    P = _cloud()
    h = 0.125
    nl = _nl(P, "quartic", h)
    d0 = _rates(P, "quartic", "morris", "none", h, nl)[0]
    d1 = _rates(P, "quartic", "morris", diffusion, h, nl, g=(0.3, -1.0))[0]
    D = d1 - d0
    V = P.m / P.rho
    assert np.abs(D).max() > 1e-3  # the diffusion acts
    assert abs(np.sum(V * D)) < 1e-14 * np.sum(np.abs(V * D))
    assert abs(np.sum(P.m * D)) > 1e-6 * np.sum(np.abs(P.m * D))  # the other weighting does not conserve


def test_diffusion_smooths_a_density_bump():
    """Sign convention: a particle denser than its neighbours loses density (D < 0), they gain."""
    P = _cloud(rho_noise=0.0, jitter=0.0)
    i = 6 * 12 + 6
    P.rho[i] = 1.01
    h = 0.125
    nl = _nl(P, "quartic", h)
    D = _rates(P, "quartic", "morris", "molteni", h, nl)[0] - _rates(P, "quartic", "morris", "none", h, nl)[0]
    assert D[i] < 0
    near = np.hypot(P.x - P.x[i], P.y - P.y[i]) < 0.15
    near[i] = False
    assert np.all(D[near] > 0)
    far = np.hypot(P.x - P.x[i], P.y - P.y[i]) > 2.5 * h + 1e-9
    assert np.all(D[far] == 0)


def test_fourtakas_is_molteni_without_body_force_and_keeps_hydrostatic_density():
    P = _cloud()
    h = 0.125
    nl = _nl(P, "quartic", h)
    m = _rates(P, "quartic", "morris", "molteni", h, nl, g=(0.0, 0.0))[0]
    f = _rates(P, "quartic", "morris", "fourtakas", h, nl, g=(0.0, 0.0))[0]
    assert np.array_equal(m, f)
    # a hydrostatic column rho = rho0 (1 + g . r / c^2): Fourtakas diffuses nothing, Molteni does
    # (at the edges of the cloud, where the kernel sums are one-sided)
    g = (0.0, -2.0)
    P.rho[:] = RHO0 * (1.0 + (g[0] * P.x + g[1] * P.y) / C**2)
    n0 = _rates(P, "quartic", "morris", "none", h, nl, g=g)[0]
    dm = _rates(P, "quartic", "morris", "molteni", h, nl, g=g)[0] - n0
    df = _rates(P, "quartic", "morris", "fourtakas", h, nl, g=g)[0] - n0
    assert np.abs(df).max() < 1e-12 * np.abs(dm).max()
    assert np.abs(dm).max() > 1e-3


def test_wall_extrapolation_matches_naive_reference():
    scene, P = _disturbed_cavity()
    h = scene.h
    nl = _nl(P, "quartic", h)
    rng = np.random.default_rng(5)
    awx, awy = rng.normal(0, 0.5, P.n), rng.normal(0, 0.5, P.n)
    ug, vg = np.full(P.n, np.nan), np.full(P.n, np.nan)
    p_ref = 0.3
    want = naive_extrapolation(P.arrays(), h, "quartic", G, {i: (awx[i], awy[i]) for i in range(P.n)},
                               RHO0, C, p_ref)
    p_fluid = P.p[P.kind == 0].copy()
    make_wall_extrapolation("quartic", velocity=True)(*pack_extrapolation(P, nl, _K(h), G, p_ref, awx, awy, ug, vg))
    w = np.array(sorted(want))
    assert np.array_equal(w, np.flatnonzero((P.kind == 1) | (P.kind == 2)))
    for col, arr in enumerate((P.p, P.rho, ug, vg)):
        _close(arr[w], [want[i][col] for i in w], rel=1e-12)
    assert np.array_equal(P.p[P.kind == 0], p_fluid)  # the fluid is untouched
    assert np.all(np.isnan(ug[P.kind == 0]))
    # the lid dummies mirror the fluid velocity about the lid speed; the outermost ghosts see no fluid
    lid = (P.uw > 0) & (P.kind == 1)
    assert np.all(ug[lid] > 0.5)
    lonely = w[[want[i][0] == p_ref for i in w]]
    assert lonely.size > 0 and np.all(P.rho[lonely] == RHO0)


def test_wall_extrapolation_reproduces_a_hydrostatic_pressure():
    """Fluid at rest with p = p0 + rho0 g . r (constant density): p_w = p0 + rho0 g . r_w exactly at every
    dummy with fluid neighbours (Adami et al. 2012, eq. 27), whatever the wall shape."""
    scene, P = _disturbed_cavity()
    h = scene.h
    nl = _nl(P, "quartic", h)
    P.u[:] = 0
    P.v[:] = 0
    P.rho[:] = RHO0
    g = (0.0, -3.0)
    f = P.kind == 0
    P.p[f] = 2.0 + RHO0 * (g[0] * P.x[f] + g[1] * P.y[f])
    z = np.zeros(P.n)
    ug, vg = P.uw.copy(), P.vw.copy()
    make_wall_extrapolation("quartic")(*pack_extrapolation(P, nl, _K(h), g, 0.0, z, z, ug, vg))
    seen = np.array([any(P.kind[j] == 0 and np.hypot(P.x[i] - P.x[j], P.y[i] - P.y[j]) < 2.5 * h
                         for j in nl.index[nl.offset[i]:nl.offset[i + 1]]) for i in range(P.n)])
    wall = ~f & seen
    assert wall.sum() > 50
    _close(P.p[wall], 2.0 + RHO0 * (g[0] * P.x[wall] + g[1] * P.y[wall]), rel=1e-12)
    assert np.array_equal(ug, P.uw) and np.array_equal(vg, P.vw)  # velocity=False: not written


def test_adami_simulation_sets_dummy_state(compiled):
    """In the solver the Adami dummies carry the extrapolated pressure and EOS-inverse density, and the
    lid's dummies a velocity mirrored about the lid speed."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01, "numerics.wall": "adami",
                                          "numerics.density_diffusion": "molteni"})
    sim = hemosph.Simulation(scene)
    sim.advance(0.2)
    P = sim.P
    w = (P.kind == 1) | (P.kind == 2)
    assert np.allclose(P.rho[w], RHO0 + (P.p[w] - sim._p_ref) / sim.c**2, rtol=0, atol=1e-14)  # p_ref = p_b
    lid = w & (P.uw > 0) & (P.y < 1.0 + 0.5 * scene.numerics.dx + 1e-9)  # the first dummy row above the lid
    assert lid.sum() == 20 and np.all(sim._ug[lid] > 1.0)  # 2 U - u~ with 0 < u~ < U
    assert sim.kinetic_energy() > 0 and sim.max_density_variation < 0.05


def test_adami_with_continuity_wall_pressure_is_refused():
    with pytest.raises(SceneError, match="numerics.wall_pressure = continuity contradicts numerics.wall = adami"):
        hemosph.load_scene("cavity", {"numerics.wall": "adami", "numerics.wall_pressure": "continuity"})
    s = hemosph.load_scene("cavity", {"numerics.wall": "adami"})
    assert s.numerics.wall_pressure == "auto"
    with pytest.raises(SceneError, match="numerics.density_diffusion must be one of none, molteni, fourtakas"):
        hemosph.load_scene("cavity", {"numerics.density_diffusion": "antuono"})


def test_wall_pressure_and_viscous_velocity_follow_the_treatments_record():
    """What the engine does with a wall treatment comes from its record (hemosph.config.formulations)."""
    assert F.wall_pressure("morris") == "continuity"
    assert F.wall_pressure("adami") == "extrapolated"
    assert F.wall_pressure("morris", "extrapolated") == "extrapolated"
    assert F.wall_pressure("adami", "extrapolated") == "extrapolated"
    with pytest.raises(ValueError, match="contradicts numerics.wall = adami"):
        F.wall_pressure("adami", "continuity")
    assert (visc_velocity_source("morris"), visc_velocity_source("adami")) == ("wall", "dummy")
    with pytest.raises(ValueError, match="unknown wall treatment"):
        visc_velocity_source("xyz")


def test_no_diffusion_code_unless_chosen():
    """Model no more than a scene needs: 'none' compiles a separate variant, and it equals the default."""
    a = make_rates("quartic", "morris", "none")
    assert a is make_rates("quartic", "morris")
    assert a is not make_rates("quartic", "morris", "molteni")
    with pytest.raises(ValueError, match="unknown density diffusion"):
        make_rates("quartic", "morris", "xyz")


@pytest.mark.parametrize("scene_name", ["cavity", "channel"])
def test_adami_dummies_lie_half_a_spacing_outside_the_wall(scene_name):
    """Adami et al. (2012): the wall surface lies half-way between the last fluid row and the first dummy
    row, so the fluid fills the whole domain (mass rho0 x area) from dx/2 inside; Morris' walls (the
    paper) put a particle on the surface and the fluid from dx inside."""
    ov = {"numerics.dx": 0.05, "fluid.nu": 0.01} if scene_name == "cavity" else {}
    for wall, first in (("adami", 0.5), ("morris", 1.0)):
        scene = hemosph.load_scene(scene_name, {**ov, "numerics.wall": wall})
        P = builders.build(scene).particles
        dx = scene.numerics.dx
        f = P.kind == 0
        below = (P.x > P.x[f].min() - 1e-9) & (P.x < P.x[f].max() + 1e-9) & (P.y < 0.5 * scene.channel_height)
        w = (P.kind == 1) & below
        assert P.y[f].min() == pytest.approx(first * dx)
        assert P.y[w].max() == pytest.approx((first - 1.0) * dx)
        if wall == "adami":
            area = scene.geometry.length * scene.channel_height
            assert P.m[f].sum() == pytest.approx(scene.fluid.rho0 * area, rel=1e-12)
