"""The one place numba options live.

Every compiled function in hemosph is decorated with :func:`jit` (serial) or :func:`pjit`
(parallel over particles, gather form).  All arithmetic is float64.  ``cache=True`` stores the
machine code next to the sources, so a second process (a test session, a CLI run) does not pay the
compile time again.  Threads follow ``NUMBA_NUM_THREADS`` / :func:`set_threads`.
"""

from __future__ import annotations

import numba

# Floating point: IEEE semantics except that a multiply followed by an add may be fused into one FMA
# instruction (LLVM's "contract" flag alone; the default of GCC and of most C/Fortran compilers).  FMA
# rounds once where mul + add rounds twice, so results move at round-off, and the pair loops, built of
# multiply-adds, run 12-15 % faster (the rates pass at the cavity's dx = 1/80: 2.78 -> 2.45 ms, with the
# shear history's velocity gradient 3.24 -> 2.76 ms; benchmarks/results/throughput.csv, 2026-12-16).  No
# reassociation, no approximate reciprocals, no finite-math assumptions: the order of every sum is the
# source's, so results stay bit-identical for any thread count.  They may differ in the last bits between
# CPUs with and without FMA units.
FASTMATH = {"contract"}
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


prange = numba.prange


def by_period(flat, periodic, arg: int):
    """A function calling ``periodic`` when its argument number ``arg`` (a period, 0 for none) is > 0,
    else ``flat``: for callers that do not pick the compiled variant of a pair loop themselves."""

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
