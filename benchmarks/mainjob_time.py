"""How long `make run` takes: the main job's solver rate measured on a slice of its run, extrapolated.

    python benchmarks/mainjob_time.py [--t 0.16]

The main job (hemosph.app.mainjob: the realistic LV for three cycles with every particle tracked, then the
report) runs 2.4 s of simulated time.  This script runs the same scene with the same tracking for the first
``--t`` seconds into a temporary store (compile excluded: a short warm-up first), measures wall and CPU time,
counts the steps, and extrapolates the solver's wall time to the main job's step count (the particle count
stays within a few per cent over the cycles, so the cost per step is nearly constant).  The report takes
10-20 s more (measured by the main job itself; see its log).  A full `make run` is the definitive number;
this is the one that fits between other jobs on a shared machine.

Writes benchmarks/results/mainjob_time.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shutil
import tempfile
import time
from pathlib import Path

from _machine import commit, cpu_name

import hemosph
from hemosph.physics._numba import get_threads

RES = Path(__file__).resolve().parent / "results"
TRACK = {"tracking.select": "all", "tracking.interval": 0.01}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t", type=float, default=0.16, help="simulated seconds measured")
    a = ap.parse_args(argv)
    scene = hemosph.load_scene("lv_realistic", {**TRACK, "output.progress": False})
    T_job = 3 * scene.inlet.period
    warm = hemosph.Simulation(scene)
    warm.advance(0.002)  # compiles the engine
    dt = warm.last_dt
    tmp = Path(tempfile.mkdtemp(prefix="hemosph-mainjob-"))
    try:
        load0 = os.getloadavg()
        t0, c0 = time.perf_counter(), time.process_time()
        res = hemosph.simulate(scene, out=tmp / "run", t_end=a.t)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        load1 = os.getloadavg()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    steps_job = T_job / dt
    est = wall * steps_job / res.steps
    lines = [f"# Main job time ({datetime.datetime.now().isoformat(timespec='seconds')}, commit {commit()})", "",
             f"Command: `python benchmarks/mainjob_time.py --t {a.t:g}`", "",
             f"Machine: {cpu_name()}, {os.cpu_count()} cores, {get_threads()} numba threads; load average "
             f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (other jobs on the machine count).", "",
             "| quantity | value |", "|---|---|",
             f"| scene | lv_realistic, dx = {scene.numerics.dx * 1e3:g} mm, c = {scene.c:g} m/s, cfl = "
             f"{scene.numerics.cfl:g}, every particle tracked (samples every 0.01 s) |",
             f"| measured slice | t = 0-{a.t:g} s: {res.steps} steps, {res.n_particles} particles, "
             f"{wall:.1f} s wall, {cpu:.1f} s CPU (all threads) |",
             f"| main job | t = 0-{T_job:g} s: {steps_job:,.0f} steps (dt = {dt:.4g} s) |",
             f"| solver wall time, extrapolated | **{est:.0f} s** ({est / 60:.1f} min; the report adds 10-20 s) |"]
    RES.mkdir(parents=True, exist_ok=True)
    (RES / "mainjob_time.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
