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
# # Quickstart: run a scene, open its store, follow a particle
#
# A short run of the `duct` scene (a 10 mm x 2 mm channel with a velocity inlet on the left and a
# pressure outlet on the right) with every fluid particle tracked.  We open the store it writes and look
# at its frames, one snapshot, one particle's history and the mass ledger.
#
# Plain Python in jupytext percent format: `python notebooks/01_quickstart.py` runs it top to bottom,
# Jupyter (with jupytext) opens it as a notebook.  Environment:
#
# * `HEMOSPH_NOTEBOOK_SMALL=1`: a tiny configuration (t_end = 0.02 s) for the tests;
# * `HEMOSPH_NOTEBOOK_OUT=DIR`: everything is written below `DIR/01_quickstart/` (default `runs/notebooks`).

# %%
import os
import shutil
from pathlib import Path

import numpy as np

import hemosph
from analysis import plots
from hemosph.app import testing as T

SMALL = os.environ.get("HEMOSPH_NOTEBOOK_SMALL", "0") == "1"
OUT = Path(os.environ.get("HEMOSPH_NOTEBOOK_OUT", "runs/notebooks")) / "01_quickstart"
OUT.mkdir(parents=True, exist_ok=True)
T_END = 0.02 if SMALL else 0.3  # s of simulated time
print(f"small = {SMALL}, writing below {OUT}")

# %% [markdown]
# ## The scene
#
# `load_scene` takes a built-in name (or a TOML path) and dotted overrides.  dx = 0.3 mm is the coarsest
# lattice the 2 mm duct accepts; `tracking.select = "all"` samples every fluid particle every
# `tracking.interval` seconds.  A run this small (about 600 particles) is fastest on one thread.

# %%
scene = hemosph.load_scene("duct", {
    "numerics.dx": 0.0003,
    "tracking.select": "all",
    "tracking.interval": 0.005,
    "output.frame_interval": 0.01 if SMALL else 0.05,
    "numerics.threads": 1,
})
print(scene.scene.description)
print(f"dx = {scene.numerics.dx} m, h = {scene.h:.3g} m, inflow {scene.inlet.u_peak} m/s "
      f"(ramped over {scene.inlet.ramp} s), outlet at {scene.outlet.pressure} Pa")

# %% [markdown]
# ## Run it
#
# `simulate` writes the run directory (scene.toml, manifest.json and Parquet parts) and returns a summary.

# %%
run_dir = OUT / "duct"
if run_dir.exists():
    shutil.rmtree(run_dir)
result = hemosph.simulate(scene, out=run_dir, t_end=T_END, progress=not SMALL)
print(f"{result.steps} steps to t = {result.t:.4g} s in {result.wall_s:.1f} s wall; "
      f"{result.n_fluid} fluid of {result.n_particles} particles; status {result.status}")

# %% [markdown]
# ## The store
#
# `open_store` reads only what the manifest lists.  Frames are full snapshots of every particle.

# %%
store = hemosph.open_store(run_dir)
print(store)
print("tables:", store.tables)
frames = store.frames()
print(frames)

# %%
snap = store.snapshot(result.t)  # the frame nearest to t
print(snap["kind"].value_counts())
fluid = snap[snap["kind"] == "fluid"]
print(f"fluid at t = {snap['t'].iloc[0]:.4g} s: {len(fluid)} particles, mean u = {fluid['u'].mean():.4g} m/s, "
      f"max |u| = {np.hypot(fluid['u'], fluid['v']).max():.4g} m/s, "
      f"density {fluid['rho'].min():.2f}-{fluid['rho'].max():.2f} kg/m^3")
outline = T.fluid_region(store)
fig_path = plots.vector_map(snap, OUT / "snapshot_vectors.png", outline=np.vstack([outline, outline[:1]]),
                            title=f"duct, t = {snap['t'].iloc[0]:.3g} s")
print("figure:", fig_path)

# %% [markdown]
# ## One particle's history
#
# Events record what happens at the openings (`created` in the inlet buffer, `entered`, `exited`,
# `deleted`).  We pick a particle that entered during the run and read its samples: `age` is its
# residence time since entry, `tau` the shear stress [Pa], `sacc` the stress accumulated along its path
# [Pa s] (integrated by the solver at every step).

# %%
events = store.events()
print(events["event"].value_counts() if not events.empty else "no events yet")
entered = events.loc[events["event"] == "entered", "id"] if not events.empty else []
pid = int(entered.iloc[0]) if len(entered) else int(fluid["id"].iloc[len(fluid) // 2])
hist = store.history(pid)
print(f"particle {pid}: {len(hist)} samples (read {store.last_read['row_groups_read']} of "
      f"{store.last_read['row_groups']} row groups)")
print(hist[["x", "y", "u", "v", "age", "tau", "sacc"]])

# %%
h = hist.reset_index()
fig, axes = plots.new_figure(2, 1, size=(4.2, 3.4))
axes[0, 0].plot(h["x"], h["y"], "o-")
axes[0, 0].plot(*np.vstack([outline, outline[:1]]).T, "k-", linewidth=1)
axes[0, 0].set_aspect("equal", adjustable="datalim")
plots.apply_style(axes[0, 0], xlabel="x [m]", ylabel="y [m]", title=f"path of particle {pid}")
axes[0, 1].plot(h["t"], h["age"], "o-", label="age")
plots.apply_style(axes[0, 1], xlabel="t [s]", ylabel="residence time (age) [s]", title="age grows with t")
fig.savefig(OUT / "particle_history.png", dpi=plots.DPI)

# %% [markdown]
# ## The mass ledger
#
# The fluid mass changes only when a particle crosses an opening, so
# M(t) - M(0) = mass_in - mass_out holds to round-off; `ledger_error` is the difference.

# %%
g = store.globals()
print(g[["t", "n_fluid", "fluid_mass", "mass_in", "mass_out", "ledger_error"]].tail())
print(f"max |ledger error| = {g['ledger_error'].abs().max():.3g} kg/m")
print(f"inflow volume {g['inlet_volume'].iloc[-1]:.4g} m^2 per unit depth to t = {g['t'].iloc[-1]:.4g} s")

# %% [markdown]
# The pytest plugin's assertions work on any store: the same checks the test suite runs.

# %%
T.assert_ids_unique(store)
T.assert_mass_ledger(store)
T.assert_age_rate(store)
T.assert_exits_have_origins(store)
print("store checks passed")
