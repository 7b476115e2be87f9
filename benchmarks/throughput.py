"""Throughput of the solver: particle-steps per second on the cavity, compile time excluded.

    python benchmarks/throughput.py [--dx 40 80 160] [--steps 300] [--threads N]
                                    [--formulation morris-c10|scene|scene-kdk|scene-gather|scene-kdk-gather|scene-simd]
                                    [--developed T]

One predictor-corrector step (two rate evaluations) counts once, and so does one kick-drift-kick step (one
evaluation, same dt: ``--formulation scene-kdk``, the cavity's defaults with ``numerics.integrator = "kdk"``);
particle-steps count every particle the step computes (fluid + wall + ghost), and the fluid-only figure is
printed beside it.  Each row is
appended to benchmarks/results/throughput.csv with the git commit, CPU, thread count and date, so the
file keeps the history and a slowdown shows.  The history's formulation (the default, and every row
without a ``formulation`` entry) is the cavity's numerics until 2026-12-16 (``morris-c10``,
:data:`analysis.cavity.MORRIS_C10`: Morris walls, no diffusion, no shifting); ``--formulation scene``
measures the cavity's own default since (Adami + Molteni + shifting, about 1.5x the cost per step,
benchmarks/results/formulations_cost.md).  Since 2026-12-17 every formulation runs the pair-once rates pass
(``numerics.pair_loop = "symmetric"``, hemosph.physics.rates_symmetric); ``scene-gather`` and ``scene-kdk-gather`` are
``scene`` and ``scene-kdk`` with the former gather pass, which the rows before that date measured; ``scene-simd`` is
``scene`` with the chunked, vectorised pair-once pass (``numerics.pair_loop = "simd"``, hemosph.physics.rates_simd).
"""

from __future__ import annotations

import argparse
import datetime
import time
from pathlib import Path

import numpy as np
from _machine import commit, cpu_name, write_history

import hemosph
from analysis.cavity import MORRIS_C10
from hemosph.physics._numba import get_threads, set_threads

OUT = Path(__file__).resolve().parent / "results" / "throughput.csv"
FIELDS = ["date", "commit", "cpu", "threads", "scene", "dx", "n_particles", "n_fluid", "steps", "wall_s",
          "Mpps_all", "Mpps_fluid", "ms_per_step", "t_neighbors", "t_rates", "t_integrate", "t_guards", "t_openbc",
          "t_shear", "t_shifting", "formulation", "start_t"]
FORMULATIONS = {"morris-c10": MORRIS_C10, "scene": {}, "scene-kdk": {"numerics.integrator": "kdk"},
                "scene-gather": {"numerics.pair_loop": "gather"},
                "scene-kdk-gather": {"numerics.integrator": "kdk", "numerics.pair_loop": "gather"},
                "scene-simd": {"numerics.pair_loop": "simd"}}


def measure(ndx: int, steps: int, warm: int = 20, formulation: str = "morris-c10", start_t: float = 0.0) -> dict:
    """One row: ``steps`` steps of the cavity at 1/ndx after ``warm`` steps, or (``start_t`` > 0) from the
    first step past t = start_t L/U, where the flow has developed and the neighbour list is rebuilt every
    several steps (from rest it is rarely rebuilt, so the row is optimistic: benchmarks/end_to_end.py)."""
    scene = hemosph.load_scene("cavity", {**FORMULATIONS[formulation], "numerics.dx": 1.0 / ndx})
    sim = hemosph.Simulation(scene)
    for _ in range(warm):  # compile (or load from cache) and settle the start-up transient
        sim.step()
    while sim.t < start_t:
        sim.step()
    for k in sim.timers:
        sim.timers[k] = 0.0
    t0 = time.perf_counter()
    for i in range(steps):
        sim.step()
        if (i + 1) % scene.guards.check_every == 0:
            sim.check_guards()
    wall = time.perf_counter() - t0
    nf = int(np.count_nonzero(sim.P.kind == 0))
    return {"scene": "cavity", "dx": f"1/{ndx}", "n_particles": sim.P.n, "n_fluid": nf, "steps": steps,
            "wall_s": round(wall, 4), "Mpps_all": round(sim.P.n * steps / wall / 1e6, 4),
            "Mpps_fluid": round(nf * steps / wall / 1e6, 4), "ms_per_step": round(wall / steps * 1e3, 4),
            **{f"t_{k}": round(v / steps * 1e3, 4) for k, v in sim.timers.items()}, "formulation": formulation,
            "start_t": start_t}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, nargs="+", default=[40, 80, 160], help="1/dx values")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--developed", type=float, default=0.0, metavar="T",
                    help="measure from t = T L/U (a developed flow; 0.25 is what benchmarks/end_to_end.py compares) "
                         "instead of from rest")
    ap.add_argument("--formulation", choices=list(FORMULATIONS), default="morris-c10",
                    help="morris-c10: the history's numerics (default); scene: the cavity's defaults; "
                         "scene-kdk: those with kick-drift-kick integration; -gather: with the gather pass; "
                         "scene-simd: the cavity's defaults with the vectorised pair-once pass")
    a = ap.parse_args(argv)
    if a.threads:
        set_threads(a.threads)
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": commit(), "cpu": cpu_name(),
            "threads": get_threads()}
    for ndx in a.dx:
        row = {**base, **measure(ndx, a.steps, formulation=a.formulation, start_t=a.developed)}
        write_history(OUT, FIELDS, [row])  # each row as it is measured
        print(f"cavity dx=1/{ndx}: {row['n_particles']} particles, {row['Mpps_all']:.2f} M particle-steps/s "
              f"({row['Mpps_fluid']:.2f} M fluid), {row['ms_per_step']:.2f} ms/step "
              f"[neighbours {row['t_neighbors']:.2f}, rates {row['t_rates']:.2f}, integrate "
              f"{row['t_integrate']:.2f} ms] on {base['threads']} threads, {base['cpu']}, {a.formulation} numerics")


if __name__ == "__main__":
    main()
