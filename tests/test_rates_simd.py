"""The chunked, vectorised pair-once rates (``numerics.pair_loop = "simd"``, hemosph.physics.rates_simd) against the
pair-once loop (hemosph.physics.rates_symmetric, itself checked against the gather form in test_rates_symmetric): the
same outputs to round-off for every variant, on two blocks, with buffers, walls and the minimum image, with and
without the half list's split, and where kinds changed after the split was made; bit for bit the same for one and
two threads (a child process with two threads); the branch-free kernels equal the kernels; a cavity run stays
within round-off of the pair-once run."""

import copy
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_rates_symmetric import _nl, _rates, _state

import hemosph
from hemosph.physics import kernels, neighbors, variants
from hemosph.physics.rates import SHIFT_R, make_rates
from hemosph.physics.rates_symmetric import WORK_COLUMNS, n_blocks
from hemosph.setup import builders
from hemosph.setup.particles import Kind

ROOT = Path(__file__).resolve().parents[1]

VARIANTS = [  # kernel, wall, diffusion, gradient, shifting, tensile control, alpha, periodic
    ("quartic", "adami", "molteni", False, True, "none", 0.0, False),  # the cavity's default (corrector pass)
    ("quartic", "adami", "molteni", False, False, "none", 0.0, False),  # ... its predictor pass
    ("quartic", "morris", "none", True, False, "sun2017", 0.0, False),  # the LV scenes, tracked
    ("quartic", "morris", "fourtakas", True, True, "sun2017", 0.1, True),  # every term, minimum image
    ("wendland_c2", "morris", "none", False, False, "none", 0.05, False),
    ("cubic_spline", "adami", "fourtakas", True, True, "none", 0.0, True),
]


def _used(grad, shift):
    return [0, 1, 2] + ([3, 4, 5, 6] if grad else []) + (list(range(7, 12)) if shift else [])


def _fns(variant):
    kernel, wall, diff, grad, shift, tic, alpha, periodic = variant
    return (make_rates(kernel, wall, diff, grad, shift, periodic=periodic, tensile=tic, pairing=p)
            for p in ("symmetric", "simd"))


def _compare(want, got, grad, shift, rtol=1e-12):
    for q in _used(grad, shift):
        assert np.isfinite(got[q]).all(), q
        scale = np.abs(want[q]).max()
        assert scale > 0, q
        assert np.abs(got[q] - want[q]).max() <= rtol * scale, q
    for q in set(range(12)) - set(_used(grad, shift)):  # the variant without a term never writes its arrays
        assert np.isnan(got[q]).all(), q


def _split_list(P, nl):
    return neighbors.halve(copy.copy(nl), n_blocks(P.n), P.kind)


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: "-".join(str(a) for a in v))
@pytest.mark.parametrize("lattice", [False, True], ids=["random", "lattice"])
def test_simd_matches_the_pair_once_loop(variant, lattice):
    kernel, wall, diff, grad, shift, tic, alpha, periodic = variant
    scene, P = _state()
    if lattice:  # the builder's lattice: pairs at the same few distances, many at equal ones
        lay = builders.build(scene).particles
        P.x[:] = lay.x
        P.y[:] = lay.y
    assert n_blocks(P.n) == 2
    period = float(P.x.max() - P.x.min()) + scene.numerics.dx if periodic else 0.0
    nl = _nl(scene, P, period)
    neighbors.halve(nl, n_blocks(P.n))
    sym, simd = _fns(variant)
    want = _rates(sym, scene, P, nl.half_offset, nl.half_index, alpha, period)
    # without a split (the loop compacts each list itself), on the pair-once loop's own half list
    _compare(want, _rates(simd, scene, P, nl.half_offset, nl.half_index, alpha, period), grad, shift)
    # with the split half list, and with the solver's work buffer (NaN: the loop clears what it uses)
    sl = _split_list(P, nl)
    assert np.array_equal(np.diff(sl.half_offset), np.diff(nl.half_offset))
    assert (sl.half_split[0] >= sl.half_offset[:-1]).all() and (sl.half_split[0] <= sl.half_offset[1:]).all()
    assert np.array_equal(sl.half_split[1], P.kind)
    work = np.full((P.n + 5, WORK_COLUMNS), np.nan)
    got = _rates(lambda *a: simd(*a, work, sl.half_split), scene, P, sl.half_offset, sl.half_index, alpha, period)
    _compare(want, got, grad, shift)


def test_simd_split_stays_correct_when_kinds_change():
    """Buffers turned fluid and fluid turned buffer after the split was made (as the open boundaries do between
    two neighbour builds): the loop sees it and falls back to compacting the lists of the blocks concerned; here
    one block changed, the other did not."""
    variant = VARIANTS[3]
    kernel, wall, diff, grad, shift, tic, alpha, periodic = variant
    scene, P = _state()
    period = float(P.x.max() - P.x.min()) + scene.numerics.dx
    nl = _nl(scene, P, period)
    sl = _split_list(P, nl)
    rng = np.random.default_rng(5)
    fluid = np.flatnonzero(P.kind == Kind.fluid)
    buf = np.flatnonzero(P.kind == Kind.inlet)
    half = P.n // 2  # the first block's particles only
    P.kind[rng.choice(buf[buf < half], 20, replace=False)] = Kind.fluid
    P.kind[rng.choice(fluid[fluid < half], 20, replace=False)] = Kind.outlet
    neighbors.halve(nl, n_blocks(P.n))
    sym, simd = _fns(variant)
    want = _rates(sym, scene, P, nl.half_offset, nl.half_index, alpha, period)
    got = _rates(lambda *a: simd(*a, None, sl.half_split), scene, P, sl.half_offset, sl.half_index, alpha, period)
    _compare(want, got, grad, shift)


def test_simd_refuses_a_split_of_another_shape():
    scene, P = _state()
    sl = _split_list(P, _nl(scene, P))
    simd = make_rates("quartic", "morris", periodic=False, pairing="simd")
    for bad in (sl.half_split[:, :-1], sl.half_split[:1]):
        with pytest.raises(ValueError, match="split of another shape"):
            _rates(lambda *a, b=bad: simd(*a, None, b), scene, P, sl.half_offset, sl.half_index)


_CHILD = """
import json, sys
sys.path.insert(0, sys.argv[1])
from test_rates_simd import _outputs
print(json.dumps(_outputs()))
"""


def _outputs():
    """Digests of every output of the simd loop (the full variant, split half list) on the test state."""
    variant = VARIANTS[3]
    kernel, wall, diff, grad, shift, tic, alpha, periodic = variant
    scene, P = _state()
    period = float(P.x.max() - P.x.min()) + scene.numerics.dx
    sl = _split_list(P, _nl(scene, P, period))
    simd = make_rates(kernel, wall, diff, grad, shift, periodic=periodic, tensile=tic, pairing="simd")
    out = _rates(lambda *a: simd(*a, None, sl.half_split), scene, P, sl.half_offset, sl.half_index, alpha, period)
    return [hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() for a in out]


def test_simd_bit_identical_for_one_and_two_threads():
    """A child process with NUMBA_NUM_THREADS=2 (the blocks of the two-block state on two threads) against this
    process's result with one thread."""
    from hemosph.physics._numba import get_threads, set_threads

    before = get_threads()
    try:
        set_threads(1)
        here = _outputs()
    finally:
        set_threads(before)
    env = dict(os.environ, NUMBA_NUM_THREADS="2", PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-c", _CHILD, str(ROOT / "tests")], env=env, capture_output=True,
                         text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads(res.stdout.strip().splitlines()[-1]) == here


@pytest.mark.parametrize("name", kernels.names())
def test_branch_free_kernels_equal_the_kernels(name):
    mod = variants.load("hemosph.physics.rates_simd", dict(
        kernel_name=name, wall_name="morris", with_diff=False, hydrostatic=False, with_grad=False,
        with_shift=False, tic=False, wrap=False, shift_r=SHIFT_R), f"simd-{name}-morris-none")
    k = kernels.get(name)
    q = np.concatenate([np.linspace(0.0, k.q_max + 0.5, 2001), [0.5, 1.0, 1.5, 2.0, 2.5]])
    for vec, ref in ((mod.dwq_v, k.dwq_s), (mod.wq_v, k.wq_s)):
        got = np.array([vec(a) for a in q])
        want = np.array([ref(a) for a in q])
        assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()
        assert (got[q >= k.q_max] == 0.0).all()  # beyond the support: exact zeros (the padding lanes rely on it)


def _run(pairing, steps, **over):
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {"numerics.pair_loop": pairing, **over}))
    for _ in range(steps):
        sim.step()
    return sim


def test_cavity_with_the_simd_loop_stays_within_round_off(compiled):
    """The cavity's default numerics (Adami walls, delta-SPH, shifting) at 1/40: 300 steps with either loop."""
    over = {"numerics.dx": 1 / 40}
    a, b = (_run(p, 300, **over) for p in ("symmetric", "simd"))
    assert a.P.n == b.P.n and np.array_equal(a.P.id, b.P.id)
    assert 0 < np.abs(a.P.u - b.P.u).max() < 1e-9  # U = 1 m/s: round-off, grown over 300 steps
    assert np.abs(a.P.rho - b.P.rho).max() < 1e-9
    assert np.abs(a.P.x - b.P.x).max() < 1e-12


def test_lv_simplified_with_the_simd_loop(compiled):
    """Open boundaries: buffers created, turned fluid and removed; the split half list rebuilt with every resize."""
    over = {"numerics.dx": 0.0025}
    a, b = (hemosph.Simulation(hemosph.load_scene("lv_simplified", {"numerics.pair_loop": p, **over}))
            for p in ("symmetric", "simd"))
    for _ in range(40):
        a.step()
        b.step()
    ia, ib = np.argsort(a.P.id), np.argsort(b.P.id)
    assert a.P.n == b.P.n and np.array_equal(a.P.id[ia], b.P.id[ib])
    assert np.abs(a.P.v[ia] - b.P.v[ib]).max() < 1e-9  # m/s, against an inlet speed of 0.4 m/s
