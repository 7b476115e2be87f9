"""The tracked-particle samples as a CF discrete-sampling-geometry trajectory file (netCDF4), written in chunks.

Contract
--------
:func:`write_trajectories` writes ``featureType = "trajectory"``, ``Conventions = "CF-1.11"``, in CF's
*contiguous ragged array* representation (CF 1.11, section 9.3.3):

* dimensions ``trajectory`` (one per tracked particle selected) and ``obs`` (every selected sample);
* ``trajectory(trajectory)`` int64: the particle id, ``cf_role = "trajectory_id"``;
* ``rowSize(trajectory)`` int64: the number of samples of each trajectory, ``sample_dimension = "obs"``; the
  samples of trajectory k are obs ``sum(rowSize[:k]) ... + rowSize[k] - 1``, in step order, trajectories in
  increasing id;
* ``time(obs)`` float64 ``units = "seconds since <epoch>"`` (``standard_name = "time"``, ``axis = "T"``,
  ``calendar = "standard"``) holding the store's ``t`` unchanged: the epoch is the store's creation time (the
  manifest's ``created``, UTC: when the run started, t = 0), or 1970-01-01 00:00:00 when the manifest holds no
  readable one; the variable's ``comment`` and the global ``time_epoch`` say which;
* ``x(obs)``, ``y(obs)`` (``axis`` X / Y, m), ``step(obs)`` int64 and every other numeric sample column as
  ``(obs)`` with ``long_name`` / ``units`` from the per-particle schema (:mod:`hemosph.config.fields`; units
  from the manifest's ``units`` where it names them) and ``coordinates = "time x y"``;
* the particles table's columns (``origin``, ``birth_t``, ``exit_t``, ...) as ``(trajectory)`` variables
  (``particle_<name>`` where a samples variable has the name); particles without a row get NaN / -1 / "";
* ``fields`` keeps only the named samples and particles columns (``time``, ``x``, ``y``, ``step`` always);
  integer columns a part lacks read as -1;
* zlib compression (``complevel``, shuffle) and chunks of at most :data:`CHUNK_OBS` obs; each variable's HDF5
  chunk cache is set to two chunks, so the library's own caches stay small too.

Memory is bounded independent of the store's size: the samples are counted per id in a first pass and then
grouped by trajectory bucket by bucket (:mod:`hemosph.io.export_ragged`: a first pass counting samples per id
gives every trajectory's offset in ``obs``; a second pass distributes each part's rows, in batches, into
temporary bucket files of whole trajectories; each bucket is then sorted and written as one contiguous slice
of ``obs``).  Only store columns whose names are plain identifiers (:data:`~hemosph.io.export_ragged.SAFE_NAME`)
become variables.  The file is written under a hidden temp name next to ``path`` and renamed when complete:
a failed or refused export leaves no file.  Nothing to write (no samples: :class:`~hemosph.io.store.NoSamples`;
asked ids not tracked: :class:`~hemosph.io.store.NotTracked`; a window or cohort that selects nothing:
:class:`~hemosph.io.export_ragged.ExportError`) is refused before any file is created.  netCDF4 is imported
inside :func:`write_trajectories`; without it :class:`MissingPackage` names the ``xarray`` extra.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from hemosph.config import fields as particle_fields
from hemosph.io import export_ragged as rg
from hemosph.io.store import SAMPLE_UNITS, Store, StoreError

__all__ = ["write_trajectories", "TrajectoryFile", "MissingPackage", "CONVENTIONS", "CHUNK_OBS", "time_epoch"]

CONVENTIONS = "CF-1.11"
CHUNK_OBS = 131_072  # obs per HDF5 chunk (1 MiB of float64)
_EPOCH_FALLBACK = "1970-01-01 00:00:00"
_RESERVED = {"trajectory", "rowSize", "time", "obs"}
NETCDF_HINT = "pip install 'hemosph[xarray]' (or pip install netCDF4)"


class MissingPackage(RuntimeError):
    """An optional package the export needs is not installed (the message says which extra installs it)."""


@dataclass(frozen=True)
class TrajectoryFile:
    """What :func:`write_trajectories` wrote: the file, its trajectories and obs, the time epoch."""

    path: Path
    n_trajectories: int
    n_obs: int
    epoch: str


def time_epoch(store: Store) -> tuple[str, str]:
    """(``"YYYY-MM-DD hh:mm:ss[.ffffff]"`` UTC, where it comes from) of the store's time axis: the manifest's
    ``created`` when it parses as an ISO time, else 1970-01-01 00:00:00."""
    created = store.manifest.get("created")
    if isinstance(created, str):
        try:
            d = datetime.fromisoformat(created)
        except ValueError:
            d = None
        if d is not None:
            d = (d if d.tzinfo is not None else d.replace(tzinfo=UTC)).astimezone(UTC)
            text = d.strftime("%Y-%m-%d %H:%M:%S") + (f".{d.microsecond:06d}" if d.microsecond else "")
            return text, "the store's creation time (manifest 'created', UTC): the start of the run, t = 0"
    return _EPOCH_FALLBACK, "1970-01-01 (the store's manifest records no readable creation time)"


def _units(store: Store) -> dict:
    units = {**SAMPLE_UNITS}
    for k, v in (store.manifest.get("units") or {}).items():
        if isinstance(k, str) and isinstance(v, str):
            units[k] = v
    return units


def _attrs(column: str, units: dict) -> dict:
    f = particle_fields.BY_NAME.get(column)
    attrs = {}
    if f is not None:
        attrs["long_name"] = f.long_name
        if f.units:
            attrs["units"] = units.get(column, f.units)
        attrs.update({k: v for k, v in f.cf if k != "cf_role"})
    elif column in units:
        attrs["units"] = units[column]
    return attrs


def _sample_columns(store: Store, sel: rg.Selection) -> list[tuple[str, str, pa.DataType]]:
    """(store column, variable name, arrow type) of the obs variables, in schema order."""
    schema = store.schema("samples")
    out = []
    for field in schema:
        col = field.name
        if col == "id" or not rg.SAFE_NAME.match(col):
            continue
        if not (pa.types.is_integer(field.type) or pa.types.is_floating(field.type)
                or pa.types.is_boolean(field.type)):
            continue
        if sel.fields is not None and col not in sel.fields and col not in ("t", "x", "y", "step"):
            continue
        f = particle_fields.BY_NAME.get(col)
        name = (f.cf_name or col) if f is not None else col
        if name in _RESERVED and col != "t":
            name = f"sample_{name}"
        out.append((col, name, field.type))
    return out


def _np_type(t: pa.DataType):
    if pa.types.is_boolean(t):
        return np.int8
    if pa.types.is_integer(t):
        return np.int64
    return np.float64


def _column_values(col: pa.ChunkedArray, dtype) -> np.ndarray:
    if dtype is np.float64:
        return col.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    if col.null_count:
        col = pa.compute.fill_null(col, -1)
    return col.to_numpy(zero_copy_only=False).astype(dtype, copy=False)


def _particle_columns(store: Store, uid: np.ndarray, taken: set, sel: rg.Selection
                      ) -> list[tuple[str, str, np.ndarray]]:
    """(column, variable name, values by trajectory) of the particles table (last row per id)."""
    parts = store.particles()
    if parts.empty or "id" not in parts.columns:
        return []
    parts = parts.drop_duplicates("id", keep="last").set_index("id")
    out = []
    for col in parts.columns:
        if not isinstance(col, str) or not rg.SAFE_NAME.match(col):
            continue
        if sel.fields is not None and col not in sel.fields:
            continue
        s = parts[col].reindex(uid)
        if pd.api.types.is_bool_dtype(parts[col].dtype):
            arr = s.fillna(False).to_numpy(np.int8)
        elif pd.api.types.is_integer_dtype(parts[col].dtype):
            arr = s.fillna(-1).to_numpy(np.int64)
        elif pd.api.types.is_numeric_dtype(parts[col].dtype):
            arr = s.to_numpy(np.float64, na_value=np.nan)
        else:
            arr = s.astype(object).where(s.notna(), "").astype(str).to_numpy(object)
        name = col if col not in taken and col not in _RESERVED else f"particle_{col}"
        out.append((col, name, arr))
    return out


def _import_netcdf4():
    try:
        import netCDF4
    except ImportError:
        raise MissingPackage(f"writing a CF trajectory file needs the netCDF4 package: {NETCDF_HINT}") from None
    return netCDF4


def refuse_empty(store: Store, sel: rg.Selection, *, ids=None, cohort=None) -> StoreError:
    """The error of an export whose selection holds no sample (the store has samples)."""
    if cohort is not None and sel.ids is not None and sel.ids.size == 0:
        return rg.ExportError(f"nothing to export: --cohort {cohort} selects no particle of store {store.path}"
                              + (" among --ids" if ids is not None else ""))
    if ids is not None and cohort is None and sel.t0 is None and sel.t1 is None:
        return store._not_tracked([int(i) for i in sel.ids])
    return rg.ExportError(f"nothing to export: store {store.path} has no samples with {sel.describe()}")


def write_trajectories(store, path, *, ids=None, t0=None, t1=None, cohort=None, fields=None,
                       progress: bool = False, complevel: int = 4, bucket_rows: int = rg.BUCKET_ROWS,
                       batch_rows: int = rg.BATCH_ROWS, tmp_dir=None) -> TrajectoryFile:
    """Write the samples of a store (``ids`` / ``cohort`` / ``[t0, t1]`` / ``fields``: see
    :func:`hemosph.io.export_ragged.select`) to ``path`` as a CF trajectory file (see the module docstring).
    ``progress``: tqdm bars on stderr.  ``bucket_rows`` bounds the samples held in memory at once;
    temporary bucket files go to ``tmp_dir`` (default: the output's folder)."""
    st = store if isinstance(store, Store) else Store(store)
    if not st.part_paths("samples"):
        raise st._no_samples()
    sel = rg.select(st, t0=t0, t1=t1, ids=ids, cohort=cohort, fields=fields, field_tables=("samples", "particles"))
    nc4 = _import_netcdf4()
    columns = _sample_columns(st, sel)
    p = rg.plan(st, sel, [c for c, _, _ in columns], batch_rows=batch_rows, progress=progress)
    if p.n_obs == 0:
        raise refuse_empty(st, sel, ids=ids, cohort=cohort)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    epoch, epoch_source = time_epoch(st)
    units = _units(st)
    n_traj, n_obs = int(p.ids.size), p.n_obs
    chunk = max(1, min(CHUNK_OBS, n_obs))
    ds = nc4.Dataset(str(tmp), "w", format="NETCDF4")
    try:
        ds.createDimension("trajectory", n_traj)
        ds.createDimension("obs", n_obs)
        comp = {"zlib": True, "complevel": int(complevel), "shuffle": True} if complevel > 0 else {"zlib": False}
        traj = ds.createVariable("trajectory", np.int64, ("trajectory",), **comp,
                                 chunksizes=(max(1, min(CHUNK_OBS, n_traj)),))
        traj.setncatts({"cf_role": "trajectory_id", "long_name": particle_fields.BY_NAME["id"].long_name})
        traj[:] = p.ids
        rs = ds.createVariable("rowSize", np.int64, ("trajectory",), **comp,
                               chunksizes=(max(1, min(CHUNK_OBS, n_traj)),))
        rs.setncatts({"long_name": "number of observations for this trajectory", "sample_dimension": "obs"})
        rs[:] = p.counts
        obs_vars = {}
        for col, name, typ in columns:
            dtype = _np_type(typ)
            var = ds.createVariable(name, dtype, ("obs",), **comp, chunksizes=(chunk,))
            var.set_var_chunk_cache(size=2 * chunk * 8, nelems=61, preemption=0.75)
            attrs = _attrs(col, units)
            if col == "t":
                attrs.update(units=f"seconds since {epoch}", calendar="standard",
                             comment=f"the store's t (simulated time, s) unchanged; epoch: {epoch_source}")
            elif name not in ("x", "y"):
                attrs["coordinates"] = "time x y"
            var.setncatts(attrs)
            obs_vars[col] = (var, dtype)
        taken = {name for _, name, _ in columns}
        for col, name, arr in _particle_columns(st, p.ids, taken, sel):
            if arr.dtype == object:
                var = ds.createVariable(name, str, ("trajectory",))
                var[:] = arr
            else:
                var = ds.createVariable(name, arr.dtype, ("trajectory",), **comp,
                                        chunksizes=(max(1, min(CHUNK_OBS, n_traj)),))
                var[:] = arr
            var.setncatts(_attrs(col, units))
        bar = None  # opened with the first bucket, once the distributing pass's bar is done
        try:
            for b in rg.buckets(st, p, bucket_rows=bucket_rows, batch_rows=batch_rows,
                                tmp_dir=path.parent if tmp_dir is None else tmp_dir, progress=progress):
                if bar is None:
                    bar = rg.progress_bar(progress, n_obs, "write")
                lo, hi = b.start, b.start + b.table.num_rows
                for col, (var, dtype) in obs_vars.items():
                    var[lo:hi] = _column_values(b.table.column(col), dtype)
                bar.update(hi - lo)
        finally:
            if bar is not None:
                bar.close()
        scene = _scene_name(st)
        ds.setncatts({
            "featureType": "trajectory", "Conventions": CONVENTIONS,
            "title": "hemosph tracked particles" + (f": {scene}" if scene else ""),
            "source": f"hemosph {st.manifest.get('hemosph_version', 'unknown')}",
            "history": f"{datetime.now(UTC).isoformat(timespec='seconds')} hemosph export xarray",
            "time_epoch": f"{epoch} UTC: {epoch_source}",
            "hemosph_store": str(st.path), "hemosph_status": str(st.status),
            "hemosph_selection": sel.describe(), "scene": st.scene_text,
        })
        ds.close()
        os.replace(tmp, path)
    except BaseException:
        if ds.isopen():
            ds.close()
        tmp.unlink(missing_ok=True)
        raise
    return TrajectoryFile(path, n_traj, n_obs, epoch)


def _scene_name(store: Store) -> str:
    import tomllib

    try:
        name = tomllib.loads(store.scene_text).get("scene", {}).get("name", "")
    except tomllib.TOMLDecodeError:
        return ""
    return name if isinstance(name, str) else ""
