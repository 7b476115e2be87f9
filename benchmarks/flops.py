"""How much of the machine's floating-point peak the rates loop reaches (issue 6), and how that is estimated.

    python benchmarks/flops.py [--dx 80] [--repeat 15] [--threads 1]

Method.  The cavity at Re = 1000 (quartic kernel, Morris walls, relative EOS, no density diffusion: the
scene default) is stepped 20 times, then the compiled rates function alone is timed on that state
(``time.process_time``, median of ``--repeat`` rounds of 40 calls: steadier than wall time on a shared
machine).  The work of one call is counted from the source of hemosph/physics/rates.py, line by line, in
floating-point operations (an add, multiply, compare-free subtract, division or square root counts 1; an FMA
counts 2, as in the peak figures):

* per candidate pair in the neighbour list (the Verlet list holds pairs out to support + skin): the
  distance test, ``ddx, ddy, r2`` = 5;
* per pair inside the support, the quartic's shape derivative ``dwq``: 5 (``q = r (1/h)``, ``2.5 - q``,
  ``-4 a^3``) + 5 per further active range (``q < 1.5``, ``q < 0.5``; the pairs in each range are counted);
* per pair inside the support, fluid particle i: ``sqrt`` 1, ``r^2 + eta^2`` 1, the shared reciprocal
  ``1/(r (r^2 + eta^2))`` 2, ``dwr`` 3, the gradient 2, ``1/rho_j`` 1, ``dux, duy`` 2, continuity 5, ``fr``
  3, pressure 4, viscosity 4, the two force accumulations 10: 38 (33 before 2026-12-16, when ``q = r/h``
  and ``dW/dr / r`` were divisions and ``fr`` had its own);
* per pair of a wall, ghost or buffer particle i: continuity only, 11;
* wall-neighbour pairs add Morris' beta (about 9) for fluid i.

The count is that of the gather form (``numerics.pair_loop = "gather"``, every pair evaluated from both
sides).  The pair-once loop (hemosph.physics.rates_symmetric) is timed on the same state beside it and reported as the
rate at which it does the gather form's work (the same physics; its own instruction mix is not counted).

Peak.  ``/proc/cpuinfo`` gives the model and the clock; this workspace's CPU (model 167, Intel Rocket Lake
server part, 2.6 GHz, AVX-512 with two 256-bit or one 512-bit FMA per cycle) peaks at 16 double-precision
flops per cycle per core with full-width FMA vectors, and at 4 per cycle per core for scalar code (two
scalar FMAs per cycle).  The rates loop is scalar (gather form with an irregular neighbour list; numba does
not vectorise it), so both fractions are reported.  These are estimates: the kernel's branch mix, the
compiler's instruction selection and the clock under load (turbo) all move them by tens of percent.

Writes benchmarks/results/flops.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import time
from pathlib import Path

import numpy as np
from _machine import commit, cpu_name, write_result

import hemosph
from analysis.cavity import MORRIS_C10
from hemosph.physics import kernels, neighbors
from hemosph.physics._numba import get_threads, set_threads
from hemosph.physics.rates import make_rates
from hemosph.physics.rates_args import RatesConstants, pack
from hemosph.physics.rates_symmetric import n_blocks

RES = Path(__file__).resolve().parent / "results"
PEAK_VECTOR = 16  # DP flops / cycle / core, AVX-512 FMA (see the docstring)
PEAK_SCALAR = 4  # DP flops / cycle / core, two scalar FMA ports


def clock_ghz() -> float:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("cpu MHz"):
            return float(line.split(":")[1]) / 1000.0
    return float("nan")


def pair_counts(sim) -> dict:
    """Candidate pairs and pairs inside the support by the kind of i and the quartic kernel's range."""
    P, nl = sim.P, sim.nl
    i = np.repeat(np.arange(P.n), np.diff(nl.offset))
    j = nl.index[: nl.offset[-1]]
    r = np.hypot(P.x[i] - P.x[j], P.y[i] - P.y[j])
    q = r / sim.h
    inside = q < kernels.get(sim.scene.numerics.kernel).q_max
    fluid_i = P.kind[i] == 0
    wall_j = (P.kind[j] == 1) | (P.kind[j] == 2)
    wall_i = (P.kind[i] == 1) | (P.kind[i] == 2)
    skip = wall_i & wall_j  # wall-wall pairs are skipped before the distance test
    return {"candidates": int(np.count_nonzero(~skip)),
            "fluid_inside": int(np.count_nonzero(inside & fluid_i)),
            "fluid_wall_inside": int(np.count_nonzero(inside & fluid_i & wall_j)),
            "other_inside": int(np.count_nonzero(inside & ~fluid_i & ~skip)),
            "q_lt_1.5": int(np.count_nonzero(inside & ~skip & (q < 1.5))),
            "q_lt_0.5": int(np.count_nonzero(inside & ~skip & (q < 0.5))),
            "inside": int(np.count_nonzero(inside & ~skip))}


def flop_count(c: dict) -> tuple[float, dict]:
    kern = 5 * c["inside"] + 5 * c["q_lt_1.5"] + 5 * c["q_lt_0.5"]  # q, a, -4a^3; + each active range
    parts = {"distance tests": 5 * c["candidates"], "kernel derivative": kern,
             "fluid pair terms": 38 * c["fluid_inside"], "Morris beta": 9 * c["fluid_wall_inside"],
             "wall/ghost continuity": 11 * c["other_inside"]}
    return float(sum(parts.values())), parts


def _timed(fn, args, repeat: int) -> float:
    """CPU seconds of one call: the median of ``repeat`` rounds of 40 calls (after one untimed call)."""
    fn(*args)
    ts = []
    for _ in range(repeat):
        c0 = time.process_time()
        for _ in range(40):
            fn(*args)
        ts.append((time.process_time() - c0) / 40)
    return statistics.median(ts)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, default=80)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    set_threads(a.threads)
    scene = hemosph.load_scene("cavity", {**MORRIS_C10, "numerics.dx": 1.0 / a.dx, "numerics.pair_loop": "gather",
                                          "numerics.threads": a.threads})  # the Morris rates variant, gather form
    sim = hemosph.Simulation(scene)
    for _ in range(20):
        sim.step()
    P, nl, num = sim.P, sim.nl, scene.numerics
    L = [np.zeros(P.n) for _ in range(4)]
    k = RatesConstants(sim.h, sim.nu, sim.c, sim.rho0, sim.period_x, num.beta_max, num.alpha, num.delta)
    args = pack(P, nl, k, (0.0, 0.0), sim.drho, sim.ax, sim.ay, gradient=L, last_shift=np.zeros((2, P.n)),
                shift_sums=np.zeros((5, P.n)))
    t = _timed(sim._rates, args, a.repeat)
    # the same physics by the pair-once loop (hemosph.physics.rates_symmetric) on its half list
    sym = make_rates(num.kernel, num.wall, num.density_diffusion, periodic=sim.period_x > 0,
                     tensile=num.tensile_control, pairing="symmetric")
    neighbors.halve(nl, n_blocks(P.n))
    t_sym = _timed(sym, args._replace(offset=nl.half_offset, index=nl.half_index), a.repeat)
    counts = pair_counts(sim)
    flops, parts = flop_count(counts)
    ghz = clock_ghz()
    threads = get_threads()
    gflops = flops / t / 1e9
    vec = PEAK_VECTOR * ghz * threads
    sca = PEAK_SCALAR * ghz * threads
    lines = [f"# Floating-point rate of the rates loop ({datetime.datetime.now().isoformat(timespec='seconds')}, "
             f"commit {commit()})", "",
             f"Command: `python benchmarks/flops.py --dx {a.dx:g} --repeat {a.repeat} --threads {a.threads}`", "",
             f"Machine: {cpu_name()}, {os.cpu_count()} cores at {ghz:.2f} GHz (/proc/cpuinfo), {threads} numba "
             "thread(s), shared with other jobs (CPU time, median of rounds).  Method and assumptions: the "
             "docstring of benchmarks/flops.py.", "",
             f"Scene: cavity at dx = 1/{a.dx:g}, {P.n} particles ({int(np.count_nonzero(P.kind == 0))} fluid).", "",
             "| quantity | value |", "|---|---|",
             f"| candidate pairs in the neighbour list (per rates call) | {counts['candidates']:,} |",
             f"| pairs inside the support | {counts['inside']:,} (fluid i: {counts['fluid_inside']:,}, of which "
             f"with a wall/ghost j: {counts['fluid_wall_inside']:,}) |"]
    for k, v in parts.items():
        lines.append(f"| flops: {k} | {v:,.0f} |")
    lines += [f"| flops per rates call | {flops:,.0f} ({flops / counts['inside']:.1f} per pair inside the support) |",
              f"| time per rates call (CPU) | {t * 1e3:.3f} ms ({t / counts['inside'] * 1e9:.2f} ns per pair inside) |",
              f"| achieved | {gflops:.2f} GFLOP/s |",
              f"| peak, scalar ({PEAK_SCALAR} flop/cycle/core x {threads}) | {sca:.1f} GFLOP/s: "
              f"**{100 * gflops / sca:.0f} %** |",
              f"| peak, AVX-512 FMA ({PEAK_VECTOR} flop/cycle/core x {threads}) | {vec:.1f} GFLOP/s: "
              f"**{100 * gflops / vec:.1f} %** |",
              f"| the pair-once loop (`numerics.pair_loop = \"symmetric\"`, the default since 2026-12-17) on the "
              f"same state | {t_sym * 1e3:.3f} ms ({t / t_sym:.2f}x less), {flops / t_sym / 1e9:.2f} GFLOP/s of the "
              f"gather form's work: {100 * flops / t_sym / 1e9 / sca:.0f} % of the scalar peak |", "",
              "Reading: the loop is scalar and bound by its instruction count (a square root and two divisions "
              "per pair, the kernel's range branches, gathers of eight arrays per neighbour, index and branch "
              "bookkeeping: removing a never-taken test from the pair loop made it 25 % faster; letting LLVM fuse "
              "multiply-adds into FMA instructions, hemosph.physics._numba.FASTMATH, 11 % faster), so it reaches a "
              "fraction of the scalar peak; the vector peak would need the pairs batched into SIMD lanes (e.g. a "
              "cell-pair kernel over sorted particles), which this code does not do."]
    write_result(RES / "flops.md", lines)


if __name__ == "__main__":
    main()
