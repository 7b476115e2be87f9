"""Neighbour search: cell linked list against all-pairs, time per solver step (issue 6).

    python benchmarks/neighbor_search.py [--threads N] [--max-n 1e6] [--all-pairs-max 3e4] [--quick] [--replot]

Two measurements, written to benchmarks/results/ (neighbor_search.csv, neighbor_search.md,
neighbor_scaling.png):

* **The paper's table.** The realistic LV (geometries/lv_realistic.toml) at dx = 1, 0.7 and 0.5 mm,
  from rest.  For each dx the particles are built once and two :class:`hemosph.Simulation` copies
  step the same start state, one with ``numerics.neighbors = "cell_list"`` and one with
  ``"all_pairs"``.  ``numerics.skin_factor = 0``: the search runs at every step, as in the paper
  (with the solver's default Verlet skin a list is reused over several steps, and from rest almost
  never rebuilt, which would hide the search).  Both copies are first stepped twice (numba compiled or
  loaded from its cache, first list built), then timed in alternating blocks of ``--steps`` steps
  (cell, all-pairs, cell, all-pairs, ...); a block's time per step includes the guard checks every
  ``guards.check_every`` steps.  After each block the search alone is timed: the solver's own
  rebuild (``Simulation._neighbors(force=True)``, copies and periodic reordering included) at the
  current positions.  The figure reported is the fastest block, in process CPU time when numba runs
  one thread (other processes on a shared machine then cannot inflate it) and in wall time with more
  threads; the CSV has both clocks and the median block.
* **Scaling.** The lid-driven cavity at 1/dx from 26 to 994 (about 1e3 to 1e6 particles, walls and
  ghosts included, all of which the search handles), the same protocol; all-pairs only up to
  ``--all-pairs-max`` particles.  Slopes are least-squares fits of log(time) against log(N).

Particle counts are all particles (fluid + wall + ghost + open-boundary buffers).  ``make bench`` runs it
with ``--threads 1``: serial, like the paper's code, and steadier than two threads on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from _machine import commit, cpu_name

import hemosph
from analysis.cavity import MORRIS_C10
from hemosph.physics._numba import get_threads, set_threads
from hemosph.setup import builders

RESULTS = Path(__file__).resolve().parent / "results"
METHODS = ("cell_list", "all_pairs")
LV_DX_MM = (1.0, 0.7, 0.5)
PAPER_RATIO = {1.0: 45.0, 0.7: 90.0, 0.5: 158.0}  # Shahriari et al. 2010: all-pairs / linked-list time
PAPER_FLUID = {1.0: 6100, 0.7: 12600, 0.5: 25000}
CAVITY_NDX = (26, 49, 94, 167, 310, 542, 994)  # about 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6 particles


def _sims(name: str, overrides: dict, methods) -> dict:
    """One Simulation per method, all from one build of the particles (identical start states)."""
    scenes = {m: hemosph.load_scene(name, {**overrides, "numerics.neighbors": m, "numerics.skin_factor": 0.0,
                                           "output.progress": False}) for m in methods}
    layout = builders.build(scenes[methods[0]])
    return {m: hemosph.Simulation(scenes[m], layout=copy.deepcopy(layout)) for m in methods}


def _block(sim, steps: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per step over ``steps`` steps, guard checks included."""
    every = sim.scene.guards.check_every
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
        if sim.step_count % every == 0:
            sim.check_guards()
    return (time.process_time() - c0) / steps, (time.perf_counter() - w0) / steps


def _search(sim, reps: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per neighbour search as the solver runs it (copies and periodic
    cell reordering included), forced ``reps`` times at the current positions."""
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(reps):
        sim._neighbors(force=True)
    return (time.process_time() - c0) / reps, (time.perf_counter() - w0) / reps


def measure(sims: dict, steps: dict, blocks: int) -> dict:
    """Alternate timed blocks (steps, then searches) over the methods; per method the fastest and median block.

    The primary figures (``ms_per_step``, ``ms_per_search``) are process CPU time with one thread, which
    other processes on a shared machine do not inflate, and wall time with more threads (CPU time would
    add the threads up); both clocks are kept in the columns ``*_cpu`` and ``*_wall``.
    """
    for sim in sims.values():
        sim.step()
        sim.step()
    per = {m: {"step": [], "search": []} for m in sims}
    for _ in range(blocks):
        for m, sim in sims.items():
            per[m]["step"].append(_block(sim, steps[m]))
            per[m]["search"].append(_search(sim, max(1, steps[m] // 2)))
    clock = 0 if get_threads() == 1 else 1
    out = {}
    for m, d in per.items():
        sim = sims[m]
        row = {"n_particles": sim.P.n, "n_fluid": int(np.count_nonzero(sim.P.kind == 0)),
               "steps": steps[m] * blocks, "blocks": blocks, "clock": ("cpu", "wall")[clock]}
        for what in ("step", "search"):
            for k, name in enumerate(("cpu", "wall")):
                row[f"ms_per_{what}_{name}"] = 1e3 * min(v[k] for v in d[what])
            row[f"ms_per_{what}"] = 1e3 * min(v[clock] for v in d[what])
            row[f"ms_per_{what}_median"] = 1e3 * statistics.median(v[clock] for v in d[what])
        out[m] = row
    return out


def lv_table(steps: int, blocks: int, dxs, log) -> list[dict]:
    rows = []
    for dx in dxs:
        t0 = time.perf_counter()
        sims = _sims("lv_realistic", {"numerics.dx": dx * 1e-3}, METHODS)
        log(f"lv_realistic dx = {dx} mm: {sims['cell_list'].P.n} particles built in {time.perf_counter() - t0:.0f} s")
        res = measure(sims, {m: steps for m in METHODS}, blocks)
        for m in METHODS:
            rows.append({"part": "lv", "scene": "lv_realistic", "dx": dx * 1e-3, "dx_label": f"{dx} mm",
                         "method": m, **res[m]})
        c, a = res["cell_list"], res["all_pairs"]
        log(f"  cell list {c['ms_per_step']:.1f} ms/step, all-pairs {a['ms_per_step']:.1f} ms/step: ratio "
            f"{a['ms_per_step'] / c['ms_per_step']:.1f} (paper {PAPER_RATIO[dx]:.0f}); search alone "
            f"{c['ms_per_search']:.2f} / {a['ms_per_search']:.1f} ms")
        del sims
    return rows


def _steps_for(n: int, method: str, budget_s: float) -> int:
    """Steps per block so that a block takes about budget_s (rough cost model; at least 2)."""
    per_step = 1.2e-6 * n if method == "cell_list" else 1.2e-6 * n + 2.5e-9 * n * n
    return int(max(2, min(50, budget_s / per_step)))


def scaling(ndxs, ap_max: float, blocks: int, budget_s: float, log) -> list[dict]:
    rows = []
    for ndx in ndxs:
        t0 = time.perf_counter()
        over = {**MORRIS_C10, "numerics.dx": 1.0 / ndx, "fluid.nu": 1e-3}  # the formulation of the committed rows
        n_est = (ndx + 7) ** 2
        methods = METHODS if n_est <= ap_max * 1.1 else ("cell_list",)
        sims = _sims("cavity", over, methods)
        n = sims["cell_list"].P.n
        b = blocks if n < 3e5 else 1
        res = measure(sims, {m: _steps_for(n, m, budget_s) for m in methods}, b)
        for m in methods:
            rows.append({"part": "scaling", "scene": "cavity", "dx": 1.0 / ndx, "dx_label": f"1/{ndx}", "method": m,
                         **res[m]})
        log(f"cavity 1/dx = {ndx}: {n} particles, " + ", ".join(
            f"{m} {res[m]['ms_per_step']:.2f} ms/step (search {res[m]['ms_per_search']:.2f} ms)" for m in methods)
            + f" [{time.perf_counter() - t0:.0f} s]")
        del sims
    return rows


def slope(ns, ts) -> float:
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    if ns.size < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def slopes(rows: list[dict]) -> dict:
    """Fitted exponents of time per step and per search against N, per method (all points and N >= 1e4)."""
    out = {}
    for m in METHODS:
        r = sorted((x for x in rows if x["part"] == "scaling" and x["method"] == m), key=lambda x: x["n_particles"])
        big = [x for x in r if x["n_particles"] >= 1e4]
        for what in ("ms_per_step", "ms_per_search"):
            out[(m, what, "all")] = slope([x["n_particles"] for x in r], [x[what] for x in r])
            out[(m, what, ">=1e4")] = slope([x["n_particles"] for x in big], [x[what] for x in big])
        out[(m, "range")] = (r[0]["n_particles"], r[-1]["n_particles"]) if r else (0, 0)
    return out


def _dirty() -> bool:
    """True when tracked files differ from the commit (other developers' edits in the working tree)."""
    import subprocess

    try:
        r = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True,
                           cwd=Path(__file__).resolve().parent)
        return bool(r.stdout.strip())
    except OSError:
        return False


def chart(rows: list[dict], sl: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    style = {"cell_list": ("C0", "o", "cell linked list"), "all_pairs": ("C3", "s", "all pairs")}
    for m in METHODS:
        r = sorted((x for x in rows if x["part"] == "scaling" and x["method"] == m), key=lambda x: x["n_particles"])
        if not r:
            continue
        col, mk, lab = style[m]
        n = [x["n_particles"] for x in r]
        ax.loglog(n, [x["ms_per_step"] for x in r], marker=mk, color=col,
                  label=f"{lab}: step (slope {sl[(m, 'ms_per_step', 'all')]:.2f})")
        ax.loglog(n, [x["ms_per_search"] for x in r], marker=mk, color=col, ls="--", mfc="none",
                  label=f"{lab}: search alone (slope {sl[(m, 'ms_per_search', 'all')]:.2f})")
    lv = [x for x in rows if x["part"] == "lv"]
    for m in METHODS:
        r = [x for x in lv if x["method"] == m]
        if r:
            ax.loglog([x["n_particles"] for x in r], [x["ms_per_step"] for x in r], ls="none", marker="*", ms=11,
                      color=style[m][0], label=f"LV (1, 0.7, 0.5 mm), {style[m][2]}")
    ax.set_xlabel("particles N (fluid + wall + ghost)")
    clock = rows[0].get("clock", "wall") if rows else "wall"
    ax.set_ylabel(f"time per step or per search [ms, {'process CPU' if clock == 'cpu' else 'wall'} time]")
    thr = rows[0].get("threads", "?") if rows else "?"
    ax.set_title(f"Neighbour search: time per step against N (cavity, search every step, {thr} thread(s))",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def write_csv(rows: list[dict], base: dict, path: Path) -> None:
    import pandas as pd

    df = pd.DataFrame([{**base, **r} for r in rows])
    df.to_csv(path, index=False, float_format="%.6g")


def write_md(rows: list[dict], sl: dict, base: dict, cmd: str, notes: list[str], path: Path) -> None:
    lv = {(x["dx_label"], x["method"]): x for x in rows if x["part"] == "lv"}
    lines = ["# Neighbour search: cell linked list against all pairs", "",
             f"Made by `{cmd}` on {base['date']}, commit {base['commit']}, {base['cpu']}, {base['threads']} numba "
             f"thread(s), load average at start {base['load_start']}.", "",
             "Time per solver step (one predictor-corrector step: search, two rate evaluations, integration, open "
             "boundaries, guard checks every 10 steps) with the neighbour search run at every step "
             "(`numerics.skin_factor = 0`, as in the paper), fastest of the alternating timed blocks, clock: "
             f"{rows[0]['clock'] if rows else '?'} time (process CPU time with one thread, so that the other "
             "processes on this shared machine do not inflate it; wall time with more threads); compile time "
             "excluded. Search alone: the solver's own neighbour rebuild, forced at the positions reached. "
             "N counts every particle (fluid + wall + ghost + buffers).", "",
             "## The realistic LV (the paper's three cases)", "",
             "| dx | fluid (paper) | N | cell list ms/step | all pairs ms/step | ratio | paper ratio "
             "| search alone: cell / all pairs ms | search ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for dx in LV_DX_MM:
        c, a = lv.get((f"{dx} mm", "cell_list")), lv.get((f"{dx} mm", "all_pairs"))
        if c is None or a is None:
            continue
        lines.append(f"| {dx} mm | {c['n_fluid']} ({PAPER_FLUID[dx]}) | {c['n_particles']} | {c['ms_per_step']:.1f} "
                     f"| {a['ms_per_step']:.1f} | {a['ms_per_step'] / c['ms_per_step']:.1f}x | {PAPER_RATIO[dx]:.0f}x "
                     f"| {c['ms_per_search']:.2f} / {a['ms_per_search']:.1f} "
                     f"| {a['ms_per_search'] / c['ms_per_search']:.0f}x |")
    lines += ["", "## Scaling (lid-driven cavity), `neighbor_scaling.png`", "",
              "| method | N range | slope, step (all points) | slope, step (N >= 1e4) | slope, search alone (all) "
              "| slope, search alone (N >= 1e4) |", "|---|---|---|---|---|---|"]
    for m in METHODS:
        lo, hi = sl[(m, "range")]
        if not hi:
            continue
        lines.append(f"| {m} | {lo:.3g} - {hi:.3g} | {sl[(m, 'ms_per_step', 'all')]:.2f} "
                     f"| {sl[(m, 'ms_per_step', '>=1e4')]:.2f} | {sl[(m, 'ms_per_search', 'all')]:.2f} "
                     f"| {sl[(m, 'ms_per_search', '>=1e4')]:.2f} |")
    lines += ["", "| scene | dx | N | method | steps timed | ms/step (fastest block) | ms/step (median) "
              "| ms/step wall (fastest) | search ms (fastest) | search ms wall (fastest) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda x: (x["part"], x["n_particles"], x["method"])):
        lines.append(f"| {r['scene']} | {r['dx_label']} | {r['n_particles']} | {r['method']} | {r['steps']} "
                     f"| {r['ms_per_step']:.3g} | {r['ms_per_step_median']:.3g} | {r['ms_per_step_wall']:.3g} "
                     f"| {r['ms_per_search']:.3g} | {r['ms_per_search_wall']:.3g} |")
    lines += ["", "Reading the table: all pairs tests every pair (N^2 distance checks per search, slope 2 above), the "
              "cell list only the 3 x 3 surrounding cells (slope 1). The search-alone ratio is the one comparable with "
              "the paper's; the per-step ratio is smaller because the rest of a step (two rate evaluations, "
              "integration, wall pressure, open boundaries) costs the same with either search and is not small next "
              "to a compiled all-pairs loop at these N. In production runs the Verlet skin "
              "(`numerics.skin_factor`, default 0.1) reuses a list over several steps, so the cell-list search costs "
              "less per step than here.", "", *notes]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, help="numba threads (default: numba's default)")
    ap.add_argument("--steps", type=int, default=5, help="steps per timed block, LV table")
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks per method")
    ap.add_argument("--max-n", type=float, default=1.2e6, help="largest cavity in the scaling (particles)")
    ap.add_argument("--all-pairs-max", type=float, default=3.5e4, help="largest all-pairs case (particles)")
    ap.add_argument("--block-s", type=float, default=1.0, help="target wall time of a scaling block, s")
    ap.add_argument("--skip-lv", action="store_true", help="scaling only")
    ap.add_argument("--quick", action="store_true", help="smoke test: LV at 1 mm, cavity up to 1e4, into /tmp")
    ap.add_argument("--replot", action="store_true", help="only redraw neighbor_scaling.png from the CSV")
    a = ap.parse_args(argv)
    if a.replot:
        import pandas as pd

        rows = pd.read_csv(RESULTS / "neighbor_search.csv").to_dict("records")
        chart(rows, slopes(rows), RESULTS / "neighbor_scaling.png")
        return
    if a.threads:
        set_threads(a.threads)
    out = Path("/tmp/hemosph-neighbor-quick") if a.quick else RESULTS
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/neighbor_search.py " + " ".join(sys.argv[1:] if argv is None else argv)
    base = {"date": datetime.datetime.now().isoformat(timespec="seconds"),
            "commit": commit() + ("+dirty" if _dirty() else ""), "cpu": f"{cpu_name()} ({os.cpu_count()} CPUs)",
            "threads": get_threads(), "load_start": " ".join(f"{x:.1f}" for x in os.getloadavg())}

    def log(s):
        print(s, flush=True)

    t0 = time.perf_counter()
    rows = []
    if not a.skip_lv:
        rows += lv_table(1 if a.quick else a.steps, 1 if a.quick else a.blocks, LV_DX_MM[:1] if a.quick else LV_DX_MM,
                         log)
    max_n = 1.2e4 if a.quick else a.max_n
    ndxs = [n for n in CAVITY_NDX if (n + 7) ** 2 <= max_n]
    rows += scaling(ndxs, a.all_pairs_max, 1 if a.quick else a.blocks, a.block_s, log)
    sl = slopes(rows)
    notes = [f"Total benchmark wall time {time.perf_counter() - t0:.0f} s; load average at the end "
             f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (the 2-core machine is shared, hence CPU time "
             "and the fastest block). Largest cavity: 1/dx = " + str(ndxs[-1]) + "."]
    write_csv(rows, base, out / "neighbor_search.csv")
    write_md(rows, sl, base, cmd, notes, out / "neighbor_search.md")
    chart([{**base, **r} for r in rows], sl, out / "neighbor_scaling.png")
    log((out / "neighbor_search.md").read_text())


if __name__ == "__main__":
    main()
