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
# * `HEMOSPH_NOTEBOOK_STORE=RUN`: analyse any other run directory;
# * `HEMOSPH_NOTEBOOK_OUT=DIR`: figures and tables go below `DIR/residence_time_study/` (default
#   `runs/notebooks`).

# %%
import time

import numpy as np
import pandas as pd

import hemosph
from analysis import plots, residence
from hemosph.app.mainjob import notebook_setup, study_store

NB = notebook_setup("residence_time_study")  # environment switches, output folder, checkout root
SMALL, OUT, GIVEN, ROOT, T_START = NB.small, NB.out, NB.given, NB.root, NB.t_start

# %% [markdown]
# ## The run
#
# The main job's store if one has finished (`status = finished`, at least two cycles), else the main job
# is run here.

# %%
# given store, or the synthetic duct (small), or the main job's finished store (running it if there is none)
run_dir = study_store(OUT, small=SMALL, given=GIVEN, root=ROOT)
store = hemosph.open_store(run_dir)
sc = residence.scene_dict(store)
name = sc.get("scene", {}).get("name", run_dir.name)
t_end = residence.store_t_end(store)
rho0 = residence.store_rho0(store)
outline = residence.store_outline(store)
g = store.globals()
dx = float(sc.get("numerics", {}).get("dx", np.nan))
print(store)
print(f"scene {name}: {sc.get('scene', {}).get('description', '')}")
print(f"dx = {dx:g} m, t_end = {t_end:.4g} s, {int(g['n_fluid'].iloc[0])} fluid particles at t = 0, "
      f"{int(g['n_fluid'].iloc[-1])} at the end; max |mass-ledger error| {g['ledger_error'].abs().max():.3g} kg/m")

# %% [markdown]
# The cycle: the scene's `inlet.period` (0.8 s for the LV: E wave 0-0.30 s, A wave 0.44-0.58 s, systole
# 0.58-0.8 s, no inflow).  The synthetic duct has no cycle; there the flow-through time L / U stands in for
# it.  The inflow waves, read from the scene's waveform table, give the entry-time cohorts below.

# %%
inlet = sc.get("inlet", {})
if float(inlet.get("period", 0.0) or 0.0) > 0:
    T, T_source = float(inlet["period"]), "inlet.period"
else:
    T, T_source = float(np.ptp(outline[:, 0])) / float(inlet.get("u_peak", 0.1) or 0.1), "L / U"
n_cycles = int(np.floor(t_end / T * (1 + 1e-9) + 1e-9))
assert n_cycles >= 1, f"the store ends at t = {t_end:g} s, before one cycle of {T:g} s"


WAVES = residence.inflow_waves(inlet, T)
END_DIASTOLE = WAVES[-1][2] if inlet.get("waveform") == "table" else None  # end of the last inflow wave
print(f"cycle T = {T:.4g} s ({T_source}), {n_cycles} complete cycle(s) in the store")
print("entry-time windows:", ", ".join(f"{lab} {a:.3g}-{b:.3g} s" for lab, a, b in WAVES))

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
phase = np.mod(inl["t_in"].to_numpy(), T)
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
# From t0 = 0 (the start of the E wave, as in the report) and, for the LV, from end-diastole (the end of
# the A wave, where the classical EF is defined).

# %%
washouts = {"from t = 0": residence.washout(store, 0.0, T, stays_table=stays, t_end=t_end)}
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
# Each cycle [kT, (k+1)T] splits the blood of the ventricle (Eriksson et al. 2010) by the mitral inflow and
# the aortic outflow: direct flow (entered through the inlet and left during the cycle), retained inflow
# (entered, still inside at its end), delayed ejection (inside at its start, left during it) and residual
# volume (inside at its start and at its end).  The backflow through the outlet is apart: ejected again in
# the cycle or still inside at its end.  The identities of `analysis.residence.four_components` are
# checked: direct + retained = inflow, delayed + residual = the volume at the start, direct + delayed +
# backflow ejected = everything that left, retained + residual + backflow retained = the volume at the
# end, and the four add up to the volume at the start plus the inflow.

# %%
comp = residence.four_components(store, 0.0, T, stays_table=stays, t_end=t_end)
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
times = [T * (k + 1) for k in range(n_cycles)]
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
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=f"t = {ts:.3g} s (end of cycle {round(ts / T) - 1})",
                      grid=False)
fig.colorbar(pm, ax=axes[0, -1]).set_label("residence time [s]", fontsize=plots.STYLE["axes.labelsize"])
fig.savefig(OUT / "residence_maps_cycles.png", dpi=plots.DPI)
print(OUT / "residence_maps_cycles.png")

# %% [markdown]
# A check across two independent records: the blood present at t = 0 that has never left (from the
# events) is the blood whose age (integrated by the solver) still equals t.

# %%
snap = residence.age_snapshot(store, ts, stays_table=stays)
never_left_events = int((stays["initial"] & ~(stays["t_out"] <= ts)).sum())  # first stay still open at ts
never_left_age = int((snap["age"] >= ts * (1 - 1e-9)).sum())
print(f"t = {ts:.4g} s: {never_left_events} particles of the first fill never left (events), {never_left_age} "
      f"with age = t (samples)")
assert abs(never_left_events - never_left_age) <= max(2, 1e-3 * len(snap))

# %% [markdown]
# ## The numbers

# %%
w0 = washouts["from t = 0"]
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
# **Reading the numbers** (the main job's store of 2026-12-16: three cycles at dx = 1 mm, c = 20 u_max).
#
# * *How long.* The blood that enters through the mitral orifice stays a median 0.75 s (Kaplan-Meier):
#   almost none leaves before the systole that follows its entry, a third is still inside one cycle after
#   entry, and a tail of about 7 % is still inside after 2 s.  Blood of the A wave leaves sooner (median
#   0.50 s against 0.75 s for the E wave): it arrives just before systole.  Blood that flows back in
#   through the open aortic outlet leaves again within a median 0.06 s.
# * *How much per cycle.* 42 % of the first fill is still inside after one cycle and 27 % after three,
#   where a well-mixed chamber with the same net stroke volume (EF = SV / V = 0.68 from t = 0, 0.69 from
#   end-diastole) would keep 32 % and 3 %: the ventricle washes out far less than a mixed chamber.  The
#   inflow through the mitral orifice, 0.0041 m^2 per cycle, is the prescribed one (within 0.4 %); the
#   blood that flows back in through the open aortic outlet (0.0006-0.0010 m^2 per cycle, three quarters of
#   it ejected again within the beat) is counted apart, not as inflow or ejection.  Of each cycle's blood
#   (volume at its start plus inflow) 8 % goes from the mitral inlet to the aortic outlet within one beat
#   (direct flow), 33 % enters and stays (retained inflow), 35 % was inside and leaves (delayed ejection)
#   and 24 % stays throughout (residual volume).
# * *Where.* The apex (below y = -0.04 m or so) never sees fresh blood in these three cycles: at the end
#   of cycles 1 and 2 its age equals t (first-fill blood that never left), 32 % of the area is older than
#   two cycles at t = 2.4 s, and the centroid of the blood older than one cycle sits at y = -0.045 m.
#
# The flow is not yet periodic after three cycles (the report's RMS difference between equal phases of
# cycles 2 and 1 is 0.25 of the RMS speed over the cycle, 0.62 frame by frame on average), so these are the
# numbers of a developing flow.
