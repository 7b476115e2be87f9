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
# # Shear history of blood in the left ventricle
#
# **Question.** What stress history does blood collect on its way through the left ventricle?  Blood
# damage (hemolysis, platelet activation) depends on the stress a cell sees *and* on how long it sees it,
# so the answer is per particle, along its path:
#
# * the stress accumulation sacc = int tau dt [Pa s];
# * Giersiepen's hemolysis index HI = C D^beta [%] from the accumulated dose D = int tau^(alpha/beta) dt
#   (C = 3.62e-5, alpha = 2.416, beta = 0.785; Giersiepen et al. 1990, with the linear damage accumulation
#   of Grigioni et al. 2005), which for a constant stress is Giersiepen's C tau^alpha t^beta;
# * the time spent above 10 Pa and above 150 Pa (`tracking.thresholds`);
# * their distributions per cohort (by where the blood came from, by when it entered), the joint
#   distribution of residence time and stress accumulation, and the paths of the most exposed particles.
#
# tau = mu sqrt(2 D':D') (D' the traceless strain rate)
# is computed by the solver from the corrected SPH velocity gradient, and sacc, dose
# and the times above the thresholds are integrated at every solver step (not from the samples).
#
# **Run.** The main job's store: the realistic LV (`geometries/lv_realistic.toml`, dx = 1 mm, mitral E/A
# inflow, aortic outlet always open) for three cycles of 0.8 s with every particle tracked, as `make run`
# writes it (`runs/main/lv_realistic`; a copy run with `--out runs/main_lv` is used when that is
# missing).  With neither on disk the notebook runs the main job itself (`hemosph.app.mainjob.lv_job`, the code
# behind `make run`; about 9 minutes on 2 cores).  Environment:
#
# * `HEMOSPH_NOTEBOOK_SMALL=1`: the synthetic duct store of `hemosph.app.testing` (plug flow through a
#   10 mm x 2 mm duct with a constant stress per lane, written in a second without the solver): the same
#   analysis, with closed forms to check it against (what `tests/test_notebooks.py` runs);
# * `HEMOSPH_NOTEBOOK_STORE=RUN`: analyse any other run directory (the committed gallery page,
#   `notebooks/gallery/`, analyses the beating LV's `runs/lv_beating`; its header names the store);
# * `HEMOSPH_NOTEBOOK_OUT=DIR`: figures and tables go below `DIR/shear_history_study/` (default
#   `runs/notebooks`).

# %%
import time

import numpy as np
import pandas as pd

from analysis import pathlines, residence, shear
from hemosph.app.mainjob import notebook_setup, open_study, study_cycle

NB = notebook_setup("shear_history_study")  # environment switches, output folder, checkout root
SMALL, OUT, GIVEN, ROOT, T_START = NB.small, NB.out, NB.given, NB.root, NB.t_start

# %% [markdown]
# ## The run

# %%
# given store, or the synthetic duct (small), or the main job's finished store (running it if there is none)
S = open_study(NB)  # hemosph.app.mainjob: opens the store, prints it and its scene
run_dir, store, sc, name, t_end, outline = S.run_dir, S.store, S.scene, S.name, S.t_end, S.outline
thr1, thr2 = shear.store_thresholds(store)  # the scene's tracking.thresholds (1 / 2 Pa in the synthetic duct)
mu = float(sc["fluid"]["rho0"]) * float(sc["fluid"]["nu"])
print(f"dx = {sc.get('numerics', {}).get('dx')} m, t_end = {t_end:.4g} s, mu = {mu:.3g} Pa s, "
      f"thresholds {thr1:g} / {thr2:g} Pa")

# %% [markdown]
# The cycle (the scene's `inlet.period` from t0 = 0 for the rigid LV; a beating chamber's `motion.period` from
# t0 = `motion.settle`; for the synthetic duct its flow-through time L / U) and the inflow windows (the E and
# A waves: the runs of u > 0 of the rigid LV's waveform table, the beating LV's filling phases) define the
# entry-time cohorts.

# %%
inlet, motion = sc.get("inlet", {}), sc.get("motion", {})
cyc = study_cycle(sc, outline)  # hemosph.app.mainjob: a beating chamber's phases, or the inlet's waves
T, T0, T_source, WAVES = cyc.T, cyc.t0, cyc.source, cyc.waves
print(f"cycle T = {T:.4g} s ({T_source}) from t0 = {T0:.4g} s; entry windows (s into the cycle):",
      ", ".join(f"{lab} {a:.3g}-{b:.3g} s" for lab, a, b in WAVES))

# %% [markdown]
# ## One row per particle
#
# `analysis.shear.exposure` reads the solver's integrals at the end of each particle's stay (the particles
# table's `final_*`: at its exit, or at t_end for blood still inside), the times above the thresholds and
# the peak sampled stress from the samples, and joins the residence times.  We add the cohort (where the
# particle came from: present at t = 0, through the mitral inlet, back through the aortic outlet) and the
# mean stress along the path, sacc / age [Pa], a rate that can be compared between particles followed for
# different times.

# %%
INFLOW, OUTFLOW = residence.resolve_openings(store)  # the inlet(s) and the outlet(s)
OPENING = {**{k: "inlet" for k in INFLOW}, **{k: "outlet" for k in OUTFLOW}}
if name.startswith("lv_"):
    OPENING = {**{k: "mitral inlet" for k in INFLOW}, **{k: "aortic outlet" for k in OUTFLOW}}
stays = residence.stays(store)
ex = shear.exposure(store, stays_table=stays)  # opening_in: the opening of each particle's first entry
ex["opening_in"] = ex["opening_in"].astype(int)
ex["cohort"] = np.where(ex["initial"], "present at t = 0",
                        ex["opening_in"].map(OPENING).fillna("?").radd("entered through "))
ex["mean_tau"] = np.where(ex["age"] > 0, ex["sacc"] / ex["age"].where(ex["age"] > 0), np.nan)
phase = np.mod(ex["t_in"].to_numpy() - T0, T)
ex["window"] = ""
for lab, a, b in WAVES:
    ex.loc[~ex["initial"] & (phase >= a) & (phase < b), "window"] = lab
LABELS = {**shear.LABELS, "mean_tau": "mean stress along the path sacc / age [Pa]",
          "t_above_1": f"time above {thr1:g} Pa [s]", "t_above_2": f"time above {thr2:g} Pa [s]"}
print(f"{len(ex)} particles; {int((~ex['observed']).sum())} still inside at t_end (their exposure so far)")
print(ex[["age", "sacc", "dose", "hi", "mean_tau", "tau_max", "t_above_1", "t_above_2"]]
      .describe(percentiles=[0.5, 0.95, 0.99]).T[["count", "mean", "50%", "95%", "99%", "max"]]
      .to_string(float_format=lambda v: f"{v:.4g}"))

# %% [markdown]
# ## Checks on the integrals
#
# * For any stress history, D = int tau^k dt >= t (sacc / t)^k with k = alpha / beta > 1 (Jensen), so the
#   hemolysis index from the dose is at least Giersiepen's power law for the mean stress:
#   HI >= C (sacc / age)^alpha age^beta, with equality for a constant stress.
# * t_above(150 Pa) <= t_above(10 Pa) <= age, and sacc >= 10 Pa x t_above(10 Pa).
# * Along every sampled history sacc, dose and the times above the thresholds never decrease.
# * In the synthetic store each lane has a constant stress: there sacc = tau age and HI = C tau^alpha
#   age^beta exactly.

# %%
pos = ex["age"].to_numpy() > 0
hi_mean_tau = shear.hemolysis_index_constant(ex["mean_tau"].to_numpy()[pos], ex["age"].to_numpy()[pos])
ratio = ex["hi"].to_numpy()[pos] / np.where(hi_mean_tau > 0, hi_mean_tau, np.nan)
assert np.all(ex["hi"].to_numpy()[pos] >= hi_mean_tau * (1 - 1e-9) - 1e-300), "Jensen bound violated"
print(f"HI(dose) / HI(mean stress): median {np.nanmedian(ratio):.4g}, 95th percentile "
      f"{np.nanpercentile(ratio, 95):.4g}, max {np.nanmax(ratio):.4g} (1 = a constant stress)")
ta1, ta2 = ex["t_above_1"].fillna(0).to_numpy(), ex["t_above_2"].fillna(0).to_numpy()
assert np.all(ta2 <= ta1 + 1e-12) and np.all(ta1 <= ex["age"].to_numpy() + 1e-9)
assert np.all(ex["sacc"].to_numpy() >= thr1 * ta1 * (1 - 1e-9) - 1e-12)

sm = store.samples(columns=["id", "step", "tau", "sacc", "dose", "t_above_1", "t_above_2"])
sm = sm.sort_values(["id", "step"], kind="stable", ignore_index=True)
same = sm["id"].to_numpy()[1:] == sm["id"].to_numpy()[:-1]
for c in ("sacc", "dose", "t_above_1", "t_above_2"):
    v = sm[c].to_numpy()
    drop = np.diff(v)[same] < -1e-12 * max(1.0, float(np.abs(v).max()))
    assert not drop.any(), f"{c} decreases along {int(drop.sum())} sample pairs"
print(f"sacc, dose and the times above the thresholds never decrease along {sm['id'].nunique()} histories "
      f"({len(sm)} samples)")
if store.manifest.get("meta", {}).get("synthetic"):
    tau_lane = ex["tau_max"].to_numpy()
    assert np.allclose(ex["sacc"], tau_lane * ex["age"], rtol=1e-9, atol=1e-15)
    assert np.allclose(ex["hi"], shear.hemolysis_index_constant(tau_lane, ex["age"]), rtol=1e-9, atol=1e-30)
    print("synthetic store: sacc = tau age and HI = C tau^alpha age^beta for every particle")

# %% [markdown]
# ## How high does the stress get?
#
# The distribution of tau over every sample of every particle, and how long particles spend above the
# thresholds (integrated at every step, so a passage between two samples counts too).

# %%
tau_s = sm["tau"].to_numpy()
q = np.quantile(tau_s, [0.5, 0.9, 0.99, 0.999, 1.0])
print(f"tau over {tau_s.size} samples: median {q[0]:.3g} Pa, 90 % {q[1]:.3g}, 99 % {q[2]:.3g}, "
      f"99.9 % {q[3]:.3g}, max {q[4]:.3g} Pa; samples above {thr1:g} Pa: {int((tau_s > thr1).sum())}, "
      f"above {thr2:g} Pa: {int((tau_s > thr2).sum())}")
thr_rows = []
for c, thr in (("t_above_1", thr1), ("t_above_2", thr2)):
    v = ex[c].fillna(0.0)
    thr_rows.append({"threshold [Pa]": thr, "particles with time above": int((v > 0).sum()),
                     "fraction [-]": float((v > 0).mean()), "longest time above [s]": float(v.max()),
                     "total particle-time above [s]": float(v.sum())})
thresholds = pd.DataFrame(thr_rows)
print(thresholds.to_string(index=False, float_format=lambda v: f"{v:.4g}"))

# %% [markdown]
# ## Distributions per cohort
#
# By origin, and, for the inlet inflow, by the window of the cycle in which it entered.  Particles still
# inside at t_end carry the exposure collected so far, so the cohorts that entered late are cut short:
# the table gives the censored share, and the mean stress sacc / age compares rates regardless.

# %%
by_origin = {lab: (ex["cohort"] == lab).to_numpy() for lab in ex["cohort"].unique()}
by_window = {f"entered in the {lab}": ex["opening_in"].isin(INFLOW).to_numpy() & (ex["window"] == lab).to_numpy()
             for lab, _a, _b in WAVES}
by_window = {k: v for k, v in by_window.items() if v.any()}
rows = []
for group, cohorts in (("origin", by_origin), ("entry window", by_window)):
    for lab, m in cohorts.items():
        r = ex[m]
        for qn in ("sacc", "hi", "mean_tau", "tau_max"):
            v = r[qn].dropna()
            rows.append({"by": group, "cohort": lab, "quantity": qn, "particles": len(v),
                         "censored [%]": 100 * float((~r["observed"]).mean()), "median": float(v.median()),
                         "95th percentile": float(v.quantile(0.95)), "max": float(v.max())})
cohort_table = pd.DataFrame(rows)
print(cohort_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
cohort_table.to_csv(OUT / "cohorts.csv", index=False)


def log_bins(values) -> bool:
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size > 1 and v.max() > 100 * v.min())


for qn, fname, cohorts, title in (("sacc", "shear_sacc.png", by_origin, "stress accumulation by origin"),
                                  ("hi", "shear_hi.png", by_origin, "hemolysis index by origin"),
                                  ("mean_tau", "shear_mean_tau_entry.png", by_window,
                                   "mean stress by entry window (inlet inflow)")):
    log = log_bins(ex[qn])
    d = shear.distributions(ex, qn, cohorts, bins=40, log=log)
    print(shear.distribution_figure(d, OUT / fname, label=LABELS[qn], title=f"{name}: {title}", log=log))

# %% [markdown]
# ## Residence time and stress together
#
# The longer blood stays, the more stress it collects; how much more is the mean stress along its path.
# The dashed line is sacc = tau_m age for the median mean stress tau_m.

# %%
joint = shear.joint_distribution(ex, "age", "sacc", bins=(40, 40))
tau_m = float(np.nanmedian(ex["mean_tau"]))
ages = np.linspace(0.0, float(ex["age"].max()), 50)
print(shear.joint_figure(joint, OUT / "shear_joint.png", title=f"{name}: residence time vs stress accumulation",
                         curve=(ages, tau_m * ages, f"sacc = {tau_m:.3g} Pa x age"), labels=LABELS))
rho_s = float(ex[["age", "sacc"]].corr(method="spearman").iloc[0, 1])
print(f"Spearman correlation of age and sacc: {rho_s:.3f}; median mean stress {tau_m:.4g} Pa")
assert np.isclose(joint.counts.sum(), joint.total)

# %% [markdown]
# ## The most exposed particles
#
# The six particles with the highest hemolysis index among those that entered through the inlet and left
# during the run (a complete passage), followed from their entry to their exit (`analysis.pathlines`), the
# path coloured by the stress tau and by the stress accumulated so far.

# %%
done = ex[ex["opening_in"].isin(INFLOW) & ex["observed"]]
top = done.nlargest(6, "hi")
paths = pathlines.pathlines(store, top["id"].to_numpy(), columns=["tau", "sacc", "age"], include_exit=True)
rows = []
for pid, p in paths.groupby("id"):
    s = p[~p["exit"].astype(bool)]
    assert np.all(np.diff(s["sacc"].to_numpy()) >= -1e-12), f"sacc decreases along particle {pid}"
    k = int(np.argmax(s["tau"].to_numpy()))
    e = top.set_index("id").loc[pid]
    assert s["sacc"].iloc[-1] <= e["sacc"] * (1 + 1e-9) + 1e-15  # the last sample is before the exit
    rows.append({"id": int(pid), "entered [s]": e["t_in"], "left [s]": e["t_out"], "residence [s]": e["duration"],
                 "sacc [Pa s]": e["sacc"], "HI [%]": e["hi"], "peak tau [Pa]": float(s["tau"].iloc[k]),
                 "peak at x [m]": float(s["x"].iloc[k]), "peak at y [m]": float(s["y"].iloc[k]),
                 "left through": OPENING.get(int(e["opening_out"]), "?")})
top_table = pd.DataFrame(rows).sort_values("HI [%]", ascending=False)
print(top_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
print(f"the six against all complete passages through the inlet: HI {top['hi'].min():.3g}-{top['hi'].max():.3g} % "
      f"vs median {done['hi'].median():.3g} %")
for col, fname in (("tau", "pathlines_top_tau.png"), ("sacc", "pathlines_top_sacc.png")):
    print(pathlines.pathline_figure(paths, OUT / fname, colour_by=col, outline=outline,
                                    title=f"{name}: the six highest HI, coloured by {col}"))

# %% [markdown]
# ## The numbers

# %%
inl = ex[ex["opening_in"].isin(INFLOW)]
summary = {
    "store": str(run_dir), "particles": len(ex),
    "median sacc, inlet inflow [Pa s]": float(inl["sacc"].median()),
    "95th percentile sacc, inlet inflow [Pa s]": float(inl["sacc"].quantile(0.95)),
    "median HI, inlet inflow [%]": float(inl["hi"].median()),
    "max HI, all [%]": float(ex["hi"].max()),
    "median mean stress, all [Pa]": tau_m,
    "peak sampled tau [Pa]": float(q[-1]),
    "99.9 % of sampled tau below [Pa]": float(q[-2]),
    f"particles ever above {thr1:g} Pa": int(thresholds["particles with time above"].iloc[0]),
    f"particles ever above {thr2:g} Pa": int(thresholds["particles with time above"].iloc[1]),
    "Spearman(age, sacc)": rho_s,
    "HI(dose) / HI(mean stress), median": float(np.nanmedian(ratio)),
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
n_cycles = int(np.floor((t_end - T0) / T * (1 + 1e-9) + 1e-9))
prose = [f"**Reading the numbers** (this run: `{name}`, {len(ex):,} particles, {n_cycles} complete cycle(s) of "
         f"T = {T:.3g} s from t0 = {T0:.3g} s, t_end = {t_end:.3g} s"
         + ("; the synthetic duct of the small mode: numbers of no physiological meaning" if SMALL else "") + ").", ""]
th = thresholds.set_index("threshold [Pa]")
n1, n2 = int(th.loc[thr1, "particles with time above"]), int(th.loc[thr2, "particles with time above"])
high = (f"* *How high.* The median sampled stress is {q[0]:.2g} Pa, 99.9 % of the samples are below {q[3]:.2g} Pa "
        f"and the peak is {q[4]:.2g} Pa; {n1:,} of {len(ex):,} particles spent any time above {thr1:g} Pa"
        + (f" (at most {th.loc[thr1, 'longest time above [s]'] * 1e3:.2g} ms)" if n1 else "")
        + f", {n2:,} above {thr2:g} Pa.  The hemolysis index reaches at most {ex['hi'].max():.2g} % "
        f"(median {ex['hi'].median():.2g} %).")
prose.append(high)
prose.append(f"* *Stress accumulation and residence time.* Age and sacc correlate with a Spearman coefficient of "
             f"{rho_s:.2f} around a median mean stress of {tau_m:.2g} Pa.  The dose-based HI is a median "
             f"{np.nanmedian(ratio):.2g} times Giersiepen's law for the mean stress (1 for a constant stress; "
             f"alpha / beta = {shear.DOSE_EXPONENT:.2f} weighs the short peaks).")
ct = cohort_table[(cohort_table["by"] == "origin") & (cohort_table["quantity"] == "mean_tau")].set_index("cohort")
cs = cohort_table[(cohort_table["by"] == "origin") & (cohort_table["quantity"] == "sacc")].set_index("cohort")
if len(ct) > 1:
    hi_c, lo_c = ct["median"].idxmax(), cs["median"].idxmin()
    prose.append(f"* *By origin.* The highest median mean stress: {hi_c} ({ct.loc[hi_c, 'median']:.2g} Pa); the "
                 f"least stress accumulated: {lo_c} (median {cs.loc[lo_c, 'median']:.2g} Pa s).")
if len(top_table):
    t1_ = top_table.iloc[0]
    prose.append(f"* *The most exposed.* The six highest HI of a complete passage through the inlet, "
                 f"{top['hi'].min():.2g}-{top['hi'].max():.2g} % against a median {done['hi'].median():.2g} %, stay "
                 f"{top['duration'].min():.2g}-{top['duration'].max():.2g} s; the highest peaks at "
                 f"{t1_['peak tau [Pa]']:.2g} Pa at (x, y) = ({t1_['peak at x [m]']:.3f}, "
                 f"{t1_['peak at y [m]']:.3f}) m (the pathline figures show where they go).")
print("\n".join(prose))
