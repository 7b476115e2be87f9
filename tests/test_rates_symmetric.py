"""The pair-once rates (``numerics.pair_loop = "symmetric"``, hemosph.physics.rates_symmetric) against the gather form
(hemosph.physics.rates, itself checked against tests/naive.py in test_formulations, test_shear and test_shifting): the
same outputs to round-off for every variant, on two blocks, with buffers and with the minimum image; bit for bit
the same for one and two threads and for the full and the half neighbour list; Newton's third law for the pair
forces; and the solver's runs with either loop."""

import numpy as np
import pytest

import hemosph
from hemosph.config.scene import SceneError
from hemosph.physics import eos, neighbors
from hemosph.physics._numba import get_threads, set_threads
from hemosph.physics.rates import make_rates
from hemosph.physics.rates_args import RatesConstants, pack
from hemosph.physics.rates_symmetric import BLOCK_PARTICLES, MAX_BLOCKS, WORK_COLUMNS, n_blocks
from hemosph.setup import builders
from hemosph.setup.particles import Kind

DX = 1 / 70  # 6,084 particles: two blocks of the pair-once loop


def _state(dx=DX, seed=0, buffers=True, all_fluid=False):
    """The cavity's particles, jittered, with random velocities, densities within 1 % of 1 and pressures of the
    relative EOS with a slightly negative p_b (so that the tensile control acts); some fluid particles turned
    into inlet and outlet buffers; random wall velocities (the viscous term's wall velocity)."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": dx, "fluid.nu": 0.01})
    P = builders.build(scene).particles
    rng = np.random.default_rng(seed)
    if all_fluid:
        P.kind[:] = Kind.fluid
    f = np.flatnonzero(P.kind == Kind.fluid)
    P.x[f] += rng.uniform(-0.2, 0.2, f.size) * dx
    P.y[f] += rng.uniform(-0.2, 0.2, f.size) * dx
    P.u[f] = rng.normal(0, 0.3, f.size)
    P.v[f] = rng.normal(0, 0.3, f.size)
    if buffers:
        P.kind[f[::7]] = Kind.inlet
        P.kind[f[3::11]] = Kind.outlet
    P.m[:] *= rng.uniform(0.9, 1.1, P.n)
    P.rho[:] = 1 + rng.uniform(-0.01, 0.01, P.n)
    eos.pressure("relative")(P.rho, P.p, 1.0, 1.0, -0.003, P.n)
    P.uw[:] = rng.normal(0, 0.1, P.n)
    P.vw[:] = rng.normal(0, 0.1, P.n)
    return scene, P


def _nl(scene, P, period=0.0):
    return neighbors.build("cell_list", P.x, P.y, 2.75 * scene.h, period)


def _rates(fn, scene, P, offset, index, alpha=0.0, period=0.0, g=(0.1, -0.2)):
    """All outputs of one rates call: drho, ax, ay, the velocity gradient, the shifting sums."""
    rng = np.random.default_rng(1)
    n = P.n
    out = [np.full(n, np.nan) for _ in range(7)]
    last = rng.normal(0, 1e-4, (2, n))
    sums = np.full((5, n), np.nan)
    k = RatesConstants(scene.h, nu=0.01, c=1.0, rho0=1.0, period_x=period, alpha=alpha, delta=0.1, w_dx=0.7)
    fn(*pack(P, (offset, index), k, g, *out[:3], gradient=out[3:], last_shift=last, shift_sums=sums))
    return out + list(sums)


VARIANTS = [  # kernel, wall, diffusion, gradient, shifting, tensile control, alpha, periodic
    ("quartic", "adami", "molteni", False, True, "none", 0.0, False),  # the cavity's default
    ("quartic", "morris", "none", True, False, "sun2017", 0.0, False),  # the LV scenes, tracked
    ("quartic", "morris", "fourtakas", True, True, "sun2017", 0.1, True),  # every term, minimum image
]


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: "-".join(str(a) for a in v))
def test_symmetric_matches_gather(variant):
    kernel, wall, diff, grad, shift, tic, alpha, periodic = variant
    scene, P = _state()
    assert n_blocks(P.n) == 2
    period = float(P.x.max() - P.x.min()) + scene.numerics.dx if periodic else 0.0
    nl = _nl(scene, P, period)
    want = _rates(make_rates(kernel, wall, diff, grad, shift, periodic=periodic, tensile=tic), scene, P,
                  nl.offset, nl.index, alpha, period)
    fn = make_rates(kernel, wall, diff, grad, shift, periodic=periodic, tensile=tic, pairing="symmetric")
    got = _rates(fn, scene, P, nl.offset, nl.index, alpha, period)
    used = [0, 1, 2] + ([3, 4, 5, 6] if grad else []) + (list(range(7, 12)) if shift else [])
    for q in used:
        assert np.isfinite(got[q]).all(), q
        scale = np.abs(want[q]).max()
        assert scale > 0, q
        assert np.abs(got[q] - want[q]).max() <= 1e-12 * scale, q
    for q in set(range(12)) - set(used):  # the variant without a term never writes its arrays
        assert np.isnan(got[q]).all(), q


def test_symmetric_bit_identical_for_threads_half_list_and_work_buffer():
    scene, P = _state()
    nl = _nl(scene, P)
    fn = make_rates("quartic", "adami", "molteni", True, True, periodic=False, pairing="symmetric")
    before = get_threads()
    try:
        set_threads(1)
        one = _rates(fn, scene, P, nl.offset, nl.index)
        set_threads(min(2, before))
        two = _rates(fn, scene, P, nl.offset, nl.index)
    finally:
        set_threads(before)
    neighbors.halve(nl, n_blocks(P.n))
    assert nl.half_index.size < 0.6 * nl.index.size
    half = _rates(fn, scene, P, nl.half_offset, nl.half_index)
    # the solver's accumulator buffer: larger than n, filled with NaN (the loop must clear what it uses)
    buffered = _rates(lambda *a: fn(*a, np.full((P.n + 9, WORK_COLUMNS), np.nan)), scene, P, nl.offset, nl.index)
    for a, b, c, d in zip(one, two, half, buffered):
        assert np.array_equal(a, b)
        assert np.array_equal(a, c)
        assert np.array_equal(a, d)
    with pytest.raises(ValueError, match="work array too small"):
        _rates(lambda *a: fn(*a, np.empty((P.n - 1, WORK_COLUMNS))), scene, P, nl.offset, nl.index)


def test_symmetric_pair_forces_obey_newtons_third_law():
    """Fluid only, no tensile control: sum_a m_a a_a = M g to round-off (pressure and viscous pair forces are
    antisymmetric, and in the pair-once loop each pair adds them with opposite signs)."""
    scene, P = _state(dx=0.05, buffers=False, all_fluid=True)
    nl = _nl(scene, P)
    g = (0.1, -0.2)
    for pairing in ("gather", "symmetric"):
        fn = make_rates("quartic", "morris", "none", pairing=pairing, periodic=False)
        out = _rates(fn, scene, P, nl.offset, nl.index, g=g)
        fx, fy = P.m * out[1], P.m * out[2]
        scale = np.abs(fx).sum() + np.abs(fy).sum()
        assert abs(fx.sum() - P.m.sum() * g[0]) < 1e-13 * scale
        assert abs(fy.sum() - P.m.sum() * g[1]) < 1e-13 * scale


def test_n_blocks_is_a_power_of_two_from_n_alone():
    assert n_blocks(0) == 1
    assert n_blocks(2 * BLOCK_PARTICLES - 1) == 1
    assert n_blocks(2 * BLOCK_PARTICLES) == 2
    assert n_blocks(7744) == 2
    assert n_blocks(16 * BLOCK_PARTICLES) == 16
    assert n_blocks(10**9) == MAX_BLOCKS


def test_unknown_pairing_is_refused():
    with pytest.raises(ValueError, match="pairing"):
        make_rates("quartic", "morris", pairing="scatter")
    with pytest.raises(SceneError, match="pair_loop"):
        hemosph.load_scene("cavity", {"numerics.pair_loop": "scatter"})


def _run(scene_name, pairing, steps, **over):
    sim = hemosph.Simulation(hemosph.load_scene(scene_name, {"numerics.pair_loop": pairing, **over}))
    for _ in range(steps):
        sim.step()
    return sim


@pytest.mark.parametrize("integrator", ["pc", "kdk"])
def test_cavity_with_either_pair_loop(compiled, integrator):
    over = {"numerics.dx": 0.05, "fluid.nu": 0.01, "numerics.integrator": integrator}
    a, b = (_run("cavity", p, 60, **over) for p in ("gather", "symmetric"))
    assert a.P.n == b.P.n and np.array_equal(a.P.id, b.P.id)
    assert np.abs(a.P.u - b.P.u).max() < 1e-10  # U = 1: round-off after 60 steps
    assert np.abs(a.P.rho - b.P.rho).max() < 1e-10


def test_lv_simplified_with_either_pair_loop(compiled):
    """Open boundaries: buffers created and removed, the half list rebuilt with every resize."""
    over = {"numerics.dx": 0.0025}
    a, b = (_run("lv_simplified", p, 40, **over) for p in ("gather", "symmetric"))
    ia, ib = np.argsort(a.P.id), np.argsort(b.P.id)
    assert a.P.n == b.P.n and np.array_equal(a.P.id[ia], b.P.id[ib])
    assert abs(a.fluid_mass() - b.fluid_mass()) == 0.0
    assert np.abs(a.P.v[ia] - b.P.v[ib]).max() < 1e-9  # m/s, against an inlet speed of 0.4 m/s
