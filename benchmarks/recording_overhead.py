"""The cost of recording: one scene run with tracking none / all / cohorts, samples every step or every N steps.

    python benchmarks/recording_overhead.py [--scene cavity] [--dx 80] [--steps 300] [--repeat 3] [--threads N]

Every configuration runs ``hemosph.simulate`` on the same scene for the same number of steps (t_end =
steps x dt of the first step), writing a store (frames at t = 0 and the end, globals every 10 steps), in
this one process: first a short warm-up of every configuration (numba compiles, excluded), then
``--repeat`` rounds that run the configurations one after the other, so a change in the machine's load
hits them all alike.  The wall time of a configuration is the median over the rounds, measured around the
whole ``simulate`` call (set-up and the store's final commit included), and its ratio is to the baseline
``none`` (nothing tracked, the same store otherwise), a ratio of medians.  The process's CPU time
(``time.process_time``, all its threads) is measured around the same call and reported beside it: on a
shared machine it is the steadier of the two, while the wall time also holds what the CPU waits for (the
store's fsync).  For CPU time the table also gives the "paired" ratio: the median over the rounds of the
ratio within a round, so that a change in load between rounds cancels.
``tracking.select = all`` also switches on the shear history (velocity gradient, fused into the corrector's
rates pass, and the integrals at every step), so "all, no store" shows that part alone.

Writes benchmarks/results/recording_overhead.csv (rows appended with date, commit, CPU and threads) and
benchmarks/results/recording_overhead.md (the latest run).
"""

from __future__ import annotations

import argparse
import datetime
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import commit, cpu_name, write_history

import hemosph
from analysis.cavity import MORRIS_C10
from hemosph.physics._numba import get_threads, set_threads

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["date", "commit", "cpu", "threads", "scene", "dx", "n_particles", "n_fluid", "steps", "config",
          "select", "sample_every", "store", "repeat", "wall_s", "ratio", "sample_rows", "sample_steps",
          "bytes_per_sample", "cpu_s", "cpu_ratio", "formulation", "cpu_ratio_paired"]
# --formulation: the scene's own numerics, or (cavity) its numerics until 2026-12-16, which every row of the
# history before that date used
FORMULATIONS = {"scene": {}, "morris-c10": MORRIS_C10}


def configs(n_fluid: int) -> list[dict]:
    """(name, tracking overrides, sample every N steps, store?) of the configurations, baseline first."""
    quarter = [0.0, 0.5, 0.0, 0.5]
    return [
        {"config": "none", "select": "none", "every": 0, "store": True, "ov": {}},
        {"config": "none, no store", "select": "none", "every": 0, "store": False, "ov": {}},
        {"config": "all, no store (shear history only)", "select": "all", "every": 0, "store": False, "ov": {}},
        {"config": "all, every 100 steps", "select": "all", "every": 100, "store": True, "ov": {}},
        {"config": "all, every 10 steps", "select": "all", "every": 10, "store": True, "ov": {}},
        {"config": "all, every step", "select": "all", "every": 1, "store": True, "ov": {}},
        {"config": f"random {n_fluid // 10} (10 %), every step", "select": "random", "every": 1, "store": True,
         "ov": {"tracking.n": n_fluid // 10, "tracking.seed": 1}},
        {"config": "region (a quarter of the box), every 10 steps", "select": "region", "every": 10, "store": True,
         "ov": {"tracking.region": quarter}},
    ]


def scene_for(base: dict, cfg: dict, dt: float, steps: int):
    ov = {**base, "tracking.select": cfg["select"], **cfg["ov"], "output.frame_interval": steps * dt,
          "output.globals_interval": 10 * dt}
    if cfg["every"]:
        ov["tracking.interval"] = cfg["every"] * dt
    return ov


def run_once(scene_name, ov, t_end, out):
    scene = hemosph.load_scene(scene_name, ov)
    t0, c0 = time.perf_counter(), time.process_time()
    hemosph.simulate(scene, out=out, t_end=t_end, progress=False)
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="cavity")
    ap.add_argument("--dx", type=float, default=80, help="cavity: 1/dx (80 -> dx = 1/80); other scenes: dx in m")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--formulation", choices=list(FORMULATIONS), default="scene",
                    help="scene: the scene's defaults; morris-c10: the cavity's numerics until 2026-12-16")
    a = ap.parse_args(argv)
    if a.threads:
        set_threads(a.threads)
    dx = 1.0 / a.dx if a.dx > 1 else a.dx
    base = {**FORMULATIONS[a.formulation], "numerics.dx": dx, "output.progress": False}
    if a.threads:
        base["numerics.threads"] = a.threads
    sim = hemosph.Simulation(hemosph.load_scene(a.scene, base))
    dt = sim.step()  # compiles the engine; the step of the start, used to place samples every N steps
    n_all, n_fluid = sim.P.n, int(np.count_nonzero(sim.P.kind == 0))
    t_end = a.steps * dt
    cfgs = configs(n_fluid)
    tmp = Path(tempfile.mkdtemp(prefix="hemosph-recording-"))
    try:
        for i, c in enumerate(cfgs):  # warm-up: every configuration compiles what it needs
            run_once(a.scene, scene_for(base, c, dt, 5), 5 * dt, tmp / f"warm{i}" if c["store"] else None)
        walls = {c["config"]: [] for c in cfgs}
        cpus = {c["config"]: [] for c in cfgs}
        rows_of, bytes_of, steps_of = {}, {}, {}
        for r in range(a.repeat):
            for i, c in enumerate(cfgs):
                out = tmp / f"r{r}-{i}" if c["store"] else None
                w, cp = run_once(a.scene, scene_for(base, c, dt, a.steps), t_end, out)
                walls[c["config"]].append(w)
                cpus[c["config"]].append(cp)
                if out is not None:
                    st = hemosph.open_store(out)
                    info = st.info().get("samples", {"rows": 0, "bytes": 0})
                    rows_of[c["config"]], bytes_of[c["config"]] = info["rows"], info["bytes"]
                    steps_of[c["config"]] = st.samples(columns=["step"]).step.nunique() if info["rows"] else 0
                    shutil.rmtree(out)
                print(f"round {r + 1}/{a.repeat} {c['config']}: {w:.3f} s wall, {cp:.3f} s CPU", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    stamp = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
             "threads": get_threads()}
    ref = statistics.median(walls[cfgs[0]["config"]])
    ref_cpu = statistics.median(cpus[cfgs[0]["config"]])
    base_cpu = cpus[cfgs[0]["config"]]
    rows = []
    for c in cfgs:
        w = statistics.median(walls[c["config"]])
        cp = statistics.median(cpus[c["config"]])
        n_rows = rows_of.get(c["config"], 0)
        rows.append({**stamp, "scene": a.scene, "dx": f"1/{a.dx:g}" if a.dx > 1 else f"{dx:g}", "n_particles": n_all,
                     "n_fluid": n_fluid, "steps": a.steps, "config": c["config"], "select": c["select"],
                     "sample_every": c["every"], "store": c["store"], "repeat": a.repeat, "wall_s": round(w, 4),
                     "ratio": round(w / ref, 4), "sample_rows": n_rows,
                     "sample_steps": steps_of.get(c["config"], 0),
                     "bytes_per_sample": round(bytes_of[c["config"]] / n_rows, 1) if n_rows else "",
                     "cpu_s": round(cp, 4), "cpu_ratio": round(cp / ref_cpu, 4), "formulation": a.formulation,
                     "cpu_ratio_paired": round(statistics.median(
                         [x / b for x, b in zip(cpus[c["config"]], base_cpu)]), 4)})
    RESULTS.mkdir(parents=True, exist_ok=True)
    csv_path = RESULTS / "recording_overhead.csv"
    write_history(csv_path, FIELDS, rows)
    cmd = "python benchmarks/recording_overhead.py" + (" " + " ".join(sys.argv[1:]) if argv is None and
                                                        sys.argv[1:] else "")
    lines = [f"# Recording overhead ({stamp['date']}, commit {stamp['commit']})", "",
             f"Command: `{cmd}`", "",
             f"Machine: {stamp['cpu']}, {os.cpu_count()} cores, {stamp['threads']} numba thread(s); shared with "
             "other jobs, so the wall times are medians and only indicative; the ratios come from one process, "
             "the configurations interleaved round by round.", "",
             f"Scene: {a.scene} ({a.formulation} numerics) at dx = {rows[0]['dx']} ({n_all} particles, {n_fluid} "
             f"fluid), {a.steps} steps "
             f"(dt = {dt:.4g} s), {a.repeat} rounds; every run writes a store (frames at t = 0 and the end, "
             "globals every 10 steps) unless marked \"no store\".", "",
             "| configuration | sample rows | steps sampled | wall (median) | ratio to none | CPU (median) "
             "| CPU ratio | CPU ratio, paired | bytes per sample |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['sample_rows']:,} | {r['sample_steps']} | {r['wall_s']:.3f} s | "
                     f"{r['ratio']:.3f} | {r['cpu_s']:.3f} s | {r['cpu_ratio']:.3f} | {r['cpu_ratio_paired']:.3f} | "
                     f"{r['bytes_per_sample']} |")
    every100 = next(r for r in rows if r["config"] == "all, every 100 steps")
    shear_only = next(r for r in rows if r["config"].startswith("all, no store"))
    bare = next(r for r in rows if r["config"] == "none, no store")
    lines += ["", f"Recording every fluid particle every 100th step costs {100 * (every100['ratio'] - 1):.1f} % "
              f"extra wall time ({100 * (every100['cpu_ratio'] - 1):.1f} % extra CPU time, "
              f"{100 * (every100['cpu_ratio_paired'] - 1):.1f} % paired; issue 4 asks for at "
              "most 10 % on the cavity at dx = 1/80), shear history included.  Noise: `none, no store` "
              f"against `none` (the same solver work) reads {100 * (bare['cpu_ratio_paired'] - 1):+.1f} % paired.",
              f"Of that, sampling and writing alone (`all, every 100 steps` against `all, no store`) cost "
              f"{100 * (every100['ratio'] / shear_only['ratio'] - 1):.1f} % wall / "
              f"{100 * (every100['cpu_ratio'] / shear_only['cpu_ratio'] - 1):.1f} % CPU, and the shear history "
              f"(`all, no store` against `none, no store`) {100 * (shear_only['ratio'] / bare['ratio'] - 1):.1f} % "
              f"wall / {100 * (shear_only['cpu_ratio'] / bare['cpu_ratio'] - 1):.1f} % CPU.",
              "`all, no store` is the shear history alone (velocity gradient and integrals at every step, "
              "nothing written); the difference to the rows with a store is the sampling and writing.  "
              "Steps sampled: the distinct steps in the samples table (t = 0 and the last step included)."]
    (RESULTS / "recording_overhead.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
