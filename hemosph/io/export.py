"""Export a store to other tools: netCDF (CF trajectories, xarray) and VTK (ParaView), streaming from its parts.

* :func:`write_trajectories` (``hemosph export xarray RUN``, alias ``export cf``) -- the tracked-particle
  samples as a CF-1.11 ``featureType = "trajectory"`` netCDF4 file in the contiguous ragged representation
  (``obs`` and ``trajectory`` dimensions, ``rowSize`` with ``sample_dimension``, int64 ``trajectory`` ids with
  ``cf_role = "trajectory_id"``, ``time`` in seconds since the run's start), zlib-compressed and chunked:
  :mod:`hemosph.io.export_cf`.  :func:`to_xarray` is the same file opened with xarray and loaded (time left
  as the stored seconds, ``decode_times=False``), for stores small enough to hold.
* :func:`write_vtk` / :func:`to_vtk` (``hemosph export vtk RUN``) -- frames as ``frames/*.vtp`` +
  ``frames.pvd``, pathlines as ``pathlines.vtp`` (or, beyond one bucket of samples, ``pathlines.vtm`` over
  ``pathlines/*.vtp``): :mod:`hemosph.io.export_vtk`.
* Both take the filters of :func:`hemosph.io.export_ragged.select` (time window, ids, cohort, fields; kinds
  for the frames) and read the samples part by part in batches, grouping them by trajectory in bounded
  memory (:mod:`hemosph.io.export_ragged`): memory does not grow with the number of samples.

Nothing to write is refused, not written empty: no samples raise :class:`~hemosph.io.store.NoSamples`
(naming ``tracking.select``), ids it has no samples of :class:`~hemosph.io.store.NotTracked`, a selection
that holds nothing or an unknown option value :class:`~hemosph.io.export_ragged.ExportError` (naming the
option), a store with neither frames nor samples :class:`~hemosph.io.store.StoreError`; no file is left.
:func:`write_netcdf` writes a given xarray dataset (refusing one without trajectories) through a hidden temp
file.  The CLI turns these into a message and exit 2, and a missing netCDF4 into a message naming the
``xarray`` extra (exit 2).  Progress: tqdm bars on stderr, ``--no-progress`` turns them off.

xarray, netCDF4 and pyvista are imported inside the functions: ``import hemosph`` stays fast and needs no
display (pyvista writes files without rendering).  :func:`add_cli` adds ``hemosph export vtk|xarray|cf``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

from hemosph.io.export_cf import NETCDF_HINT, MissingPackage, TrajectoryFile, write_trajectories
from hemosph.io.export_ragged import BUCKET_ROWS, ExportError
from hemosph.io.export_vtk import VtkFiles, write_vtk
from hemosph.io.store import Store

__all__ = ["to_xarray", "write_trajectories", "TrajectoryFile", "to_vtk", "write_vtk", "VtkFiles",
           "write_netcdf", "ExportError", "MissingPackage", "add_cli"]


def _open(store) -> Store:
    return store if isinstance(store, Store) else Store(store)


# ------------------------------------------------------------------------------------------- xarray
def to_xarray(store, ids=None, **selection):
    """The CF trajectory file of :func:`write_trajectories` (``ids`` and the other filters as there) as an
    in-memory ``xarray.Dataset`` (written to a temporary file, opened with ``decode_times=False`` and loaded:
    ``time`` holds the store's t in s, its ``units`` attribute the epoch).  For stores that fit in memory; the
    CLI writes the file instead.  Needs xarray and netCDF4 (the ``xarray`` extra)."""
    import xarray as xr

    st = _open(store)
    if importlib.util.find_spec("netCDF4") is None:  # before the temp folder: refuse without side effects
        raise MissingPackage(f"to_xarray writes through netCDF4, which is not installed: {NETCDF_HINT}")
    tmp = Path(tempfile.mkdtemp(prefix="hemosph-xarray-"))
    try:
        f = write_trajectories(st, tmp / "trajectories.nc", ids=ids, **selection)
        with xr.open_dataset(f.path, decode_times=False) as ds:
            return ds.load()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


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
def to_vtk(store, out_dir, **selection) -> Path:
    """:func:`write_vtk` under ``out_dir``; returns it."""
    return write_vtk(store, out_dir, **selection).out


# ---------------------------------------------------------------------------------------------- CLI
def _default_out(run: str, suffix: str) -> Path:
    p = Path(run)
    return p.with_name(p.name + suffix)


def _selection(a) -> dict:
    return {"t0": a.t0, "t1": a.t1, "ids": a.ids, "cohort": a.cohort, "fields": a.fields,
            "bucket_rows": a.bucket_rows}


def _cmd_vtk(a) -> int:
    try:
        w = write_vtk(Store(a.run), a.out or _default_out(a.run, "-vtk"), kinds=a.kinds, progress=not a.no_progress,
                      **_selection(a))
    except (FileNotFoundError, ValueError) as e:  # StoreError, ExportError included
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    files = ([f"{w.pvd} ({w.n_frames} frames)"] if w.pvd is not None else []) + \
        ([f"{w.pathlines} (pathlines" + (f", {w.n_pieces} pieces)" if w.n_pieces > 1 else ")")]
         if w.pathlines is not None else [])
    print("VTK files: " + ", ".join(files))
    if w.pathlines is None:
        print(f"hemosph: note: no pathlines.vtp written: {w.no_pathlines}", file=sys.stderr)
    elif w.pvd is None:
        print(f"hemosph: note: no frames.pvd written: store {a.run} has no frames"
              + (" with these filters" if a.t0 is not None or a.t1 is not None or a.kinds or a.ids or a.cohort
                 else ""), file=sys.stderr)
    return 0


def _cmd_xarray(a) -> int:
    try:
        f = write_trajectories(Store(a.run), a.out or _default_out(a.run, "-trajectories.nc"),
                               progress=not a.no_progress, complevel=a.complevel, **_selection(a))
    except (FileNotFoundError, ValueError, MissingPackage) as e:  # StoreError, ExportError included
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    print(f"CF trajectories ({f.n_trajectories} trajectories, {f.n_obs} obs, contiguous ragged): {f.path}")
    return 0


def _add_filters(p, *, kinds: bool) -> None:
    p.add_argument("--t0", type=float, help="first time, s (samples and frames with t >= T0)")
    p.add_argument("--t1", type=float, help="last time, s (samples and frames with t <= T1)")
    p.add_argument("--ids", help="comma-separated particle ids (default: all)")
    p.add_argument("--cohort", help="particles of one origin in the particles table: initial, inlet or outlet "
                                    "(ANDed with --ids)")
    if kinds:
        p.add_argument("--kinds", help="comma-separated particle kinds of the frames (fluid, wall, ghost, inlet, "
                                       "outlet; samples carry no kind, so pathlines are not filtered by kind)")
    p.add_argument("--fields", help="comma-separated columns to write (default: all; positions, id and, in the "
                                    "CF file, time and step always)")
    p.add_argument("--bucket-rows", type=int, default=BUCKET_ROWS, metavar="N",
                   help=f"samples grouped in memory at a time (default {BUCKET_ROWS}): bounds the memory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def add_cli(subparsers) -> argparse.ArgumentParser:
    """Add ``export vtk RUN`` and ``export xarray RUN`` (alias ``export cf``), with their filters."""
    p = subparsers.add_parser("export", help="export a store to VTK (ParaView) or netCDF (CF trajectories)")
    sub = p.add_subparsers(dest="export_cmd", required=True)
    v = sub.add_parser("vtk", help="frames as .vtp + .pvd time series, pathlines as .vtp (.vtm for big stores)")
    v.add_argument("run", help="run directory")
    v.add_argument("--out", help="output folder (default: RUN-vtk)")
    _add_filters(v, kinds=True)
    v.set_defaults(func=_cmd_vtk)
    x = sub.add_parser("xarray", aliases=["cf"],
                       help="tracked particles as a CF-1.11 trajectory file (netCDF4, contiguous ragged array)")
    x.add_argument("run", help="run directory")
    x.add_argument("--out", help="output .nc file (default: RUN-trajectories.nc)")
    x.add_argument("--complevel", type=int, default=4, choices=range(0, 10), metavar="0-9",
                   help="zlib compression level (default 4)")
    _add_filters(x, kinds=False)
    x.set_defaults(func=_cmd_xarray)
    return p
