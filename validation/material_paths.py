"""Material paths: how far tracked paths stray from the streamlines of a steady cavity vortex (issue 25).

    python validation/material_paths.py [--dx 40 60] [--shifting fickian none] [--paths tracers] [--t-spin 60]
                                        [--t-end 120] [--skip-run] [--out runs/material_paths]

In a steady flow a material particle keeps its stream-function value psi.  For each resolution and shifting
choice this runs the cavity at Re = 1000 (the scene's default numerics otherwise) to ``--t-end`` with ``--n``
particles tracked (``tracking.select = random``, seed 0; ``--n 0``: all; ``tracking.paths`` = ``--paths``), then:

* psi of the mean flow over [t_spin, t_end]: the frames' SPH-interpolated u on a 101 x 101 grid, averaged,
  psi(x, y) = int_0^y u dy' (psi = 0 on the bottom wall); |psi_min| is the primary vortex's strength.  The same
  from each half of the window gives the measure's own floor (how steady the flow is).
* The turnover time T of the primary vortex: the median orbit period of the tracked paths whose psi is
  below psi_min / 2 (their angle about the vortex centre, unwrapped, against time).
* The drift of psi along each path, |psi(x(t)) - psi(x(t_spin))| / |psi_min|, at whole turnover times after
  t_spin: median, 90th percentile, and the median's growth per turnover (a linear fit), for two kinds of path:
  ``particles``, the SPH particles themselves (from the frames, every ``output.frame_interval`` = 1 s, or from
  the samples of a ``--paths particles`` run), and ``tracers``, the samples of a ``--paths tracers`` run (the
  massless tracers of hemosph.run.tracers, sampled every ``--sample`` s).  Turnover times are matched to the
  nearest sample or frame time.  The number of wall clamps of the tracers (hemosph.run.tracers) is read from the
  last checkpoint.

Results: validation/material_paths/summary.md and material_paths.csv, with this command line.

    python validation/material_paths.py --channel [--channel-dx 20 40] [--shifting fickian none]

The exact-path distance, in a flow with an exact flow map: the periodic plane channel (the ``channel`` scene,
H = 1 mm, nu = 1e-6 m^2/s) driven by a body force g = 0.01 m/s^2 (Poiseuille, u(y) = g y (H - y) / (2 nu),
U_max = 1.25 mm/s, Re = U_max H / nu = 1.25), at H / dx = 20 and 40, every particle tracked with
``tracking.paths = tracers``.  From t0 = 3 s (the start-up transient has decayed as exp(-pi^2 nu t / H^2), to
e^-30) to t0 + 10 L / U_mean (10 flow-through times of the period L = 0.4 mm), each path is compared with the
exact one from where it was at t0, x_e = x0 + u(y0) (t - t0), y_e = y0: the cross-stream distance |y - y0| / H
and the distance |r - r_e| / H (minimum image in x), median and 90th percentile at the end, for the particles
(frames) and the tracers (samples).  Results: validation/material_paths/channel.md.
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
from hemosph.io.store import read_checkpoint

HERE = Path(__file__).resolve().parent / "material_paths"
GRID = 101


def _simulate(scene, out: Path, t_end: float) -> Path:
    """Run ``scene`` into ``out`` to ``t_end``, saying how long it took."""
    t0 = time.perf_counter()
    hemosph.simulate(scene, out=out, t_end=t_end, progress=False)
    print(f"  ran {out.name} to t = {t_end:g} in {time.perf_counter() - t0:.0f} s", flush=True)
    return out


def run(dx_inv: int, shifting: str, t_end: float, out: Path, sample: float, paths: str, n: int,
        tracer_velocity: str = "transport") -> Path:
    cohort = {"tracking.select": "random", "tracking.n": n} if n else {"tracking.select": "all"}
    scene = hemosph.load_scene("cavity", {"numerics.dx": 1.0 / dx_inv, "numerics.shifting": shifting,
                                          **cohort, "tracking.interval": sample,
                                          "tracking.paths": paths, "numerics.threads": 1,
                                          "tracking.tracer_velocity": tracer_velocity,
                                          "output.frame_interval": 1.0, "output.checkpoint_interval": 10.0,
                                          "output.progress": False})
    return _simulate(scene, out, t_end)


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


def frame_paths(store, t0: float) -> pd.DataFrame:
    """(id, t, x, y) of the fluid particles in every frame from t0 on."""
    fr = store.frames()
    parts = []
    for step, t in zip(fr["step"], fr["t"]):
        if t < t0 - 1e-9:
            continue
        f = store.frame(int(step))
        f = f[f["kind"] == "fluid"]
        parts.append(pd.DataFrame({"id": f["id"].to_numpy(), "t": float(t), "x": f["x"].to_numpy(),
                                   "y": f["y"].to_numpy()}))
    return pd.concat(parts, ignore_index=True)


def turnover(s: pd.DataFrame, psi_min: float, xc: float, yc: float) -> float:
    """The median orbit period of the paths in s (id, t, x, y, psi; sorted) well inside the primary vortex."""
    first = s.groupby("id")["psi"].transform("first")
    core = s[first < 0.5 * psi_min]
    periods = []
    for _, g in core.groupby("id"):
        ang = np.unwrap(np.arctan2(g["y"].to_numpy() - yc, g["x"].to_numpy() - xc))
        tt = g["t"].to_numpy()
        if len(tt) > 10 and abs(ang[-1] - ang[0]) > 2 * np.pi:
            rate = np.polyfit(tt, ang, 1)[0]
            periods.append(2 * np.pi / abs(rate))
    return float(np.median(periods)) if periods else float("nan")


def drift(s: pd.DataFrame, psi_min: float, t_spin: float, t_end: float, T: float) -> tuple[list, float]:
    """Rows (turnovers, t, median, p90) of |psi - psi(t_spin)| / |psi_min| at whole turnovers, and the growth."""
    first = s.groupby("id")["psi"].transform("first")
    d_all = np.abs(s["psi"] - first) / abs(psi_min)
    rows = []
    k = 1
    times = np.unique(s["t"].to_numpy())
    while np.isfinite(T) and t_spin + k * T <= t_end + 1e-9:
        tk = float(times[np.argmin(np.abs(times - (t_spin + k * T)))])
        d = d_all[s["t"] == tk]
        rows.append({"turnovers": k, "t": tk, "median": float(d.median()), "p90": float(d.quantile(0.9))})
        k += 1
    growth = float(np.polyfit([r["turnovers"] for r in rows], [r["median"] for r in rows], 1)[0]) \
        if len(rows) > 1 else float("nan")
    return rows, growth


def measure(run_dir: Path, t_spin: float) -> list[dict]:
    store = hemosph.open_store(run_dir)
    sc = store.scene()
    dx = float(sc["numerics"]["dx"])
    h = dx * float(sc["numerics"].get("h_factor", 1.25))
    paths = sc["tracking"].get("paths", "particles")
    tv = sc["tracking"].get("tracer_velocity", "fluid")  # stores written before the key: the fluid velocity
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
    kinds = {paths: s}
    if paths == "tracers":  # the particles of the same ids, from the frames
        p = frame_paths(store, t_spin)
        kinds["particles"] = p[p["id"].isin(s["id"].unique())].copy()
    for k, v in kinds.items():
        v = v.sort_values(["id", "t"], ignore_index=True)
        v["psi"] = sample_psi(xs, ys, psi, v["x"].to_numpy(), v["y"].to_numpy())
        kinds[k] = v
    T = turnover(kinds[paths], psi_min, xc, yc)
    clamps = float("nan")
    if paths == "tracers":
        ck = read_checkpoint(run_dir)
        clamps = int(ck[2]["trk_tracer_clamped"].sum()) if ck is not None else float("nan")
    out = []
    for kind in ("particles", "tracers"):
        if kind not in kinds:
            continue
        rows, growth = drift(kinds[kind], psi_min, t_spin, t_end, T)
        out.append({"run": run_dir.name, "dx": f"1/{round(1 / dx)}", "shifting": sc["numerics"].get("shifting", "none"),
                    "paths": kind if kind == "particles" else f"tracers ({tv})", "t_spin": t_spin, "t_end": t_end,
                    "psi_min": psi_min, "centre": (xc, yc),
                    "steadiness_floor": floor, "turnover_T": T, "n_tracked": int(kinds[kind]["id"].nunique()),
                    "wall_clamps": clamps if kind == "tracers" else float("nan"),
                    "by_turnover": rows, "growth_per_turnover": growth})
    return out


CH_G = 1e-2  # body force of the channel case, m/s^2


def channel_run(ndx: int, shifting: str, out: Path, tracer_velocity: str = "transport") -> Path:
    """The channel case (module docstring) at H / dx = ndx, written to ``out``."""
    base = hemosph.load_scene("channel")
    H, L = base.channel_height, base.geometry.length
    u_mean = CH_G * H * H / (12 * base.fluid.nu)
    t_end = 3.0 + 10 * L / u_mean
    scene = hemosph.load_scene("channel", {"numerics.dx": H / ndx, "numerics.shifting": shifting,
                                           "fluid.body_force": f"[{CH_G}, 0.0]", "tracking.select": "all",
                                           "tracking.paths": "tracers", "tracking.interval": 0.05,
                                           "tracking.tracer_velocity": tracer_velocity,
                                           "numerics.threads": 1, "output.frame_interval": 0.05,
                                           "output.progress": False})
    return _simulate(scene, out, t_end)


def channel_measure(run_dir: Path, t0: float = 3.0) -> list[dict]:
    store = hemosph.open_store(run_dir)
    sc = store.scene()
    H = float(sc["geometry"]["height"])
    L = float(sc["geometry"]["length"])
    nu = float(sc["fluid"]["nu"])
    g = float(sc["fluid"]["body_force"][0])
    tv = sc["tracking"].get("tracer_velocity", "fluid")  # stores written before the key: the fluid velocity
    kinds = {f"tracers ({tv})": store.samples(columns=["id", "t", "x", "y"], filters=[("t", ">=", t0 - 1e-9)]),
             "particles": frame_paths(store, t0)}
    out = []
    for kind, s in kinds.items():
        s = s.sort_values(["id", "t"], ignore_index=True)
        g0 = s.groupby("id")
        x0, y0, ts = g0["x"].transform("first"), g0["y"].transform("first"), g0["t"].transform("first")
        ue = g * y0 * (H - y0) / (2 * nu)
        ddx = s["x"] - (x0 + ue * (s["t"] - ts))
        ddx -= L * np.rint(ddx / L)
        s["cross"] = np.abs(s["y"] - y0) / H
        s["dist"] = np.hypot(ddx, s["y"] - y0) / H
        last = s[s["t"] == s["t"].max()]
        out.append({"run": run_dir.name, "dx": f"H/{round(H / float(sc['numerics']['dx']))}",
                    "shifting": sc["numerics"].get("shifting", "none"), "paths": kind, "t0": t0,
                    "t_end": float(s["t"].max()),
                    "flow_throughs": (float(s["t"].max()) - t0) * g * H * H / (12 * nu) / L,
                    "n": int(s["id"].nunique()), "cross_median": float(last["cross"].median()),
                    "cross_p90": float(last["cross"].quantile(0.9)), "dist_median": float(last["dist"].median()),
                    "dist_p90": float(last["dist"].quantile(0.9))})
    return out


def channel_main(a, command: str) -> int:
    results = []
    dirs = []
    for ndx in a.channel_dx:
        for sh in a.shifting:
            out = Path(a.out) / f"channel-dx{ndx}-{sh}-tracers-{a.tracer_velocity}"
            if not a.skip_run:
                channel_run(ndx, sh, out, a.tracer_velocity)
            dirs.append(out)
    for out in dirs + [Path(d) for d in a.also]:
        results += channel_measure(out)
        for r in results[-2:]:
            print(f"{r['dx']} {r['shifting']} {r['paths']}: median |y - y0| / H {r['cross_median']:.2e}, "
                  f"median |r - r_e| / H {r['dist_median']:.2e}", flush=True)
    HERE.mkdir(parents=True, exist_ok=True)
    lines = ["# Exact-path distance in a steady Poiseuille channel (Re = 1.25)", "",
             f"Made by `{command}` on {datetime.date.today()}; the case is described in the script's docstring.",
             "Distances from the exact path x_e = x0 + u(y0) (t - t0), y_e = y0, in units of H, at the end "
             "(10 flow-through times of the period after t0 = 3 s).", "",
             "| dx | shifting | paths | tracked | median |y - y0| / H | p90 | median |r - r_e| / H | p90 |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['dx']} | {r['shifting']} | {r['paths']} | {r['n']} | {r['cross_median']:.2e} | "
                     f"{r['cross_p90']:.2e} | {r['dist_median']:.2e} | {r['dist_p90']:.2e} |")
    lines += ["", "|r - r_e| includes the error of the SPH velocity itself (the exact profile is the continuum's); "
              "|y - y0| is the cross-stream drift alone, the analogue of the cavity's psi drift."]
    (HERE / "channel.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {HERE / 'channel.md'}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=int, nargs="+", default=[40, 60])
    ap.add_argument("--shifting", nargs="+", default=["fickian", "none"])
    ap.add_argument("--paths", default="tracers", choices=("particles", "tracers"),
                    help="tracking.paths of the runs (tracers: both kinds of path are measured)")
    ap.add_argument("--t-spin", type=float, default=60.0)
    ap.add_argument("--t-end", type=float, default=120.0)
    ap.add_argument("--sample", type=float, default=0.25, help="tracking.interval, s")
    ap.add_argument("--n", type=int, default=400, help="tracking.select = random with this tracking.n (0: all)")
    ap.add_argument("--out", default="runs/material_paths")
    ap.add_argument("--skip-run", action="store_true")
    ap.add_argument("--tracer-velocity", default="transport", choices=("transport", "fluid"),
                    help="tracking.tracer_velocity of a --paths tracers run")
    ap.add_argument("--also", nargs="*", default=[], help="more cavity run directories to measure into the table")
    ap.add_argument("--channel", action="store_true", help="the channel case (exact flow map) instead")
    ap.add_argument("--channel-dx", type=int, nargs="+", default=[20, 40], help="H / dx of the channel case")
    a = ap.parse_args(argv)
    command = "python validation/material_paths.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    if a.channel:
        return channel_main(a, command)
    results = []
    dirs = []
    for ndx in a.dx:
        for sh in a.shifting:
            out = Path(a.out) / f"cavity-dx{ndx}-{sh}" if a.paths == "particles" else \
                Path(a.out) / f"cavity-dx{ndx}-{sh}-{a.paths}-{a.tracer_velocity}"
            if not a.skip_run:
                run(ndx, sh, a.t_end, out, a.sample, a.paths, a.n, a.tracer_velocity)
            dirs.append(out)
    for out in dirs + [Path(d) for d in a.also]:
        for r in measure(out, a.t_spin):
            results.append(r)
            last = r["by_turnover"][-1] if r["by_turnover"] else {}
            print(f"{r['dx']} shifting={r['shifting']} {r['paths']}: T = {r['turnover_T']:.2f} s, psi_min = "
                  f"{r['psi_min']:.4f}, after {last.get('turnovers')} turnovers median drift "
                  f"{last.get('median', float('nan')):.4f} |psi_min| (p90 {last.get('p90', float('nan')):.4f}); "
                  f"floor {r['steadiness_floor']:.4f}", flush=True)
    HERE.mkdir(parents=True, exist_ok=True)
    flat = [{**{k: v for k, v in r.items() if k != "by_turnover"}, **row} for r in results for row in r["by_turnover"]]
    pd.DataFrame(flat).to_csv(HERE / "material_paths.csv", index=False)
    lines = ["# Material paths in the steady cavity vortex (Re = 1000)", "",
             f"Made by `{command}` on {datetime.date.today()}; the measure is described in the script's docstring.",
             "Drift: |psi(x(t)) - psi(x(t_spin))| / |psi_min| of every tracked path, at whole turnover times after "
             f"t_spin = {a.t_spin:g} s.  paths = particles: the SPH particles (from the frames, every 1 s, of the "
             "tracked ids; a `--paths particles` run: from its samples); paths = tracers: the tracers of "
             "`tracking.paths = \"tracers\"` (hemosph.run.tracers), from the samples.  Each run's t_end is the "
             "table's T x (last whole turnover) + t_spin or more.", "",
             "| run | t_end (s) | dx | shifting | paths | T (s) | psi_min | tracked | floor | median drift at 1 / 5 / "
             "10 turnovers | p90 at 10 | last whole turnover: median (p90) | growth per turnover | wall clamps |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        by = {row["turnovers"]: row for row in r["by_turnover"]}
        med = " / ".join(f"{by[k]['median']:.4f}" if k in by else "-" for k in (1, 5, 10))
        p90 = f"{by[10]['p90']:.4f}" if 10 in by else "-"
        clamps = "-" if not np.isfinite(r["wall_clamps"]) else f"{r['wall_clamps']:.0f}"
        lk = r["by_turnover"][-1] if r["by_turnover"] else None
        last = f"{lk['turnovers']}: {lk['median']:.4f} ({lk['p90']:.4f})" if lk else "-"
        lines.append(f"| {r['run']} | {r['t_end']:g} | {r['dx']} | {r['shifting']} | {r['paths']} | "
                     f"{r['turnover_T']:.2f} | {r['psi_min']:.4f} | "
                     f"{r['n_tracked']} | {r['steadiness_floor']:.4f} | {med} | {p90} | {last} | "
                     f"{r['growth_per_turnover']:.5f} | {clamps} |")
    lines += ["", "floor: the median |psi_a - psi_b| / |psi_min| between the mean flows of the window's two halves "
              "(inside the vortex, psi < psi_min / 10): drifts near it are not resolved by this measure.",
              "wall clamps: how many times over the run a tracer was moved back to half a spacing from a wall "
              "(hemosph.run.tracers; up to the last checkpoint, every 10 s).", "",
              "The exact-path distance, in a channel with an exact flow map: [channel.md](channel.md)."]
    (HERE / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {HERE / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
