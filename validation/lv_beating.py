"""The beating left ventricle's own results (issue 21): ledgers, inflow figures, velocity maps, the diastolic
vortex and the four components at the valve planes, against healthy bands.

    python validation/lv_beating.py [--dx 0.001] [--max-cycles 10 | --cycles 3] [--out runs/lv_beating]
                                    [--skip-run]

Runs ``lv_beating`` (every fluid particle tracked every 0.01 s) after its settling until its flow is periodic
(``hemosph run --until-periodic``: at least 3, at most ``--max-cycles`` cycles; hemosph.run.periodic), or for
``--cycles`` cycles, into ``--out`` (``--skip-run``: analyse the store already there, e.g. the main job's
``runs/main/lv_beating``), then writes ``validation/lv_beating/``:
``summary.md`` (the command, the machine, the numbers below), ``ledger.csv`` (per cycle), ``components.csv``,
``vortex.csv`` and velocity maps of the last cycle (``velocity_*.png``, the moving outline drawn).

Per cycle k (from end diastole t_k = settle + k T):

* the volume ledger: V_f / A_c (``volume_fluid`` / ``volume_chamber``: the fluid's volume over the area inside
  the chamber's no-slip surface), its range over the cycle; the mass ledger's largest error;
* inflow (mitral, ``entered`` through opening 0) against net outflow (aortic ``exited`` through opening 1 less
  what came back in through it) and their difference relative to the stroke area;
* the isovolumic phases: the largest |rho - rho0| / rho0 and the change of V_f while the walls and valves
  are still (a density drift);
* the E wave: its peak inflow speed and the vortex formation time VFT = int_E U dt / D (Gharib et al. 2006,
  D the mitral width);
* the strongest diastolic vortex's circulation (analysis.vortex at the end of the E wave), against 2-D
  colour-Doppler controls 0.006 +- 0.005 m^2/s (Bermejo et al. 2014);
* the four components at the valve planes (analysis.residence.four_components) against 4D-flow MRI in 45
  healthy controls (Stoll et al. 2018): direct 38 +- 4, retained 16 +- 4, delayed 16 +- 3, residual 30 +- 4 %.
"""

from __future__ import annotations

import argparse
import datetime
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

from _machine import commit, cpu_name  # noqa: E402

import hemosph  # noqa: E402
from analysis import residence, vortex  # noqa: E402
from analysis.report import _md_table, _vector_grid, velocity_figure  # noqa: E402
from hemosph.config import cardiac  # noqa: E402
from hemosph.config.scene import load_scene  # noqa: E402

OUT = HERE / "lv_beating"
BANDS = {"direct": (38, 4), "retained": (16, 4), "delayed": (16, 3), "residual": (30, 4)}  # Stoll et al. 2018, %


def run(out: Path, dx: float, cycles: int | None, max_cycles: int) -> float:
    scene = load_scene("lv_beating")
    if cycles:
        how = ["--t-end", str(scene.motion.settle + cycles * scene.motion.period)]
    else:
        how = ["--until-periodic", str(max_cycles)]
    cmd = [sys.executable, "-m", "hemosph.app.cli", "run", "lv_beating", "--out", str(out), *how,
           "--set", f"numerics.dx={dx}", "--set", "tracking.select=all", "--set", "tracking.interval=0.01",
           "--set", "output.checkpoint_interval=0.2", "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


class _Chamber:
    """The moving outline at t, from the store's scene (the engine's own kinematics)."""

    def __init__(self, st):
        from hemosph.physics.motion import LVContraction
        from hemosph.setup.beating import mean_taper_weight
        from hemosph.setup.polygons import polygon_area

        scene = load_scene("lv_beating", _flat(st.scene()))
        self.outline = np.asarray(st.outline(), float)
        m = scene.motion
        self.motion = LVContraction(m, m.axis_x, 0.0, abs(polygon_area(self.outline)),
                                    mean_taper_weight(self.outline, 0.0, m.taper))

    def at(self, t: float) -> np.ndarray:
        x, y = self.motion.state(self.outline[:, 0], self.outline[:, 1], t)[:2]
        return np.column_stack([x, y])


def _flat(d: dict) -> dict:
    return {f"{t}.{k}": v for t, tab in d.items() if isinstance(tab, dict) for k, v in tab.items()
            if t not in ("scene",) and not (t == "tracking" and k == "regions")}


def analyse(st, scene) -> dict:
    m, rho0 = scene.motion, scene.fluid.rho0
    T = m.period
    g = st.globals()
    ev = st.events()
    t_end = float(g.t.iloc[-1])
    n = int(np.floor((t_end - m.settle) / T + 1e-9))
    b = {name: (t0, t1) for name, t0, t1 in cardiac.phase_bounds(m)}
    mitral_w = float(st.openings()[0]["width"])
    m_part = float(st.particles().m.iloc[0]) if len(st.particles()) else rho0 * scene.numerics.dx ** 2
    rows = []
    for k in range(n):
        a = m.settle + k * T
        z = a + T
        gc = g[(g.t >= a - 1e-9) & (g.t <= z + 1e-9)]
        r = gc.volume_fluid / gc.volume_chamber
        e = ev[(ev.t > a) & (ev.t <= z)]
        vin = e[(e.event == "entered") & (e.opening == 0)].shape[0] * m_part / rho0
        vout = e[(e.event == "exited") & (e.opening == 1)].shape[0] * m_part / rho0
        vback = e[(e.event == "entered") & (e.opening == 1)].shape[0] * m_part / rho0
        sa = float(gc.volume_chamber.max() - gc.volume_chamber.min())
        iso = []
        for ph in ("ivc", "ivr"):
            gi = g[(g.t >= a + b[ph][0] + 1e-6) & (g.t <= a + b[ph][1] - 1e-6)]
            vf = gi.volume_fluid.to_numpy()
            iso.append((float(gi.max_density_variation.max()), float(vf[-1] / vf[0] - 1)))
        ge = g[(g.t >= a + b["e_wave"][0]) & (g.t <= a + b["e_wave"][1])]
        u_e = ge.inlet_speed.to_numpy()
        te = ge.t.to_numpy()
        vft = float(np.sum(0.5 * (u_e[1:] + u_e[:-1]) * np.diff(te))) / mitral_w
        rows.append(dict(cycle=k, t_start=a, t_end=z, vf_over_ac_min=float(r.min()), vf_over_ac_max=float(r.max()),
                         vf_over_ac_range=float(r.max() - r.min()),
                         mass_ledger_max=float(np.abs(gc.ledger_error).max()), stroke_area=sa, inflow=vin,
                         outflow=vout, backflow=vback, net_outflow=vout - vback,
                         in_minus_out_over_stroke=(vin - (vout - vback)) / sa if sa else np.nan,
                         ivc_max_drho=iso[0][0], ivc_volume_change=iso[0][1], ivr_max_drho=iso[1][0],
                         ivr_volume_change=iso[1][1], e_peak_speed=float(u_e.max()) if u_e.size else np.nan,
                         vft=vft))
    ledger = pd.DataFrame(rows)
    # Eriksson et al.'s beat runs from the start of diastole (the mitral opening) to the end of the following
    # systole: blood entering in its diastole can leave in its systole (direct flow)
    beat0 = m.settle + b["e_wave"][0]
    comps = residence.four_components(st, beat0, T, inflow=(0,), outflow=(1,))
    # the diastolic vortex: the strongest core at the end of the E wave, each cycle
    vort = []
    for k in range(n):
        t = m.settle + k * T + b["e_wave"][1]
        try:
            cores, _ = vortex.cores_from_store(st, [t], min_frames=1)
        except Exception as exc:  # noqa: BLE001 - reported, not hidden
            vort.append(dict(cycle=k, t=t, note=f"not available: {exc}"))
            continue
        if cores.empty:
            vort.append(dict(cycle=k, t=t, note="no core"))
            continue
        c = cores.iloc[np.argmax(np.abs(cores.circulation.to_numpy()))]
        vort.append(dict(cycle=k, t=float(c.t), x=float(c.xc), y=float(c.yc), circulation=float(c.circulation),
                         area=float(c.area)))
    return dict(ledger=ledger, components=comps, vortex=pd.DataFrame(vort), n=n, b=b, mitral_w=mitral_w)


def maps(st, scene, res, out: Path) -> list[str]:
    m, b = scene.motion, res["b"]
    a = m.settle + (res["n"] - 1) * m.period
    ch = _Chamber(st)
    inst = [("peak ejection", a + 0.5 * sum(b["ejection"])), ("end of ejection", a + b["ejection"][1] - 0.01),
            ("peak E", a + 0.5 * sum(b["e_wave"])), ("end of E", a + b["e_wave"][1]),
            ("diastasis", a + 0.5 * sum(b["diastasis"])), ("peak A", a + 0.5 * sum(b["a_wave"]))]

    class Ctx:
        h = scene.h
        kernel = scene.numerics.kernel
        outline = None

    files = []
    frames = st.frames()
    for label, t in inst:
        i = int(np.argmin(np.abs(frames.t.to_numpy() - t)))
        snap = st.frame(int(frames.step.iloc[i]))
        tf = float(frames.t.iloc[i])
        ctx = Ctx()
        ctx.outline = ch.at(tf)
        X, Y, U, V = _vector_grid(ctx, snap, 0.003, (-0.026, 0.026, -0.09, 0.002))
        name = f"velocity_{label.replace(' ', '_')}.png"
        velocity_figure(X, Y, U, V, out / name, outline=ctx.outline, vmax=0.8,
                        title=f"{label}: t = {tf:.3f} s ({tf - a:.3f} s into cycle {res['n']})")
        files.append((label, tf, name, float(np.nanmax(np.hypot(U, V)))))
    return files


def summary(st, scene, res, files, wall, args) -> str:
    led, comps, vort = res["ledger"], res["components"], res["vortex"]
    m = scene.motion
    L = [f"# The beating left ventricle (`lv_beating`) at dx = {scene.numerics.dx * 1e3:g} mm", "",
         f"Command: `python validation/lv_beating.py {' '.join(sys.argv[1:])}`  ",
         f"Date: {datetime.date.today()}, commit {commit()}; machine: {cpu_name()}; store `{args.out}`"
         + (f"; run wall time {wall:.0f} s" if wall else "") + ".", "",
         f"Cycle: T = {m.period} s after {m.settle} s of settling; phases IVC {m.ivc}, ejection {m.ejection}, IVR "
         f"{m.ivr}, E {m.e_wave}, diastasis {m.diastasis}, A {m.a_wave} s; area ejection fraction "
         f"{m.ejection_fraction}, long-axis shortening {m.long_axis}.", "",
         "## Ledgers, per cycle", "",
         "V_f / A_c: the fluid's volume over the area inside the chamber's no-slip surface (target: within 0.5 % "
         "over every cycle).  Inflow and outflow counted at the valve planes (the openings) from the events, in "
         "m^2 per unit depth; `in_minus_out_over_stroke` (target: within 1 % once periodic).  The isovolumic "
         "phases: largest |rho - rho0| / rho0 and the change of V_f with walls and valves still.", "",
         _md_table(led), "",
         "## Inflow", "",
         f"E-wave peak inflow speed {led.e_peak_speed.iloc[-1]:.3f} m/s (healthy 3-D: 0.7-0.9 m/s); vortex formation "
         f"time {led.vft.iloc[-1]:.2f} (healthy 3.5-5.5, Gharib et al. 2006), last cycle.  In 2-D the stroke area "
         f"that the physiological wall motion ejects enters through a {res['mitral_w'] * 100:.1f} cm slit: the E "
         "velocity and the VFT follow from the kinematics and come out below the 3-D values; we did not tune "
         "them.", "",
         "## Diastolic vortex", "",
         "Strongest vortex core at the end of the E wave (analysis.vortex), against 2-D colour-Doppler controls "
         "0.006 +- 0.005 m^2/s (Bermejo et al. 2014):", "", _md_table(vort), "",
         "## Four components at the valve planes", "",
         "Per beat, from the mitral opening to the end of the following ejection (Eriksson et al. 2010; "
         "analysis.residence.four_components, inflow = mitral, outflow = aortic), percent of v_start + inflow, "
         "beside 4D-flow MRI of 45 healthy controls (Stoll et al. 2018):", ""]
    cols = ["cycle", *[f"{c}_fraction" for c in BANDS]]
    tab = comps[cols].copy()
    for c in BANDS:
        tab[f"{c}_fraction"] = 100 * tab[f"{c}_fraction"]
    L += [_md_table(tab, 3), "",
          "| band | " + " | ".join(f"{c} {v[0]} +- {v[1]}" for c, v in BANDS.items()) + " |", ""]
    L += periodic_section(st)
    L += ["## Velocity maps (last cycle)", ""]
    for label, t, name, vmax in files:
        L.append(f"- {label}, t = {t:.3f} s, max {vmax:.2f} m/s: ![{label}]({name})")
    return "\n".join(L) + "\n"


def periodic_section(st) -> list[str]:
    """The run's periodic-state criterion per cycle (analysis.periodic_state), when it used one."""
    from analysis import periodic_state as ps

    df = ps.criterion_table(st)
    s = ps.settings(st)
    if df.empty:
        return ["## Periodic state", "", ps.verdict(df, s) + ".", ""]
    df.to_csv(OUT / "periodic_state.csv", index=False)
    ps.criterion_figure(df, OUT / "periodic_state.png", s)
    cols = ["cycle", "field_diff", "field_floor", "ke_change", "ke_floor", "gamma_pos_change", "gamma_neg_change",
            "centre_shift", "centre_floor", "passes", "converged"]
    return ["## Periodic state", "",
            f"The run's criterion (hemosph.run.periodic; tolerances field {s['field_tol']:g}, integrals "
            f"{s['integral_tol']:g}, vortex centre {s['centre_tol']:g} dx, each also passed at {s['noise_factor']:g} "
            f"x its noise floor): {ps.verdict(df, s)}.  Data: periodic_state.csv.", "",
            "![periodic state](periodic_state.png)", "", _md_table(df[cols], 4), ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.001)
    ap.add_argument("--cycles", type=int, help="a fixed number of cycles (default: until periodic)")
    ap.add_argument("--max-cycles", type=int, default=10)
    ap.add_argument("--out", default="runs/lv_beating")
    ap.add_argument("--skip-run", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    wall = 0.0 if a.skip_run else run(out, a.dx, a.cycles, a.max_cycles)
    st = hemosph.open_store(out)
    scene = load_scene("lv_beating", _flat(st.scene()))
    OUT.mkdir(exist_ok=True)
    res = analyse(st, scene)
    res["ledger"].to_csv(OUT / "ledger.csv", index=False)
    res["components"].to_csv(OUT / "components.csv", index=False)
    res["vortex"].to_csv(OUT / "vortex.csv", index=False)
    files = maps(st, scene, res, OUT)
    text = summary(st, scene, res, files, wall, a)
    (OUT / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
