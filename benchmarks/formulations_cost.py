"""Cost per step of each formulation choice (wall treatment, density diffusion, particle shifting) on the
same machine.

    python benchmarks/formulations_cost.py [--dx 40] [--steps 300] [--rounds 3] [--threads N]

Runs the cavity (Re = 1000) with each formulation for ``steps`` steps after 20 start-up steps, in
``rounds`` interleaved rounds (A B C D A B C D ...) so that a change of machine load hits every variant
alike, and reports the median ms per step and its ratio to the Morris formulation (Morris walls, no
diffusion: the default until 2026-12-16, :data:`analysis.cavity.MORRIS_C10`, on which every variant adds its
overrides), with the rates and the rest of the step apart, and the CPU time per step beside the wall time
(steadier on a shared machine).  Every variant runs at c = 10 U and cfl = 0.25, so the cost is per step,
not per simulated time (the default's c = 20 U, cfl = 0.375 takes 1.33x the steps).  Writes
benchmarks/results/formulations_cost.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

import numpy as np
from _machine import commit, cpu_name

import hemosph
from analysis.cavity import MORRIS_C10
from hemosph.physics._numba import get_threads, set_threads

OUT = Path(__file__).resolve().parent / "results" / "formulations_cost.md"
VARIANTS = {
    "morris (default until 2026-12-16)": {},
    "morris + molteni": {"numerics.density_diffusion": "molteni"},
    "adami": {"numerics.wall": "adami"},
    "adami + molteni": {"numerics.wall": "adami", "numerics.density_diffusion": "molteni"},
    "adami + molteni + shifting (default)": {"numerics.wall": "adami", "numerics.density_diffusion": "molteni",
                                   "numerics.shifting": "fickian"},
}


BASE = "morris (default until 2026-12-16)"  # every variant is MORRIS_C10 plus its overrides; ratios to this


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, default=40, help="1/dx")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args(argv)
    set_threads(a.threads)
    sims = {}
    for name, ov in VARIANTS.items():
        sims[name] = hemosph.Simulation(hemosph.load_scene("cavity", {**MORRIS_C10, "numerics.dx": 1.0 / a.dx, **ov}))
        for _ in range(20):
            sims[name].step()
    res = {name: [] for name in VARIANTS}
    for _ in range(a.rounds):
        for name, sim in sims.items():
            for k in sim.timers:
                sim.timers[k] = 0.0
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(a.steps):
                sim.step()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            res[name].append((wall / a.steps, sim.timers["rates"] / a.steps, cpu / a.steps))
    base = np.median([r[0] for r in res[BASE]])
    base_cpu = np.median([r[2] for r in res[BASE]])
    load = os.getloadavg()
    cmd = "python benchmarks/formulations_cost.py " + " ".join(argv if argv is not None else sys.argv[1:])
    n = sims[BASE].P.n
    lines = [
        "# Cost per step of the formulation choices", "",
        f"Made by: `{cmd}` on {datetime.date.today()} (commit {commit()}, {cpu_name()}, {get_threads()} "
        f"thread(s), load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores).", "",
        f"Cavity Re = 1000, dx = 1/{a.dx}, {a.steps} steps per variant and round, {a.rounds} interleaved rounds;",
        "medians. Adami's fluid fills the whole box (its dummies lie dx/2 outside the walls), so it has more",
        "particles at equal dx. The rates include the Adami extrapolation only where it runs inside them",
        "(after a neighbour rebuild); the extrapolation after each half step is in the rest.", "",
        "| formulation | particles (fluid) | ms per step | rates ms per step | rest ms per step | cost / default "
        "| cost per particle-step / default | CPU ms per step | CPU cost / default |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res.items():
        step = float(np.median([x[0] for x in r]))
        rates = float(np.median([x[1] for x in r]))
        cpu = float(np.median([x[2] for x in r]))
        P = sims[name].P
        nf = int(np.sum(P.kind == 0))
        lines.append(f"| {name} | {P.n} ({nf}) | {1e3 * step:.2f} | {1e3 * rates:.2f} | {1e3 * (step - rates):.2f} "
                     f"| {step / base:.2f} | {step / P.n / (base / n):.2f} | {1e3 * cpu:.2f} | {cpu / base_cpu:.2f} |")
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
