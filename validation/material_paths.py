"""Material paths: how far tracked particles stray from the streamlines of a steady cavity vortex (issue 25).

    python validation/material_paths.py [--dx 40 60] [--shifting fickian none] [--t-spin 60] [--t-end 120]
                                        [--skip-run] [--out runs/material_paths]

In a steady flow a material particle keeps its stream-function value psi.  For each resolution and shifting
choice this runs the cavity at Re = 1000 (the scene's default numerics otherwise) to ``--t-end`` with every
particle tracked, then:

* psi of the mean flow over [t_spin, t_end]: the frames' SPH-interpolated u on a 101 x 101 grid, averaged,
  psi(x, y) = int_0^y u dy' (psi = 0 on the bottom wall); |psi_min| is the primary vortex's strength.  The same
  from each half of the window gives the measure's own floor (how steady the flow is).
* The turnover time T of the primary vortex: the median orbit period of the tracked particles whose psi is
  below psi_min / 2 (their angle about the vortex centre, unwrapped, against time).
* The drift of each tracked particle's psi along its path, |psi(x(t)) - psi(x(t_spin))| / |psi_min|, at whole
  turnover times after t_spin: median, 90th percentile, and the median's growth per turnover (a linear fit).

Results: validation/material_paths/summary.md and material_paths.csv, with this command line.
"""

from __future__ import annotations

import argparse
import datetime
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import hemosph
from analysis import fields

HERE = Path(__file__).resolve().parent / "material_paths"
GRID = 101


def run(dx_inv: int, shifting: str, t_end: float, out: Path, sample: float) -> Path:
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / dx_inv, "numerics.shifting": shifting,
                                          "tracking.select": "all", "tracking.interval": sample,
                                          "output.frame_interval": 1.0, "output.progress": False})
    t0 = time.perf_counter()
    hemosph.simulate(scene, out=out, t_end=t_end, progress=False)
    print(f"  ran {out.name} to t = {t_end:g} in {time.perf_counter() - t0:.0f} s", flush=True)
    return out


def mean_psi(store, h: float, t0: float, t1: float):
    """(xs, ys, psi) of the mean flow over the frames in [t0, t1] on a GRID x GRID grid of the unit cavity."""
    fr = store.frames()
    sel = fr[(fr["t"] >= t0 - 1e-9) & (fr["t"] <= t1 + 1e-9)]
    U = None
    for step in sel["step"]:
        X, Y, q = fields.to_grid(store.frame(int(step)), ["u"], h, GRID, GRID, bounds=(0.0, 1.0, 0.0, 1.0),
                                 min_shepard=0.0)
        u = np.nan_to_num(q["u"])
        U = u if U is None else U + u
    U /= len(sel)
    ys = Y[:, 0]
    psi = np.concatenate([np.zeros((1, GRID)), np.cumsum(0.5 * (U[1:] + U[:-1]) * np.diff(ys)[:, None], axis=0)])
    return X[0], ys, psi


def sample_psi(xs, ys, psi, x, y):
    """Bilinear psi at points (x, y)."""
    fx = np.clip((x - xs[0]) / (xs[1] - xs[0]), 0, len(xs) - 1 - 1e-9)
    fy = np.clip((y - ys[0]) / (ys[1] - ys[0]), 0, len(ys) - 1 - 1e-9)
    i, j = fx.astype(int), fy.astype(int)
    a, b = fx - i, fy - j
    return ((1 - a) * (1 - b) * psi[j, i] + a * (1 - b) * psi[j, i + 1] + (1 - a) * b * psi[j + 1, i]
            + a * b * psi[j + 1, i + 1])


def measure(run_dir: Path, t_spin: float) -> dict:
    store = hemosph.open_store(run_dir)
    sc = store.scene()
    dx = float(sc["numerics"]["dx"])
    h = dx * float(sc["numerics"].get("h_factor", 1.25))
    t_end = float(store.frames()["t"].max())
    xs, ys, psi = mean_psi(store, h, t_spin, t_end)
    mid = 0.5 * (t_spin + t_end)
    _, _, psi_a = mean_psi(store, h, t_spin, mid)
    _, _, psi_b = mean_psi(store, h, mid, t_end)
    jmin, imin = np.unravel_index(np.argmin(psi), psi.shape)
    psi_min = float(psi[jmin, imin])
    xc, yc = float(xs[imin]), float(ys[jmin])
    floor = float(np.median(np.abs(psi_a - psi_b)[psi < 0.1 * psi_min]) / abs(psi_min))
    s = store.samples(columns=["id", "t", "x", "y"], filters=[("t", ">=", t_spin - 1e-9)])
    s = s.sort_values(["id", "t"], ignore_index=True)
    s["psi"] = sample_psi(xs, ys, psi, s["x"].to_numpy(), s["y"].to_numpy())
    first = s.groupby("id")["psi"].transform("first")
    s["drift"] = np.abs(s["psi"] - first) / abs(psi_min)
    # turnover time: orbit periods of particles well inside the primary vortex
    core = s[first < 0.5 * psi_min]
    periods = []
    for _, g in core.groupby("id"):
        ang = np.unwrap(np.arctan2(g["y"].to_numpy() - yc, g["x"].to_numpy() - xc))
        tt = g["t"].to_numpy()
        if len(tt) > 10 and abs(ang[-1] - ang[0]) > 2 * np.pi:
            rate = np.polyfit(tt, ang, 1)[0]
            periods.append(2 * np.pi / abs(rate))
    T = float(np.median(periods)) if periods else float("nan")
    rows = []
    k = 1
    times = np.unique(s["t"].to_numpy())
    while np.isfinite(T) and t_spin + k * T <= t_end + 1e-9:
        tk = float(times[np.argmin(np.abs(times - (t_spin + k * T)))])
        d = s[s["t"] == tk]["drift"]
        rows.append({"turnovers": k, "t": tk, "median": float(d.median()), "p90": float(d.quantile(0.9))})
        k += 1
    growth = float(np.polyfit([r["turnovers"] for r in rows], [r["median"] for r in rows], 1)[0]) \
        if len(rows) > 1 else float("nan")
    return {"run": run_dir.name, "dx": f"1/{round(1 / dx)}", "shifting": sc["numerics"].get("shifting", "none"),
            "t_spin": t_spin, "t_end": t_end, "psi_min": psi_min, "centre": (xc, yc), "steadiness_floor": floor,
            "turnover_T": T, "n_tracked": int(s["id"].nunique()), "by_turnover": rows, "growth_per_turnover": growth}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, nargs="+", default=[40, 60])
    ap.add_argument("--shifting", nargs="+", default=["fickian", "none"])
    ap.add_argument("--t-spin", type=float, default=60.0)
    ap.add_argument("--t-end", type=float, default=120.0)
    ap.add_argument("--sample", type=float, default=0.25, help="tracking.interval, s")
    ap.add_argument("--out", default="runs/material_paths")
    ap.add_argument("--skip-run", action="store_true")
    a = ap.parse_args(argv)
    command = "python validation/material_paths.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    results = []
    for ndx in a.dx:
        for sh in a.shifting:
            out = Path(a.out) / f"cavity-dx{ndx}-{sh}"
            if not a.skip_run:
                run(ndx, sh, a.t_end, out, a.sample)
            results.append(measure(out, a.t_spin))
            r = results[-1]
            last = r["by_turnover"][-1] if r["by_turnover"] else {}
            print(f"{r['dx']} shifting={r['shifting']}: T = {r['turnover_T']:.2f} s, psi_min = {r['psi_min']:.4f}, "
                  f"after {last.get('turnovers')} turnovers median drift {last.get('median', float('nan')):.4f}"
                  f" |psi_min| (p90 {last.get('p90', float('nan')):.4f}); floor {r['steadiness_floor']:.4f}",
                  flush=True)
    HERE.mkdir(parents=True, exist_ok=True)
    flat = [{**{k: v for k, v in r.items() if k != "by_turnover"}, **row} for r in results for row in r["by_turnover"]]
    pd.DataFrame(flat).to_csv(HERE / "material_paths.csv", index=False)
    lines = ["# Material paths in the steady cavity vortex (Re = 1000)", "",
             f"Made by `{command}` on {datetime.date.today()}; the measure is described in the script's docstring.",
             "Drift: |psi(x(t)) - psi(x(t_spin))| / |psi_min| of every tracked particle, at whole turnover times.", "",
             "| dx | shifting | T (s) | psi_min | tracked | floor | median drift at 1 / 5 / 10 turnovers | p90 at 10 | "
             "growth per turnover |", "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        by = {row["turnovers"]: row for row in r["by_turnover"]}
        med = " / ".join(f"{by[k]['median']:.4f}" if k in by else "-" for k in (1, 5, 10))
        p90 = f"{by[10]['p90']:.4f}" if 10 in by else "-"
        lines.append(f"| {r['dx']} | {r['shifting']} | {r['turnover_T']:.2f} | {r['psi_min']:.4f} | {r['n_tracked']} | "
                     f"{r['steadiness_floor']:.4f} | {med} | {p90} | {r['growth_per_turnover']:.5f} |")
    lines += ["", "floor: the median |psi_a - psi_b| / |psi_min| between the mean flows of the window's two halves "
              "(inside the vortex, psi < psi_min / 10): drifts near it are not resolved by this measure."]
    (HERE / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {HERE / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
