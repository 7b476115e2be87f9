"""The rates pass alone, the pair-once loop (``numerics.pair_loop = "symmetric"``) against its chunked, vectorised
form (``"simd"``, hemosph.physics.rates_simd), on the cavity's state at 1/80 after 20 steps, one thread.

    python benchmarks/simd_rates.py [--dx 80] [--calls 200] [--rounds 5]

Both rates variants of the cavity's default numerics (the predictor's Adami + Molteni; the corrector's with the
shifting sums) are called ``--calls`` times per round, the loops alternating round by round (so that a change in
the machine's load reaches both); per round the median and the minimum of one call.  The two loops' outputs are
compared too (largest difference relative to the output's largest magnitude).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
from _machine import commit, cpu_name

import hemosph
from hemosph.physics import neighbors
from hemosph.physics._numba import set_threads
from hemosph.physics.rates import make_rates
from hemosph.physics.rates_args import RatesConstants, pack
from hemosph.physics.rates_symmetric import WORK_COLUMNS, n_blocks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, default=80)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    set_threads(1)
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / a.dx})
    sim = hemosph.Simulation(scene)
    for _ in range(20):
        sim.step()
    P, nl = sim.P, sim.nl
    split = neighbors.halve(copy.copy(nl), n_blocks(P.n), P.kind)
    num = scene.numerics
    k = RatesConstants(sim.h, sim.nu, sim.c, sim.rho0, sim.period_x, num.beta_max, num.alpha, num.delta, sim._w_dx)
    work = np.empty((P.n, WORK_COLUMNS))
    print(f"cavity 1/{a.dx}, {P.n} particles, {nl.half_index.size} half-list entries, 1 thread, {cpu_name()}, "
          f"commit {commit()}")
    for shifting, name in ((False, "predictor (adami, molteni)"), (True, "corrector (+ shifting sums)")):
        calls, outs = {}, {}
        for pairing in ("symmetric", "simd"):
            fn = make_rates(num.kernel, num.wall, num.density_diffusion, shifting=shifting, periodic=False,
                            pairing=pairing)
            lists = split if pairing == "simd" else nl
            args = pack(P, lists, k, (0.0, 0.0), np.zeros(P.n), np.zeros(P.n), np.zeros(P.n), uw=sim._ug,
                        vw=sim._vg, last_shift=sim._last_shift, shift_sums=np.zeros((5, P.n)), half=True)
            extra = (work, split.half_split) if pairing == "simd" else (work,)
            fn(*args, *extra)
            calls[pairing] = (fn, args, extra)
            outs[pairing] = [args.drho.copy(), args.ax.copy(), args.ay.copy()] + list(args.shift_sums.copy())
        times = {p: [] for p in calls}
        for _ in range(a.rounds):
            for p, (fn, args, extra) in calls.items():
                ts = []
                for _ in range(a.calls):
                    t0 = time.perf_counter()
                    fn(*args, *extra)
                    ts.append(time.perf_counter() - t0)
                times[p].append((np.median(ts) * 1e3, np.min(ts) * 1e3))
        diff = max(float(np.abs(x - y).max() / np.abs(x).max()) for x, y in zip(outs["symmetric"], outs["simd"])
                   if np.abs(x).max() > 0)
        print(f"\n{name}: largest relative difference of the outputs {diff:.1e}")
        for p, v in times.items():
            print(f"  {p:9s} median ms/call by round: " + " ".join(f"{m:.3f}" for m, _ in v)
                  + "   min: " + " ".join(f"{m:.3f}" for _, m in v))
        med = {p: float(np.median([m for m, _ in v])) for p, v in times.items()}
        low = {p: float(np.min([m for _, m in v])) for p, v in times.items()}
        print(f"  simd / symmetric: {med['simd'] / med['symmetric']:.3f} (medians), "
              f"{low['simd'] / low['symmetric']:.3f} (minima)")


if __name__ == "__main__":
    main()
