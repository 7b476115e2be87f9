"""Resolution study of the main job's metrics with a grid-convergence uncertainty (issue 25 part 4).

    python validation/resolution_study.py [--dx 0.001 0.0007 0.0005] [--cycles 4] [--out runs/resolution]
                                          [--skip-run] [--threads 1]

Runs ``lv_beating`` (every fluid particle tracked every 0.01 s) at each ``--dx`` for the settling and ``--cycles``
cycles into ``--out/dx{mm}`` (a store there that already runs further is kept: ``--skip-run``), then measures
at every resolution on the same cycle, the ``--cycles``-th (0-based cycle k = cycles - 1), and at its end
t = settle + cycles T, whatever the store holds after it:

* the four components of the last complete beat at the valve planes (Eriksson et al. 2010; from the mitral
  opening, as validation/lv_beating.py);
* the washout: the fraction of the t = settle blood still inside after the cycles;
* the residence time (age) of the fluid inside at the end: mean and median; the stagnant area, the fraction
  of the chamber's fluid volume older than two cycles;
* shear: the 99th percentile and the median of tau over the cycle's samples; the median stress accumulation
  and the median Giersiepen hemolysis index of the inflow of the run, at the cycle's end;
* the main diastolic vortex at the end of the last E wave: circulation and centre (x, y).

For three resolutions h1 < h2 < h3 (fine to coarse) each metric f gets the observed order p, the Richardson
extrapolation and the fine-grid convergence index of Roache (1994) in the procedure of Celik et al. (2008, J.
Fluids Eng. 130:078001): r21 = h2/h1, r32 = h3/h2, e21 = f2 - f1, e32 = f3 - f2, s = sign(e32/e21), p from the
fixed-point iteration p = |ln|e32/e21| + q(p)| / ln r21, q(p) = ln((r21^p - s)/(r32^p - s)); GCI_fine = 1.25
|e21 / f1| / (r21^p - 1).  A metric whose changes alternate in sign (s < 0: oscillatory) or whose p falls outside
[0.5, 4] is flagged, and its uncertainty taken as the larger of the GCI with p bounded to that range and the
spread max |f_i - f1| of the three values; with two resolutions only the spread is given.

Writes validation/resolution/summary.md and resolution.csv (one row per metric: the values at each dx, p,
the extrapolated value, the uncertainty and how it was formed), with this command.
"""

from __future__ import annotations

import argparse
import datetime
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(HERE))

from _machine import commit, cpu_name  # noqa: E402

import hemosph  # noqa: E402
from analysis import residence, shear  # noqa: E402
from analysis.report import _md_table  # noqa: E402

OUT = HERE / "resolution"
FS = 1.25  # Roache's safety factor for three grids


def run(out: Path, dx: float, cycles: int, threads: int) -> float:
    scene = hemosph.load_scene("lv_beating")
    t_end = scene.motion.settle + cycles * scene.motion.period
    cmd = [sys.executable, "-m", "hemosph", "run", "lv_beating", "--out", str(out), "--t-end", str(t_end),
           "--set", f"numerics.dx={dx}", "--set", "tracking.select=all", "--set", "tracking.interval=0.01",
           "--set", "output.checkpoint_interval=0.4", "--set", f"numerics.threads={threads}", "--no-progress"]
    if (out / "manifest.json").is_file():
        cmd.append("--resume")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def metrics(st, cycles: int) -> dict:
    """The study's metrics of one store (see the module docstring)."""
    import lv_beating as LB  # validation/lv_beating.py: the ledger, components and vortex of each cycle

    scene = hemosph.load_scene("lv_beating", LB._flat(st.scene()))
    m = scene.motion
    T, t0 = m.period, m.settle
    res = LB.analyse(st, scene)
    comps = res["components"]
    beat = comps[comps["t_end"] <= t0 + cycles * T + 1e-9].iloc[-1]
    out = {f"{c}_%": 100 * float(beat[f"{c}_fraction"]) for c in ("direct", "retained", "delayed", "residual")}
    w = residence.washout(st, t0, T, n_cycles=cycles)
    out["washout_remaining_%"] = 100 * float(w.remaining[cycles])
    t_end = t0 + cycles * T
    ages = residence.age_snapshot(st, t_end)
    vol = ages["m"].to_numpy(float) / ages["rho"].to_numpy(float)
    age = ages["age"].to_numpy(float)
    out["age_mean_s"] = float(np.sum(vol * age) / np.sum(vol))
    out["age_median_s"] = float(np.median(age))
    out["stagnant_%"] = 100 * float(np.sum(vol[age > 2 * T]) / np.sum(vol))
    last = st.samples(columns=["tau"], filters=[("t", ">", t_end - T), ("t", "<=", t_end + 1e-9)])
    out["tau_p99_Pa"] = float(np.percentile(last["tau"], 99))
    out["tau_median_Pa"] = float(np.median(last["tau"]))
    ex = shear.exposure(st, t=t_end + 1e-9, source="samples")
    inflow = ex[ex["origin"].astype(str) == "inlet"]
    out["sacc_median_Pa_s"] = float(np.median(inflow["sacc"]))
    out["hi_median_%"] = float(np.median(inflow["hi"]))
    v = res["vortex"]
    vk = v[v["cycle"] == cycles - 1]
    if len(vk) and "circulation" in vk and np.isfinite(vk["circulation"].iloc[0]):
        out["vortex_circulation_m2_s"] = abs(float(vk["circulation"].iloc[0]))
        out["vortex_x_mm"] = 1e3 * float(vk["x"].iloc[0])
        out["vortex_y_mm"] = 1e3 * float(vk["y"].iloc[0])
    return out


def gci(h: list[float], f: list[float]) -> dict:
    """Observed order, Richardson extrapolation and uncertainty of one metric (module docstring); h, f ordered
    fine to coarse."""
    f = [float(x) for x in f]
    spread = max(abs(x - f[0]) for x in f)
    if len(f) < 3 or not all(math.isfinite(x) for x in f):
        return {"p": math.nan, "extrapolated": math.nan, "uncertainty": spread, "how": "spread of the values"}
    r21, r32 = h[1] / h[0], h[2] / h[1]
    e21, e32 = f[1] - f[0], f[2] - f[1]
    if e21 == 0 or e32 == 0:
        return {"p": math.nan, "extrapolated": f[0], "uncertainty": spread, "how": "no change between two grids"}
    s = math.copysign(1.0, e32 / e21)
    p = abs(math.log(abs(e32 / e21))) / math.log(r21)
    for _ in range(100):
        q = math.log((r21 ** p - s) / (r32 ** p - s)) if (r21 ** p - s) > 0 and (r32 ** p - s) > 0 else 0.0
        p_new = abs(math.log(abs(e32 / e21)) + q) / math.log(r21)
        if abs(p_new - p) < 1e-10:
            p = p_new
            break
        p = p_new
    ext = (r21 ** p * f[0] - f[1]) / (r21 ** p - 1)
    g = FS * abs(e21) / (r21 ** p - 1)  # GCI_fine in the metric's own units: FS |e21| / (r^p - 1)
    if s > 0 and 0.5 <= p <= 4:
        return {"p": p, "extrapolated": ext, "uncertainty": g, "how": "GCI (monotone)"}
    pb = min(max(p, 0.5), 4.0)
    g_b = FS * abs(e21) / (r21 ** pb - 1)
    why = "oscillatory" if s < 0 else f"p = {p:.2g} outside [0.5, 4]"
    return {"p": p, "extrapolated": math.nan, "uncertainty": max(g_b, spread),
            "how": f"{why}: max(GCI at p = {pb:g}, spread)"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.001, 0.0007, 0.0005])
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("--out", default="runs/resolution")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skip-run", action="store_true")
    ap.add_argument("--note", action="append", default=[], help="a line for the summary (e.g. how the runs were made)")
    a = ap.parse_args()
    dxs = sorted(a.dx)  # fine to coarse
    walls, vals = {}, {}
    for dx in dxs:
        out = Path(a.out) / f"dx{dx * 1e3:g}mm"
        walls[dx] = 0.0 if a.skip_run else run(out, dx, a.cycles, a.threads)
        vals[dx] = metrics(hemosph.open_store(out), a.cycles)
        print(f"dx = {dx * 1e3:g} mm: {vals[dx]}", flush=True)
    rows = []
    for name in vals[dxs[0]]:
        f = [vals[dx].get(name, math.nan) for dx in dxs]
        rows.append({"metric": name, **{f"dx {dx * 1e3:g} mm": v for dx, v in zip(dxs, f)}, **gci(dxs, f)})
    tab = pd.DataFrame(rows)
    OUT.mkdir(exist_ok=True)
    tab.to_csv(OUT / "resolution.csv", index=False)
    import shlex

    cmd = "python validation/resolution_study.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"# Resolution study of the main job's metrics (lv_beating, cycle {a.cycles - 1})", "",
             f"Command: `{cmd}`  ", f"Date: {datetime.date.today()}, commit {commit()}; machine: {cpu_name()}; "
             + ("run wall times: " + ", ".join(f"{dx * 1e3:g} mm {walls[dx]:.0f} s" for dx in dxs) + "."
                if not a.skip_run else "stores analysed as found (--skip-run)."), "", *[f"- {n}" for n in a.note],
             "",
             "Each metric at each resolution, the observed order p, the Richardson-extrapolated value and the "
             "uncertainty of the finest value (Roache's GCI with Fs = 1.25 in Celik et al. 2008's procedure, "
             "or, where the changes are not monotone or p is outside [0.5, 4], the larger of the bounded GCI and "
             "the spread of the values; see the script's docstring).  Report a figure as fine value +- "
             "uncertainty.", "", _md_table(tab, 4), ""]
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
