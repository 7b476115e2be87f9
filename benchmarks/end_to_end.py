"""Time per step of what a user runs against the benchmark's loop: the cavity by four paths, side by side.

    python benchmarks/end_to_end.py [--dx 80] [--t 0.25 1.25] [--threads 1] [--rounds 3]
                                    [--paths step advance simulate cli]

Each path runs the built-in ``cavity`` scene (its default numerics and output intervals: frames every 1 s,
globals every 0.1 s) from t = 0 twice, to the two end times ``--t`` (default 0.25 and 1.25 L/U), and its time
per step is the difference of the two runs' wall times over the difference of their step counts, so that
start-up, compilation (or loading it from the cache) and the first steps' transient cancel and what is left
is the cost of a step of the developed flow:

* ``step``: the benchmark's own loop (``Simulation.step`` and the guards every ``guards.check_every``
  steps, as :func:`throughput.measure` runs it), in this process;
* ``advance``: ``Simulation.advance(t_end)``, in this process;
* ``simulate``: ``hemosph.simulate(scene, out=DIR, t_end=...)``, recording a store, in this process;
* ``cli``: ``python -m hemosph run cavity --out DIR --t-end T --no-progress`` in a fresh process (its
  import and cache loading cancel in the difference); ``cli-bar``: the same with the progress bar (the
  default; drawn into a pipe), not among the default paths.

The paths run in a rotating order in every round (a drift of the machine's speed does not favour one), and
each round's ratio path / step is reported and its median over the rounds.  One warm-up run compiles (or loads)
the pair loops first.  Rows go to ``benchmarks/results/end_to_end.csv`` with the command line; the summary is
printed.  The benchmark's own ``throughput.py`` loop starts from the fluid at rest, where the neighbour list
is rarely rebuilt: its ``--developed`` option measures from t = 0.25 instead, the state this compares.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import commit, cpu_name, write_history

import hemosph
from hemosph.physics._numba import get_threads, set_threads

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "end_to_end.csv"
FIELDS = ["date", "commit", "cpu", "command", "threads", "dx", "round", "path", "t1", "t2", "steps1", "steps2",
          "wall1_s", "wall2_s", "ms_per_step", "ratio_to_step"]
PATHS = ("step", "advance", "simulate", "cli", "cli-bar")


def _scene(ndx: int):
    return hemosph.load_scene("cavity", {"numerics.dx": 1.0 / ndx})


def run_once(path: str, ndx: int, t_end: float, work: Path) -> tuple[float, int]:
    """(wall seconds, steps) of one run of ``path`` from t = 0 to ``t_end``."""
    if path in ("step", "advance"):
        scene = _scene(ndx)
        t0 = time.perf_counter()
        sim = hemosph.Simulation(scene)
        if path == "step":
            every = scene.guards.check_every
            while sim.t < t_end - 1e-12:
                sim.step()
                if sim.step_count % every == 0:
                    sim.check_guards()
            sim.check_guards()
        else:
            sim.advance(t_end)
        return time.perf_counter() - t0, sim.step_count
    out = work / f"{path}-{t_end:g}"
    shutil.rmtree(out, ignore_errors=True)
    if path == "simulate":
        t0 = time.perf_counter()
        r = hemosph.simulate(_scene(ndx), out=out, t_end=t_end, progress=False)
        return time.perf_counter() - t0, r.steps
    if path in ("cli", "cli-bar"):
        env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": str(get_threads())}
        cmd = [sys.executable, "-m", "hemosph", "run", "cavity", "--set", f"numerics.dx={1.0 / ndx!r}",
               "--out", str(out), "--t-end", repr(t_end), "--threads", str(get_threads())]
        if path == "cli":
            cmd.append("--no-progress")
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        wall = time.perf_counter() - t0
        from hemosph.io.store import Store

        return wall, int(Store(out).globals()["step"].max())
    raise ValueError(f"unknown path {path!r}; choose from {', '.join(PATHS)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, default=80, help="1/dx of the cavity")
    ap.add_argument("--t", type=float, nargs=2, default=[0.25, 1.25], metavar=("T1", "T2"),
                    help="the two end times (L/U)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--paths", nargs="+", choices=PATHS, default=list(PATHS[:4]))
    a = ap.parse_args(argv)
    if "step" not in a.paths:
        a.paths = ["step", *a.paths]
    set_threads(a.threads)
    t1, t2 = a.t
    command = "python benchmarks/end_to_end.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
            "command": command, "threads": a.threads, "dx": f"1/{a.dx}", "t1": t1, "t2": t2}
    ratios: dict[str, list[float]] = {p: [] for p in a.paths}
    ms_all: dict[str, list[float]] = {p: [] for p in a.paths}
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        run_once("simulate", a.dx, 0.01, work)  # compile (or load) every pass the paths use
        for rnd in range(1, a.rounds + 1):
            k = (rnd - 1) % len(a.paths)
            order = a.paths[k:] + a.paths[:k]
            res = {}
            for p in order:
                w1, s1 = run_once(p, a.dx, t1, work)
                w2, s2 = run_once(p, a.dx, t2, work)
                res[p] = (w1, w2, s1, s2, (w2 - w1) / (s2 - s1) * 1e3)
            rows = []
            for p in a.paths:
                w1, w2, s1, s2, ms = res[p]
                ratio = ms / res["step"][4]
                ratios[p].append(ratio)
                ms_all[p].append(ms)
                rows.append({**base, "round": rnd, "path": p, "steps1": s1, "steps2": s2, "wall1_s": round(w1, 3),
                             "wall2_s": round(w2, 3), "ms_per_step": round(ms, 4), "ratio_to_step": round(ratio, 4)})
                print(f"round {rnd}, {p:>8}: {ms:.3f} ms/step ({s2 - s1} steps in {w2 - w1:.2f} s), "
                      f"{ratio:.3f} x the step loop", flush=True)
            write_history(OUT, FIELDS, rows)
    print(f"\n{a.threads} thread(s), cavity 1/{a.dx}, steps between t = {t1:g} and {t2:g}:")
    for p in a.paths:
        print(f"  {p:>8}: median {statistics.median(ms_all[p]):.3f} ms/step, "
              f"{statistics.median(ratios[p]):.3f} x the step loop")
    return 0


if __name__ == "__main__":
    sys.exit(main())
