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
# # Residence time and shear exposure from a store
#
# How long does blood stay in a chamber, how much of it is washed out per cycle, and how much shear does
# it collect on the way?  The `analysis` package answers from a tracked-particle store alone:
# `analysis.residence` (stays, Kaplan-Meier residence-time distributions with censoring, washout, the
# four-component split of Eriksson et al. 2010, residence-time maps) and `analysis.shear` (stress
# accumulation, Giersiepen's hemolysis index, distributions per cohort).
#
# The store: in small mode (`HEMOSPH_NOTEBOOK_SMALL=1`) the synthetic duct store of `hemosph.testing`
# (plug flow through a 10 mm x 2 mm duct, written in a second without the solver); otherwise a run of the
# `duct` scene to 0.5 s; `HEMOSPH_NOTEBOOK_STORE=RUN` analyses any other run directory instead.  Outputs go
# below `$HEMOSPH_NOTEBOOK_OUT/02_residence_and_shear/` (default `runs/notebooks`).

# %%
import os
import shutil
from pathlib import Path

import numpy as np

import hemosph
from analysis import residence, shear
from hemosph.testing import write_synthetic_store

SMALL = os.environ.get("HEMOSPH_NOTEBOOK_SMALL", "0") == "1"
OUT = Path(os.environ.get("HEMOSPH_NOTEBOOK_OUT", "runs/notebooks")) / "02_residence_and_shear"
OUT.mkdir(parents=True, exist_ok=True)
GIVEN = os.environ.get("HEMOSPH_NOTEBOOK_STORE")

# %%
if GIVEN:
    run_dir = Path(GIVEN)
else:
    run_dir = OUT / ("synthetic-duct" if SMALL else "duct")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    if SMALL:
        write_synthetic_store(run_dir, "duct")
    else:
        scene = hemosph.load_scene("duct", {"numerics.dx": 0.0003, "tracking.select": "all",
                                            "tracking.interval": 0.005, "numerics.threads": 1})
        hemosph.simulate(scene, out=run_dir, t_end=0.5)
store = hemosph.open_store(run_dir)
t_end = residence.store_t_end(store)
print(store, f"t_end = {t_end:.4g} s")

# %% [markdown]
# ## Stays
#
# A stay is one uninterrupted period of a particle inside the fluid region, from its `entered` event (or
# t = 0) to its `exited` event (NaN while still inside).  Everything below is computed from the stays.

# %%
stays = residence.stays(store)
print(f"{len(stays)} stays of {stays['id'].nunique()} particles; {int(stays['initial'].sum())} present at t = 0, "
      f"{int(stays['t_out'].isna().sum())} still inside at the end")
print(stays.head())

# %% [markdown]
# ## Residence-time distribution
#
# Particles still inside at the end are right-censored, so the distribution is the Kaplan-Meier survival
# S(t) = P(residence time > t).  The inflow cohort (entered during the run) is the one with known entry
# times; for the blood present at t = 0 the residence times are lower bounds.

# %%
res = residence.residence_times(store, "all", stays_table=stays)
curves = {}
for label, sel in (("inflow", ~res["initial"]), ("initial (lower bounds)", res["initial"])):
    r = res[sel]
    if len(r):
        curves[label] = residence.kaplan_meier(r["duration"], r["observed"])
        print(f"{label}: {len(r)} particles, {int(r['observed'].sum())} left, median residence time "
              f"{curves[label].median():.4g} s")
print(residence.km_figure(curves, OUT / "residence_km.png", title="residence-time distribution"))

# %% [markdown]
# ## Washout and the four components
#
# The duct has no heart cycle; we take its flow-through time L / U as the "cycle" T.  Washout: the mass
# fraction of the blood present at t = 0 still inside after n cycles, beside a perfectly mixed chamber
# with the same ejection fraction, (1 - EF)^n.  Plug flow washes out faster than a mixed chamber: nothing
# of the first fill is left after one flow-through time.

# %%
sc = residence.scene_dict(store)
outline = residence.store_outline(store)
length = float(np.ptp(outline[:, 0]))
u_in = float(sc.get("inlet", {}).get("u_peak", 0.1)) or 0.1
period = float(sc.get("inlet", {}).get("period", 0.0)) or length / u_in
print(f"cycle T = {period:.4g} s ({'inlet.period' if sc.get('inlet', {}).get('period') else 'L / U'})")
if t_end < period:  # a store given from outside may be shorter than one cycle
    period = t_end / 2
    print(f"the store ends before one cycle: T = t_end / 2 = {period:.4g} s instead")
wo = residence.washout(store, 0.0, period, stays_table=stays)
print(wo.to_frame())
print(residence.washout_figure(wo, OUT / "washout.png"))

# %%
comp = residence.four_components(store, 0.0, period, stays_table=stays)
print(comp[["cycle", "direct", "retained", "delayed", "residual", "inflow", "outflow"]])
# the identities of the split
assert np.allclose(comp["direct"] + comp["retained"], comp["inflow"])
assert np.allclose(comp["direct"] + comp["delayed"], comp["outflow"])
assert np.allclose(comp["delayed"] + comp["residual"], comp["v_start"])

# %% [markdown]
# ## Residence-time map
#
# The particles' ages at one instant interpolated onto a grid (SPH, Shepard-normalised), masked to the
# fluid: the Eulerian picture of where old blood sits.

# %%
X, Y, Tmap, ts = residence.residence_map(store, t_end, nx=60 if SMALL else 120)
print(f"t = {ts:.4g} s: mean age {np.nanmean(Tmap):.4g} s, max {np.nanmax(Tmap):.4g} s")
print(residence.residence_map_figure(X, Y, Tmap, OUT / "residence_map.png", outline=outline,
                                     title=f"residence time at t = {ts:.3g} s"))

# %% [markdown]
# ## Shear exposure
#
# The solver integrates along every path, at every time step: the stress accumulation
# sacc = int tau dt [Pa s] and the Giersiepen dose D = int tau^(alpha/beta) dt, from which
# HI = C D^beta [%] (C = 3.62e-5, alpha = 2.416, beta = 0.785).  `shear.exposure` gives one row per particle.

# %%
ex = shear.exposure(store, stays_table=stays)
print(ex[["duration", "age", "sacc", "hi", "tau_max"]].describe().T[["mean", "50%", "max"]])
cohorts = {"inflow": shear.cohort_mask(ex, origin="inflow"), "initial": shear.cohort_mask(ex, origin="initial")}
cohorts = {k: v for k, v in cohorts.items() if v.any()}
d_sacc = shear.distributions(ex, "sacc", cohorts, bins=30)
for label, d in d_sacc.items():
    print(f"{label}: median sacc {d.quantile(0.5):.4g} Pa s, 95th percentile {d.quantile(0.95):.4g} Pa s")
print(shear.distribution_figure(d_sacc, OUT / "shear_sacc.png", title="stress accumulation"))
print(shear.distribution_figure(shear.distributions(ex, "hi", cohorts, bins=30), OUT / "shear_hi.png",
                                title="hemolysis index"))
print(shear.joint_figure(shear.joint_distribution(ex, "age", "sacc", bins=(20, 20)), OUT / "shear_joint.png",
                         title="residence time vs stress accumulation"))

# %% [markdown]
# In the synthetic store every particle keeps its lane, and so its stress: there sacc = tau x age exactly
# (a closed form to check the reading against).

# %%
if store.manifest.get("meta", {}).get("synthetic"):
    assert np.allclose(ex["sacc"], ex["tau_max"] * ex["age"], rtol=1e-9, atol=1e-15)
    print("sacc = tau age holds for every particle of the synthetic store")

# %% [markdown]
# All of this, with the velocity maps, pathlines and vortex tracks, is what `hemosph report RUN` writes
# (`analysis.report.make_report`).
