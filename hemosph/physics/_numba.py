"""The one place numba options live.

Every compiled function in hemosph is decorated with :func:`jit` (serial) or :func:`pjit`
(parallel over particles, gather form).  All arithmetic is float64.  ``cache=True`` stores the
machine code next to the sources, so a second process (a test session, a CLI run) does not pay the
compile time again.  Threads follow ``NUMBA_NUM_THREADS`` / :func:`set_threads`.

Waiting threads and a shared machine: numba's OpenMP layer (libgomp) lets a worker that waits for the next
parallel region spin for a while before it sleeps.  hemosph leaves that default alone: on a quiet machine
sleeping workers (``OMP_WAIT_POLICY=PASSIVE``) made two threads 2x slower (the cavity at 1/80: 9.6 against 4.8
ms per step; waking a sleeping worker costs this virtual machine about a millisecond), while beside a busy
program spinning workers made them 7-40x slower (83 ms against 11 ms sleeping;
benchmarks/threading_policy.py, benchmarks/results/threading_policy.md).  On a machine busy with other work,
run one thread (``--threads 1``) or set ``OMP_WAIT_POLICY=PASSIVE`` yourself.
"""

from __future__ import annotations

import numba

# Floating point.  Everything compiled with jit/pjit keeps IEEE semantics (FASTMATH = False).  The pair loops
# (the variant modules of hemosph.physics.variants: hemosph.physics.rates_gather, rates_symmetric,
# walls_extrapolation, hemosph.run.outlet_acceleration) and their pair terms (hemosph.physics.pair_terms) are
# compiled with PAIR_FASTMATH: a multiply followed by an add may
# be fused into one FMA instruction (LLVM's "contract" flag alone; GCC's default too).  FMA rounds once where
# mul + add rounds twice, so results move at round-off, and the pair loops, built of multiply-adds, run
# 11-15 % faster (the corrector's rates pass at the cavity's dx = 1/80: 2.78 -> 2.45 ms, with the shear
# history's velocity gradient 3.24 -> 2.76 ms; 2026-12-16).  No reassociation, no approximate reciprocals, no
# finite-math assumptions: every sum keeps the source's order, so results stay bit-identical for any thread
# count; they may differ in the last bits between CPUs with and without FMA units.
# Why not everywhere: the integrator, EOS and the other loops gain nothing measurable from it, and with it
# everywhere the simplified LV's closest fluid pair over a cycle at 2.5 mm fell from 0.51 to 0.39 dx
# (tests/test_openbc.py::test_lv_default_stays_on_the_safe_side_of_the_stability_map): that statistic is
# a round-off-sensitive extreme with a thin margin over the map's 0.5 dx threshold.
# Caution: numba's on-disk cache key holds no compile flags; after changing these, delete the
# __pycache__ folders (or set NUMBA_CACHE_DIR) or cached functions keep the old arithmetic.  (The pair loops'
# variant modules carry a digest of these flags and of the physics sources in their names: they recompile.)
FASTMATH = False
PAIR_FASTMATH = {"contract"}
CACHE = True


def jit(fn=None, **kw):
    """Serial nopython compile with the project's options."""
    opts = dict(cache=CACHE, fastmath=FASTMATH, error_model="numpy")
    opts.update(kw)
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)


def pjit(fn=None, **kw):
    """Parallel nopython compile (use ``numba.prange`` over particles, write only slot i)."""
    return jit(fn, parallel=True, **kw)


LIGHT_PARALLEL_MIN = 50_000  # light passes run on one thread below this many elements (see pjit_light)


def pjit_light(fn):
    """A light element-wise pass (a few operations per particle, no reduction but max/min): compiled twice,
    serial and parallel, and called serially when its first argument holds fewer than
    :data:`LIGHT_PARALLEL_MIN` elements.  A parallel region costs its wake-up (about 15 us with sleeping
    workers, benchmarks/results/threading_policy.md) whatever its size, and such a pass over ten thousand
    particles takes 2-10 us on one core: on two threads a predictor-corrector step has five of them.  Each
    element is computed by the same code either way, so the results are bit-identical.  The first argument
    must be an array over the particles; callable from Python only (not from other compiled functions)."""
    def call(*args):
        return (call.parallel if args[0].shape[0] >= LIGHT_PARALLEL_MIN else call.serial)(*args)

    call.__name__, call.__qualname__, call.__doc__ = fn.__name__, fn.__qualname__, fn.__doc__
    call.__wrapped__ = fn
    call.serial, call.parallel = jit(fn), pjit(fn)
    return call


prange = numba.prange


def by_period(flat, periodic, fields, name: str = "period_x"):
    """A function calling ``periodic`` when its argument ``name`` (a period, 0 for none) is > 0, else ``flat``:
    for callers that do not pick the compiled variant of a pair loop themselves.  ``fields`` names the
    arguments in order (a NamedTuple class's ``_fields``, e.g. :class:`hemosph.physics.rates_args.RatesArgs`), so
    the period is found by its name."""
    arg = list(fields).index(name)

    def either(*args):
        return (periodic if args[arg] > 0.0 else flat)(*args)

    return either


def set_threads(n: int | None) -> int:
    """Set the number of worker threads (None: leave as is); returns the number in force."""
    if n is not None:
        numba.set_num_threads(int(n))
    return numba.get_num_threads()


def get_threads() -> int:
    return numba.get_num_threads()
