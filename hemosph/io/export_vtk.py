"""A store as VTK files for ParaView (pyvista writes them), streamed: frames one at a time, pathlines by bucket.

Contract
--------
:func:`write_vtk` writes under ``OUT``:

* ``frames/frame_{step:010d}.vtp`` per selected frame (one vertex per particle; point data ``id``, ``kind``
  (code into :data:`hemosph.config.kinds.KIND_NAMES`, also in the field data ``kind_names``), ``u``, ``v``,
  ``velocity``, ``rho``, ``p`` and any other numeric frame column) and ``frames.pvd``, the time series;
* the pathlines: one polyline per tracked particle through its samples in step order, every sample column
  as point data (``t``, ``tau``, ``age``, ``sacc``, ...), ``id`` and the particles table's numeric columns
  (and ``origin`` as a code, names in the field data ``origin_names``) as cell data.  When the selected
  samples fit in one bucket (at most ``bucket_rows``, default
  :data:`hemosph.io.export_ragged.BUCKET_ROWS`) that is one file, ``pathlines.vtp``; otherwise
  ``pathlines/pathlines_{k:04d}.vtp``, each holding whole particles in id order, tied together by
  ``pathlines.vtm`` (a VTK multiblock file ParaView and ``pyvista.read`` open as one dataset).

Columns whose schema field says ``vtk=False`` are left out.  Filters (:func:`hemosph.io.export_ragged.select`):
``t0`` / ``t1`` (frames and samples with ``t0 <= t <= t1``), ``ids`` / ``cohort`` (those particles in frames
and pathlines), ``kinds`` (frame particles of those kinds: samples carry no kind, so pathlines are not
filtered by kind), ``fields`` (the point- and cell-data arrays; positions and ``id`` always).

Memory is bounded independent of the store's size: one frame at a time (read by its step), and the samples
grouped by particle through :mod:`hemosph.io.export_ragged` (count per id, distribute into temporary
bucket files of whole trajectories, one bucket in memory at a time).  ``frames.pvd`` is written only when a
frame was, the pathlines only when there are selected samples; nothing to write at all raises
:class:`~hemosph.io.store.StoreError` and creates nothing.  pyvista is imported inside :func:`write_vtk`
(no display needed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pandas as pd
import pyarrow as pa

from hemosph.config import fields as particle_fields
from hemosph.config.kinds import KIND_NAMES
from hemosph.io import export_ragged as rg
from hemosph.io.store import Store, StoreError

__all__ = ["write_vtk", "VtkFiles", "ORIGIN_CODES"]

ORIGIN_CODES = {"initial": 0, "inlet": 1, "outlet": 2}


@dataclass(frozen=True)
class VtkFiles:
    """What :func:`write_vtk` wrote: the folder, ``frames.pvd`` (None without frames) and the number of frame
    files, the pathlines (``pathlines.vtp`` or ``pathlines.vtm``; None without samples) and, then, why they
    were not written, and the number of pathline pieces."""

    out: Path
    pvd: Path | None
    n_frames: int
    pathlines: Path | None
    no_pathlines: str | None = None
    n_pieces: int = 0


def _vtk(column: str) -> bool:
    """Whether the column is written: the schema's ``vtk`` flag (columns it does not know: yes)."""
    f = particle_fields.BY_NAME.get(column)
    return f is None or f.vtk


def _kind_codes(kind) -> np.ndarray:
    return pd.Categorical(pd.Series(kind).astype(str), categories=list(KIND_NAMES)).codes.astype(np.int8)


def _numeric(values: pd.Series) -> np.ndarray | None:
    if pd.api.types.is_bool_dtype(values.dtype):
        return values.to_numpy(np.int8)
    if pd.api.types.is_integer_dtype(values.dtype):
        return values.to_numpy()
    if pd.api.types.is_numeric_dtype(values.dtype):
        return values.to_numpy(np.float64, na_value=np.nan)
    return None


def _arrow_numeric(col: pa.ChunkedArray) -> np.ndarray | None:
    t = col.type
    if pa.types.is_boolean(t):
        return col.to_numpy(zero_copy_only=False).astype(np.int8)
    if pa.types.is_integer(t):
        if col.null_count:
            col = pa.compute.fill_null(col, -1)
        return col.to_numpy(zero_copy_only=False)
    if pa.types.is_floating(t):
        return col.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    return None


def _xyz(x, y) -> np.ndarray:
    pts = np.zeros((len(x), 3))
    pts[:, 0] = x
    pts[:, 1] = y
    return pts


def _write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, file in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(file)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def _write_vtm(path: Path, files: list[str]) -> None:
    lines = ['<?xml version="1.0"?>', '<VTKFile type="vtkMultiBlockDataSet" version="1.0" '
             'byte_order="LittleEndian">', "  <vtkMultiBlockDataSet>"]
    for k, file in enumerate(files):
        lines.append(f'    <DataSet index="{k}" name="pathlines_{k:04d}" file={quoteattr(file)}/>')
    lines += ["  </vtkMultiBlockDataSet>", "</VTKFile>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def _wanted(col: str, sel: rg.Selection) -> bool:
    return _vtk(col) and (sel.fields is None or col in sel.fields or col == "id")


def _frame_mesh(pv, df: pd.DataFrame, sel: rg.Selection, t: float, step: int):
    mesh = pv.PolyData(_xyz(df["x"].to_numpy(np.float64), df["y"].to_numpy(np.float64)))
    for col in df.columns:
        if col in ("step", "t") or not _wanted(col, sel):
            continue
        if col == "kind":
            mesh.point_data["kind"] = _kind_codes(df["kind"])
            continue
        arr = _numeric(df[col])
        if arr is not None:
            mesh.point_data[col] = arr
    if {"u", "v"} <= set(df.columns) and (sel.fields is None or "velocity" in sel.fields):
        vel = np.zeros((len(df), 3))
        vel[:, 0], vel[:, 1] = df["u"].to_numpy(np.float64), df["v"].to_numpy(np.float64)
        mesh.point_data["velocity"] = vel
    mesh.field_data["kind_names"] = list(KIND_NAMES)
    mesh.field_data["time"] = np.array([float(t)])
    mesh.field_data["step"] = np.array([int(step)], dtype=np.int64)
    return mesh


def _particle_cells(store: Store, uid: np.ndarray, sel: rg.Selection) -> dict[str, np.ndarray]:
    parts = store.particles()
    if parts.empty or "id" not in parts.columns:
        return {}
    parts = parts.drop_duplicates("id", keep="last").set_index("id")
    out = {}
    for col in parts.columns:
        if not isinstance(col, str) or not _wanted(col, sel) or not rg.SAFE_NAME.match(col):
            continue
        s = parts[col].reindex(uid)
        if pd.api.types.is_bool_dtype(parts[col].dtype):
            out[col] = s.fillna(False).to_numpy(np.int8)
        elif pd.api.types.is_integer_dtype(parts[col].dtype):
            out[col] = s.fillna(-1).to_numpy(np.int64)
        elif pd.api.types.is_numeric_dtype(parts[col].dtype):
            out[col] = s.to_numpy(np.float64, na_value=np.nan)
        elif col == "origin":
            out[col] = np.array([ORIGIN_CODES.get(v, -1) for v in s.astype(object)], dtype=np.int8)
    return out


def _pathline_mesh(pv, b: rg.Bucket, sel: rg.Selection, cells: dict[str, np.ndarray], first: int):
    tbl = b.table
    n, m = tbl.num_rows, b.ids.size
    lines = np.empty(n + m, dtype=np.int64)
    header = np.cumsum(b.counts) - b.counts + np.arange(m)
    is_header = np.zeros(lines.size, bool)
    is_header[header] = True
    lines[header] = b.counts
    lines[~is_header] = np.arange(n)
    mesh = pv.PolyData(_xyz(tbl.column("x").to_numpy(zero_copy_only=False),
                            tbl.column("y").to_numpy(zero_copy_only=False)), lines=lines)
    for col in tbl.column_names:
        if not _wanted(col, sel):
            continue
        arr = _arrow_numeric(tbl.column(col))
        if arr is not None:
            mesh.point_data[col] = arr
    mesh.cell_data["id"] = b.ids
    for col, arr in cells.items():
        mesh.cell_data[col if col != "id" else "particle_id"] = arr[first:first + m]
    if "origin" in cells:
        mesh.field_data["origin_names"] = list(ORIGIN_CODES)
    return mesh


def write_vtk(store, out_dir, *, t0=None, t1=None, ids=None, cohort=None, kinds=None, fields=None,
              progress: bool = False, bucket_rows: int = rg.BUCKET_ROWS, batch_rows: int = rg.BATCH_ROWS,
              tmp_dir=None) -> VtkFiles:
    """Write the VTK files of a store under ``out_dir`` (see the module docstring) and say what was written."""
    st = store if isinstance(store, Store) else Store(store)
    out = Path(out_dir)
    sel = rg.select(st, t0=t0, t1=t1, ids=ids, cohort=cohort, kinds=kinds, fields=fields,
                    field_tables=("frames", "samples", "particles"))
    frames = st.frames()
    if sel.t0 is not None:
        frames = frames[frames["t"] >= sel.t0]
    if sel.t1 is not None:
        frames = frames[frames["t"] <= sel.t1]
    no_pathlines, p = None, None
    if not st.part_paths("samples"):
        no_pathlines = str(st._no_samples())
    else:
        cols = [c for c in st.schema("samples").names if c in ("x", "y", "step") or _wanted(c, sel)]
        p = rg.plan(st, sel, cols, batch_rows=batch_rows, progress=progress)
        if p.n_obs == 0:
            no_pathlines = f"store {st.path} has no samples with {sel.describe()}"
    if frames.empty and (p is None or p.n_obs == 0):
        what = "no frames" if st.frames().empty else f"no frames with {sel.describe()}"
        raise StoreError(f"nothing to export: store {st.path} has {what}, and {no_pathlines}")
    import pyvista as pv

    entries = []
    frame_cols = None if sel.fields is None else list(dict.fromkeys(
        ["id", "kind", "x", "y", *sel.fields, *(("u", "v") if "velocity" in sel.fields else ())]))
    bar = rg.progress_bar(progress, len(frames), "frames", unit="frame")
    try:
        for step, t in frames.itertuples(index=False):
            df = st.frame(int(step), columns=frame_cols)
            if sel.ids is not None:
                df = df[df["id"].isin(sel.ids)]
            if sel.kinds is not None and "kind" in df.columns:
                df = df[df["kind"].astype(str).isin(sel.kinds)]
            bar.update(1)
            if df.empty:
                continue
            rel = f"frames/frame_{int(step):010d}.vtp"
            (out / "frames").mkdir(parents=True, exist_ok=True)
            _frame_mesh(pv, df.reset_index(drop=True), sel, t, step).save(out / rel, binary=True)
            entries.append((float(t), rel))
    finally:
        bar.close()
    pvd = None
    if entries:
        pvd = out / "frames.pvd"
        _write_pvd(pvd, entries)

    pathlines, pieces = None, []
    if p is not None and p.n_obs:
        cells = _particle_cells(st, p.ids, sel)
        bar = None  # opened with the first bucket, once the distributing pass's bar is done
        first = 0
        try:
            out.mkdir(parents=True, exist_ok=True)
            for b in rg.buckets(st, p, bucket_rows=bucket_rows, batch_rows=batch_rows,
                                tmp_dir=out if tmp_dir is None else tmp_dir, progress=progress):
                if bar is None:
                    bar = rg.progress_bar(progress, p.n_obs, "pathlines")
                mesh = _pathline_mesh(pv, b, sel, cells, first)
                first += b.ids.size
                if b.index == 0 and b.table.num_rows == p.n_obs:
                    pathlines = out / "pathlines.vtp"
                    mesh.save(pathlines, binary=True)
                else:
                    rel = f"pathlines/pathlines_{b.index:04d}.vtp"
                    (out / "pathlines").mkdir(exist_ok=True)
                    mesh.save(out / rel, binary=True)
                    pieces.append(rel)
                del mesh
                bar.update(b.table.num_rows)
        finally:
            if bar is not None:
                bar.close()
        if pieces:
            pathlines = out / "pathlines.vtm"
            _write_vtm(pathlines, pieces)
    elif no_pathlines is None:
        no_pathlines = f"store {st.path} has no sample rows"
    if entries == [] and pathlines is None:
        raise StoreError(f"nothing to export: store {st.path} has no frame particles with {sel.describe()}, and "
                         f"{no_pathlines}")
    return VtkFiles(out, pvd, len(entries), pathlines, no_pathlines, len(pieces) or (1 if pathlines else 0))
