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
# # The store at scale: DuckDB and Dask over the Parquet parts
#
# A store is plain Parquet: `store.part_paths(table)` lists the committed parts of a table and
# `store.dataset(table)` is a `pyarrow.dataset` over them.  When the samples outgrow memory (every fluid
# particle of a three-cycle LV run, sampled every few ms, is tens of millions of rows), query them where
# they lie: with DuckDB (SQL, out of core) or `dask.dataframe` (pandas, partitioned).  Both are in the
# `dev` and `big` extras (`pip install -e '.[big]'`).  We check each against the pandas reader.
#
# The store: a synthetic duct store (`hemosph.app.testing.write_synthetic_store`, no solver; small with
# `HEMOSPH_NOTEBOOK_SMALL=1`, larger otherwise) or any run directory given as `HEMOSPH_NOTEBOOK_STORE`.
# Outputs below `$HEMOSPH_NOTEBOOK_OUT/03_store_at_scale/` (default `runs/notebooks`).

# %%
import os
import shutil
import time
from pathlib import Path

import dask
import dask.dataframe as dd
import duckdb
import numpy as np
import pandas as pd

import hemosph
from analysis import plots
from hemosph.app.testing import write_synthetic_store
from hemosph.io.store import compact

SMALL = os.environ.get("HEMOSPH_NOTEBOOK_SMALL", "0") == "1"
OUT = Path(os.environ.get("HEMOSPH_NOTEBOOK_OUT", "runs/notebooks")) / "03_store_at_scale"
OUT.mkdir(parents=True, exist_ok=True)
GIVEN = os.environ.get("HEMOSPH_NOTEBOOK_STORE")

# %%
if GIVEN:
    run_dir = Path(GIVEN)
else:
    run_dir = OUT / "synthetic-duct"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    # small: 40 samples in 3 parts; full: 400 samples of a finer lattice in 20 parts
    if SMALL:
        write_synthetic_store(run_dir, "duct", n_samples=40, flush_every=15, row_group_rows=500)
    else:
        write_synthetic_store(run_dir, "duct", n_samples=400, flush_every=20, dx=0.0001, frame_every=50)
store = hemosph.open_store(run_dir)
files = [str(p) for p in store.part_paths("samples")]
info = store.info()["samples"]
print(f"{store}: samples in {info['parts']} parts, {info['row_groups']} row groups, {info['rows']} rows, "
      f"{info['bytes'] / 2**20:.2f} MiB")
print(store.schema("samples"))

# %% [markdown]
# ## DuckDB
#
# `read_parquet([...])` over the part files, or the pyarrow dataset by its Python name.  Per particle:
# number of samples, residence time reached, mean and peak shear stress.

# %%
file_list = ", ".join(f"'{f}'" for f in files)
t0 = time.perf_counter()
per_particle = duckdb.sql(f"""
    select id, count(*) as n, max(age) as age, avg(tau) as tau_mean, max(tau) as tau_max, max(sacc) as sacc
    from read_parquet([{file_list}])
    group by id order by id
""").df()
print(f"DuckDB: {len(per_particle)} particles in {time.perf_counter() - t0:.2f} s")
print(per_particle.head())

# %%
samples = store.dataset("samples")  # a pyarrow dataset: DuckDB finds it by its variable name
by_time = duckdb.sql("""
    select t, count(*) as n, avg(sqrt(u * u + v * v)) as speed, quantile_cont(tau, 0.95) as tau_p95
    from samples group by t order by t
""").df()
print(by_time.tail())

# %% [markdown]
# Joins with the other tables work the same way: here the samples of the particles that entered during
# the run (origin `inlet` in the particles table), by the time since their birth.

# %%
part_files = ", ".join(f"'{p}'" for p in store.part_paths("particles"))
inflow = duckdb.sql(f"""
    select s.id, s.t - p.birth_t as since_birth, s.age, s.sacc
    from read_parquet([{file_list}]) s join read_parquet([{part_files}]) p using (id)
    where p.origin = 'inlet' and s.age > 0
    order by s.id, s.t
""").df()
print(f"{inflow['id'].nunique()} inflow particles, {len(inflow)} samples; age <= time since birth: "
      f"{bool((inflow['age'] <= inflow['since_birth'] + 1e-12).all())}")

# %% [markdown]
# ## Dask
#
# `dask.dataframe.read_parquet` makes one partition per part (or row group); groupbys and filters run
# partition by partition.

# %%
ddf = dd.read_parquet(files)
print(f"Dask: {ddf.npartitions} partitions, columns {list(ddf.columns)}")
with dask.config.set(scheduler="threads", num_workers=2):
    t0 = time.perf_counter()
    tau_max = ddf.groupby("id")["tau"].max().compute().sort_index()
    late = ddf[ddf["t"] >= ddf["t"].max()].compute()  # the last sample of everything still tracked
    print(f"Dask: groupby over {len(tau_max)} particles and a filter in {time.perf_counter() - t0:.2f} s")
print(f"{len(late)} particles sampled at the last sample time {late['t'].max():.4g} s")

# %% [markdown]
# ## Every reader agrees
#
# The same numbers from pandas (`store.samples`), DuckDB and Dask.

# %%
ref = store.samples(columns=["id", "t", "age", "tau", "sacc"])
ref_pp = ref.groupby("id").agg(n=("age", "size"), age=("age", "max"), tau_mean=("tau", "mean"),
                               tau_max=("tau", "max"), sacc=("sacc", "max")).reset_index()
np.testing.assert_array_equal(per_particle["id"], ref_pp["id"])
np.testing.assert_array_equal(per_particle["n"], ref_pp["n"])
np.testing.assert_allclose(per_particle[["age", "tau_max", "sacc"]], ref_pp[["age", "tau_max", "sacc"]])
np.testing.assert_allclose(per_particle["tau_mean"], ref_pp["tau_mean"], rtol=1e-12)
pd.testing.assert_series_equal(tau_max, ref.groupby("id")["tau"].max(), check_names=False)
assert len(by_time) == ref["t"].nunique()
print("pandas, DuckDB and Dask agree")

# %% [markdown]
# ## One particle out of many
#
# `store.history(ids)` reads only the row groups whose `id` statistics can hold the ids; `hemosph store
# compact RUN` (here `compact`) rewrites the samples sorted by id, so one particle's history is one or two
# row groups however long the run.

# %%
pid = int(per_particle["id"].iloc[len(per_particle) // 2])
h = store.history(pid)
print(f"particle {pid}: {len(h)} samples; read {store.last_read['row_groups_read']} of "
      f"{store.last_read['row_groups']} row groups")
cdir = OUT / "synthetic-duct-compact" if not GIVEN else OUT / f"{run_dir.name}-compact"
if cdir.exists():
    shutil.rmtree(cdir)
cstore = hemosph.open_store(compact(run_dir, cdir, part_rows=2000))
hc = cstore.history(pid)
print(f"compacted: read {cstore.last_read['row_groups_read']} of {cstore.last_read['row_groups']} row groups")
pd.testing.assert_frame_equal(h, hc)
rg = {"before compact": (store.last_read["row_groups_read"], store.last_read["row_groups"]),
      "after compact": (cstore.last_read["row_groups_read"], cstore.last_read["row_groups"])}

# %% [markdown]
# ## In pictures
#
# Left: what DuckDB's query over every sample gave per sample time (mean speed and the 95th percentile of the
# shear stress).  Right: the row groups `store.history` read for one particle against all of them, before and
# after `compact`.

# %%
fig, axes = plots.new_figure(2, 1, size=(4.2, 3.2))
ax = axes[0, 0]
ax.plot(by_time["t"], by_time["speed"], "-", label="mean speed [m/s]")
ax.plot(by_time["t"], by_time["tau_p95"], "--", label="95th percentile tau [Pa]")
plots.apply_style(ax, xlabel="t [s]", ylabel="value [m/s], [Pa]", title="DuckDB: per sample time")
ax.legend(fontsize=plots.STYLE["legend.fontsize"])
ax = axes[0, 1]
labels = list(rg)
ax.bar(labels, [rg[k][1] for k in labels], color="0.8", label="row groups in the samples")
ax.bar(labels, [rg[k][0] for k in labels], color="C0", label=f"read for particle {pid}")
for i, k in enumerate(labels):
    ax.text(i, rg[k][1], f"{rg[k][0]} of {rg[k][1]}", ha="center", va="bottom")
ax.set_yscale("log")
plots.apply_style(ax, ylabel="row groups [-] (log)", title="one history: row groups read")
ax.legend(fontsize=plots.STYLE["legend.fontsize"], loc="center right")
fig.savefig(OUT / "store_at_scale.png", dpi=plots.DPI)
print(OUT / "store_at_scale.png")
