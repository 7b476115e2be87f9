"""The tracked-particle samples grouped by trajectory in bounded memory: the engine under the CF and VTK exports.

Contract
--------
A store's samples parts are time-ordered (each part holds the samples of a span of steps, sorted by
``(id, step)``), while a trajectory file (CF contiguous ragged array, VTK polylines) wants every particle's
samples together, in time order, particles one after another by id.  :func:`plan` and :func:`buckets` get
there without ever holding more than a fixed number of rows, whatever the size of the store:

1. **count** (:func:`plan`): every samples part, one after another, in batches of at most ``batch_rows`` rows
   of its ``id`` column (plus ``t`` when a time window is asked), counts the selected samples of each id.
   The result is one row per selected trajectory: sorted ids, counts, and the offset of each trajectory in
   the output's ``obs`` dimension (``start = cumsum(count) - count``).
2. **distribute** (:func:`buckets`): the trajectories are cut, in id order, into buckets of at most
   ``bucket_rows`` samples (a single trajectory longer than that is a bucket of its own).  Each part is read
   again in batches; a batch's rows (sorted by id when they are not already) are split by bucket and
   appended to that bucket's temporary Arrow IPC file (lz4) in a hidden folder next to the output, which is
   removed when the export ends, failed or not.
3. **emit**: bucket by bucket, its file is read back (at most ``bucket_rows`` rows, plus one trajectory's
   overshoot), sorted by ``(id, step)`` and handed to the writer with its trajectories' ids, counts and
   first ``obs`` index: a contiguous slice of the output, written in one go.  A bucket whose rows do not add
   up to the counts of pass 1 raises :class:`~hemosph.io.store.StoreError`.

When everything selected fits in one bucket, step 2 keeps the rows in memory instead (they are at most
``bucket_rows``).  Memory is therefore O(``bucket_rows`` x columns + ``batch_rows`` x columns + the number of
trajectories), independent of the number of samples; the temporary files take about the selected samples'
size on disk (at most :func:`max_buckets` of them are open at once, :data:`MAX_BUCKETS` or a quarter of the
open-files limit: beyond that many times ``bucket_rows`` selected samples the buckets grow).  Each part is
checked against its digest (:meth:`~hemosph.io.store.Store.part_paths`) and read through :func:`part_batches`
alone, never through a whole-table reader.

:class:`Selection` is what an export is asked for: a time window ``[t0, t1]`` (inclusive), particle ids
(already resolved from ``--ids`` / ``--cohort``), kinds (frames only: samples carry no kind) and fields
(the data columns to write; ``None``: all).  No name read from the store is used as a path: the temporary
files are numbered.
"""

from __future__ import annotations

import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pads

from hemosph.io.store import Store, StoreError

__all__ = ["ExportError", "Selection", "select", "Plan", "Bucket", "plan", "buckets", "part_batches",
           "progress_bar", "BATCH_ROWS", "BUCKET_ROWS", "MAX_BUCKETS", "SAFE_NAME", "COHORTS"]

BATCH_ROWS = 131_072  # rows per batch read from a part
BUCKET_ROWS = 250_000  # samples per bucket: one contiguous slice of the output held in memory at a time
MAX_BUCKETS = 1024  # temporary bucket files open at once, at most (more selected samples: larger buckets)
SAFE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")  # store column names an export writes as variables


class ExportError(StoreError):
    """An export asked for something the store cannot give (the message names the option)."""


@dataclass(frozen=True)
class Selection:
    """What to export (see the module docstring); ``ids`` sorted unique int64 or None (all)."""

    t0: float | None = None
    t1: float | None = None
    ids: np.ndarray | None = None
    kinds: tuple[str, ...] | None = None
    fields: tuple[str, ...] | None = None

    def sample_filter(self) -> pc.Expression | None:
        """The row filter on samples (time window, ids); None when nothing is filtered."""
        expr = None
        for e in ((pc.field("t") >= self.t0) if self.t0 is not None else None,
                  (pc.field("t") <= self.t1) if self.t1 is not None else None,
                  pc.field("id").isin(pa.array(self.ids, pa.int64())) if self.ids is not None else None):
            if e is not None:
                expr = e if expr is None else expr & e
        return expr

    def describe(self) -> str:
        out = []
        if self.t0 is not None or self.t1 is not None:
            out.append(f"t in [{'-inf' if self.t0 is None else f'{self.t0:g}'}, "
                       f"{'inf' if self.t1 is None else f'{self.t1:g}'}] s")
        if self.ids is not None:
            out.append(f"{self.ids.size} ids")
        if self.kinds is not None:
            out.append(f"kinds {','.join(self.kinds)}")
        if self.fields is not None:
            out.append(f"fields {','.join(self.fields)}")
        return "; ".join(out) or "everything"


class _NoBar:
    def update(self, n=1):
        pass

    def close(self):
        pass


def progress_bar(progress: bool, total: int, desc: str, unit: str = "rows"):
    """A tqdm bar on stderr (or a stand-in that shows nothing when ``progress`` is False)."""
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, file=sys.stderr, dynamic_ncols=True)


def part_batches(store: Store, path: Path, columns: list[str], filter=None, batch_rows: int = BATCH_ROWS,
                 schema: pa.Schema | None = None) -> Iterator[pa.RecordBatch]:
    """The rows of one samples part (``columns``, missing ones as nulls, rows passing ``filter``) in batches of
    at most ``batch_rows`` rows; ``schema``: the samples' unified schema (default: asked of the store).  The
    only way the exports read samples."""
    store.check_part(path)
    schema = store.schema("samples") if schema is None else schema
    ds = pads.dataset(str(path), format="parquet", schema=schema)
    scanner = ds.scanner(columns=columns, filter=filter, batch_size=batch_rows, batch_readahead=1,
                         fragment_readahead=1)
    for b in scanner.to_batches():
        if b.num_rows:
            yield b


def _part_rows(store: Store, paths: list[Path]) -> int:
    return int(sum(store._part_meta(p)[0].num_rows for p in paths))


def _merge_counts(uid: np.ndarray, counts: np.ndarray, u: np.ndarray, c: np.ndarray):
    if uid.size:
        idx = np.minimum(np.searchsorted(uid, u), uid.size - 1)
        if np.array_equal(uid[idx], u):  # every id seen before: add in place
            counts[idx] += c
            return uid, counts
    allid = np.concatenate([uid, u])
    m, inv = np.unique(allid, return_inverse=True)
    out = np.zeros(m.size, np.int64)
    np.add.at(out, inv, np.concatenate([counts, c]))
    return m, out


@dataclass
class Plan:
    """Pass 1's result: the selected trajectories (sorted ids, sample counts, first obs index) and the
    samples parts they come from."""

    ids: np.ndarray
    counts: np.ndarray
    starts: np.ndarray
    paths: list[Path]
    columns: list[str]
    filter: pc.Expression | None
    store_rows: int
    schema: pa.Schema

    @property
    def n_obs(self) -> int:
        return int(self.counts.sum())


def plan(store: Store, sel: Selection, columns: list[str], *, batch_rows: int = BATCH_ROWS,
         progress: bool = False) -> Plan:
    """Pass 1 (see the module docstring): count the selected samples of each id, part by part.  ``columns``
    are the samples columns the writer will want (``id`` is added)."""
    paths = store.part_paths("samples")
    filt = sel.sample_filter()
    need = ["id"] + (["t"] if sel.t0 is not None or sel.t1 is not None else [])
    rows = _part_rows(store, paths)
    schema = store.schema("samples")
    uid, counts = np.zeros(0, np.int64), np.zeros(0, np.int64)
    bar = progress_bar(progress, rows, "count")
    try:
        for path in paths:
            for b in part_batches(store, path, need, filt, batch_rows, schema):
                ids = b.column(0).to_numpy(zero_copy_only=False).astype(np.int64, copy=False)
                u, c = np.unique(ids, return_counts=True)
                uid, counts = _merge_counts(uid, counts, u, c.astype(np.int64))
            bar.update(store._part_meta(path)[0].num_rows)
    finally:
        bar.close()
    cols = ["id"] + [c for c in columns if c != "id"]
    return Plan(uid, counts, np.cumsum(counts) - counts, paths, cols, filt, rows, schema)


@dataclass
class Bucket:
    """One contiguous slice of the output: trajectories ``ids`` (with ``counts``) starting at obs index
    ``start``; ``table`` their samples sorted by (id, step)."""

    index: int
    ids: np.ndarray
    counts: np.ndarray
    start: int
    table: pa.Table


def max_buckets() -> int:
    """How many bucket files may be open at once: :data:`MAX_BUCKETS`, or a quarter of the process's limit
    on open files where that is lower (at least 16)."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):
        return 256
    if soft == resource.RLIM_INFINITY or soft <= 0:
        return MAX_BUCKETS
    return max(16, min(MAX_BUCKETS, soft // 4))


def _bounds(counts: np.ndarray, bucket_rows: int) -> list[tuple[int, int]]:
    cum = np.cumsum(counts)
    out, start = [], 0
    while start < counts.size:
        before = cum[start] - counts[start]
        end = max(start + 1, int(np.searchsorted(cum, before + bucket_rows, side="right")))
        out.append((start, end))
        start = end
    return out


def _sort_key(tbl: pa.Table) -> np.ndarray:
    ids = tbl.column("id").to_numpy(zero_copy_only=False)
    second = "step" if "step" in tbl.column_names else ("t" if "t" in tbl.column_names else None)
    if second is None:
        return np.argsort(ids, kind="stable")
    return np.lexsort((tbl.column(second).to_numpy(zero_copy_only=False), ids))


def _sorted_by_id(batch: pa.RecordBatch) -> tuple[pa.RecordBatch, np.ndarray]:
    ids = batch.column(0).to_numpy(zero_copy_only=False).astype(np.int64, copy=False)
    if ids.size > 1 and np.any(ids[1:] < ids[:-1]):
        order = np.argsort(ids, kind="stable")
        return batch.take(pa.array(order)), ids[order]
    return batch, ids


def buckets(store: Store, p: Plan, *, bucket_rows: int = BUCKET_ROWS, batch_rows: int = BATCH_ROWS,
            tmp_dir: Path | None = None, progress: bool = False) -> Iterator[Bucket]:
    """Passes 2 and 3 (see the module docstring): the selected samples bucket by bucket, in id order."""
    if p.ids.size == 0:
        return
    bucket_rows = max(1, int(bucket_rows), -(-p.n_obs // max_buckets()))
    bounds = _bounds(p.counts, bucket_rows)
    first_ids = p.ids[[a for a, _ in bounds]]
    if len(bounds) == 1:  # everything fits in one bucket: keep it in memory
        batches = []
        bar = progress_bar(progress, p.store_rows, "read")
        try:
            for path in p.paths:
                batches += list(part_batches(store, path, p.columns, p.filter, batch_rows, p.schema))
                bar.update(store._part_meta(path)[0].num_rows)
        finally:
            bar.close()
        yield _emit(0, bounds[0], p, pa.Table.from_batches(batches) if batches else None)
        return
    tmp = Path(tempfile.mkdtemp(prefix=".hemosph-export-", dir=tmp_dir))
    writers: dict[int, pa.ipc.RecordBatchStreamWriter] = {}
    sinks = {}
    options = pa.ipc.IpcWriteOptions(compression="lz4")
    try:
        bar = progress_bar(progress, p.store_rows, "sort")
        try:
            for path in p.paths:
                for b in part_batches(store, path, p.columns, p.filter, batch_rows, p.schema):
                    b, ids = _sorted_by_id(b)
                    cut = np.searchsorted(ids, first_ids, side="left")
                    cut = np.append(cut, ids.size)
                    for k in np.flatnonzero(cut[1:] > cut[:-1]):
                        lo, hi = int(cut[k]), int(cut[k + 1])
                        if k not in writers:
                            sinks[k] = pa.OSFile(str(tmp / f"bucket-{k:06d}.arrow"), "wb")
                            writers[k] = pa.ipc.new_stream(sinks[k], b.schema, options=options)
                        writers[k].write_batch(b.slice(lo, hi - lo))
                bar.update(store._part_meta(path)[0].num_rows)
        finally:
            bar.close()
            for k in list(writers):
                writers.pop(k).close()
                sinks.pop(k).close()
        for k, bound in enumerate(bounds):
            f = tmp / f"bucket-{k:06d}.arrow"
            tbl = None
            if f.exists():
                with pa.OSFile(str(f), "rb") as src:
                    tbl = pa.ipc.open_stream(src).read_all()
                f.unlink()
            yield _emit(k, bound, p, tbl)
    finally:
        for k in list(writers):
            writers.pop(k).close()
            sinks.pop(k).close()
        shutil.rmtree(tmp, ignore_errors=True)


def _emit(k: int, bound: tuple[int, int], p: Plan, tbl: pa.Table | None) -> Bucket:
    a, b = bound
    want = int(p.counts[a:b].sum())
    got = 0 if tbl is None else tbl.num_rows
    if got != want:
        raise StoreError(f"samples changed while they were exported: {got} rows for ids {p.ids[a]}..{p.ids[b - 1]}, "
                         f"{want} counted")
    tbl = tbl.take(pa.array(_sort_key(tbl))).combine_chunks()
    ids = tbl.column("id").to_numpy(zero_copy_only=False)
    expect = np.repeat(p.ids[a:b], p.counts[a:b])
    if not np.array_equal(ids, expect):
        raise StoreError("samples changed while they were exported: the ids of a bucket do not match the count")
    return Bucket(k, p.ids[a:b], p.counts[a:b], int(p.starts[a]), tbl)


COHORTS = ("initial", "inlet", "outlet")  # the particles table's origins: where a particle came from


def _parse_list(value) -> list[str] | None:
    if value is None:
        return None
    items = value.split(",") if isinstance(value, str) else list(value)
    return [str(v).strip() for v in items if str(v).strip()]


def select(store: Store, *, t0=None, t1=None, ids=None, cohort=None, kinds=None, fields=None,
           field_tables: tuple[str, ...] = ("samples",)) -> Selection:
    """Check and resolve an export's options into a :class:`Selection`.

    ``ids``: ints or a comma-separated string; ``cohort``: a particles-table origin (:data:`COHORTS`), turned
    into the ids of that origin (ANDed with ``ids``); ``kinds``: names of
    :data:`hemosph.config.kinds.KIND_NAMES`; ``fields``: columns of the tables ``field_tables`` of this store.
    Anything unknown raises :class:`ExportError` naming the option (``--t0``, ``--ids``, ``--cohort``,
    ``--kinds``, ``--fields``) and what exists."""
    from hemosph.config.kinds import KIND_NAMES

    t0 = None if t0 is None else float(t0)
    t1 = None if t1 is None else float(t1)
    for name, v in (("--t0", t0), ("--t1", t1)):
        if v is not None and not np.isfinite(v):
            raise ExportError(f"{name} must be a finite time in s, got {v}")
    if t0 is not None and t1 is not None and t1 < t0:
        raise ExportError(f"--t1 ({t1:g} s) is before --t0 ({t0:g} s)")
    id_arr = None
    if ids is not None:
        try:
            id_arr = np.unique(np.asarray([int(i) for i in _parse_list(ids)], dtype=np.int64))
        except (TypeError, ValueError, OverflowError):
            raise ExportError(f"--ids must be comma-separated integer particle ids, got {ids!r}") from None
        if id_arr.size == 0:
            raise ExportError("--ids names no particle id")
    if cohort is not None:
        if cohort not in COHORTS:
            raise ExportError(f"unknown --cohort {cohort!r}: one of {', '.join(COHORTS)} (the particles table's "
                              "origin)")
        parts = store.particles()
        if parts.empty or not {"id", "origin"} <= set(parts.columns):
            raise ExportError(f"--cohort {cohort}: store {store.path} has no particles table with an origin column")
        c_ids = np.unique(parts.loc[parts["origin"].astype(str) == cohort, "id"].to_numpy(np.int64))
        id_arr = c_ids if id_arr is None else np.intersect1d(id_arr, c_ids)
    kind_list = _parse_list(kinds)
    if kind_list is not None:
        bad = [k for k in kind_list if k not in KIND_NAMES]
        if bad or not kind_list:
            raise ExportError(f"unknown --kinds {', '.join(bad) or repr(kinds)}: kinds are {', '.join(KIND_NAMES)}")
    field_list = _parse_list(fields)
    if field_list is not None:
        have = {t: [n for n in store.schema(t).names if n != "id"] for t in field_tables}
        known = {n for names in have.values() for n in names}
        if "velocity" in known or ("frames" in have and {"u", "v"} <= set(have["frames"])):
            known.add("velocity")
        bad = [f for f in field_list if f not in known]
        if bad or not field_list:
            what = "; ".join(f"its {t}: {', '.join(n) or 'none'}" for t, n in have.items())
            raise ExportError(f"unknown --fields {', '.join(bad) or repr(fields)} for store {store.path} ({what})")
    return Selection(t0, t1, id_arr, None if kind_list is None else tuple(kind_list),
                     None if field_list is None else tuple(field_list))
