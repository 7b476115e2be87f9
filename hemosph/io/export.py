"""Export a store to other tools: xarray / netCDF (CF trajectories) and VTK (ParaView).

* :func:`to_xarray` -- the tracked-particle samples as a CF-1.10 ``featureType = "trajectory"`` dataset in
  the incomplete multidimensional form: dimensions ``trajectory`` x ``obs``; ``id(trajectory)`` with
  ``cf_role = "trajectory_id"``; ``time``, ``x``, ``y`` (coordinates) and every other sample column as
  ``(trajectory, obs)`` float64 padded with NaN (``step`` too); ``row_size(trajectory)`` the number of
  observations of each trajectory; the particles table's columns (``origin``, ``birth_t``, ``exit_t``,
  ...) as ``(trajectory)`` variables.  Units come from the manifest (``units`` attributes), falling back
  on :data:`hemosph.io.store.SAMPLE_UNITS`; long names, which columns are coordinates (those with a CF
  ``axis``) and the CF attributes come from the per-particle schema :mod:`hemosph.config.fields`.
* :func:`to_vtk` -- ``OUT/frames/frame_{step:010d}.vtp`` per frame (one vertex per particle, point data
  ``id``, ``kind`` (code into :data:`hemosph.setup.particles.KIND_NAMES`, also in the field data
  ``kind_names``), ``u``, ``v``, ``velocity``, ``rho``, ``p`` and any other numeric frame column),
  ``OUT/frames.pvd`` (the time series for ParaView) and ``OUT/pathlines.vtp``: one polyline per tracked
  particle through its samples, sorted by step, with every sample column as point data (``t``, ``tau``,
  ``age``, ``sacc``, ...) and ``id`` plus the particles table's numeric columns as cell data (columns
  whose schema field says ``vtk=False`` left out).  ``frames.pvd`` is written only for a store with frames,
  ``pathlines.vtp`` only for one with samples.

Nothing to write is refused, not written empty: :func:`to_xarray` raises
:class:`~hemosph.io.store.NoSamples` for a store that tracked nothing (and
:class:`~hemosph.io.store.NotTracked` for ``ids`` it has no samples of), :func:`write_netcdf` refuses a
dataset without trajectories and writes through a hidden temp file (a failed write leaves no file), and
:func:`to_vtk` raises :class:`~hemosph.io.store.StoreError` for a store with neither frames nor samples.
The CLI turns these into a message and exit status 2.

xarray and pyvista are imported inside the functions: ``import hemosph`` stays fast and needs no display
(pyvista writes files without rendering).  :func:`add_cli` adds ``hemosph export vtk|xarray``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pandas as pd

from hemosph.config import fields as particle_fields
from hemosph.config.kinds import KIND_NAMES
from hemosph.io.store import SAMPLE_UNITS, Store, StoreError

__all__ = ["to_xarray", "to_vtk", "write_vtk", "VtkFiles", "write_netcdf", "add_cli"]

# long names and CF attributes come from the per-particle schema (hemosph.config.fields); these are the
# export's own variables
_EXPORT_LONG_NAMES = {"row_size": "number of observations of this trajectory"}
_CF_COLUMN = {f.cf_name: f.name for f in particle_fields.FIELDS if f.cf_name}  # CF variable -> store column


def _cf_name(column: str) -> str:
    f = particle_fields.BY_NAME.get(column)
    return f.cf_name or column if f is not None else column


def _is_coordinate(column: str) -> bool:
    """A CF coordinate: a field with an ``axis`` attribute (t, x, y)."""
    f = particle_fields.BY_NAME.get(column)
    return f is not None and "axis" in dict(f.cf)


def _variable_attrs(name: str, units: dict) -> dict:
    """long_name, units and the schema's CF attributes of the xarray variable ``name``."""
    col = _CF_COLUMN.get(name, name)
    f = particle_fields.BY_NAME.get(col) or particle_fields.BY_NAME.get(col.removeprefix("particle_"))
    attrs = {}
    if f is None:
        if name in _EXPORT_LONG_NAMES:
            attrs["long_name"] = _EXPORT_LONG_NAMES[name]
        if col in units:
            attrs["units"] = units[col]
        return attrs
    attrs["long_name"] = f.long_name
    if f.units:  # no units on ids, steps, codes and names
        attrs["units"] = units.get(f.name, f.units)
    if f.name == col:  # the schema's CF attributes on the samples' own variables, not on particle_* copies
        attrs.update(dict(f.cf))
    return attrs


def _open(store) -> Store:
    return store if isinstance(store, Store) else Store(store)


def _units(store: Store) -> dict:
    return {**SAMPLE_UNITS, **store.manifest.get("units", {})}


def _scene_name(store: Store) -> str:
    import tomllib

    try:
        return str(tomllib.loads(store.scene_text).get("scene", {}).get("name", ""))
    except tomllib.TOMLDecodeError:
        return ""


def _sorted_samples(store: Store, ids=None) -> pd.DataFrame:
    if ids is None:
        df = store.samples()
    else:
        df = store.history(ids).reset_index()
    if df.empty:
        return df
    keys = [k for k in ("id", "step", "t") if k in df.columns]
    return df.sort_values(keys, kind="stable", ignore_index=True)


def _ragged_index(ids: np.ndarray):
    """(unique ids, trajectory index per row, obs index per row, counts) of rows sorted by id."""
    uid, inv, counts = np.unique(ids, return_inverse=True, return_counts=True)
    starts = np.cumsum(counts) - counts
    obs = np.arange(ids.size) - starts[inv]
    return uid, inv, obs, counts


def _particles_by_id(store: Store, uid: np.ndarray) -> pd.DataFrame:
    parts = store.particles()
    if parts.empty or "id" not in parts.columns:
        return pd.DataFrame(index=uid)
    parts = parts.drop_duplicates("id", keep="last").set_index("id")
    out = {}
    for col in parts.columns:
        s = parts[col]
        r = s.reindex(uid)
        if pd.api.types.is_integer_dtype(s.dtype):
            r = r.fillna(-1).astype(s.dtype)
        elif pd.api.types.is_bool_dtype(s.dtype):
            r = r.fillna(False).astype(bool)
        elif not pd.api.types.is_numeric_dtype(s.dtype):
            r = r.astype(object).where(r.notna(), "").astype(str)
        out[col] = r.to_numpy()
    return pd.DataFrame(out, index=uid)


# ------------------------------------------------------------------------------------------- xarray
def to_xarray(store, ids=None):
    """The samples of ``ids`` (default: all tracked particles) as a CF trajectory ``xarray.Dataset``.

    A store without samples raises :class:`~hemosph.io.store.NoSamples` (naming ``tracking.select``), ids it
    has no samples of :class:`~hemosph.io.store.NotTracked`: there is no empty dataset to write."""
    import xarray as xr

    st = _open(store)
    df = _sorted_samples(st, ids)
    units = _units(st)
    if df.empty:
        raise StoreError(f"nothing to export: store {st.path} has no sample rows"
                         + (f" of the ids {list(ids)}" if ids is not None else ""))
    id_values, inv, obs, counts = _ragged_index(df["id"].to_numpy(np.int64))
    nobs = int(counts.max())
    columns = [c for c in df.columns if c != "id"]
    ntraj = id_values.size

    data_vars, coords = {}, {"id": ("trajectory", id_values)}
    for col in columns:
        name = _cf_name(col)
        values = df[col]
        if pd.api.types.is_numeric_dtype(values.dtype) or pd.api.types.is_bool_dtype(values.dtype):
            arr = np.full((ntraj, nobs), np.nan)
            arr[inv, obs] = values.to_numpy(np.float64, na_value=np.nan)
        else:
            arr = np.full((ntraj, nobs), "", dtype=object)
            arr[inv, obs] = values.astype(str).to_numpy()
        target = coords if _is_coordinate(col) else data_vars
        target[name] = (("trajectory", "obs"), arr)
    data_vars["row_size"] = ("trajectory", counts.astype(np.int32))
    extra = _particles_by_id(st, id_values)
    for col in extra.columns:
        name = col if col not in data_vars and col not in coords else f"particle_{col}"
        data_vars[name] = ("trajectory", extra[col].to_numpy())

    ds = xr.Dataset(data_vars=data_vars, coords=coords)
    for name, var in ds.variables.items():
        var.attrs.update(_variable_attrs(str(name), units))
    ds.attrs.update(
        featureType="trajectory",
        Conventions="CF-1.10",
        title=f"hemosph tracked particles{': ' + _scene_name(st) if _scene_name(st) else ''}",
        source=f"hemosph {st.manifest.get('hemosph_version', 'unknown')}",
        hemosph_store=str(st.path),
        hemosph_status=str(st.status),
        scene=st.scene_text,
    )
    return ds


def _netcdf_engine() -> str | None:
    for engine, module in (("netcdf4", "netCDF4"), ("h5netcdf", "h5netcdf"), ("scipy", "scipy")):
        if importlib.util.find_spec(module) is not None:
            return engine
    return None


def write_netcdf(ds, path) -> Path:
    """Write ``ds`` with the first netCDF engine available (netCDF4, h5netcdf, else scipy's netCDF3).

    A dataset without trajectories is refused (ValueError; scipy's netCDF3 writes a file of zero-length
    dimensions that it cannot read back).  The file is written under a hidden temp name and renamed to
    ``path`` when complete, so a failed write leaves no file at ``path``."""
    engine = _netcdf_engine()
    if engine is None:
        raise RuntimeError("writing netCDF needs one of the packages netCDF4, h5netcdf or scipy; "
                           "install one (e.g. pip install netCDF4)")
    if ds.sizes.get("trajectory", 1) == 0 or ds.sizes.get("obs", 1) == 0:
        raise ValueError(f"nothing to write to {path}: the dataset has no trajectories")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        ds.to_netcdf(tmp, engine=engine)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# ---------------------------------------------------------------------------------------------- VTK
def _xyz(df: pd.DataFrame) -> np.ndarray:
    pts = np.zeros((len(df), 3))
    pts[:, 0] = df["x"].to_numpy(np.float64)
    pts[:, 1] = df["y"].to_numpy(np.float64)
    return pts


def _vtk(column: str) -> bool:
    """Whether to_vtk writes the column: the schema's ``vtk`` flag (columns it does not know: yes)."""
    f = particle_fields.BY_NAME.get(column)
    return f is None or f.vtk


def _kind_codes(kind: pd.Series) -> np.ndarray:
    return pd.Categorical(kind.astype(str), categories=list(KIND_NAMES)).codes.astype(np.int8)


def _numeric(values: pd.Series) -> np.ndarray | None:
    if pd.api.types.is_bool_dtype(values.dtype):
        return values.to_numpy(np.int8)
    if pd.api.types.is_integer_dtype(values.dtype):
        return values.to_numpy()
    if pd.api.types.is_numeric_dtype(values.dtype):
        return values.to_numpy(np.float64, na_value=np.nan)
    return None


def _write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, file in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(file)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


@dataclass(frozen=True)
class VtkFiles:
    """What :func:`write_vtk` wrote: the folder, ``frames.pvd`` (None without frames) and the number of frame
    files, ``pathlines.vtp`` (None without samples) and, then, why it was not written."""

    out: Path
    pvd: Path | None
    n_frames: int
    pathlines: Path | None
    no_pathlines: str | None = None


def to_vtk(store, out_dir) -> Path:
    """Write frames (``frames/*.vtp`` + ``frames.pvd``) and ``pathlines.vtp`` under ``out_dir``; returns it.

    Each is written only when the store has it (frames, samples); a store with neither raises
    :class:`~hemosph.io.store.StoreError` and creates nothing.  :func:`write_vtk` says what was written."""
    return write_vtk(store, out_dir).out


def write_vtk(store, out_dir) -> VtkFiles:
    """:func:`to_vtk`, returning what it wrote (:class:`VtkFiles`)."""
    st = _open(store)
    out = Path(out_dir)
    frames = st.frames()
    no_pathlines = None
    if not st.part_paths("samples"):
        no_pathlines = str(st._no_samples())
        if frames.empty:
            raise StoreError(f"nothing to export: store {st.path} has no frames, and {no_pathlines}")
    import pyvista as pv

    pvd = None
    if not frames.empty:
        (out / "frames").mkdir(parents=True, exist_ok=True)
    entries = []
    for step, t in frames.itertuples(index=False):
        df = st.frame(int(step))
        mesh = pv.PolyData(_xyz(df))
        for col in df.columns:
            if col in ("step", "t") or not _vtk(col):
                continue
            if col == "kind":
                mesh.point_data["kind"] = _kind_codes(df["kind"])
                continue
            arr = _numeric(df[col])
            if arr is not None:
                mesh.point_data[col] = arr
        if {"u", "v"} <= set(df.columns):
            vel = np.zeros((len(df), 3))
            vel[:, 0], vel[:, 1] = df["u"].to_numpy(np.float64), df["v"].to_numpy(np.float64)
            mesh.point_data["velocity"] = vel
        mesh.field_data["kind_names"] = list(KIND_NAMES)
        mesh.field_data["time"] = np.array([float(t)])
        mesh.field_data["step"] = np.array([int(step)], dtype=np.int64)
        rel = f"frames/frame_{int(step):010d}.vtp"
        mesh.save(out / rel, binary=True)
        entries.append((float(t), rel))
    if entries:
        pvd = out / "frames.pvd"
        _write_pvd(pvd, entries)

    pathlines = None
    df = _sorted_samples(st) if no_pathlines is None else pd.DataFrame()
    if no_pathlines is None and df.empty:
        no_pathlines = f"store {st.path} has no sample rows"
    if not df.empty:
        uid, _, _, counts = _ragged_index(df["id"].to_numpy(np.int64))
        n = len(df)
        lines = np.empty(n + uid.size, dtype=np.int64)
        header = np.cumsum(counts) - counts + np.arange(uid.size)
        is_header = np.zeros(lines.size, bool)
        is_header[header] = True
        lines[header] = counts
        lines[~is_header] = np.arange(n)
        mesh = pv.PolyData(_xyz(df), lines=lines)
        for col in df.columns:
            if not _vtk(col):
                continue
            arr = _numeric(df[col]) if col != "kind" else _kind_codes(df["kind"])
            if arr is not None:
                mesh.point_data[col] = arr
        mesh.cell_data["id"] = uid
        extra = _particles_by_id(st, uid)
        for col in extra.columns:
            if not _vtk(col):
                continue
            arr = _numeric(extra[col])
            if arr is not None:
                mesh.cell_data[col if col != "id" else "particle_id"] = arr
            elif col == "origin":
                codes = {"initial": 0, "inlet": 1, "outlet": 2}
                mesh.cell_data["origin"] = np.array([codes.get(v, -1) for v in extra[col]], dtype=np.int8)
                mesh.field_data["origin_names"] = list(codes)
        out.mkdir(parents=True, exist_ok=True)
        pathlines = out / "pathlines.vtp"
        mesh.save(pathlines, binary=True)
    return VtkFiles(out, pvd, len(entries), pathlines, no_pathlines)


# ---------------------------------------------------------------------------------------------- CLI
def _default_out(run: str, suffix: str) -> Path:
    p = Path(run)
    return p.with_name(p.name + suffix)


def _cmd_vtk(a) -> int:
    try:
        w = write_vtk(Store(a.run), a.out or _default_out(a.run, "-vtk"))
    except (FileNotFoundError, ValueError) as e:
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    files = ([f"{w.pvd} ({w.n_frames} frames)"] if w.pvd is not None else []) + \
        ([f"{w.pathlines} (pathlines)"] if w.pathlines is not None else [])
    print("VTK files: " + ", ".join(files))
    if w.pathlines is None:
        print(f"hemosph: note: no pathlines.vtp written: {w.no_pathlines}", file=sys.stderr)
    elif w.pvd is None:
        print(f"hemosph: note: no frames.pvd written: store {a.run} has no frames", file=sys.stderr)
    return 0


def _cmd_xarray(a) -> int:
    if importlib.util.find_spec("xarray") is None:
        print("hemosph: error: export xarray needs the xarray package (pip install xarray)", file=sys.stderr)
        return 2
    if _netcdf_engine() is None:
        print("hemosph: error: writing netCDF needs one of the packages netCDF4, h5netcdf or scipy "
              "(pip install netCDF4)", file=sys.stderr)
        return 2
    try:
        ids = [int(i) for i in a.ids.split(",") if i.strip()] if a.ids else None
        ds = to_xarray(Store(a.run), ids=ids)
        out = write_netcdf(ds, a.out or _default_out(a.run, "-trajectories.nc"))
    except (FileNotFoundError, ValueError, RuntimeError) as e:
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    print(f"netCDF trajectories ({ds.sizes['trajectory']} x {ds.sizes['obs']}): {out}")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    """Add ``export vtk RUN [--out DIR]`` and ``export xarray RUN [--out FILE.nc] [--ids 1,2]``."""
    p = subparsers.add_parser("export", help="export a store to VTK (ParaView) or netCDF (xarray)")
    sub = p.add_subparsers(dest="export_cmd", required=True)
    v = sub.add_parser("vtk", help="frames as .vtp + .pvd time series, pathlines as .vtp")
    v.add_argument("run", help="run directory")
    v.add_argument("--out", help="output folder (default: RUN-vtk)")
    v.set_defaults(func=_cmd_vtk)
    x = sub.add_parser("xarray", help="tracked particles as CF trajectories in netCDF")
    x.add_argument("run", help="run directory")
    x.add_argument("--out", help="output .nc file (default: RUN-trajectories.nc)")
    x.add_argument("--ids", help="comma-separated particle ids (default: all tracked particles)")
    x.set_defaults(func=_cmd_xarray)
    return p
