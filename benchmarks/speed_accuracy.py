"""The speed-accuracy chart: cavity at Re = 1000, error against Ghia versus cost, ours and PySPH's.

    python benchmarks/speed_accuracy.py [--sweep DIR ...] [--time cpu|wall]

Reads the results tables of the speed-accuracy sweeps (``hemosph sweep benchmarks/sweeps/speed_accuracy.toml``
and ``speed_accuracy_fine.toml``; default directories runs/sweeps/speed_accuracy and
runs/sweeps/speed_accuracy_fine) and PySPH's cases (benchmarks/results/pysph_cavity.csv, made by
benchmarks/pysph_cavity.py), and writes

* benchmarks/results/speed_accuracy.csv: one row per point (ours: formulation, dx, error figures, wall and CPU
  time, particle-steps/s, steadiness; PySPH: the same columns).  Rows of earlier runs whose sweep directory
  is not on this machine are kept (a point is replaced when its (code, formulation, dx) is measured again);
* benchmarks/results/speed_accuracy.png: RMS error ``sqrt((rms_u^2 + rms_v^2)/2)`` at Ghia's 17 points per
  centreline (the paper's strip profiles averaged over the last 5 L/U, units of U) against the run's time
  (log axis), one marker per formulation, dx written beside each point, our Pareto front (no other point of
  ours is both cheaper and more accurate) drawn as a line, PySPH's points in black;
* benchmarks/results/speed_accuracy.md: the table, the front, and the ratio to PySPH at equal accuracy.

Time axis: ``--time cpu`` (default) uses each run's CPU time (ours: the sweep worker's process time over
``simulate``, one numba thread; PySPH: the subprocess's user + system time, OMP_NUM_THREADS=1), which on a
machine shared with other jobs is far steadier than wall time; ``--time wall`` uses wall time.  Both codes run
serially, so CPU time is the cost on one core.

Ratio at equal accuracy: for each PySPH point (error e, time T) the cheapest of our points with error <= e,
and, where our front brackets e, the time log-interpolated along the front; the ratio is T / our time (> 1:
we are faster).  A PySPH error below every one of ours is reported as "not reached".
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
from _machine import commit, cpu_name

ROOT = Path(__file__).resolve().parent.parent
RES = ROOT / "benchmarks" / "results"
SWEEPS = [ROOT / "runs" / "sweeps" / name for name in ("speed_accuracy", "speed_accuracy_fine",
                                                        "speed_accuracy_shifting", "speed_accuracy_t30",
                                                        "speed_accuracy_pb05_t30", "speed_accuracy_c10_t30",
                                                        "speed_accuracy_pb05_f2_t30", "speed_accuracy_kdk_t30",
                                                        "speed_accuracy_kdk_f2_t30", "speed_accuracy_kdk_f2_sym_t30")]
COLS = ["code", "formulation", "dx", "n_fluid", "n_particles", "t_end", "steps", "rms_u", "rms_v", "rms",
        "max_u", "max_v", "ke_rel_change", "wall_s", "cpu_s", "Mpps", "status", "date", "commit", "source"]
MARKERS = {"paper": ("s", "tab:red"), "default": ("o", "tab:blue"), "molteni": ("^", "tab:green"),
           "adami+molteni": ("D", "tab:purple"), "wendland+adami+molteni": ("P", "tab:orange"),
           "adami+molteni+shifting": ("X", "tab:cyan"), "adami+molteni+shifting, p_b = 0.5": ("v", "tab:brown"),
           "adami+molteni+shifting, c = 10 U": ("<", "tab:olive"),
           "adami+molteni+shifting, p_b = 0.5, c = 10 U": (">", "tab:pink"),
           "adami+molteni+shifting, p_b = 0.5, f = 2": ("h", "tab:gray"),
           "adami+molteni+shifting, p_b = 0.5, kick-drift-kick": ("p", "tab:red"),
           "adami+molteni+shifting, p_b = 0.5, f = 2, kick-drift-kick": ("d", "tab:orange"),
           "adami+molteni+shifting, p_b = 0.5, f = 2, kick-drift-kick, pairs once": ("8", "tab:green"),
           "PySPH TVF": ("*", "black")}
LABELS = {"paper": "paper: P = c^2 rho, Morris walls",
          "default": "P = c^2 (rho - rho0), Morris walls (default until 2026-12-16)",
          "molteni": "default + Molteni delta-SPH", "adami+molteni": "Adami walls + Molteni, p_b = 1",
          "wendland+adami+molteni": "Wendland C2 + Adami walls + Molteni, p_b = 1",
          "adami+molteni+shifting": "Adami + Molteni + Fickian shifting, c = 20 U (default)",
          "adami+molteni+shifting, p_b = 0.5": "the default with p_b = 0.5 rho0 U^2",
          "adami+molteni+shifting, c = 10 U": "the default with c = 10 U",
          "adami+molteni+shifting, p_b = 0.5, c = 10 U": "the default with p_b = 0.5 rho0 U^2 and c = 10 U",
          "adami+molteni+shifting, p_b = 0.5, f = 2": "the default with p_b = 0.5 rho0 U^2 and cfl = 0.5 (f = 2)",
          "adami+molteni+shifting, p_b = 0.5, kick-drift-kick": "the default with p_b = 0.5 rho0 U^2, kick-drift-kick "
                                                               "integration (one rates evaluation per step)",
          "adami+molteni+shifting, p_b = 0.5, f = 2, kick-drift-kick": "the default with p_b = 0.5 rho0 U^2, "
                                                                      "kick-drift-kick and f = 2",
          "adami+molteni+shifting, p_b = 0.5, f = 2, kick-drift-kick, pairs once":
              "the same, each pair evaluated once (pair_loop = symmetric, the default since 2026-12-17)",
          "PySPH TVF": "PySPH 1.0b2, transport velocity (its cavity example)"}


def formulation(ov: dict) -> str:
    """Name of the formulation of one sweep task from its overrides."""
    if ov.get("numerics.eos") == "absolute":
        return "paper"
    if ov.get("numerics.shifting", "none") != "none":
        name = formulation({k: v for k, v in ov.items() if k != "numerics.shifting"}) + "+shifting"
        if not name.startswith("adami"):
            return name
        pb = float(ov.get("numerics.background_pressure", 1.0))
        c = float(ov.get("numerics.c_factor", 20.0))
        f = float(ov.get("numerics.cfl", 0.375)) / 0.25  # the step's factor over (cfl, force, viscous) = (0.25, ..)
        return (name + (f", p_b = {pb:g}" if pb != 1.0 else "") + (f", c = {c:g} U" if c != 20.0 else "")
                + (f", f = {f:g}" if f != 1.5 else "")
                + (", kick-drift-kick" if ov.get("numerics.integrator", "pc") == "kdk" else "")
                + (", pairs once" if ov.get("numerics.pair_loop", "gather") == "symmetric" else ""))
    if ov.get("numerics.kernel") == "wendland_c2":
        return "wendland+" + formulation({k: v for k, v in ov.items() if k != "numerics.kernel"})
    adami = ov.get("numerics.wall") == "adami"
    molteni = ov.get("numerics.density_diffusion") == "molteni"
    if adami and molteni:
        return "adami+molteni"
    if molteni:
        return "molteni"
    if adami:
        return "adami"
    return "default"


def _run_created(run_dir: Path) -> str:
    """When a sweep task's run was made (its store manifest's ``created``, UTC, to the minute; "" if
    unknown): the sweep tables record no commit, and the engine changed speed between runs."""
    try:
        return json.loads((run_dir / "manifest.json").read_text())["created"][:16]
    except (OSError, KeyError, ValueError):
        return ""


def ours(dirs: list[Path]) -> pd.DataFrame:
    rows = []
    for d in dirs:
        f = d / "results.csv"
        if not f.is_file():
            continue
        df = pd.read_csv(f)
        for _, r in df.iterrows():
            ov = json.loads(r["overrides"])
            rows.append({"code": "hemosph", "formulation": formulation(ov), "dx": float(ov["numerics.dx"]),
                         "n_fluid": r.get("n_fluid"), "n_particles": r.get("n_particles"), "t_end": r.get("t"),
                         "steps": r.get("steps"), "rms_u": r.get("ghia_rms_u"), "rms_v": r.get("ghia_rms_v"),
                         "rms": r.get("ghia_rms"), "max_u": r.get("ghia_max_u"), "max_v": r.get("ghia_max_v"),
                         "ke_rel_change": r.get("ke_rel_change"), "wall_s": r.get("wall_s"),
                         "cpu_s": r.get("cpu_s"), "Mpps": r.get("particle_steps_per_s", math.nan) / 1e6,
                         "status": r.get("status"), "date": _run_created(ROOT / str(r.get("run_dir", ""))),
                         "commit": "", "source": str(f.relative_to(ROOT))})
    return pd.DataFrame(rows, columns=COLS)


def pysph() -> pd.DataFrame:
    f = RES / "pysph_cavity.csv"
    if not f.is_file():
        return pd.DataFrame(columns=COLS)
    df = pd.read_csv(f)
    out = pd.DataFrame({
        "code": "PySPH", "formulation": "PySPH TVF", "dx": 1.0 / df.nx, "n_fluid": df.n_fluid,
        "n_particles": df.n_particles, "t_end": df.t_end, "steps": df.steps, "rms_u": df.rms_u_strip,
        "rms_v": df.rms_v_strip, "rms": np.sqrt(0.5 * (df.rms_u_strip ** 2 + df.rms_v_strip ** 2)),
        "max_u": math.nan, "max_v": math.nan, "ke_rel_change": df.ke_rel_change_last_unit, "wall_s": df.wall_s,
        "cpu_s": df.cpu_s if "cpu_s" in df else math.nan, "Mpps": df.Mpps_wall, "status": "finished",
        "date": df.date, "commit": df.commit, "source": "benchmarks/results/pysph_cavity.csv"})
    return out[COLS]


def merge(new: pd.DataFrame, old_csv: Path) -> pd.DataFrame:
    """New points replace old ones with the same (code, formulation, dx); other old rows are kept."""
    if old_csv.is_file():
        old = pd.read_csv(old_csv)
        key = lambda d: d.code + "|" + d.formulation + "|" + d.dx.round(8).astype(str)  # noqa: E731
        old = old[~key(old).isin(set(key(new)))] if len(new) else old
        new = pd.concat([old, new], ignore_index=True) if len(old) else new
    return new.sort_values(["code", "formulation", "dx"], ascending=[True, True, False]).reset_index(drop=True)


def pareto(df: pd.DataFrame, tcol: str) -> pd.DataFrame:
    """Points no other point beats in both time and error, by increasing time."""
    d = df.dropna(subset=[tcol, "rms"]).sort_values([tcol, "rms"])
    keep, best = [], math.inf
    for i, r in d.iterrows():
        if r["rms"] < best:
            keep.append(i)
            best = r["rms"]
    return d.loc[keep]


def time_at_error(front: pd.DataFrame, e: float, tcol: str) -> float:
    """Time of our front at error e, log-log interpolated between the bracketing front points (nan if the
    front does not reach e)."""
    t, err = front[tcol].to_numpy(float), front["rms"].to_numpy(float)
    if err.size == 0 or e < err.min():
        return math.nan
    if e >= err[0]:
        return float(t[0])
    k = int(np.flatnonzero(err <= e)[0])  # first front point at or below e (errors decrease along the front)
    a, b = k - 1, k
    w = (math.log(e) - math.log(err[a])) / (math.log(err[b]) - math.log(err[a]))
    return float(math.exp(math.log(t[a]) + w * (math.log(t[b]) - math.log(t[a]))))


def _nearest(mine: pd.DataFrame, p, tcol: str) -> str:
    """Our point whose error is closest (in log) to PySPH point p's, with the time ratio: a rough reading
    where no point of ours is at or below p's error."""
    d = mine.dropna(subset=[tcol, "rms"])
    if not len(d):
        return ""
    r = d.loc[(np.log(d.rms) - math.log(p.rms)).abs().idxmin()]
    return f"{r.formulation} 1/{1 / r.dx:.0f} ({r.rms:.4f}; {r[tcol]:.0f} s, {p[tcol] / r[tcol]:.2f})"


def chart(df: pd.DataFrame, front: pd.DataFrame, tcol: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(13, 6))
    for name, g in df.dropna(subset=[tcol, "rms"]).groupby("formulation"):
        m, c = MARKERS.get(name, ("x", "gray"))
        ax.scatter(g[tcol], g["rms"], marker=m, color=c, s=110 if m == "*" else 55, label=LABELS.get(name, name),
                   zorder=3)
        for _, r in g.iterrows():
            tag = f"1/{1 / r['dx']:.0f}" + ("" if r["code"] == "PySPH" or r["t_end"] > 59 else f", t={r['t_end']:.0f}")
            ax.annotate(tag, (r[tcol], r["rms"]), textcoords="offset points", xytext=(6, 3),
                        fontsize=8, color=c)
    if len(front) > 1:
        ax.plot(front[tcol], front["rms"], "-", color="0.4", lw=1.2, zorder=2, label="Pareto front (hemosph)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{'CPU' if tcol == 'cpu_s' else 'wall'} time of the run, one core [s]")
    ax.set_ylabel("RMS error against Ghia et al. (1982) [U]")
    ax.set_title("Lid-driven cavity, Re = 1000: accuracy against cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)  # beside the data
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweep", type=Path, nargs="+", default=SWEEPS, help="sweep output directories")
    ap.add_argument("--time", choices=["cpu", "wall"], default="cpu")
    a = ap.parse_args(argv)
    tcol = "cpu_s" if a.time == "cpu" else "wall_s"
    RES.mkdir(parents=True, exist_ok=True)
    csv_path = RES / "speed_accuracy.csv"
    df = merge(pd.concat([ours(a.sweep), pysph()], ignore_index=True), csv_path)
    df.to_csv(csv_path, index=False)
    mine = df[(df.code == "hemosph") & (df.status == "finished")]
    front = pareto(mine, tcol)
    chart(df, front, tcol, RES / "speed_accuracy.png")

    lines = [f"# Speed against accuracy: lid-driven cavity, Re = 1000 ({datetime.date.today().isoformat()}, "
             f"commit {commit()})", "",
             "Made by `python benchmarks/speed_accuracy.py" + ("" if a.time == "cpu" else " --time wall") + "` from "
             "the sweep tables (`hemosph sweep benchmarks/sweeps/speed_accuracy.toml`, and `speed_accuracy_fine.toml` "
             "where run; the default's variants: `speed_accuracy_shifting.toml`, `_t30`, `_pb05_t30`, `_c10_t30`, "
             "`_pb05_f2_t30`, `_kdk_t30`, `_kdk_f2_t30`) and benchmarks/results/pysph_cavity.csv "
             "(`python benchmarks/pysph_cavity.py --nx N --tf 30`).",
             "", f"Machine: {cpu_name()}, {os.cpu_count()} cores, shared with other jobs; every run serial (one numba "
             "thread / OMP_NUM_THREADS=1).  Time = CPU time of the run (see the script's docstring); wall time in "
             "the table beside it.", "",
             "Error: RMS over Ghia's 17 points per centreline of the strip profiles averaged over the last 5 L/U, "
             "units of U; `rms` = sqrt((rms_u^2 + rms_v^2)/2).  Our runs go to t = 60 L/U (the cavity settles "
             "slowly; `dKE/KE` = relative change of kinetic energy over the last L/U) and the default's also to "
             "t = 30 (`speed_accuracy_t30.toml`, the chart marks them t=30), PySPH's to t = 30 (its example's "
             "transport-velocity scheme is within ~0.05 U by then) and at 1/40 also to t = 60 "
             "(`benchmarks/pysph_cavity.py --nx 40 --tf 60`).", "",
             "Engine versions: `run at` is when each run was made (its store's creation, UTC; PySPH: the "
             "date of its row).  The default's rows (`speed_accuracy_shifting.toml`, `speed_accuracy_t30.toml`) "
             "were rerun after the faster pair loops (commit 515a1a6, 2026-12-16 14:2x UTC: 1.45-1.55x less CPU "
             "per step, results equal to round-off, which moves the unsteady runs' errors by up to 0.006 U); the "
             "other formulations' rows ran before it and would take about 1.5x less CPU now.  The default's rows at "
             "1/100 and 1/120 (t = 30) ran with fused multiply-adds in every compiled loop (commit b0c6952, "
             "2026-12-16 17:1x UTC: 11-18 % less CPU per step with the default numerics, results equal to "
             "round-off; since commit 94b5708 the code fuses them in the pair loops only, where the gain is, "
             "hemosph/physics/_numba.py); its 1/40-1/80 rows before them.", "",
             "![chart](speed_accuracy.png)", "",
             "| code | formulation | dx | t_end | steps | RMS u | RMS v | rms | dKE/KE | CPU s | wall s "
             "| Mpps (CPU) | status | run at |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda v, fmt: "" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)  # noqa: E731
    for _, r in df.iterrows():
        lines.append(f"| {r.code} | {LABELS.get(r.formulation, r.formulation)} | 1/{1 / r.dx:.0f} "
                     f"| {f(r.t_end, '.0f')} | {f(r.steps, '.0f')} | {f(r.rms_u, '.4f')} | {f(r.rms_v, '.4f')} "
                     f"| {f(r.rms, '.4f')} "
                     f"| {f(r.ke_rel_change, '.1e')} | {f(r.cpu_s, '.0f')} | {f(r.wall_s, '.0f')} "
                     f"| {f(r.n_particles * r.steps / r.cpu_s / 1e6, '.2f')} | {r.status} | {r.date} |")
    lines += ["", "Pareto front (ours, by increasing time): " + (", ".join(
        f"{r.formulation} 1/{1 / r.dx:.0f} ({r[tcol]:.0f} s, {r.rms:.4f})" for _, r in front.iterrows()) or "none"), ""]
    lines += ["## Ratio to PySPH at equal accuracy", "",
              "Two readings: against our runs to PySPH's own end time (the issue's comparison; our front among those "
              "runs), and against all our runs (most of them to t = 60, twice PySPH's end time).", "",
              "| PySPH point | our runs | PySPH error | PySPH time s | our cheapest point at <= that error "
              "| its time s | ratio | front interpolated time s | ratio "
              "| our point nearest in error (its time s, PySPH time / ours) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for _, p in df[df.code == "PySPH"].dropna(subset=[tcol]).iterrows():
        same = mine[(mine.t_end - p.t_end).abs() < 0.5]
        for scope, pool in (("same end time", same), ("all", mine)):
            if not len(pool):
                lines.append(f"| 1/{1 / p.dx:.0f}, t = {p.t_end:.0f} | {scope} | {p.rms:.4f} | {p[tcol]:.0f} "
                             "| no run of ours | | | | | |")
                continue
            ok = pool[pool.rms <= p.rms].dropna(subset=[tcol])
            best = ok.loc[ok[tcol].idxmin()] if len(ok) else None
            ti = time_at_error(pareto(pool, tcol), p.rms, tcol)
            lines.append(f"| 1/{1 / p.dx:.0f}, t = {p.t_end:.0f} | {scope} | {p.rms:.4f} | {p[tcol]:.0f} | "
                         + (f"{best.formulation} 1/{1 / best.dx:.0f} t = {best.t_end:.0f} ({best.rms:.4f}) | "
                            f"{best[tcol]:.0f} | {p[tcol] / best[tcol]:.2f}" if best is not None
                            else "not reached | | ")
                         + f" | {f(ti, '.0f')} | {f(p[tcol] / ti if ti == ti else math.nan, '.2f')} | "
                         + _nearest(pool, p, tcol) + " |")
    missing = [p for p in (RES / "pysph_cavity.csv",) if not p.is_file()]
    if missing:
        lines += ["", "PySPH: no results table (benchmarks/pysph_cavity.py not run or PySPH could not be installed)."]
    (RES / "speed_accuracy.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
