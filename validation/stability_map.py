"""Stability map (issue 7): which sound speed, time step, resolution and formulation are safe, and which is cheapest.

    python validation/stability_map.py                      # the whole grid (skips rows already in the CSV)
    python validation/stability_map.py --scene cavity --formulation relative+morris --c 10 --dt 1
    python validation/stability_map.py --report-only        # summary.md and the charts from the CSV alone
    python validation/stability_map.py --quick              # a tiny smoke version into /tmp (t_end / 20)

For the lid-driven cavity (Re = 1000, to t = 4 L/U) and the simplified LV (to t = 0.45 s: through the peak
inflow at 0.3 s into the deceleration, where the LV used to fail) every combination of

* the sound-speed factor ``numerics.c_factor`` = c / U_max in :data:`C_FACTORS`,
* the time-step factor f in :data:`DT_FACTORS`: the whole step limit is scaled by f, i.e.
  ``numerics.cfl``, ``numerics.force_factor`` and ``numerics.visc_factor`` are the scene defaults
  (0.25, 0.25, 0.125) times f; dt = min(cfl h / c, force_factor sqrt(h / |a|max), visc_factor h^2 / nu)
  (hemosph.physics.integrate.time_step),
* two coarse resolutions ``numerics.dx`` per scene (:data:`RESOLUTIONS`),
* three formulations (:data:`FORMULATIONS`),

is run with the solver driven directly (``hemosph.Simulation``, one at a time, ``numerics.threads = 1``).
Every ``CHECK_EVERY`` steps the solver's guards run (non-finite values, max |rho - rho0|/rho0 > 20 %,
penetration: a fluid particle outside the fluid region) and the running maximum of max |rho - rho0|/rho0
over the fluid and the running minimum of the closest fluid pair (from the neighbour list, in units of
dx) are recorded.  Each run is classified by :func:`classify` and appended as one row to
``stability/stability.csv`` as soon as it ends, so a partial map survives; a second invocation skips the
rows already there.  ``--report-only`` rebuilds ``stability/summary.md`` and the charts
``stability/<scene>_<formulation>.png`` from the CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
OUT = ROOT / "stability"
CSV = OUT / "stability.csv"

C_FACTORS = (2.5, 5.0, 10.0, 20.0)
DT_FACTORS = (0.25, 0.5, 1.0, 1.5, 2.0)
# scene defaults of the step limits (hemosph.config.scene.Numerics); the time-step factor scales all three
BASE_CFL, BASE_FORCE, BASE_VISC = 0.25, 0.25, 0.125
RESOLUTIONS = {"cavity": (1 / 20, 1 / 30), "lv_simplified": (0.0025, 0.002)}
T_END = {"cavity": 4.0, "lv_simplified": 0.45}
CHECK_EVERY = 10
STEP_CAP = 400_000
WALL_CAP_S = 300.0  # per run

# the scene's own setting, for the "cheapest safe" paragraph
SCENE_DEFAULT = {"cavity": ("adami+molteni+shifting", 20.0, 1.5),
                 "lv_simplified": ("adami+molteni+shifting-pb0-tic-total-adamiwalls", 20.0, 1.5)}

# the cavity's default since 2026-12-16: Adami walls, Molteni, p_b = rho0 U^2, Fickian shifting
_CAVITY_SHIFTING = {"numerics.wall": "adami", "numerics.density_diffusion": "molteni",
                    "numerics.background_pressure": 1.0, "numerics.shifting": "fickian"}

# lv_simplified's settings the rows measured before 2026-12-17 had implicitly (the scene since: the tensile
# control, the total pressure where fluid comes back in, and from that evening Adami wall particles)
_LV_UNTIL_1217 = {"numerics.tensile_control": "none", "outlet.inflow": "static", "numerics.wall": "morris"}
# ... and its default of 2026-12-17 (Morris ghosts), pinned
_LV_SINCE_1217 = {"numerics.background_pressure": 0.0, "numerics.shifting": "fickian",
                  "numerics.tensile_control": "sun2017", "outlet.inflow": "total", "numerics.wall": "morris"}

# name -> (overrides, description), per scene
FORMULATIONS = {
    "cavity": {
        "paper": ({"numerics.eos": "absolute", "numerics.wall": "morris", "numerics.density_diffusion": "none",
                   "numerics.kernel": "quartic"},
                  "paper: P = c^2 rho, quartic kernel, Morris walls (continuity wall pressure), no diffusion"),
        "relative+morris": ({}, "scene default: P = c^2 (rho - rho0), quartic, Morris walls, no diffusion"),
        "adami+molteni": ({"numerics.wall": "adami", "numerics.density_diffusion": "molteni",
                           "numerics.background_pressure": 1.0},
                          "relative EOS, quartic, Adami walls, Molteni delta = 0.1, p_b = 1 Pa"),
        # added after the first map: every quartic-kernel cavity run above pairs particles (< 0.5 dx)
        "wendland+adami+molteni": ({"numerics.kernel": "wendland_c2", "numerics.wall": "adami",
                                    "numerics.density_diffusion": "molteni", "numerics.background_pressure": 1.0},
                                   "relative EOS, Wendland C2 (h = 1.25 dx), Adami walls, Molteni delta = 0.1, "
                                   "p_b = 1 Pa"),
        # added after the Wendland map: Fickian particle shifting against the quartic kernel's disorder
        "adami+molteni+shifting": (_CAVITY_SHIFTING,
                                   "relative EOS, quartic, Adami walls, Molteni delta = 0.1, p_b = 1 Pa, Fickian "
                                   "shifting (Lind 2012, A = 2, with the volume correction)"),
        # added 2026-12-16 evening: half the background pressure (the wall-layer lock, tests/test_wall_layer.py)
        "adami+molteni+shifting-pb05": ({**_CAVITY_SHIFTING, "numerics.background_pressure": 0.5},
                                        "the same with p_b = 0.5 Pa"),
        # added 2026-12-17: the chart's cheapest formulation integrates with kick-drift-kick (one rates pass a step)
        "adami+molteni+shifting-pb05-kdk": ({**_CAVITY_SHIFTING, "numerics.background_pressure": 0.5,
                                             "numerics.integrator": "kdk"},
                                            "the same with kick-drift-kick integration"),
        # added 2026-12-20 (issue 23): the shifted velocity Taylor-corrected, v += (d . grad) v; not run yet
        "adami+molteni+shifting-taylor": ({**_CAVITY_SHIFTING, "numerics.shift_velocity": "taylor"},
                                          "the default with the shifted velocity Taylor-corrected"),
    },
    "lv_simplified": {
        "paper": ({"numerics.eos": "absolute", "numerics.kernel": "quartic", "numerics.density_diffusion": "none",
                   "numerics.wall_pressure": "auto", "numerics.background_pressure": 0.0, **_LV_UNTIL_1217},
                  "paper: P = c^2 rho, quartic kernel, Morris walls (continuity wall pressure), no diffusion"),
        # pinned to the settings they measured (the scene's p_b = 1000 Pa without shifting until 2026-12-16)
        "relative+morris": ({"numerics.density_diffusion": "none", "numerics.background_pressure": 1000.0,
                             "numerics.shifting": "none", **_LV_UNTIL_1217},
                            "the scene's numerics until 2026-12-16 without diffusion: relative EOS, p_b = 1000 Pa, "
                            "Wendland C2, Morris walls with extrapolated wall pressure"),
        "adami+molteni": ({"numerics.background_pressure": 1000.0, "numerics.shifting": "none", **_LV_UNTIL_1217},
                          "the scene's numerics until 2026-12-16: relative EOS, p_b = 1000 Pa, Wendland C2, Morris "
                          "walls with extrapolated (Adami) wall pressure, Molteni delta = 0.1"),
        # the scene default since 2026-12-16 (tests/test_wall_layer.py: p_b = 1000 Pa locked the wall layers)
        "adami+molteni+shifting": ({"numerics.background_pressure": 300.0, "numerics.shifting": "fickian",
                                    **_LV_UNTIL_1217},
                                   "scene default 2026-12-16/17: relative EOS, p_b = 300 Pa, Wendland C2, Morris "
                                   "walls with extrapolated wall pressure, Molteni delta = 0.1, Fickian shifting"),
        # tried first: stable on the map, but at 0.5 mm the density guard stopped it at the outlet's corner in
        # the reverse flow (t = 0.58 s)
        "adami+molteni+shifting-pb100": ({"numerics.background_pressure": 100.0, "numerics.shifting": "fickian",
                                          **_LV_UNTIL_1217},
                                         "the same with p_b = 100 Pa"),
        # the scene default of 2026-12-17 (the separating wall layer under the inlet: validation/lv_simplified)
        "adami+molteni+shifting-pb0-tic-total": (_LV_SINCE_1217,
                                                 "scene default of 2026-12-17: p_b = 0 with the Sun et al. (2017) "
                                                 "tensile control, "
                                                 "Fickian shifting, the total pressure where fluid comes back in "
                                                 "through the outlet"),
        # the scene default since the evening of 2026-12-17: the same with Adami walls (validation/lv_simplified:
        # 0.049 on y = -0.02 m at 0.5 mm)
        "adami+molteni+shifting-pb0-tic-total-adamiwalls": (
            {**_LV_SINCE_1217, "numerics.wall": "adami"},
            "scene default: the same with Adami walls (dummy particles with velocity 2 v_w - v~)"),
    },
}
FORM_ORDER = ("paper", "relative+morris", "adami+molteni", "wendland+adami+molteni", "adami+molteni+shifting",
              "adami+molteni+shifting-pb05", "adami+molteni+shifting-pb05-kdk", "adami+molteni+shifting-taylor",
              "adami+molteni+shifting-pb100",
              "adami+molteni+shifting-pb0-tic-total", "adami+molteni+shifting-pb0-tic-total-adamiwalls")

CLASSES = ("blow-up", "wall penetration", "particle disorder", "compressibility error >3%",
           "compressibility error 1-3%", "stable and accurate")
SHORT = {"blow-up": "B", "wall penetration": "W", "particle disorder": "D", "compressibility error >3%": "C3",
         "compressibility error 1-3%": "C1", "stable and accurate": "OK"}
COLOURS = {"blow-up": "#000000", "wall penetration": "#7b3294", "particle disorder": "#d7191c",
           "compressibility error >3%": "#fdae61", "compressibility error 1-3%": "#ffffbf",
           "stable and accurate": "#1a9641"}
DISORDER_DX = 0.5  # closest fluid pair below this many dx: particle disorder
DRHO_HIGH = 0.03
DRHO_LOW = 0.01

FIELDS = ["scene", "formulation", "dx", "c_factor", "dt_factor", "cfl", "force_factor", "visc_factor", "t_end",
          "klass", "status", "guard", "message", "t_reached", "steps", "wall_s", "n_particles", "n_fluid",
          "particle_steps_per_s", "dt_mean", "dt_min", "dt_max", "dt_acoustic", "frac_force_limited", "max_drho",
          "max_drho_t", "max_drho_x", "max_drho_y", "min_pair_dx", "min_pair_t", "min_pair_x", "min_pair_y",
          "t_disorder", "pair_end_dx",
          "non_finite", "commit", "threads", "finished_at"]


# --- classification --------------------------------------------------------------------------------------
def classify(guard: str | None, non_finite: bool, max_drho: float, min_pair_dx: float) -> str:
    """The class of one run, the first that applies in this order:

    1. ``blow-up``: a non-finite value, or a guard other than penetration tripped (density > 20 %,
       non_finite, or an exception in the solver, given as guard ``"error"``);
    2. ``wall penetration``: the penetration guard tripped (a fluid particle left the fluid region);
    3. ``particle disorder``: the closest fluid pair came below 0.5 dx at some check;
    4. ``compressibility error >3%``: max |rho - rho0|/rho0 > 0.03;
    5. ``compressibility error 1-3%``: max |rho - rho0|/rho0 > 0.01;
    6. ``stable and accurate``.

    ``guard`` is None for a run that reached its end time; ``max_drho`` and ``min_pair_dx`` are the running
    maximum / minimum over the checks made (a non-finite ``max_drho`` counts as non-finite).
    """
    if non_finite or (guard not in (None, "", "penetration")) or not math.isfinite(max_drho):
        return "blow-up"
    if guard == "penetration":
        return "wall penetration"
    if min_pair_dx < DISORDER_DX:
        return "particle disorder"
    if max_drho > DRHO_HIGH:
        return "compressibility error >3%"
    if max_drho > DRHO_LOW:
        return "compressibility error 1-3%"
    return "stable and accurate"


# --- one run ----------------------------------------------------------------------------------------------
def overrides_for(scene: str, form: str, dx: float, c_factor: float, dt_factor: float, t_end: float) -> dict:
    ov = dict(FORMULATIONS[scene][form][0])
    ov.update({"numerics.dx": dx, "numerics.c_factor": c_factor, "numerics.cfl": BASE_CFL * dt_factor,
               "numerics.force_factor": BASE_FORCE * dt_factor, "numerics.visc_factor": BASE_VISC * dt_factor,
               "numerics.threads": 1, "run.t_end": t_end, "output.progress": False,
               "guards.check_every": CHECK_EVERY, "guards.min_pair_distance": 0.0})
    if scene == "cavity":
        ov["fluid.nu"] = 1.0e-3  # Re = U L / nu = 1000
    return ov


_WARM: set = set()


def run_one(scene_name: str, form: str, dx: float, c_factor: float, dt_factor: float, t_end: float,
            wall_cap: float = WALL_CAP_S, step_cap: int = STEP_CAP) -> dict:
    """Run one cell of the map and return its CSV row (classified)."""
    import hemosph
    from hemosph.run.diagnostics import Unstable, closest_fluid_pair

    scene = hemosph.load_scene(scene_name, overrides_for(scene_name, form, dx, c_factor, dt_factor, t_end))
    row = {"scene": scene_name, "formulation": form, "dx": dx, "c_factor": c_factor, "dt_factor": dt_factor,
           "cfl": scene.numerics.cfl, "force_factor": scene.numerics.force_factor,
           "visc_factor": scene.numerics.visc_factor, "t_end": t_end}
    warm_key = (scene_name, form, dx)
    if warm_key not in _WARM:  # compile (or load) every function first: the timing is of the run alone
        w = hemosph.Simulation(scene)
        for _ in range(2):
            w.step()
        w.check_guards()
        _WARM.add(warm_key)
    sim = hemosph.Simulation(scene)
    dt_ac = scene.numerics.cfl * scene.h / scene.c
    rho0 = scene.fluid.rho0
    xlo, xhi, ylo, yhi = sim.box
    span = max(xhi - xlo, yhi - ylo)
    lo_x, hi_x, lo_y, hi_y = xlo - 0.5 * span, xhi + 0.5 * span, ylo - 0.5 * span, yhi + 0.5 * span
    m = {"max_drho": 0.0, "max_drho_t": 0.0, "max_drho_x": math.nan, "max_drho_y": math.nan,
         "min_pair_dx": math.inf, "min_pair_t": math.nan, "min_pair_x": math.nan, "min_pair_y": math.nan,
         "t_disorder": math.nan, "pair_end_dx": math.nan}
    n_sum, n_checks = 0, 0
    dts = {"min": math.inf, "max": 0.0, "forced": 0}
    guard, message, status, non_finite = None, "", "finished", False

    def measure():
        nonlocal n_sum, n_checks
        P = sim.P
        f = np.flatnonzero(P.kind == 0)
        n_sum += P.n
        n_checks += 1
        if f.size:
            d = np.abs(P.rho[f] - rho0) / rho0
            k = int(np.argmax(d))
            if d[k] > m["max_drho"]:
                m.update(max_drho=float(d[k]), max_drho_t=sim.t, max_drho_x=float(P.x[f[k]]),
                         max_drho_y=float(P.y[f[k]]))
        if sim.nl is not None:
            dmin, ia, ib = closest_fluid_pair(P.x, P.y, P.kind, sim.nl.offset, sim.nl.index, sim.period_x)
            m["pair_end_dx"] = dmin / dx
            if dmin / dx < DISORDER_DX and not math.isfinite(m["t_disorder"]):
                m["t_disorder"] = sim.t
            if dmin / dx < m["min_pair_dx"]:
                m.update(min_pair_dx=dmin / dx, min_pair_t=sim.t, min_pair_x=float(P.x[ia]),
                         min_pair_y=float(P.y[ia]))

    t0 = time.perf_counter()
    try:
        sim.check_guards()
        while sim.t < t_end - 1e-12:
            dt = sim.step()
            if not (math.isfinite(dt) and dt > 0):
                non_finite, guard, status = True, "non_finite", "unstable"
                message = f"time step {dt!r} at step {sim.step_count}"
                break
            dts["min"] = min(dts["min"], dt)
            dts["max"] = max(dts["max"], dt)
            dts["forced"] += dt < dt_ac * (1 - 1e-9)
            P = sim.P
            # safety net between checks: a particle far outside the domain (or NaN) would make the next
            # cell-list build huge; run the guards at once then
            if not (P.x.min() > lo_x and P.x.max() < hi_x and P.y.min() > lo_y and P.y.max() < hi_y):
                sim.check_guards()
            if sim.step_count % CHECK_EVERY == 0:
                sim.check_guards()
                measure()
            if sim.step_count >= step_cap:
                status, message = "step_cap", f"step cap {step_cap} reached at t = {sim.t:.6g}"
                break
            if time.perf_counter() - t0 > wall_cap:
                status, message = "wall_cap", f"wall-time cap {wall_cap:g} s reached at t = {sim.t:.6g}"
                break
        else:
            sim.check_guards()
            measure()
    except Unstable as e:
        guard, status, message = e.guard, "unstable", str(e).split(" Hint:")[0]
        non_finite = e.guard == "non_finite"
    except Exception as e:  # noqa: BLE001 - a solver crash (e.g. NaN positions in the cell list) is a blow-up
        guard, status, message = "error", "error", f"{type(e).__name__}: {e}"
    wall = time.perf_counter() - t0
    steps = sim.step_count
    n_mean = n_sum / n_checks if n_checks else sim.P.n
    row.update(m)
    row.update({
        "status": status, "guard": guard or "", "message": message.replace("\n", " ")[:300], "t_reached": sim.t,
        "steps": steps, "wall_s": wall, "n_particles": sim.P.n, "n_fluid": int(np.count_nonzero(sim.P.kind == 0)),
        "particle_steps_per_s": n_mean * steps / wall if wall > 0 else math.nan,
        "dt_mean": sim.t / steps if steps else math.nan, "dt_min": dts["min"] if steps else math.nan,
        "dt_max": dts["max"] if steps else math.nan, "dt_acoustic": dt_ac,
        "frac_force_limited": dts["forced"] / steps if steps else math.nan, "non_finite": non_finite,
        "threads": scene.numerics.threads,
    })
    row["klass"] = classify(guard, non_finite, row["max_drho"], row["min_pair_dx"])
    return row


# --- the grid, the CSV -------------------------------------------------------------------------------------
def dx_key(dx) -> float:
    """dx as the CSV holds it (6 significant digits), so that 1/30 written and read back compares equal."""
    return float(f"{float(dx):.6g}")


def key_of(row: dict) -> tuple:
    return (row["scene"], row["formulation"], dx_key(row["dx"]), float(row["c_factor"]), float(row["dt_factor"]))


def read_rows(path: Path = CSV) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def append_row(row: dict, path: Path = CSV) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        fh.flush()
        os.fsync(fh.fileno())


def commit_id() -> str:
    """HEAD of this checkout, with "+dirty" when the imported hemosph is this checkout's and differs from HEAD,
    or "(package at PATH)" when hemosph was imported from elsewhere (e.g. a snapshot of HEAD)."""
    import hemosph

    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, check=False)

    try:
        head = git("rev-parse", "--short", "HEAD").stdout.strip() or "unknown"
        pkg = Path(hemosph.__file__).resolve().parent
        if pkg == ROOT.parent / "hemosph":
            return head + ("+dirty" if git("diff", "--quiet", "HEAD", "--", "hemosph").returncode else "")
        return f"{head} (package at {pkg})"
    except OSError:
        return "unknown"


def grid(scenes, forms, cs, fs, dxs=None):
    """Cells in run order: the scenes' default formulations first (so that a partial map already answers
    "cheapest safe"), then the others; per formulation each resolution, c / U ascending, f descending."""
    ranked = []
    for sc in scenes:
        default = SCENE_DEFAULT[sc][0]
        for rank, form in enumerate([default] + [f for f in FORM_ORDER if f != default]):
            ranked.append((rank, list(scenes).index(sc), sc, form))
    cells = []
    for _, _, sc, form in sorted(ranked):
        if form not in forms or form not in FORMULATIONS[sc]:
            continue
        for dx in RESOLUTIONS[sc]:
            if dxs and not any(abs(dx - d) < 1e-12 for d in dxs):
                continue
            for c in cs:
                for f in sorted(fs, reverse=True):
                    cells.append((sc, form, dx, float(c), float(f)))
    return cells


# --- report ------------------------------------------------------------------------------------------------
def _f(r, k):
    try:
        return float(r[k])
    except (KeyError, TypeError, ValueError):
        return math.nan


def res_label(scene: str, dx: float) -> str:
    return f"dx = 1/{round(1 / dx)} L" if scene == "cavity" else f"dx = {dx * 1e3:g} mm"


def cheapest_safe(rows: list[dict], scene: str, form: str):
    """Cells (c, f) that are "stable and accurate" at every resolution of the scene that was run for that
    formulation, with their cost (steps to t_end at the finest resolution); (safe cells sorted by cost,
    resolutions)."""
    sel = [r for r in rows if r["scene"] == scene and r["formulation"] == form]
    dxs = sorted({dx_key(_f(r, "dx")) for r in sel}, reverse=True)
    cells = {}
    for r in sel:
        cells.setdefault((_f(r, "c_factor"), _f(r, "dt_factor")), {})[dx_key(_f(r, "dx"))] = r
    safe = []
    for (c, f), by in cells.items():
        if len(by) == len(dxs) and all(r["klass"] == "stable and accurate" for r in by.values()):
            finest = by[min(by)]
            safe.append((int(_f(finest, "steps")), c, f, _f(finest, "wall_s")))
    return sorted(safe), dxs


def chart(rows: list[dict], scene: str, form: str, path: Path) -> None:
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    dxs = RESOLUTIONS[scene]
    fig = Figure(figsize=(4.2 * len(dxs) + 1.8, 4.0))
    axes = fig.subplots(1, len(dxs), sharey=True, squeeze=False)[0]
    for ax, dx in zip(axes, dxs):
        sel = [r for r in rows
               if r["scene"] == scene and r["formulation"] == form and dx_key(_f(r, "dx")) == dx_key(dx)]
        for r in sel:
            c, f, k = _f(r, "c_factor"), _f(r, "dt_factor"), r["klass"]
            ax.scatter([c], [f], s=260, marker="s", color=COLOURS[k], edgecolor="0.3", linewidth=0.6, zorder=3)
            drho = _f(r, "max_drho")
            txt = f"{100 * drho:.1f}%" if math.isfinite(drho) and drho < 10 else "-"
            if r["status"] in ("unstable", "error"):
                txt = f"t={_f(r, 't_reached'):.2g}s"
            ax.annotate(txt, (c, f), xytext=(10, 0), textcoords="offset points", ha="left", va="center",
                        fontsize=6.5, color="0.15")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(C_FACTORS)
        ax.set_xticklabels([f"{c:g}" for c in C_FACTORS])
        ax.set_yticks(DT_FACTORS)
        ax.set_yticklabels([f"{f:g}" for f in DT_FACTORS])
        ax.minorticks_off()
        ax.set_xlim(C_FACTORS[0] / 1.4, C_FACTORS[-1] * 2.0)
        ax.set_ylim(DT_FACTORS[0] / 1.3, DT_FACTORS[-1] * 1.3)
        ax.set_xlabel("sound speed c / U_max [-] (log)")
        ax.set_title(res_label(scene, dx), fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=9)
    axes[0].set_ylabel("time-step factor f [-] (log; every dt limit x f)")
    handles = [Patch(facecolor=COLOURS[k], edgecolor="0.3", label=k) for k in CLASSES]
    fig.legend(handles=handles, loc="center right", fontsize=7.5, frameon=False, title="class", title_fontsize=8)
    t_end = T_END[scene]
    unit = "L/U" if scene == "cavity" else "s"
    fig.suptitle(f"{scene}, {form}: stability to t = {t_end:g} {unit} (label: max |rho-rho0|/rho0, "
                 f"or the time of failure)", fontsize=9)
    fig.subplots_adjust(left=0.08, right=0.80, bottom=0.14, top=0.85, wspace=0.08)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def report(rows: list[dict], cmd: str) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    lines = ["# Stability map (issue 7)", ""]
    commits = sorted({r.get("commit", "") for r in rows} - {""})
    total = sum(_f(r, "wall_s") for r in rows)
    lines += [
        f"Made by: `{cmd}` (solver at commit {', '.join(commits) or 'unknown'}); this file and the charts are "
        "rebuilt from `stability.csv` alone by `python validation/stability_map.py --report-only`.",
        "",
        "Machine: 2-core Intel Xeon, shared with other work; one run at a time, `numerics.threads = 1`, "
        f"`NUMBA_NUM_THREADS=1`. {len(rows)} runs, {total / 60:.1f} min of solver wall time in all.",
        "",
        "Grid: c / U_max (`numerics.c_factor`) x time-step factor f x resolution x formulation. f scales the whole "
        f"step limit: `numerics.cfl` = {BASE_CFL:g} f, `numerics.force_factor` = {BASE_FORCE:g} f and "
        f"`numerics.visc_factor` = {BASE_VISC:g} f (dt = min(cfl h/c, force_factor sqrt(h/|a|max), "
        "visc_factor h^2/nu)); f = 1 is the scene default. Cavity: Re = 1000 to t = 4 L/U. Simplified LV: to "
        "t = 0.45 s (peak inflow at 0.3 s, into the deceleration). Guards (every 10 steps): non-finite, "
        "max |rho - rho0|/rho0 > 20 %, penetration (a fluid particle outside the fluid region).",
        "",
        "Classes, first that applies: **B** blow-up (non-finite, density guard > 20 % or a solver error), "
        "**W** wall penetration (penetration guard), **D** particle disorder (closest fluid pair < 0.5 dx at "
        "some check), **C3** max |rho - rho0|/rho0 > 3 %, **C1** > 1 %, **OK** stable and accurate. Each cell "
        "gives the class at the coarse / fine resolution; `.` = not run.",
        "",
    ]
    for scene in ("cavity", "lv_simplified"):
        srows = [r for r in rows if r["scene"] == scene]
        if not srows:
            continue
        dxs = RESOLUTIONS[scene]
        lines += [f"## {scene}", "", "Resolutions: " + ", ".join(res_label(scene, d) for d in dxs) + ".", ""]
        for form in FORM_ORDER:
            frows = [r for r in srows if r["formulation"] == form]
            if not frows:
                continue
            by = {(dx_key(_f(r, "dx")), _f(r, "c_factor"), _f(r, "dt_factor")): r for r in frows}
            lines += [f"### {form}: {FORMULATIONS[scene][form][1]}", "",
                      f"Class (coarse / fine); chart `{scene}_{form}.png`.", "",
                      "| f \\ c/U | " + " | ".join(f"{c:g}" for c in C_FACTORS) + " |",
                      "|---|" + "---|" * len(C_FACTORS)]
            for f in sorted(DT_FACTORS, reverse=True):
                cells = []
                for c in C_FACTORS:
                    cls = [SHORT[by[(dx_key(d), c, f)]["klass"]] if (dx_key(d), c, f) in by else "."
                           for d in dxs]
                    cells.append(" / ".join(cls))
                lines.append(f"| {f:g} | " + " | ".join(cells) + " |")
            lines += ["", "max |rho - rho0|/rho0 [%], closest pair [dx], steps (coarse / fine; failed runs: "
                          "the guard and time):", "",
                      "| f \\ c/U | " + " | ".join(f"{c:g}" for c in C_FACTORS) + " |",
                      "|---|" + "---|" * len(C_FACTORS)]
            for f in sorted(DT_FACTORS, reverse=True):
                cells = []
                for c in C_FACTORS:
                    parts = []
                    for d in dxs:
                        r = by.get((dx_key(d), c, f))
                        if r is None:
                            parts.append(".")
                        elif r["status"] in ("unstable", "error"):
                            parts.append(f"{r['guard']} t={_f(r, 't_reached'):.3g}")
                        else:
                            mark = "" if r["status"] == "finished" else f" ({r['status']})"
                            parts.append(f"{100 * _f(r, 'max_drho'):.2f}, {_f(r, 'min_pair_dx'):.2f}, "
                                         f"{int(_f(r, 'steps'))}{mark}")
                    cells.append(" / ".join(parts))
                lines.append(f"| {f:g} | " + " | ".join(cells) + " |")
            lines.append("")
        # cheapest safe setting
        dform, dc, df = SCENE_DEFAULT[scene]
        lines += [f"### Cheapest safe setting: {scene}", ""]
        for form in [dform] + [f for f in FORM_ORDER if f != dform]:
            if not any(r["formulation"] == form for r in srows):
                continue
            safe, res = cheapest_safe(rows, scene, form)
            tag = " (the scene's default formulation)" if form == dform else ""
            if not safe:
                lines.append(f"- {form}{tag}: no cell is stable and accurate at every resolution run "
                             f"({len(res)}).")
                continue
            steps, c, f, w = safe[0]
            big_f = max(s[2] for s in safe)
            small_c = min(s[1] for s in safe)
            cells = ", ".join(f"(c/U {s[1]:g}, f {s[2]:g})" for s in sorted(safe, key=lambda s: (s[1], -s[2])))
            lines.append(f"- {form}{tag}: stable and accurate at every resolution in {cells}. Cheapest: "
                         f"c/U = {c:g}, f = {f:g} (cfl = {BASE_CFL * f:g}), {steps} steps to t_end at the finest "
                         f"resolution ({w:.0f} s here); largest safe f = {big_f:g}, smallest safe c/U = "
                         f"{small_c:g}.")
        lines.append("")
    notes = OUT / "reading.md"
    if notes.exists():
        lines += [notes.read_text().rstrip(), ""]
    path = OUT / "summary.md"
    path.write_text("\n".join(lines))
    for scene in RESOLUTIONS:
        for form in FORM_ORDER:
            if any(r["scene"] == scene and r["formulation"] == form for r in rows):
                chart(rows, scene, form, OUT / f"{scene}_{form}.png")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", action="append", choices=list(RESOLUTIONS))
    ap.add_argument("--formulation", action="append", choices=list(FORM_ORDER))
    ap.add_argument("--c", action="append", type=float, help="c / U_max values (default: all)")
    ap.add_argument("--dt", action="append", type=float, help="time-step factors (default: all)")
    ap.add_argument("--dx", action="append", type=float, help="resolutions (default: both of the scene)")
    ap.add_argument("--wall-cap", type=float, default=WALL_CAP_S, help="wall-time cap per run, s")
    ap.add_argument("--step-cap", type=int, default=STEP_CAP)
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--quick", action="store_true", help="t_end / 20 into /tmp/stability_quick.csv")
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--cmd", default=None, help="the command line to quote in summary.md")
    ap.add_argument("--solver-label", default=None,
                    help="what the commit column says (default: this checkout's HEAD, +dirty when the imported "
                         "hemosph differs from it; give it when hemosph is imported from a snapshot elsewhere)")
    args = ap.parse_args(argv)
    cmd = args.cmd or "python validation/stability_map.py " + " ".join(sys.argv[1:] if argv is None else argv)
    path = args.csv or (Path("/tmp/stability_quick.csv") if args.quick else CSV)
    if args.report_only:
        print(report(read_rows(path), cmd))
        return 0
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    done = {key_of(r) for r in read_rows(path)}
    cells = grid(args.scene or list(RESOLUTIONS), args.formulation or list(FORM_ORDER), args.c or C_FACTORS,
                 args.dt or DT_FACTORS, args.dx)
    todo = [c for c in cells if (c[0], c[1], dx_key(c[2]), float(c[3]), float(c[4])) not in done]
    print(f"{len(cells)} cells, {len(cells) - len(todo)} already in {path}, {len(todo)} to run "
          f"({platform.node()})", flush=True)
    commit = args.solver_label or commit_id()
    for i, (sc, form, dx, c, f) in enumerate(todo):
        t_end = T_END[sc] / (20 if args.quick else 1)
        row = run_one(sc, form, dx, c, f, t_end, args.wall_cap, args.step_cap)
        row.update(commit=commit, finished_at=time.strftime("%Y-%m-%d %H:%M:%S"))
        append_row(row, path)
        print(f"[{i + 1}/{len(todo)}] {sc} {form} dx={dx:.4g} c/U={c:g} f={f:g}: {row['klass']} "
              f"({row['status']} {row['guard']}, t={row['t_reached']:.3g}, drho={100 * row['max_drho']:.2f}%, "
              f"pair={row['min_pair_dx']:.3f} dx, {row['steps']} steps, {row['wall_s']:.1f} s, "
              f"{row['particle_steps_per_s'] / 1e6:.2f} Mpps)", flush=True)
    if path == CSV:  # the map's own CSV: rebuild summary.md and the charts (not for --quick or another --csv)
        report(read_rows(path), cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
