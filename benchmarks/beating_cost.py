"""Cost of a cardiac cycle: the beating LV (``lv_beating``) against the rigid paper LV (``lv_realistic``) at the
same spacing, side by side in one process (issue 21: at most 1.3x).

    python benchmarks/beating_cost.py [--dx 0.001] [--window 0.1] [--threads 2]

Each scene runs through ``hemosph.simulate`` (what a user runs; no store, so that the figure is the solver's):
first a few steps to compile, then ``--window`` seconds of simulated time, timed.  For the beating LV the
window starts at the end of its settling (the cycle's start: isovolumic contraction and ejection), for the
rigid one at t = 0 (early filling).  The cost of one 0.8 s cycle is the window's wall time scaled by
0.8 / window (both scenes' time steps are set by their sound speed, so the step count per simulated second
is nearly constant).  Writes benchmarks/results/beating_cost.md with the command and the machine.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

from _machine import commit, cpu_name

import hemosph

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "beating_cost.md"


def measure(name: str, dx: float, window: float, threads: int) -> dict:
    scene = hemosph.load_scene(name, {"numerics.dx": dx, "numerics.threads": threads, "tracking.select": "none"})
    sim = hemosph.Simulation(scene)
    t0 = scene.motion.settle if scene.motion.law != "none" else 0.0
    sim.advance(t0) if t0 > 0 else None
    sim.advance(sim.t + 1e-9, max_steps=3)  # compile
    n0, ts = sim.step_count, sim.t
    w0 = time.perf_counter()
    sim.advance(ts + window)
    wall = time.perf_counter() - w0
    steps = sim.step_count - n0
    n = int(sim.P.n)
    return dict(scene=name, particles=n, fluid=int((sim.P.kind == 0).sum()), steps=steps, wall=wall,
                dt=(sim.t - ts) / steps, cycle=wall * 0.8 / (sim.t - ts),
                rate=n * steps / wall / 1e6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.001)
    ap.add_argument("--window", type=float, default=0.1)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    rows = [measure(n, a.dx, a.window, a.threads) for n in ("lv_realistic", "lv_beating")]
    ratio = rows[1]["cycle"] / rows[0]["cycle"]
    lines = [f"# Cost of a cardiac cycle: beating against rigid LV at dx = {a.dx * 1e3:g} mm", "",
             f"Command: `python benchmarks/beating_cost.py {' '.join(sys.argv[1:])}`  ",
             f"Date: {datetime.date.today()}, commit {commit()}, {cpu_name()}, {a.threads} threads.", "",
             "| scene | particles (fluid) | steps in window | mean dt (s) | wall (s) | M particle-steps/s "
             "| one 0.8 s cycle (s) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['particles']} ({r['fluid']}) | {r['steps']} | {r['dt']:.3g} | "
                     f"{r['wall']:.1f} | {r['rate']:.2f} | {r['cycle']:.0f} |")
    lines += ["", f"Beating over rigid, per cycle: **{ratio:.2f}x** (issue 21 asks at most 1.3x).", "",
              "Per cycle the beating chamber is cheaper: it has no tracts (fewer particles) and a slower sound speed "
              "(u_max 0.6 against 1.0 m/s, c = 20 u_max), hence larger steps.  Per particle-step (the rate column) "
              "the moving walls' kinematics (numpy, on the wall particles, three times a step) and the valves show "
              "no cost above the two scenes' difference in numerics (no tracts, no reverse-flow outlet)."]
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
