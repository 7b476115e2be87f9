# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Residence time in the left ventricle
#
# **Question.** How long does blood stay in the left ventricle, how much of it is washed out per cycle,
# and where does it stagnate?  A tracked-particle store answers all three from the particles' own
# histories, with no tracer equation: every fluid particle carries its entry and exit events and its age.
#
# * **How long**: the residence-time distribution, S(t) = P(residence time > t), by Kaplan-Meier
#   because the blood still inside at the end of the run has not finished its stay (right-censored);
# * **how much per cycle**: the washout of the blood present at a cycle's start against a perfectly mixed
#   chamber, (1 - EF)^n, and the split of each cycle's blood into Eriksson's four components (direct
#   flow, retained inflow, delayed ejection, residual volume);
# * **where**: the residence-time map, the particles' ages interpolated onto a grid, at the end of each
#   cycle.
#
# **Run.** The main job's store: the realistic LV (`geometries/lv_realistic.toml`, dx = 1 mm, mitral E/A
# inflow, aortic outlet always open) for three cycles of 0.8 s with every particle tracked, as `make run`
# writes it (`runs/main/lv_realistic`; a copy run with `--out runs/main_lv` is used when that is
# missing).  With neither on disk the notebook runs the main job itself (`hemosph.app.mainjob.lv_job`, the code
# behind `make run`; about 9 minutes on 2 cores).  Environment:
#
# * `HEMOSPH_NOTEBOOK_SMALL=1`: the synthetic duct store of `hemosph.app.testing` (plug flow through a
#   10 mm x 2 mm duct, written in a second without the solver) instead: the same analysis, numbers of
#   no physiological meaning (what `tests/test_notebooks.py` runs);
# * `HEMOSPH_NOTEBOOK_STORE=RUN`: analyse any other run directory (the committed gallery page,
#   `notebooks/gallery/`, analyses the beating LV's `runs/lv_beating`; its header names the store);
# * `HEMOSPH_NOTEBOOK_OUT=DIR`: figures and tables go below `DIR/residence_time_study/` (default
#   `runs/notebooks`).

# %%
import time

import numpy as np
import pandas as pd

from analysis import plots, residence
from hemosph.app.mainjob import notebook_setup, open_study, study_cycle

NB = notebook_setup("residence_time_study")  # environment switches, output folder, checkout root
SMALL, OUT, GIVEN, ROOT, T_START = NB.small, NB.out, NB.given, NB.root, NB.t_start

# %% [markdown]
# ## The run
#
# The main job's store if one has finished (`status = finished`, at least two cycles), else the main job
# is run here.

# %%
# given store, or the synthetic duct (small), or the main job's finished store (running it if there is none)
S = open_study(NB)  # hemosph.app.mainjob: opens the store, prints it and its scene
run_dir, store, sc, name, t_end, outline = S.run_dir, S.store, S.scene, S.name, S.t_end, S.outline
rho0 = residence.store_rho0(store)
g = store.globals()
dx = float(sc.get("numerics", {}).get("dx", np.nan))
print(f"dx = {dx:g} m, t_end = {t_end:.4g} s, {int(g['n_fluid'].iloc[0])} fluid particles at t = 0, "
      f"{int(g['n_fluid'].iloc[-1])} at the end; max |mass-ledger error| {g['ledger_error'].abs().max():.3g} kg/m")

# %% [markdown]
# The cycle: the scene's `inlet.period` for the rigid LV (0.8 s: E wave 0-0.30 s, A wave 0.44-0.58 s, systole
# 0.58-0.8 s, no inflow), from t0 = 0; for a beating chamber (`lv_beating`) its `motion.period` from the end
# of its settling, t0 = `motion.settle`, each cycle starting at end-diastole (isovolumic contraction,
# ejection, isovolumic relaxation, E filling, diastasis, A filling).  The synthetic duct has no cycle; there
# the flow-through time L / U stands in for it.  The inflow waves (the waveform table's runs of u > 0, or the
# beating chamber's E and A filling phases) give the entry-time cohorts below.

# %%
inlet, motion = sc.get("inlet", {}), sc.get("motion", {})
cyc = study_cycle(sc, outline)  # hemosph.app.mainjob: a beating chamber's phases, or the inlet's waves
T, T0, T_source, WAVES, PHASES = cyc.T, cyc.t0, cyc.source, cyc.waves, cyc.phases
END_DIASTOLE = None  # where the classical EF is defined, when it is not the cycle start
if PHASES is None and inlet.get("waveform") == "table":
    END_DIASTOLE = WAVES[-1][2]  # end of the last inflow wave
n_cycles = int(np.floor((t_end - T0) / T * (1 + 1e-9) + 1e-9))
assert n_cycles >= 1, f"the store ends at t = {t_end:g} s, before one cycle of {T:g} s from t0 = {T0:g} s"
print(f"cycle T = {T:.4g} s ({T_source}) from t0 = {T0:.4g} s, {n_cycles} complete cycle(s) in the store")
print("entry-time windows (s into the cycle):", ", ".join(f"{lab} {a:.3g}-{b:.3g} s" for lab, a, b in WAVES))

# %% [markdown]
# ## Stays and visits
#
# A stay is one uninterrupted period of a particle inside the fluid region, from an `entered` event (or
# t = 0) to an `exited` event (NaN while still inside at the end).  Every number below is counted from the
# stays.  The inlet (the mitral orifice) is the inflow opening, the outlet (the aortic tract) the outflow
# opening (`analysis.residence.resolve_openings`, from the store's records): the aortic outlet is always
# open (no valve), so blood also flows back into the ventricle through it.  A particle that leaves through
# an opening and comes back through the same one was out in that opening's buffer strip, often for a few
# solver steps: its stays are one *visit* (`analysis.residence.visits`).  Blood that first comes in through
# the outlet is *backflow*.

# %%
INFLOW, OUTFLOW = residence.resolve_openings(store)
OPENING = {-1: "present at t = 0", **{k: "inlet" for k in INFLOW}, **{k: "outlet" for k in OUTFLOW}}
if name.startswith("lv_"):
    OPENING.update({**{k: "mitral inlet" for k in INFLOW}, **{k: "aortic outlet" for k in OUTFLOW}})
stays = residence.stays(store)
visits = residence.visits(stays_table=stays)
tab = (stays.assign(entered_through=stays["opening_in"].map(OPENING),
                    left_through=stays["opening_out"].map(OPENING).where(stays["t_out"].notna(), "still inside"))
       .groupby(["entered_through", "left_through"]).size().rename("stays").reset_index())
print(f"inflow openings {INFLOW}, outflow openings {OUTFLOW}")
print(f"{len(stays)} stays of {stays['id'].nunique()} particles, {len(visits)} visits; "
      f"{int((stays.groupby('id').size() > 1).sum())} particles have more than one stay (at most "
      f"{int(visits['n_stays'].max())}), {int((visits.groupby('id').size() > 1).sum())} more than one visit")
print(tab.to_string(index=False))
open_at_end = int(stays["t_out"].isna().sum())
n_fluid_end = int(g["n_fluid"].iloc[-1])
print(f"inside at t_end: {open_at_end} stays open, {n_fluid_end} fluid particles in the solver's globals")
assert abs(open_at_end - n_fluid_end) <= max(2, 1e-3 * n_fluid_end), "stays and globals disagree at t_end"

# %% [markdown]
# ## How long: the residence-time distribution
#
# A particle's residence time runs from its first entry to its final exit: one value per particle, however
# often it crosses an opening back and forth (`analysis.residence.residence_times`).  Three cohorts: blood
# present at t = 0 (its entry time is unknown, so its residence times are lower bounds), blood that entered
# through the mitral inlet (the inflow), and blood that came in through the aortic outlet (the backflow).
# Particles still inside at t_end are right-censored at t_end - t_in; the Kaplan-Meier estimate uses them
# without biasing S(t) (as long as censoring does not depend on the residence time to come).
#
# The dashed reference is a perfectly mixed chamber of the same mean volume V and mean inflow Q (through
# the inlet): S(t) = exp(-t Q / V).

# %%
COHORTS = {"inflow": f"entered through {OPENING[INFLOW[0]]}" if INFLOW else "inflow",
           "backflow": f"entered through {OPENING[OUTFLOW[0]]} (backflow)" if OUTFLOW else "backflow",
           "initial": "present at t = 0 (lower bounds)"}
res = {c: residence.residence_times(store, c, stays_table=stays, t_end=t_end) for c in COHORTS}
assert sum(int((~r["observed"]).sum()) for r in res.values()) == open_at_end  # one open stay each inside at t_end
V_mean = float(g["fluid_mass"].mean()) / rho0  # m^2 per unit depth
Q = res["inflow"]["m"].sum() / rho0 / t_end  # through the inlet, whole run
tau_mix = V_mean / Q
print(f"mean volume V = {V_mean:.4g} m^2, inlet inflow Q = {Q:.4g} m^2/s, V / Q = {tau_mix:.4g} s "
      f"({tau_mix / T:.3g} cycles)")

curves, rows = {}, []
for c, label in COHORTS.items():
    r = res[c]
    if r.empty:
        continue
    km = residence.kaplan_meier(r["duration"], r["observed"])
    assert np.all(np.diff(km.survival) <= 1e-15) and 0 <= km.survival.min() and km.survival.max() <= 1
    curves[label] = km
    t_grid = np.linspace(0.0, float(r["duration"].max()), 2001)
    rows.append({"cohort": label, "particles": len(r), "left": int(r["observed"].sum()),
                 "censored": int((~r["observed"]).sum()), "median [s]": km.median(),
                 "S(T) [-]": float(km(T)), "S(2T) [-]": float(km(2 * T)) if 2 * T <= t_end else np.nan,
                 "restricted mean [s]": float(np.trapezoid(km(t_grid), t_grid)),
                 "more than one stay": int((r["n_stays"] > 1).sum()), "most stays": int(r["n_stays"].max())})
km_table = pd.DataFrame(rows)
print(km_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
tt = np.linspace(0.0, t_end, 400)
print(residence.km_figure(curves, OUT / "residence_km.png", title=f"{name}: residence-time distribution",
                          reference=(tt, np.exp(-tt / tau_mix), f"well mixed, exp(-t Q/V), V/Q = {tau_mix:.3g} s")))

# %% [markdown]
# The restricted mean is the area under S(t) up to the longest observed time: a lower bound on the mean
# residence time while censoring is heavy.  Next the inlet inflow by the window in which it entered (the E
# or the A wave of any cycle): does blood of the late, atrial filling stay longer or shorter?

# %%
inl = res["inflow"].copy()
phase = np.mod(inl["t_in"].to_numpy() - T0, T)
inl["window"] = "other"
for lab, a, b in WAVES:
    inl.loc[(phase >= a) & (phase < b), "window"] = lab
curves_w, rows_w = {}, []
for lab, _a, _b in WAVES:
    r = inl[inl["window"] == lab]
    if len(r):
        km = residence.kaplan_meier(r["duration"], r["observed"])
        curves_w[f"entered in the {lab}"] = km
        rows_w.append({"entered in": lab, "particles": len(r), "censored": int((~r["observed"]).sum()),
                       "median [s]": km.median(), "S(T) [-]": float(km(T))})
print(pd.DataFrame(rows_w).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
print(residence.km_figure(curves_w, OUT / "residence_km_entry.png",
                          title=f"{name}: inlet inflow by entry window"))

# %% [markdown]
# ## How much per cycle: washout
#
# The mass fraction of the blood present at t0 that is still inside after n cycles, beside a well-mixed
# chamber that ejects the fraction EF of its content per cycle, (1 - EF)^n, with EF = (net stroke volume) /
# (volume at the cycle start): the outflow through the aortic outlet less the backflow through it, the
# classical SV / EDV of a chamber whose volume does not change (rigid walls).
#
# From t0 (the rigid LV: t = 0, the start of the E wave, as in the report; a beating chamber: the end of its
# settling, end-diastole) and, for the rigid LV, also from its end-diastole (the end of the A wave, where the
# classical EF is defined).

# %%
W0 = f"from t0 = {T0:.3g} s" + (" (end-diastole)" if T0 > 0 else "")
washouts = {W0: residence.washout(store, T0, T, stays_table=stays, t_end=t_end)}
if END_DIASTOLE is not None and END_DIASTOLE + T <= t_end * (1 + 1e-9):
    washouts[f"from end-diastole, t = {END_DIASTOLE:.3g} s"] = residence.washout(store, END_DIASTOLE, T,
                                                                                 stays_table=stays, t_end=t_end)
w_rows = []
for label, w in washouts.items():
    assert w.remaining[0] == 1.0 and np.all(np.diff(w.remaining) <= 1e-15)
    for k in range(w.n.size):
        w_rows.append({"washout": label, "n": int(w.n[k]), "t [s]": w.t[k], "remaining [-]": w.remaining[k],
                       "well mixed (1 - EF)^n [-]": w.well_mixed[k]})
    print(f"{label}: EF = SV / V = {w.ejection_fraction:.4g} (net SV per cycle {np.mean(w.stroke_volume):.4g} m^2, "
          f"V at the start {w.volume_start:.4g} m^2)")
washout_table = pd.DataFrame(w_rows)
print(washout_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
print(residence.washout_figure(washouts, OUT / "washout.png", title=f"{name}: washout, T = {T:.3g} s"))

# %% [markdown]
# ## How much per cycle: the four components
#
# Each cycle [t0 + kT, t0 + (k+1)T] (for a beating chamber each beat, from the mitral opening to the end of
# the following ejection, as Eriksson et al. define it) splits the blood of the ventricle by the mitral inflow and
# the aortic outflow: direct flow (entered through the inlet and left during the cycle), retained inflow
# (entered, still inside at its end), delayed ejection (inside at its start, left during it) and residual
# volume (inside at its start and at its end).  The backflow through the outlet is apart: ejected again in
# the cycle or still inside at its end.  The identities of `analysis.residence.four_components` are
# checked: direct + retained = inflow, delayed + residual = the volume at the start, direct + delayed +
# backflow ejected = everything that left, retained + residual + backflow retained = the volume at the
# end, and the four add up to the volume at the start plus the inflow.

# %%
# a beating chamber's beat from the mitral opening (the end of the isovolumic relaxation), as in the report
BEAT0 = T0 + PHASES["e_wave"][0] if str(motion.get("law", "none")) != "none" else T0
comp = residence.four_components(store, BEAT0, T, stays_table=stays, t_end=t_end)
print(f"beats of T = {T:.3g} s from t = {BEAT0:.3g} s")
vq = 1e-9 * comp["v_start"].max()  # round-off of sums of particle volumes
assert np.allclose(comp["direct"] + comp["retained"], comp["inflow"], atol=vq)
assert np.allclose(comp["delayed"] + comp["residual"], comp["v_start"], atol=vq)
assert np.allclose(comp["backflow_ejected"] + comp["backflow_retained"], comp["backflow"], atol=vq)
assert np.allclose(comp["direct"] + comp["delayed"] + comp["backflow_ejected"], comp["outflow"] + comp["reflux"],
                   atol=vq)
assert np.allclose(comp["retained"] + comp["residual"] + comp["backflow_retained"], comp["v_end"], atol=vq)
assert np.allclose(comp[["direct", "retained", "delayed", "residual"]].sum(axis=1), comp["v_start"] + comp["inflow"],
                   atol=vq)
assert np.allclose(comp["v_end"].to_numpy()[:-1], comp["v_start"].to_numpy()[1:], atol=vq)
# the volume inside at each cycle end against the solver's fluid mass (visits count the few particles out on an
# excursion through an opening at that instant)
g_end = g.set_index("t")["fluid_mass"]
comp["solver_volume_end"] = [float(g_end.iloc[np.argmin(np.abs(g_end.index.to_numpy() - b))]) / rho0
                             for b in comp["t_end"]]
print("percent of (volume at start + inflow):")
pct = comp[["cycle"]].copy()
for c in ("direct", "retained", "delayed", "residual"):
    pct[c] = 100 * comp[f"{c}_fraction"]
print(pct.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
print("volumes [m^2 per unit depth]:")
cols = ["cycle", "v_start", "inflow", "backflow", "outflow", "net_outflow", "reflux", "v_end", "solver_volume_end",
        "ejection_fraction"]
print(comp[cols].to_string(index=False, float_format=lambda v: f"{v:.5g}"))
dv = np.abs(comp["v_end"] - comp["solver_volume_end"]).max()
print(f"largest |visits - solver| volume at a cycle end: {dv:.3g} m^2 ({dv / dx**2:.2g} particle volumes)")
comp.to_csv(OUT / "components.csv", index=False)

# %%
fig, axes = plots.new_figure(1, 1, size=(6.5, 4.0))
ax = axes[0, 0]
parts = [("direct flow", comp["direct"]), ("retained inflow", comp["retained"]),
         ("delayed ejection", comp["delayed"]), ("residual volume", comp["residual"])]
bottom = np.zeros(len(comp))
total = (comp["v_start"] + comp["inflow"]).to_numpy()
for (label, v), colour in zip(parts, ("C0", "C1", "C2", "C3")):
    frac = 100 * v.to_numpy() / total
    ax.bar(comp["cycle"], frac, bottom=bottom, label=label, color=colour, width=0.6)
    bottom += frac
assert np.allclose(bottom, 100.0)
back = 100 * comp["backflow"].to_numpy() / total
ax.bar(comp["cycle"] + 0.4, back, width=0.15, color="C9", label="backflow through the outlet (apart)")
ax.set_xticks(comp["cycle"])
ax.set_xlim(-0.6, len(comp) + 1.0)
plots.apply_style(ax, xlabel="cycle k [-]", ylabel="percent of (volume at start + inflow) [%]",
                  title=f"{name}: four components per cycle")
ax.legend(loc="upper right", fontsize=plots.STYLE["legend.fontsize"])
fig.savefig(OUT / "components.png", dpi=plots.DPI)
print(OUT / "components.png")

# %% [markdown]
# ## Where: the residence-time map
#
# The ages of the particles at one instant, interpolated onto a grid (SPH, Shepard-normalised) and masked
# to the fluid: the Eulerian picture of where old blood sits.  At the end of each cycle, on one colour
# scale.  Ages of the blood present at t = 0 are lower bounds (they equal t while it has not left).

# %%
nx = 50 if SMALL else 100
times = [T0 + T * (k + 1) for k in range(n_cycles)]
maps = [residence.residence_map(store, t, nx=nx) for t in times]
rows_m = []
for X, Y, Tm, ts in maps:
    ok = np.isfinite(Tm)
    old = ok & (Tm > T)
    row = {"t [s]": ts, "mean age [s]": float(np.nanmean(Tm)), "max age [s]": float(np.nanmax(Tm)),
           "area older than T [%]": 100 * old.sum() / ok.sum(),
           "area older than 2T [%]": 100 * (ok & (Tm > 2 * T)).sum() / ok.sum()}
    if old.any():
        row["old blood centroid x [m]"], row["old blood centroid y [m]"] = float(X[old].mean()), float(Y[old].mean())
    rows_m.append(row)
map_table = pd.DataFrame(rows_m)
print(map_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))

X, Y, Tm, ts = maps[-1]
print(residence.residence_map_figure(X, Y, Tm, OUT / "residence_map.png", outline=outline,
                                     title=f"{name}: residence time at t = {ts:.3g} s"))
w_ol, h_ol = np.ptp(outline[:, 0]), np.ptp(outline[:, 1])
fig, axes = plots.new_figure(len(maps), 1, size=(3.4, float(np.clip(3.0 * h_ol / w_ol + 0.9, 2.0, 6.0))))
vmax = max(float(np.nanmax(m[2])) for m in maps)
for ax, (X, Y, Tm, ts) in zip(axes[0], maps):
    pm = ax.pcolormesh(X, Y, np.ma.masked_invalid(Tm), shading="nearest", cmap=plots.STYLE["cmap"], vmin=0,
                       vmax=vmax)
    ax.plot(np.r_[outline[:, 0], outline[0, 0]], np.r_[outline[:, 1], outline[0, 1]], "k-", linewidth=1.0)
    ax.set_aspect("equal", adjustable="box")
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", grid=False,
                      title=f"t = {ts:.3g} s (end of cycle {round((ts - T0) / T) - 1})")
fig.colorbar(pm, ax=axes[0, -1]).set_label("residence time [s]", fontsize=plots.STYLE["axes.labelsize"])
fig.savefig(OUT / "residence_maps_cycles.png", dpi=plots.DPI)
print(OUT / "residence_maps_cycles.png")

# %% [markdown]
# A check across two independent records: the blood present at t = 0 that has never left (from the
# events: its first visit still open, an excursion into an opening's buffer and back joined, as the solver
# keeps the age of a particle that comes back) is the blood whose age (integrated by the solver) still
# equals t.

# %%
snap = residence.age_snapshot(store, ts, stays_table=stays)
never_left_stays = int((stays["initial"] & ~(stays["t_out"] <= ts)).sum())  # first stay still open at ts
never_left_events = int((visits["initial"] & ~(visits["t_out"] <= ts)).sum())  # first visit still open at ts
never_left_age = int((snap["age"] >= ts * (1 - 1e-9)).sum())
print(f"t = {ts:.4g} s: {never_left_events} particles of the first fill never left (events; {never_left_stays} "
      f"counting stays, excursions not joined), {never_left_age} with age = t (samples)")
assert abs(never_left_events - never_left_age) <= max(2, 1e-3 * len(snap))

# %% [markdown]
# ## The numbers

# %%
w0 = washouts[W0]
summary = {
    "store": str(run_dir), "cycle T [s]": T, "complete cycles": n_cycles,
    "median residence time, inlet inflow [s]": curves[COHORTS["inflow"]].median(),
    "median residence time, backflow [s]": curves[COHORTS["backflow"]].median()
    if COHORTS["backflow"] in curves else np.nan,
    "well-mixed V / Q [s]": tau_mix,
    "inflow per cycle, last cycle [m^2]": float(comp["inflow"].iloc[-1]),
    "backflow per cycle, last cycle [m^2]": float(comp["backflow"].iloc[-1]),
    "net stroke volume, last cycle [m^2]": float(comp["net_outflow"].iloc[-1]),
    "EF = SV / V [-]": w0.ejection_fraction,
    "first fill remaining after the last cycle [-]": float(w0.remaining[-1]),
    "well mixed (1 - EF)^n [-]": float(w0.well_mixed[-1]),
    "direct flow, last cycle [%]": float(pct["direct"].iloc[-1]),
    "retained inflow, last cycle [%]": float(pct["retained"].iloc[-1]),
    "delayed ejection, last cycle [%]": float(pct["delayed"].iloc[-1]),
    "residual volume, last cycle [%]": float(pct["residual"].iloc[-1]),
    "area older than T at t_end [%]": float(map_table["area older than T [%]"].iloc[-1]),
}
numbers = pd.Series(summary, name="value")
print(numbers.map(lambda v: f"{v:.4g}" if isinstance(v, float) else v).to_string())
numbers.to_csv(OUT / "numbers.csv")
print(f"notebook time {time.perf_counter() - T_START:.1f} s")

# %% [markdown]
# ## Reading the numbers
#
# The paragraph below is written by the cell from this run's numbers (rendered as text by
# `notebooks/render.py`; in Jupyter the cell prints it), so it always describes the store analysed above.

# %% tags=["prose"]
def s_(v, fmt=".2f", unit=" s"):
    """A number for the prose; 'not reached' for a Kaplan-Meier median that more than half never reach."""
    return f"{v:{fmt}}{unit}" if np.isfinite(v) else "not reached (more than half still inside)"


km_rows = km_table.set_index("cohort")
k_in = km_rows.loc[COHORTS["inflow"]]
prose = [f"**Reading the numbers** (this run: `{name}`, dx = {dx * 1e3:g} mm, {n_cycles} complete cycle(s) of "
         f"T = {T:.3g} s from t0 = {T0:.3g} s, t_end = {t_end:.3g} s"
         + ("; the synthetic duct of the small mode: numbers of no physiological meaning" if SMALL else "") + ").", ""]
how_long = (f"* *How long.* The blood that enters through the {OPENING[INFLOW[0]]} stays a median "
            f"{s_(k_in['median [s]'])} (Kaplan-Meier, {int(k_in['censored'])} of {int(k_in['particles'])} censored); "
            f"{100 * k_in['S(T) [-]']:.0f} % of it is still inside one cycle after entry")
if np.isfinite(k_in["S(2T) [-]"]):
    how_long += f", {100 * k_in['S(2T) [-]']:.0f} % two cycles after"
how_long += "."
win = pd.DataFrame(rows_w).set_index("entered in") if rows_w else pd.DataFrame()
if {"E wave", "A wave"} <= set(win.index):
    e_med, a_med = win.loc["E wave", "median [s]"], win.loc["A wave", "median [s]"]
    if np.isfinite(e_med) and np.isfinite(a_med):
        how_long += (f"  Blood of the A wave leaves {'sooner' if a_med < e_med else 'later'} than blood of the E "
                     f"wave (medians {a_med:.2f} and {e_med:.2f} s).")
if COHORTS["backflow"] in km_rows.index:
    k_b = km_rows.loc[COHORTS["backflow"]]
    how_long += (f"  The {int(k_b['particles'])} particles that flow back in through the {OPENING[OUTFLOW[0]]} "
                 f"leave again within a median {s_(k_b['median [s]'], '.3f')}.")
prose.append(how_long)
rem, mix = w0.remaining, w0.well_mixed
much = (f"* *How much per cycle.* Of the blood inside at t0 = {T0:.3g} s, {100 * rem[1]:.0f} % is still inside "
        f"after one cycle and {100 * rem[-1]:.0f} % after {w0.n[-1]} cycles, where a well-mixed chamber with the "
        f"same net stroke volume (EF = SV / V = {w0.ejection_fraction:.2f}) would keep {100 * mix[1]:.0f} % and "
        f"{100 * mix[-1]:.0f} %: the chamber washes out "
        + ("about as much as" if abs(rem[-1] - mix[-1]) < 0.01 else "less than" if rem[-1] > mix[-1] else "more than")
        + " a mixed one.")
much += (f"  The inflow through the {OPENING[INFLOW[0]]} is {comp['inflow'].mean():.2g} m^2 per cycle; "
         f"the backflow through the {OPENING[OUTFLOW[0]] if OUTFLOW else 'outlet'} "
         f"({comp['backflow'].min():.2g}-{comp['backflow'].max():.2g} m^2 per cycle) is counted apart.")
last = pct.iloc[-1]
much += (f"  Of the blood of the last cycle (cycle {int(last['cycle'])}: volume at its start plus inflow) "
         f"{last['direct']:.1f} % is direct flow, {last['retained']:.1f} % retained inflow, {last['delayed']:.1f} % "
         f"delayed ejection and {last['residual']:.1f} % residual volume.")
prose.append(much)
mt = map_table.iloc[-1]
where = (f"* *Where.* At t = {mt['t [s]']:.3g} s, {mt['area older than T [%]']:.0f} % of the chamber holds blood "
         f"older than one cycle and {mt['area older than 2T [%]']:.0f} % older than two")
if "old blood centroid y [m]" in map_table.columns and np.isfinite(mt.get("old blood centroid y [m]", np.nan)):
    where += (f"; the centroid of the blood older than one cycle sits at (x, y) = "
              f"({mt['old blood centroid x [m]']:.3f}, {mt['old blood centroid y [m]']:.3f}) m")
where += (f".  {never_left_events} particles of the first fill ({100 * never_left_events / len(snap):.0f} % of "
          "the particles inside) never left.")
prose.append(where)
print("\n".join(prose))
