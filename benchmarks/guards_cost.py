"""Cost of the solver's guards when nothing is wrong: fraction of the step time, in the same run.

    python benchmarks/guards_cost.py [--dx 40] [--steps 2000] [--threads N]

Runs the cavity (Re = 1000, scene defaults plus the clumping guard at guards.min_pair_distance = 0.001 dx, which the
scene default flow does not trip: its closest pair falls to ~0.04 dx at the lid corner)
for ``steps`` steps with ``Simulation.advance``'s schedule (guards every guards.check_every = 10 steps),
and reports the guards' share of the wall time of the same run (the solver's own timers), then the
cost of one call of each guard piece on the final state (guard_scan: non-finite, density, penetration,
kinetic energy; closest_fluid_pair: clumping) against one step.  Writes
benchmarks/results/guards_cost.md (replaced) with the command, machine, threads and load average.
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
from hemosph.physics._numba import get_threads, set_threads
from hemosph.run.diagnostics import closest_fluid_pair, guard_scan

OUT = Path(__file__).resolve().parent / "results" / "guards_cost.md"


def per_call(fn, k=50):
    fn()
    t0 = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - t0) / k


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, default=40, help="1/dx")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args(argv)
    set_threads(a.threads)
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / a.dx, "guards.min_pair_distance": 0.001})
    sim = hemosph.Simulation(scene)
    for _ in range(20):  # compile and settle the start-up transient
        sim.step()
    sim.check_guards()
    for k in sim.timers:
        sim.timers[k] = 0.0
    every = scene.guards.check_every
    t0 = time.perf_counter()
    for _ in range(a.steps):
        sim.step()
        if sim.step_count % every == 0:
            sim.check_guards()
    wall = time.perf_counter() - t0
    tg = sim.timers["guards"]
    P, nl = sim.P, sim.nl
    xlo, xhi, ylo, yhi = sim.box
    t_scan = per_call(lambda: guard_scan(P.x, P.y, P.u, P.v, P.rho, P.m, P.kind, sim.rho0, xlo, xhi, ylo, yhi, True))
    t_pair = per_call(lambda: closest_fluid_pair(P.x, P.y, P.kind, nl.offset, nl.index, sim.period_x))
    t_check = per_call(sim.check_guards)
    t_step = wall / a.steps
    load = os.getloadavg()
    cmd = "python benchmarks/guards_cost.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = [
        "# Cost of the guards when nothing is wrong", "",
        f"Made by: `{cmd}` on {datetime.date.today()} (commit {commit()}, {cpu_name()}, {get_threads()} "
        f"thread(s), load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores).", "",
        f"Cavity Re = 1000, dx = 1/{a.dx} ({P.n} particles, {int(np.sum(P.kind == 0))} fluid), {a.steps} steps "
        f"after 20 start-up steps, guards every guards.check_every = {every} steps (non-finite, density, "
        "penetration, and clumping at guards.min_pair_distance = 0.001 dx).", "",
        "| quantity | value |", "|---|---|",
        f"| wall time of the run | {wall:.2f} s ({1e3 * t_step:.2f} ms per step) |",
        f"| of which guards (solver timer, same run) | {tg:.3f} s = **{tg / wall:.2%}** of the step time |",
        f"| one check_guards call | {1e3 * t_check:.3f} ms = {t_check / t_step:.2f} steps |",
        f"| one guard_scan (non-finite, density, penetration, energy) | {1e3 * t_scan:.3f} ms |",
        f"| one closest_fluid_pair (clumping, from the neighbour list) | {1e3 * t_pair:.3f} ms |",
        f"| guards if checked every step (estimate: check / step) | {t_check / (t_step + t_check):.1%} |",
        "",
        "The clumping guard reuses the neighbour list of the step (no search of its own) and, like the",
        f"others, runs only every check_every steps: one check costs {t_check / t_step:.2f} of a step, so the",
        f"guards add about {t_check / t_step / every:.1%} to a run checked every {every} steps. The timings of a",
        "loaded machine (see the load average) scatter; the fraction is taken within one run.",
    ]
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
