"""Lid-driven cavity against Ghia, Ghia & Shin (1982): runs the cases and writes validation/cavity/.

    python validation/cavity_ghia.py                 # every case (skips cases already finished)
    python validation/cavity_ghia.py --case re1000-dx80 --case re100-dx80
    python validation/cavity_ghia.py --report-only   # rebuild the report from finished runs
    python validation/cavity_ghia.py --quick         # a short smoke version (t_end / 20) into /tmp
    python validation/cavity_ghia.py --case re1000-dx40-adami --set numerics.delta=0.05   # extra overrides

The formulation cases (issue 7) vary the wall treatment (``numerics.wall``: morris, adami), the density
diffusion (``numerics.density_diffusion``: none, molteni, fourtakas) and the EOS at equal dx; ``--set``
adds overrides to the named cases (a run with extra overrides goes to ``<case>+<key>=<value>...``).

Each case runs the built-in ``cavity`` scene with the overrides listed in CASES until ``t_end``
(Re = 1000 settles slowly: 60 L/U; Re = 100 and 400: 30 L/U).  The steady-state figures are the
centreline profiles averaged over the frames of the last ``T_AVG`` time units, taken two ways: the
paper's strip of particles one dx wide, and an SPH (Shepard) interpolation onto the centrelines.
Reported per case: RMS and maximum error at Ghia's 17 points (u and v, units of U), the primary
vortex centre, max |rho - rho0|/rho0 in the averaging window and over the run, the relative change
of kinetic energy over the last time unit (the steadiness measure), the smallest distance between two
fluid particles over the stored frames (in dx: particle clumping), particle counts and wall time.

The report (``cavity/summary.md``, ``.csv``, ``.json``) lists every finished run found under runs/validation
and keeps, from the previous ``summary.json``, the rows of cases whose runs are not on this machine (marked
"(kept)"); the hand-written notes in ``cavity/reading.md`` are appended to ``summary.md`` verbatim.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import hemosph
from analysis import cavity as C
from analysis import plots

ROOT = Path(__file__).resolve().parent
OUT = ROOT / "cavity"
RUNS = ROOT.parent / "runs" / "validation"
T_AVG = 5.0

# name -> (Re, 1/dx, t_end, overrides, label).  Every case pins its formulation, so that a change of the
# scene's defaults does not relabel finished runs: _MORRIS is the cavity default until 2026-12-16 (relative
# EOS with p_b = 0, Morris walls, no diffusion, no shifting, c = 10 U, cfl = 0.25), _SHIFT the default since
# (the stability map's cheapest safe setting: Adami walls, Molteni, p_b = 1, Fickian shifting, c = 20 U,
# cfl = 0.375).
_MORRIS = C.MORRIS_C10
_SHIFT = C.SHIFT_C20
_MOLTENI = {**_MORRIS, "numerics.density_diffusion": "molteni"}
_ADAMI = {**_MORRIS, "numerics.wall": "adami"}
_ADAMI_MOLTENI = {**_MORRIS, "numerics.wall": "adami", "numerics.density_diffusion": "molteni"}
_OLD = "relative EOS, Morris walls, c = 10 U (default until 2026-12-16)"
_NEW = "Adami + Molteni + shifting, c = 20 U, cfl = 0.375 (default since 2026-12-16)"
CASES = {
    "re1000-dx80-paper": (1000, 80, 60.0, {**_MORRIS, "numerics.eos": "absolute"}, "paper: P = c^2 rho"),
    "re1000-dx80": (1000, 80, 60.0, _MORRIS, _OLD),
    "re100-dx80": (100, 80, 30.0, _MORRIS, _OLD),
    "re400-dx80": (400, 80, 30.0, _MORRIS, _OLD),
    "re1000-dx40": (1000, 40, 60.0, _MORRIS, _OLD),
    # 1/120 to t = 40 (the 1/80 kinetic energy is on its plateau from t ~ 30): about 36 min here
    "re1000-dx120": (1000, 120, 40.0, _MORRIS, _OLD),
    # formulations (issue 7); the clumping guard is off so that the closest pair can be measured
    "re1000-dx40-molteni": (1000, 40, 60.0, _MOLTENI, "relative EOS, Morris walls, Molteni delta = 0.1"),
    "re1000-dx40-adami": (1000, 40, 60.0, _ADAMI, "relative EOS, Adami walls"),
    "re1000-dx40-adami-molteni": (1000, 40, 60.0, _ADAMI_MOLTENI,
                                  "relative EOS, Adami walls, Molteni delta = 0.1"),
    "re1000-dx40-paper-adami": (1000, 40, 60.0, {"numerics.eos": "absolute", **_ADAMI},
                                "P = c^2 rho, Adami walls"),
    "re1000-dx40-paper-molteni": (1000, 40, 60.0, {"numerics.eos": "absolute", **_MOLTENI},
                                  "P = c^2 rho, Morris walls, Molteni delta = 0.1"),
    "re1000-dx60": (1000, 60, 40.0, _MORRIS, _OLD),
    "re1000-dx60-molteni": (1000, 60, 40.0, _MOLTENI, "relative EOS, Morris walls, Molteni delta = 0.1"),
    "re1000-dx60-adami": (1000, 60, 40.0, _ADAMI, "relative EOS, Adami walls"),
    "re1000-dx60-adami-molteni": (1000, 60, 40.0, _ADAMI_MOLTENI,
                                  "relative EOS, Adami walls, Molteni delta = 0.1"),
    # the stability map's only stable-and-accurate cavity region without shifting (validation/stability):
    # Wendland C2 at c = 20 U; cfl = 0.5 gives the same step as the old default's c = 10 U, cfl = 0.25
    "re1000-dx80-wendland-c20": (1000, 80, 60.0, {**_ADAMI_MOLTENI, "numerics.kernel": "wendland_c2",
                                                  "numerics.background_pressure": 1.0, "numerics.c_factor": 20.0,
                                                  "numerics.cfl": 0.5},
                                 "Wendland C2, c = 20 U, cfl = 0.5, Adami walls, Molteni delta = 0.1, p_b = 1"),
    # the scene default since 2026-12-16
    "re1000-dx80-shifting": (1000, 80, 60.0, _SHIFT, _NEW),
    "re1000-dx40-shifting": (1000, 40, 60.0, _SHIFT, _NEW),
    "re100-dx80-shifting": (100, 80, 30.0, _SHIFT, _NEW),
    "re400-dx80-shifting": (400, 80, 30.0, _SHIFT, _NEW),
    # issue 23: what damps the wall jets; the default (re1000-dx40-shifting) with one change each
    "re1000-dx40-noshift": (1000, 40, 60.0, {**_SHIFT, "numerics.shifting": "none"}, "default, shifting off"),
    "re1000-dx40-taylor": (1000, 40, 60.0, {**_SHIFT, "numerics.shift_velocity": "taylor"},
                           "default, shifted velocity Taylor-corrected (v += d . grad v)"),
    "re1000-dx60-shifting": (1000, 60, 60.0, _SHIFT, _NEW),
    "re1000-dx60-taylor": (1000, 60, 60.0, {**_SHIFT, "numerics.shift_velocity": "taylor"},
                           "default, shifted velocity Taylor-corrected (v += d . grad v)"),
    "re1000-dx80-taylor": (1000, 80, 60.0, {**_SHIFT, "numerics.shift_velocity": "taylor"},
                           "default, shifted velocity Taylor-corrected (v += d . grad v)"),
    "re1000-dx40-delta005": (1000, 40, 60.0, {**_SHIFT, "numerics.delta": 0.05}, "default, Molteni delta = 0.05"),
    "re1000-dx40-c40": (1000, 40, 60.0, {**_SHIFT, "numerics.c_factor": 40.0}, "default, c = 40 U"),
    "re1000-dx40-morris": (1000, 40, 60.0, {**_SHIFT, "numerics.wall": "morris"},
                           "default, Morris walls (exact wall distance) instead of Adami's"),
    "re1000-dx40-pb0": (1000, 40, 60.0, {**_SHIFT, "numerics.background_pressure": 0.0}, "default, p_b = 0"),
    "re1000-dx40-wendland-h2": (1000, 40, 60.0, {**_SHIFT, "numerics.kernel": "wendland_c2",
                                                 "numerics.h_factor": 2.0},
                                "default, Wendland C2 at h = 2 dx (support 4 dx)"),
    "re1000-dx40-h1": (1000, 40, 60.0, {**_SHIFT, "numerics.h_factor": 1.0},
                       "default, quartic at h = 1.0 dx (support 2.5 dx)"),
    "re1000-dx40-taylor-h1": (1000, 40, 60.0, {**_SHIFT, "numerics.shift_velocity": "taylor",
                                               "numerics.h_factor": 1.0}, "taylor, quartic at h = 1.0 dx"),
    "re1000-dx40-taylor-pb0": (1000, 40, 60.0, {**_SHIFT, "numerics.shift_velocity": "taylor",
                                                "numerics.background_pressure": 0.0}, "taylor, p_b = 0"),
}


def run_name(name, extra=None):
    """The run directory name: the case, plus the extra --set overrides if any."""
    if not extra:
        return name
    return name + "+" + "+".join(f"{k}={v}" for k, v in sorted(extra.items()))


def scene_for(name, quick=False, extra=None):
    re, ndx, t_end, ov, _ = CASES[name]
    over = {"numerics.dx": 1.0 / ndx, "fluid.nu": 1.0 / re, "run.t_end": t_end / (20 if quick else 1),
            "output.frame_interval": 0.5, "output.globals_interval": 0.1, "guards.min_pair_distance": 0.0,
            "scene.name": f"cavity-{run_name(name, extra)}"}
    over.update(ov)
    over.update(extra or {})
    return hemosph.load_scene("cavity", over)


def run_case(name, runs: Path, quick=False, force=False, extra=None) -> Path:
    out = runs / run_name(name, extra)
    if (out / "manifest.json").exists():
        st = hemosph.open_store(out)
        if st.status == "finished" and not force:
            print(f"[{name}] already finished, skipping (use --force to rerun)")
            return out
        import shutil

        shutil.rmtree(out)
    scene = scene_for(name, quick, extra)
    print(f"[{name}] running to t = {scene.run.t_end} s ...", flush=True)
    res = hemosph.simulate(scene, out=out, progress=sys.stderr.isatty())
    print(f"[{name}] {res.steps} steps, {res.wall_s:.0f} s wall, {res.particle_steps_per_s / 1e6:.2f} M pps")
    return out


def closest_pair_dx(snap, dx) -> float:
    """Smallest distance between two fluid particles of a snapshot, in units of dx."""
    from scipy.spatial import cKDTree

    f = snap[snap.kind.astype(str) == "fluid"]
    d, _ = cKDTree(np.c_[f.x.to_numpy(), f.y.to_numpy()]).query(np.c_[f.x.to_numpy(), f.y.to_numpy()], k=2)
    return float(d[:, 1].min() / dx)


def analyse(name, out: Path) -> dict:
    st = hemosph.open_store(out)
    scene = hemosph.load_scene(out / "scene.toml")
    base = name.split("+")[0]
    re, ndx, _, _, label = CASES[base]
    if base != name:
        label += " (" + name.split("+", 1)[1].replace("+", ", ") + ")"
    L, U, dx, h, kern = scene.geometry.length, scene.lid.u, scene.numerics.dx, scene.h, scene.numerics.kernel
    fr = st.frames()
    t_last = float(fr.t.max())
    win = fr[fr.t >= t_last - T_AVG - 1e-9]
    prof = C.averaged_profiles((st.snapshot(float(t)) for t in win.t), L, U, dx, h=h, kernel=kern)
    (strip_u, strip_v), (int_u, int_v) = prof["strip"], prof["interp"]
    grid_y = strip_u.y.to_numpy()
    e_strip = C.errors_at_ghia(strip_u, strip_v, re)
    e_int = C.errors_at_ghia(int_u, int_v, re)
    last = st.snapshot(t_last)
    pair_min = min(closest_pair_dx(st.snapshot(float(t)), dx) for t in fr.t if t > 0)
    pair_end = closest_pair_dx(last, dx)
    xc, yc, psi = C.primary_vortex_centre(last, L, h, kern, U=U)
    g = st.globals()
    ke = g.set_index("t").kinetic_energy
    ke_end = float(ke.iloc[-1])
    ke_prev = float(np.interp(t_last - 1.0, ke.index.values, ke.values))
    gw = g[g.t >= t_last - T_AVG - 1e-9]
    meta = st.manifest.get("meta", {})
    wall = float(g.wall_s.iloc[-1])
    steps = int(g.step.iloc[-1])
    centre = C.GHIA_VORTEX_CENTRE[re]
    C.centreline_figure({"SPH strip (paper)": (strip_u, strip_v), "SPH interpolation": (int_u, int_v)},
                        re, OUT / f"{name}_centrelines.png")
    fig, axes = plots.new_figure(size=(6.0, 3.5))
    ax = axes[0, 0]
    ax.semilogy(ke.index, ke.values, color="C0")
    plots.apply_style(ax, xlabel="t [s]", ylabel="kinetic energy per unit depth [J/m]",
                      title=f"{name}: kinetic energy history")
    fig.savefig(OUT / f"{name}_energy.png", dpi=plots.DPI)
    pd.DataFrame({"y": grid_y, "u_strip": strip_u.u, "u_interp": int_u.u, "v_strip": strip_v.v,
                  "v_interp": int_v.v}).to_csv(OUT / f"{name}_profiles.csv", index=False, float_format="%.6g")
    return {
        "case": name, "formulation": label, "Re": re, "dx": f"1/{ndx}", "t_end": t_last,
        "rms_u_strip": e_strip["rms_u"], "rms_v_strip": e_strip["rms_v"],
        "max_u_strip": e_strip["max_u"], "max_v_strip": e_strip["max_v"],
        "rms_u_interp": e_int["rms_u"], "rms_v_interp": e_int["rms_v"],
        "max_u_interp": e_int["max_u"], "max_v_interp": e_int["max_v"],
        "vortex_x": xc, "vortex_y": yc, "ghia_vortex_x": centre[0], "ghia_vortex_y": centre[1],
        "max_drho_window": float(gw.max_density_variation.max()),
        "max_drho_run": float(g.max_density_variation.max()),
        "ke_rel_change_last_unit": abs(ke_end - ke_prev) / ke_end,
        "min_pair_dx_run": pair_min, "min_pair_dx_end": pair_end,
        "wall": scene.numerics.wall, "eos": scene.numerics.eos, "density_diffusion": scene.numerics.density_diffusion,
        "delta": scene.numerics.delta,
        "n_fluid": meta.get("n_fluid"), "n_particles": meta.get("n_particles"), "threads": meta.get("threads"),
        "steps": steps, "wall_s": wall, "Mpps": meta.get("n_particles", 0) * steps / wall / 1e6,
    }


def _fmt(r, key, spec, default="-"):
    v = r.get(key)
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return default
    return format(v, spec)


def extrema_rows(rows: list[dict]) -> list[str]:
    """The spectral-extrema table (Re = 1000 rows whose ``<case>_profiles.csv`` is in validation/cavity, kept rows
    included): u_min on x = 0.5, v_max and v_min on y = 0.5 against Botella & Peyret (1998), strip and interp."""
    ref = C.BOTELLA_PEYRET_1000
    lines = ["## Centreline extrema against the spectral solution (Re = 1000)", "",
             f"Botella & Peyret (1998): u_min = {ref['u_min'][0]} at y = {ref['u_min'][1]} (x = 0.5), v_max = "
             f"{ref['v_max'][0]} at x = {ref['v_max'][1]} and v_min = {ref['v_min'][0]} at x = {ref['v_min'][1]} "
             "(y = 0.5); `analysis.cavity.spectral_extrema` (the averaged profile's extremum refined by a "
             "parabola over +-0.02 L).  Error: 100 (|sim| - |ref|) / |ref| (negative: a weaker jet); position: the "
             "extremum's coordinate.", "",
             "| case | dx | u_min strip / interp (err %) | at y | v_max strip / interp (err %) | at x "
             "| v_min strip / interp (err %) | at x | wall s |", "|" + "---|" * 9]
    for r in rows:
        csv = OUT / f"{r['case']}_profiles.csv"
        if int(r["Re"]) != 1000 or not csv.exists():
            continue
        d = pd.read_csv(csv)
        e = {k: C.spectral_extrema(pd.DataFrame({"y": d.y, "u": d[f"u_{k}"]}),
                                   pd.DataFrame({"x": d.y, "v": d[f"v_{k}"]})) for k in ("strip", "interp")}
        cells = []
        for name in ("u_min", "v_max", "v_min"):
            s_, i_ = e["strip"][name], e["interp"][name]
            cells.append(f"{s_['value']:.4f} / {i_['value']:.4f} ({s_['err_pct']:+.1f} / {i_['err_pct']:+.1f})")
            cells.append(f"{s_['at']:.3f} / {i_['at']:.3f}")
        kept = " (kept)" if r.get("kept") else ""
        lines.append(f"| {r['case']}{kept} | {r['dx']} | " + " | ".join(cells) + f" | {r['wall_s']:.0f} |")
    return lines


def report(rows: list[dict], cmd: str) -> None:
    df = pd.DataFrame(rows)
    df.to_csv(OUT / "summary.csv", index=False, float_format="%.5g")
    lines = [
        "# Lid-driven cavity against Ghia et al. (1982)", "",
        f"Made by: `{cmd}` on {time.strftime('%Y-%m-%d')} ({hemosph.__version__}); rows marked (kept) come",
        "from the previous summary.json (their runs are not on the machine that made this file).", "",
        "Errors are in units of the lid speed U at Ghia's 17 points per centreline (wall points included),",
        f"from profiles averaged over the frames of the last {T_AVG:g} time units. Strip: the paper's",
        "particles within dx/2 of the centreline. Interp: Shepard-normalised SPH interpolation.",
        "Steadiness: relative change of kinetic energy over the last time unit. Closest pair: the smallest",
        "distance between two fluid particles over the stored frames (t > 0) / in the last frame, in dx.", "",
        "| case | formulation | Re | dx | t_end | RMS u strip | RMS v strip | RMS u interp | RMS v interp "
        "| max u | max v | vortex centre (Ghia) | max drho window / run | dKE/KE last unit "
        "| closest pair run / end [dx] | fluid | wall s | Mpps |",
        "|" + "---|" * 18,
    ]
    for r in rows:
        kept = " (kept)" if r.get("kept") else ""
        lines.append(
            f"| {r['case']}{kept} | {r['formulation']} | {r['Re']} | {r['dx']} | {r['t_end']:.0f} "
            f"| {r['rms_u_strip']:.4f} | {r['rms_v_strip']:.4f} | {r['rms_u_interp']:.4f} | {r['rms_v_interp']:.4f} "
            f"| {r['max_u_strip']:.3f} | {r['max_v_strip']:.3f} "
            f"| ({r['vortex_x']:.3f}, {r['vortex_y']:.3f}) ({r['ghia_vortex_x']:.3f}, {r['ghia_vortex_y']:.3f}) "
            f"| {r['max_drho_window']:.2%} / {r['max_drho_run']:.2%} | {r['ke_rel_change_last_unit']:.1e} "
            f"| {_fmt(r, 'min_pair_dx_run', '.3f')} / {_fmt(r, 'min_pair_dx_end', '.3f')} "
            f"| {r['n_fluid']} | {r['wall_s']:.0f} | {r['Mpps']:.2f} |")
    lines += ["", "Figures: `<case>_centrelines.png` (profiles against Ghia), `<case>_energy.png` (kinetic energy).",
              "Profiles: `<case>_profiles.csv`.", ""]
    lines += extrema_rows(rows)
    notes = OUT / "reading.md"
    if notes.exists():
        lines += ["", notes.read_text().rstrip()]
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _overrides(items):
    from hemosph.config.scene import _parse_value

    out = {}
    for it in items or []:
        k, sep, v = it.partition("=")
        if not sep:
            raise SystemExit(f"--set expects KEY=VALUE, got {it!r}")
        out[k.strip()] = _parse_value(v.strip())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", action="append", choices=list(CASES))
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="extra scene override for the cases run")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    global OUT
    runs = RUNS
    if a.quick:
        runs = Path("/tmp/hemosph-validation-quick")
        OUT = runs / "report"
    OUT.mkdir(parents=True, exist_ok=True)
    extra = _overrides(a.set)
    names = a.case or list(CASES)
    if not a.report_only:
        for n in names:
            run_case(n, runs, quick=a.quick, force=a.force, extra=extra)
    rows = []
    found = sorted(p.name for p in runs.iterdir() if p.name.split("+")[0] in CASES) if runs.exists() else []
    order = {n: k for k, n in enumerate(CASES)}
    found.sort(key=lambda n: (order[n.split("+")[0]], n))
    for n in found:
        out = runs / n
        if (out / "manifest.json").exists() and hemosph.open_store(out).status == "finished":
            rows.append(analyse(n, out))
    prev = OUT / "summary.json"
    if prev.exists() and not a.quick:
        have = {r["case"] for r in rows}
        old = [dict(r, kept=True) for r in json.loads(prev.read_text()) if r["case"] not in have]
        for r in old:  # the label of the case as it is pinned now (a kept row may predate the label)
            base = r["case"].split("+")[0]
            if base in CASES:
                r["formulation"] = CASES[base][4]
        rows = sorted(old + rows, key=lambda r: (order.get(r["case"].split("+")[0], 99), r["case"]))
    report(rows, "python validation/cavity_ghia.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    (OUT / "summary.json").write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
