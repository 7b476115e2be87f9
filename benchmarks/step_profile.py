"""Where a step's time goes: the cavity's developed flow at 1/80 and 1/160, by phase, and what recording adds.

    python benchmarks/step_profile.py [--dx 80 160] [--steps 400] [--threads 1] [--builds 30]

For each resolution the built-in ``cavity`` scene (its default numerics) is stepped from rest to t = 0.25 L/U
(the lid's shear layer has formed and the neighbour list is rebuilt every several steps: from rest it almost
never is), then ``--steps`` steps run under :mod:`cProfile` and every compiled or Python function's own time
(``tottime``) is summed into the phases below.  The profiler costs about a microsecond per call (some
120 calls a step), which the table's "python" row carries.  One numba thread by default: then process CPU
time, which other programs on a shared machine inflate far less than wall time, is also reported.

Phases: ``rates`` (the two pair-loop passes of a predictor-corrector step), ``neighbours`` (cells, sort,
distance passes, compaction, the half list; the skin check), ``walls`` (the Adami extrapolation of wall
pressure and dummy velocity), ``integrate`` (time step, predictor, corrector, ages, EOS), ``shifting``,
``guards``, ``python`` (everything else: the step loop's own code, argument packing, the boundaries' hooks).

``recording``: the same steps through :func:`hemosph.simulate` with the scene's output intervals (frames every
1 L/U, globals every 0.1) add the store's own functions (and pyarrow's) to the profile; reported as the
recording share of a step.  Then the neighbour build alone, A/B in this process on the developed state: the
one-distance-pass build against the former count-then-fill build (``SINGLE_PASS_MAX = -1``), alternating
``--builds`` times, median CPU time.  Written to benchmarks/results/step_profile.md (and .csv) with the command.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import os
import pstats
import shlex
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _machine import commit, cpu_name, write_history

import hemosph
from hemosph.physics import neighbors
from hemosph.physics._numba import get_threads, set_threads

HERE = Path(__file__).resolve().parent
OUT_MD = HERE / "results" / "step_profile.md"
OUT_CSV = HERE / "results" / "step_profile.csv"
PHASES = {
    "rates": ("rates",),
    "neighbours": ("_cell_pass", "_candidates", "_compact", "_halve", "_counting_sort", "_cells", "_prefix",
                   "build_cell_list", "build", "halve", "_neighbors", "_reorder", "cell_order"),
    "walls": ("extrapolate", "_extrapolate", "pack_extrapolation"),
    "integrate": ("predict", "correct", "time_step", "accumulate_age", "relative", "absolute", "_pressure",
                  "kick_drift", "final_kick", "wrap_x"),
    "shifting": ("shift", "_shift"),
    "guards": ("guard_scan", "closest_fluid_pair", "check_guards", "outside_region"),
}
FIELDS = ["date", "commit", "cpu", "threads", "dx", "n_particles", "steps", "ms_per_step", "cpu_ms_per_step",
          *[f"ms_{p}" for p in (*PHASES, "recording", "python")], "ms_build_one_pass", "ms_build_two_pass",
          "builds_per_step"]


def _phase(fn_name: str, filename: str) -> str:
    if "hemosph/io/" in filename or "pyarrow" in filename or "pandas" in filename:
        return "recording"
    for phase, names in PHASES.items():
        if fn_name in names and ("hemosph" in filename or "variants" in filename):
            return phase
    return "python"


def _phases(prof: cProfile.Profile) -> dict[str, float]:
    out = {p: 0.0 for p in (*PHASES, "recording", "python")}
    for (filename, _line, name), (_cc, _nc, tt, _ct, _callers) in pstats.Stats(prof).stats.items():
        out[_phase(name, filename)] += tt
    return out


def _developed(ndx: int):
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / ndx})
    sim = hemosph.Simulation(scene)
    while sim.t < 0.25:
        sim.step()
    return scene, sim


def profile_steps(ndx: int, steps: int, builds: int = 30) -> dict:
    scene, sim = _developed(ndx)
    every = scene.guards.check_every
    b0, n0 = sim.n_builds, sim.step_count
    prof = cProfile.Profile()
    w0, c0 = time.perf_counter(), time.process_time()
    prof.enable()
    for _ in range(steps):
        sim.step()
        if sim.step_count % every == 0:
            sim.check_guards()
    prof.disable()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    ph = _phases(prof)
    row = {"dx": f"1/{ndx}", "n_particles": sim.P.n, "steps": steps, "ms_per_step": wall / steps * 1e3,
           "cpu_ms_per_step": cpu / steps * 1e3, "builds_per_step": (sim.n_builds - b0) / (sim.step_count - n0),
           **{f"ms_{k}": v / steps * 1e3 for k, v in ph.items()}}
    # the neighbour build alone, one pass against two, alternating on this state
    args = (scene.numerics.neighbors, sim.P.x, sim.P.y, sim.support + sim.skin, sim.period_x)
    one, two = [], []
    saved = neighbors.SINGLE_PASS_MAX
    try:
        for k in range(2 * builds):
            neighbors.SINGLE_PASS_MAX = -1 if k % 2 else saved
            t0 = time.process_time()
            neighbors.build(*args)
            (two if k % 2 else one).append(time.process_time() - t0)
    finally:
        neighbors.SINGLE_PASS_MAX = saved
    row["ms_build_one_pass"] = statistics.median(one) * 1e3
    row["ms_build_two_pass"] = statistics.median(two) * 1e3
    return row


def recording_share(ndx: int, t1: float, t2: float) -> tuple[float, float, int]:
    """(recording ms per step, all ms per step, steps) of hemosph.simulate between t1 and t2, by the
    difference of two profiled runs."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / ndx})
    res = []
    with tempfile.TemporaryDirectory() as d:
        for t in (t1, t2):
            out = Path(d) / f"r{t:g}"
            shutil.rmtree(out, ignore_errors=True)
            prof = cProfile.Profile()
            w0 = time.perf_counter()
            prof.enable()
            r = hemosph.simulate(scene, out=out, t_end=t, progress=False)
            prof.disable()
            res.append((_phases(prof)["recording"], time.perf_counter() - w0, r.steps))
    (rec1, w1, s1), (rec2, w2, s2) = res
    n = s2 - s1
    return (rec2 - rec1) / n * 1e3, (w2 - w1) / n * 1e3, n


LOAD0 = " ".join(f"{v:.1f}" for v in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, nargs="+", default=[80, 160])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--builds", type=int, default=30)
    ap.add_argument("--no-md", action="store_true", help="append to the CSV only")
    a = ap.parse_args(argv)
    set_threads(a.threads)
    command = "python benchmarks/step_profile.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
            "threads": get_threads()}
    hemosph.simulate(hemosph.load_scene("cavity", {"numerics.dx": 1 / 20}), out=None, t_end=0.01,
                     progress=False)  # compile
    rows = []
    for ndx in a.dx:
        row = {**base, **profile_steps(ndx, a.steps, a.builds)}
        rec, allms, nrec = recording_share(ndx, 0.25, 1.25 if ndx <= 80 else 0.75)
        row["ms_recording"] = rec
        row["recording_steps"] = nrec
        row["simulate_ms_per_step"] = allms
        rows.append(row)
        write_history(OUT_CSV, FIELDS, [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()
                                         if k in FIELDS}])
        print(f"1/{ndx}: {row['ms_per_step']:.3f} ms/step; " + ", ".join(
            f"{p} {row[f'ms_{p}']:.3f}" for p in (*PHASES, "python")) + f"; recording {rec:.4f} ms/step; build "
            f"one pass {row['ms_build_one_pass']:.3f} ms, two passes {row['ms_build_two_pass']:.3f} ms", flush=True)
    if a.no_md:
        return 0
    lines = ["# Where a step's time goes (issue 27)", "",
             f"Made by `{command}` on {base['date']}, commit {base['commit']}, {base['cpu']}, "
             f"{base['threads']} numba thread(s), load average at the start {LOAD0} and at the end "
             f"{' '.join(f'{v:.1f}' for v in os.getloadavg())} (other programs on the machine).  "
             "Method: the docstring of benchmarks/step_profile.py (cProfile's "
             "own time per function, summed by phase, over the steps after t = 0.25 L/U of the cavity with its "
             "default numerics: Adami walls, Molteni delta-SPH, Fickian shifting, predictor-corrector).", "",
             "| phase | " + " | ".join(f"1/{r['dx'].split('/')[1]} ms/step | share" for r in rows) + " |",
             "|---|" + "---|---|" * len(rows)]
    for p in (*PHASES, "python"):
        cells = " | ".join(f"{r[f'ms_{p}']:.3f} | {100 * r[f'ms_{p}'] / r['ms_per_step']:.1f} %" for r in rows)
        lines.append(f"| {p} | {cells} |")
    lines.append("| **step (wall)** | " + " | ".join(f"**{r['ms_per_step']:.3f}** | " for r in rows) + " |")
    lines.append("| step (process CPU) | " + " | ".join(f"{r['cpu_ms_per_step']:.3f} | " for r in rows) + " |")
    lines += ["", "| | " + " | ".join(r["dx"] for r in rows) + " |", "|---|" + "---|" * len(rows),
              "| particles (fluid + wall) | " + " | ".join(str(r["n_particles"]) for r in rows) + " |",
              "| neighbour builds per step | " + " | ".join(f"{r['builds_per_step']:.3f}" for r in rows) + " |",
              "| recording (store functions, pyarrow) per step of `hemosph.simulate` | " + " | ".join(
                  f"{r['ms_recording']:.4f} ms ({100 * r['ms_recording'] / r['simulate_ms_per_step']:.2f} %, "
                  f"{r['recording_steps']} steps)" for r in rows) + " |",
              "| one neighbour build, one distance pass (median CPU ms) | " + " | ".join(
                  f"{r['ms_build_one_pass']:.3f}" for r in rows) + " |",
              "| one neighbour build, count then fill (the build before) | " + " | ".join(
                  f"{r['ms_build_two_pass']:.3f}" for r in rows) + " |", ""]
    OUT_MD.write_text("\n".join(lines))
    print(f"wrote {OUT_MD}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
