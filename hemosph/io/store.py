"""The tracked-particle store: a run directory written by :class:`Recorder`, read by :class:`Store`.

Contract
--------
A run directory ``RUN`` holds::

    RUN/
      scene.toml        the resolved scene text, exactly as run
      geometry.json     the geometry record: outline, openings and their laws (hemosph.io.geometry)
      manifest.json     the index of everything committed (see below)
      run.log           the run's plain-text log (hemosph.app.runlog; not a part: no digest)
      frames/           part-{s0:010d}-{s1:010d}.parquet: full snapshots, rows sorted by (step, id)
      samples/          tracked particles, long format, rows sorted by (id, step)
      particles/        per-particle records
      events/           event records
      globals/          one row per output: step, t, dt and any scalar columns the caller gives
      checkpoints/      ckpt-{step:010d}.npz: restartable solver state

* ``manifest.json`` holds ``schema_version`` (:data:`SCHEMA_VERSION`), ``units`` (column -> SI unit),
  ``hemosph_version``, ``created`` (ISO time), ``parts`` ({table: [part file names]}), ``frames``
  ([[step, t], ...] of committed frames, increasing step), ``last_committed_step`` (highest step held
  by any committed part, or null), ``last_checkpoint`` (file name or null), ``status`` ("running",
  "finished", "failed" or "interrupted"; a killed run stays "running"), ``message`` (str or null),
  ``meta`` (the caller's free dict), ``digests`` ({"<table>/<part>" or "checkpoints/<ckpt>": {size, sha256}}
  of every committed part and checkpoint; absent in stores written before digests, whose files read as
  "unverified") and, once :meth:`Recorder.write_geometry` has written it, ``geometry`` (the file name of the
  geometry record, ``geometry.json``).
* Integrity: a part's or checkpoint's digest is taken from the fsync'd file and enters the manifest with
  it.  Every reader checks a part before reading it (:meth:`Store.check_part`: missing, truncated, digest
  mismatch raise :class:`StoreError` naming the file; a file verified before in this process and unchanged in
  size, mtime, inode and ctime is not hashed again); :func:`read_checkpoint` checks the checkpoint it loads;
  :func:`verify_store` (``hemosph store verify``) hashes everything; a resuming :class:`Recorder` continues
  from the newest good checkpoint whose rewind keeps only good parts, or refuses before touching the store.
* One writer: a Recorder (and :func:`compact` into its output) holds ``RUN/writer.lock`` (:class:`WriterLock`:
  O_CREAT | O_EXCL, holding pid, host and start time) until it closes, failed closes included; a second writer
  is refused (:class:`StoreLocked`), a lock left by a dead process on this host is taken over with a warning.
* The store is self-contained: its readers (:class:`Store`, the exports, the analysis) take the domain and
  the openings from the geometry record (:meth:`Store.geometry`), never from the geometry builder or the
  solver.  A store without a record (written before it existed) is read from its scene.toml
  (:func:`hemosph.io.geometry.from_scene`); what that cannot tell raises
  :class:`~hemosph.io.geometry.GeometryMissing` naming it.
* Only what the manifest lists exists.  A part is written to a hidden temp file in its table folder,
  fsync'd and renamed to its final name; the manifest is then replaced atomically (hidden temp file,
  fsync, ``os.replace``, fsync of the directory).  A crash therefore leaves at worst orphan parts or
  hidden temp files, which readers never look at.  An exception inside a flush (the SystemExit of the
  CLI's SIGTERM handler, a KeyboardInterrupt) leaves its rows either listed or still buffered for
  :meth:`Recorder.close` to commit, never both (tests/test_kill_resume.py).
* Parts are Parquet with zstd compression.  A part's name carries the first and last step of its rows
  (tables without a ``step`` column use ``part-seq{n:06d}.parquet``).  Parts of one table may differ
  in columns; readers fill missing ones with nulls.
* ``kind`` arrives as int8 codes of :data:`hemosph.setup.particles.KIND_NAMES` and is stored as a
  dictionary-encoded string column, so readers see strings (a pandas Categorical).
* Parts of the long tables (``samples``, ``particles``, ``events``, ...) are written in row groups of at
  most :data:`ROW_GROUP_ROWS` rows (``Recorder(row_group_rows=...)``); as each part is sorted by
  ``(id, step)``, the Parquet min/max statistics of ``id`` then let :meth:`Store.history` read only the
  row groups that can hold the asked ids.  Frames keep about one frame per row group.
* Readers: :meth:`Store.history` (one or a few particles, row-group selective, :attr:`Store.last_read`
  says what was read), :meth:`Store.samples` (columns, filters), :meth:`Store.dataset` (a
  ``pyarrow.dataset`` over a table's committed parts: the entry point for DuckDB, Dask, Polars) and
  :meth:`Store.part_paths`; :func:`compact` copies a store with its samples sorted by id.
* Checkpoints are written right after a flush, so every committed part lies wholly at or before the
  newest checkpoint's step or wholly after it; :meth:`Recorder.rewind` relies on that to drop what a
  restarted run will record again.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import os
import re
import shutil
import socket
import stat as stat_mod
import sys
import warnings
import zipfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from hemosph.config import fields as particle_fields
from hemosph.config.kinds import KIND_NAMES
from hemosph.io import geometry

SCHEMA_VERSION = 1
ROW_GROUP_ROWS = 65_536  # rows per Parquet row group in the long tables (selective id statistics)
COMPACT_PART_ROWS = 2_000_000  # rows per samples part written by compact()

TABLES = ("frames", "samples", "particles", "events", "globals")
STATUSES = ("running", "finished", "failed", "interrupted")
# the per-particle columns come from the schema (hemosph.config.fields): the columns every frame must have
# (the store adds step and t), and the units of every per-particle column
FRAME_COLUMNS = tuple(f.name for f in particle_fields.frame_fields())
# units of the tracked-particle tables (samples, particles, events) as the solver records them; readers and
# exporters fall back on these for columns the manifest's ``units`` does not name
SAMPLE_UNITS = dict(particle_fields.UNITS)
# the manifest's ``units`` of a new store: the clock, then every per-particle column
DEFAULT_UNITS = {"t": "s", "dt": "s", **SAMPLE_UNITS}

_MANIFEST = "manifest.json"
_SCENE = "scene.toml"
_CKPT_DIR = "checkpoints"
_CKPT_META = "__meta__"
_LOCK = "writer.lock"  # the one writer's lock file in the run directory (pid, host, start time)
DIGEST = "sha256"  # the digest of every part and checkpoint recorded in the manifest's ``digests``
_HEX_RE = re.compile(r"^[0-9a-f]{64}$")
_PART_RE = re.compile(r"^part-(\d+)-(\d+)(?:-\d+)?\.parquet$")
_CKPT_RE = re.compile(r"^ckpt-(\d+)\.npz$")
_TABLE_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_KIND_DICT = pa.array(KIND_NAMES, type=pa.string())


# ----------------------------------------------------------------------------------------- file helpers
def _fsync_dir(path: Path) -> None:
    if os.name == "nt":  # directories cannot be opened for fsync on Windows
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


def _commit_tmp(tmp: Path, path: Path) -> None:
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = _tmp_name(path)
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    _commit_tmp(tmp, path)


def _manifest_text(manifest: dict) -> str:
    return json.dumps(manifest, indent=1) + "\n"


def _hemosph_version() -> str:
    try:
        from importlib.metadata import version

        return version("hemosph")
    except Exception:
        return "unknown"


_PART_NAME_RE = re.compile(r"^part-(?:\d+-\d+(?:-\d+)?|seq\d+)\.parquet$")


RUN_LOG = "run.log"  # the run's plain-text log (written by hemosph.app.runlog; not a part, no digest)


class StoreError(ValueError):
    """A run directory that fails its checks (the message names the file)."""


# ------------------------------------------------------------------------------------------ integrity
# A digest per committed file in the manifest's ``digests``: {"<table>/<part>" or "checkpoints/<ckpt>":
# {"size": bytes, "sha256": hex}}, recorded after the file is fsync'd and renamed and before the manifest lists it.
# Stores written before digests existed have none: their files are "unverified" (read, never refused for that).
_CHUNK = 1 << 20
_VERIFIED: dict[str, tuple] = {}  # absolute path -> (size, mtime_ns, ino, ctime_ns, digest) of a verified file
_VERIFIED_MAX = 200_000


def _stat_key(st: os.stat_result) -> tuple:
    return st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns


def _file_digest(path: Path) -> dict:
    """{"size", "sha256"} of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
            size += len(chunk)
    return {"size": size, DIGEST: h.hexdigest()}


def _remember_verified(path: Path, digest: dict) -> None:
    """Note ``path`` as holding ``digest`` (as it is now on disk), so readers in this process need not hash it."""
    if len(_VERIFIED) > _VERIFIED_MAX:
        _VERIFIED.clear()
    try:
        _VERIFIED[os.path.abspath(path)] = (*_stat_key(path.stat()), digest[DIGEST])
    except OSError:
        pass


def file_problem(path: Path, expect: dict | None, *, cached: bool = True, content: bool = True) -> str | None:
    """What is wrong with the committed file ``path`` against its recorded digest ``expect`` (None: nothing):
    ``missing``, ``truncated (...)``, ``size changed (...)``, ``digest mismatch (...)`` or ``unreadable (...)``.
    A file without a recorded digest (``expect`` None) is only checked to exist.  ``cached``: a file verified
    before in this process whose size, mtime, inode and ctime are unchanged is not hashed again; ``content=False``
    checks the size only."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return "missing"
    except OSError as e:
        return f"unreadable ({e.strerror or e})"
    if not stat_mod.S_ISREG(st.st_mode):
        return "not a regular file"
    if expect is None:
        return None
    size = expect["size"]
    if st.st_size != size:
        if st.st_size < size:
            return f"truncated ({st.st_size} of {size} bytes)"
        return f"size changed ({st.st_size} bytes, {size} recorded)"
    if not content:
        return None
    key = os.path.abspath(path)
    if cached and _VERIFIED.get(key) == (*_stat_key(st), expect[DIGEST]):
        return None
    try:
        got = _file_digest(path)
    except OSError as e:
        return f"unreadable ({e.strerror or e})"
    if got[DIGEST] != expect[DIGEST] or got["size"] != size:
        return f"digest mismatch ({DIGEST} {got[DIGEST][:16]}..., {expect[DIGEST][:16]}... recorded)"
    _remember_verified(path, got)
    return None


def _digest_key(folder: str, name: str) -> str:
    return f"{folder}/{name}"


# ----------------------------------------------------------------------------------------------- lock
class StoreLocked(StoreError):
    """Another writer holds the run directory's lock (the message names it)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except (OverflowError, ValueError):
        return False
    return True


def _process_start(pid: int) -> float | None:
    """When process ``pid`` started (Unix time), from /proc; None where that cannot be told."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _read_lock(path: Path) -> dict | None:
    """The holder recorded in a lock file ({pid, host, started, ...}); {} when unreadable; None when absent."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError):
        return {}
    try:
        holder = json.loads(text)
    except json.JSONDecodeError:
        return {}
    return holder if isinstance(holder, dict) else {}


def _describe_holder(holder: dict) -> str:
    if not holder:
        return "an unknown writer (the lock file is empty or unreadable)"
    return (f"pid {holder.get('pid')} on host {holder.get('host')!r} since {holder.get('started')}"
            + (f" ({holder['what']})" if holder.get("what") else ""))


class WriterLock:
    """The one-writer lock of a run directory: ``RUN/writer.lock``, created with O_CREAT | O_EXCL and holding
    the writer's pid, host and start time.  A second writer is refused (:class:`StoreLocked` naming the
    holder); a lock left by a process that is gone (same host, pid not alive) is taken over with a warning.
    Readers do not take it."""

    def __init__(self, run_dir, what: str = "writer"):
        self.path = Path(run_dir) / _LOCK
        self.what = what
        self.held = False

    def acquire(self) -> WriterLock:
        now = datetime.now(UTC)
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "started": now.isoformat(timespec="seconds"),
                "started_unix": now.timestamp(), "what": self.what}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = _read_lock(self.path)
                if holder is None:  # released meanwhile: try again
                    continue
                if not self._stale(holder):
                    raise StoreLocked(f"{self.path.parent} is being written by {_describe_holder(holder)}: one "
                                      f"writer at a time (lock {self.path}; remove it only if that writer is "
                                      "gone)") from None
                self._take_over(holder)
                continue
            try:
                os.write(fd, (json.dumps(mine) + "\n").encode())
                os.fsync(fd)
            finally:
                os.close(fd)
            self.held = True
            return self
        raise StoreLocked(f"{self.path.parent}: could not take the writer lock {self.path} (another writer keeps "
                          "taking it)")

    @staticmethod
    def _stale(holder: dict) -> bool:
        """A lock left by a process that is gone: same host, and the pid not alive or (where /proc tells)
        alive but started after the lock was taken (the pid reused, e.g. after a reboot).  A lock of another
        host (or an unreadable one) is never taken as stale."""
        pid = holder.get("pid")
        if not (isinstance(pid, int) and holder.get("host") == socket.gethostname() and pid != os.getpid()):
            return False
        if not _pid_alive(pid):
            return True
        taken, started = holder.get("started_unix"), _process_start(pid)
        return isinstance(taken, (int, float)) and started is not None and started > taken + 2.0

    def _take_over(self, holder: dict) -> None:
        """Remove a stale lock, guarded so that of two writers taking it over at once only one removes it
        (the other then finds the new holder's lock and is refused)."""
        guard = self.path.with_name(f".{self.path.name}.takeover")
        try:
            fd = os.open(guard, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:  # a guard left by a process killed inside the takeover: clear it after a minute
                if datetime.now().timestamp() - guard.stat().st_mtime > 60:
                    guard.unlink(missing_ok=True)
            except OSError:
                pass
            return
        try:
            os.close(fd)
            if _read_lock(self.path) == holder:  # still the stale holder's lock
                warnings.warn(f"{self.path}: taking over a stale writer lock of {_describe_holder(holder)} "
                              "(that process is gone)", stacklevel=4)
                self.path.unlink(missing_ok=True)
        finally:
            guard.unlink(missing_ok=True)

    def release(self) -> None:
        """Remove the lock if this process holds it (a second call does nothing)."""
        if not self.held:
            return
        self.held = False
        holder = _read_lock(self.path)
        if holder is not None and holder.get("pid") == os.getpid():
            self.path.unlink(missing_ok=True)


def lock_holder(run_dir) -> dict | None:
    """The holder of ``run_dir``'s writer lock ({pid, host, started, what}), or None when it is not locked."""
    return _read_lock(Path(run_dir) / _LOCK)


def list_checkpoints(run_dir) -> list[Path]:
    """The checkpoint files (ckpt-*.npz) in ``run_dir``'s checkpoints folder, oldest first."""
    return [p for _, p in _checkpoints(Path(run_dir))]


def load_manifest(path: Path) -> dict:
    """The manifest at ``path``, checked before anything is read, written or deleted by its names: valid JSON
    of the expected shape, table names plain, every part a plain ``part-*.parquet`` file name of this store's
    own pattern (no separators, no ``..``, not absolute) and the last checkpoint a ``ckpt-*.npz`` name.
    StoreError (a ValueError) naming the file and the offending entry otherwise (a run directory is untrusted input)."""
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise StoreError(f"{path}: not a readable hemosph manifest ({e})") from None
    if not isinstance(m, dict):
        raise StoreError(f"{path}: not a hemosph manifest (a JSON object expected)")
    for key, kind in (("parts", dict), ("frames", list)):
        if not isinstance(m.get(key), kind):
            raise StoreError(f"{path}: not a hemosph manifest ({key!r} missing or not a {kind.__name__})")
    for table, names in m["parts"].items():
        if not (isinstance(table, str) and _TABLE_RE.match(table)) or not isinstance(names, list):
            raise StoreError(f"{path}: bad table entry {table!r} in 'parts'")
        for name in names:
            if not (isinstance(name, str) and _PART_NAME_RE.match(name)):
                raise StoreError(f"{path}: part name {name!r} of table {table!r} is not a plain part file name of "
                                 "this store (part-*.parquet); refusing to read, write or delete by it")
    ck = m.get("last_checkpoint")
    if ck is not None and not (isinstance(ck, str) and _CKPT_RE.match(ck)):
        raise StoreError(f"{path}: last_checkpoint {ck!r} is not a plain checkpoint file name (ckpt-*.npz)")
    if not all(isinstance(f, list) and len(f) == 2 for f in m["frames"]):
        raise StoreError(f"{path}: bad 'frames' entries (expected [step, t] pairs)")
    digests = m.get("digests")
    if digests is not None:
        if not isinstance(digests, dict):
            raise StoreError(f"{path}: 'digests' is not a JSON object")
        for key, d in digests.items():
            folder, _, name = key.partition("/") if isinstance(key, str) else ("", "", "")
            plain = (_CKPT_RE.match(name) if folder == _CKPT_DIR else
                     _TABLE_RE.match(folder) and _PART_NAME_RE.match(name))
            if not plain:
                raise StoreError(f"{path}: digest entry {key!r} is not a plain <table>/part-*.parquet or "
                                 "checkpoints/ckpt-*.npz name")
            if not (isinstance(d, dict) and isinstance(d.get("size"), int) and d["size"] >= 0
                    and isinstance(d.get(DIGEST), str) and _HEX_RE.match(d[DIGEST])):
                raise StoreError(f"{path}: digest entry {key!r} is not {{size, {DIGEST}}}")
    m["digests"] = digests or {}  # none recorded (a store written before digests): every file unverified
    return m


def _part_range(name: str) -> tuple[int, int] | None:
    m = _PART_RE.match(name)
    return (int(m.group(1)), int(m.group(2))) if m else None


def _part_name(tbl: pa.Table, listed) -> tuple[str, tuple[int, int] | None]:
    """A part file name for ``tbl`` not among ``listed``, and the step range it carries (or None)."""
    rng = _step_range(tbl)
    listed = set(listed)
    if rng is None:
        n = len(listed)
        while f"part-seq{n:06d}.parquet" in listed:
            n += 1
        return f"part-seq{n:06d}.parquet", None
    base = f"part-{rng[0]:010d}-{rng[1]:010d}"
    name, k = f"{base}.parquet", 0
    while name in listed:
        k += 1
        name = f"{base}-{k:03d}.parquet"
    return name, rng


def _dictionary_columns(tbl: pa.Table) -> list[str]:
    """The columns worth Parquet's dictionary encoding: strings (event names, origins, openings).  The
    numeric columns are written plain: their dictionaries overflow (unique floats) and only cost time; on
    a cavity store, plain numeric columns wrote samples 2.4x faster and 23 % smaller (82 -> 63 bytes per
    sample, benchmarks/results/recording_overhead.md)."""
    return [f.name for f in tbl.schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
            or pa.types.is_dictionary(f.type)]


def _write_parquet_atomic(path: Path, tbl: pa.Table, row_group: int | None) -> dict:
    """zstd Parquet to a hidden temp file, fsync'd, renamed to ``path`` (its folder fsync'd); returns the
    file's digest ({size, sha256}, read back from the fsync'd file)."""
    path.parent.mkdir(exist_ok=True)
    tmp = _tmp_name(path)
    with open(tmp, "wb") as f:
        pq.write_table(tbl, f, compression="zstd", row_group_size=row_group,
                       use_dictionary=_dictionary_columns(tbl) or False)
        f.flush()
        os.fsync(f.fileno())
    digest = _file_digest(tmp)
    _commit_tmp(tmp, path)
    _remember_verified(path, digest)
    return digest


def _checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(step, path) of the committed checkpoint files, oldest first."""
    folder = run_dir / _CKPT_DIR
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _CKPT_RE.match(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def _concat(tables: list[pa.Table]) -> pa.Table:
    return tables[0] if len(tables) == 1 else pa.concat_tables(tables, promote_options="permissive")


# ------------------------------------------------------------------------------------------- columns
def _kind_array(codes) -> pa.Array:
    """int codes -> dictionary<int8, string> of KIND_NAMES; strings pass through as strings."""
    arr = np.asarray(codes)
    if arr.dtype.kind not in "iu":
        return pa.array(arr.tolist(), type=pa.string())
    if arr.size and (arr.min() < 0 or arr.max() >= len(KIND_NAMES)):
        raise ValueError(f"kind codes must lie in 0..{len(KIND_NAMES) - 1}, got {arr.min()}..{arr.max()}")
    return pa.DictionaryArray.from_arrays(pa.array(arr.astype(np.int8), type=pa.int8()), _KIND_DICT)


def _to_table(cols: dict[str, np.ndarray], extra: dict[str, np.ndarray] | None = None) -> pa.Table:
    """Copy numpy columns into an Arrow table (``kind`` dictionary-encoded)."""
    cols = {**cols, **(extra or {})}
    lengths = {name: np.shape(a)[0] if np.ndim(a) == 1 else -1 for name, a in cols.items()}
    if len(set(lengths.values())) > 1 or -1 in lengths.values():
        raise ValueError(f"columns must be 1-D arrays of one length, got lengths {lengths}")
    arrays = {}
    for name, a in cols.items():
        if name == "kind":
            arrays[name] = _kind_array(a)
        else:
            a = np.array(a, copy=True)  # Arrow may wrap numpy memory without copying
            arrays[name] = pa.array(a.tolist()) if a.dtype == object else pa.array(a)
    return pa.table(arrays)


def _step_range(table: pa.Table) -> tuple[int, int] | None:
    if "step" not in table.column_names or table.num_rows == 0:
        return None
    lo, hi = pc.min_max(table["step"]).values()
    return int(lo.as_py()), int(hi.as_py())


def _scalar(v):
    return v.item() if isinstance(v, np.generic) else v


# ------------------------------------------------------------------------------------------ Recorder
class Recorder:
    """Writes a run directory while the solver runs.  Use as a context manager.

    ``add_frame``/``add_globals``/``add_rows`` buffer rows; :meth:`flush` commits every non-empty
    buffer as one part per table, then the manifest.  Buffers flush on their own once more than
    ``flush_rows`` rows (all tables together) are buffered.  Parts of tables other than ``frames`` are
    written in row groups of at most ``row_group_rows`` rows.

    The Recorder holds the run directory's writer lock (:class:`WriterLock`) from its start to :meth:`close`
    (a second writer is refused with :class:`StoreLocked`).  Every part and checkpoint it commits gets its
    digest in the manifest.  ``resume=True`` first finds where the store can continue (before it marks the
    store "running"): :attr:`checkpoint` is the newest good checkpoint ((step, t, arrays, state), digest
    checked and loaded; None when the store has none) such that every part a rewind to it keeps is good;
    :attr:`skipped` lists what was passed over and why ((path, problem)); tables in ``resume_drop`` are
    dropped by the rewind, so their parts need not be good.  When checkpoints exist but none qualifies it
    raises :class:`StoreError` and leaves the store as it was.
    """

    def __init__(
        self,
        run_dir,
        scene_text: str,
        *,
        meta: dict | None = None,
        units: dict | None = None,
        flush_rows: int = 2_000_000,
        resume: bool = False,
        keep_checkpoints: int = 2,
        row_group_rows: int = ROW_GROUP_ROWS,
        resume_drop=(),
    ):
        self.path = Path(run_dir)
        self.flush_rows = int(flush_rows)
        self.row_group_rows = max(1, int(row_group_rows))
        self.keep_checkpoints = max(1, int(keep_checkpoints))
        self._closed = False
        self._frames: list[pa.Table] = []
        self._frame_index: list[list] = []
        self._globals: list[dict] = []
        self._rows: dict[str, list[pa.Table]] = {}
        self._buffered = 0
        self.checkpoint: tuple[int, float, dict[str, np.ndarray], dict] | None = None
        self.skipped: list[tuple[Path, str]] = []

        manifest_path = self.path / _MANIFEST
        if manifest_path.exists() and not resume:
            raise FileExistsError(
                f"run directory {self.path} already holds a store; pass a new --out or --resume"
            )
        if resume and not manifest_path.exists():
            raise FileNotFoundError(f"cannot resume: {manifest_path} not found")

        self.path.mkdir(parents=True, exist_ok=True)
        self._lock = WriterLock(self.path, "hemosph resume" if resume else "hemosph run").acquire()
        try:
            self._open(manifest_path, scene_text, meta, units, resume, tuple(resume_drop))
        except BaseException:
            self._lock.release()
            raise

    def _open(self, manifest_path: Path, scene_text: str, meta, units, resume: bool, drop: tuple) -> None:
        if manifest_path.exists() and not resume:  # another writer made it between the check and the lock
            raise FileExistsError(f"run directory {self.path} already holds a store; pass a new --out or --resume")
        if resume:
            self.manifest = load_manifest(manifest_path)
            if self.manifest.get("schema_version", 0) > SCHEMA_VERSION:
                raise ValueError(
                    f"store {self.path} has schema_version {self.manifest['schema_version']}, "
                    f"newer than this hemosph ({SCHEMA_VERSION})"
                )
            self.checkpoint, self.skipped = _resume_point(self.path, self.manifest, drop)
        for table in (*TABLES, _CKPT_DIR):
            (self.path / table).mkdir(exist_ok=True)
        if resume:
            scene_path = self.path / _SCENE
            if not scene_path.exists():
                _write_text_atomic(scene_path, scene_text)
            elif scene_path.read_text(encoding="utf-8") != scene_text:
                warnings.warn(
                    f"resuming {self.path} with a scene text that differs from its scene.toml; "
                    "keeping the original",
                    stacklevel=3,
                )
            self.manifest.setdefault("digests", {})
            self.manifest["status"] = "running"
            self.manifest["message"] = None
            self.manifest["meta"].update(meta or {})
            self.manifest["units"].update(units or {})
        else:
            _write_text_atomic(self.path / _SCENE, scene_text)
            self.manifest = {
                "schema_version": SCHEMA_VERSION,
                "units": {**DEFAULT_UNITS, **(units or {})},
                "hemosph_version": _hemosph_version(),
                "created": datetime.now(UTC).isoformat(timespec="seconds"),
                "parts": {},
                "frames": [],
                "last_committed_step": None,
                "last_checkpoint": None,
                "status": "running",
                "message": None,
                "meta": dict(meta or {}),
                "digests": {},
            }
        frames = self.manifest["frames"]
        self._last_frame_step = frames[-1][0] if frames else None
        self._write_manifest()

    # -------------------------------------------------------------------------------- buffering
    def add_frame(self, step: int, t: float, cols: dict[str, np.ndarray]) -> None:
        """Buffer a full snapshot (arrays are copied); steps must increase from frame to frame."""
        self._check_open()
        step = int(step)
        missing = [c for c in FRAME_COLUMNS if c not in cols]
        if missing:
            raise ValueError(f"frame columns missing: {missing}")
        if "step" in cols or "t" in cols:
            raise ValueError("frame columns must not contain 'step' or 't'; they are added by the store")
        if step < 0 or (self._last_frame_step is not None and step <= self._last_frame_step):
            raise ValueError(
                f"frame step {step} must be >= 0 and after the last frame ({self._last_frame_step})"
            )
        order = np.argsort(np.asarray(cols["id"]), kind="stable")
        sorted_cols = {}
        for name, a in cols.items():
            a = np.asarray(a)
            if name == "id":
                a = a.astype(np.int64, copy=False)
            elif name in FRAME_COLUMNS and name != "kind":
                a = a.astype(np.float64, copy=False)
            sorted_cols[name] = a[order] if a.ndim == 1 and a.shape[0] == order.shape[0] else a
        n = order.shape[0]
        table = _to_table(sorted_cols, {"step": np.full(n, step, np.int64), "t": np.full(n, float(t))})
        self._frames.append(table)
        self._frame_index.append([step, float(t)])
        self._last_frame_step = step
        self._grow(n)

    def add_globals(self, row: dict) -> None:
        """Buffer one row of scalars; it must contain ``step`` and ``t``."""
        self._check_open()
        if "step" not in row or "t" not in row:
            raise ValueError("a globals row must contain 'step' and 't'")
        self._globals.append({k: _scalar(v) for k, v in row.items()})
        self._grow(1)

    def add_rows(self, table: str, cols: dict[str, np.ndarray]) -> None:
        """Buffer long-format rows for a table such as 'samples', 'particles' or 'events'."""
        self._check_open()
        if not _TABLE_RE.match(table) or table in ("frames", "globals", _CKPT_DIR):
            raise ValueError(f"add_rows cannot write table {table!r}; use add_frame/add_globals for those")
        tbl = _to_table(cols)
        if tbl.num_rows:
            self._rows.setdefault(table, []).append(tbl)
            self._grow(tbl.num_rows)

    def _grow(self, n: int) -> None:
        self._buffered += n
        if self._buffered > self.flush_rows:
            self.flush()

    # -------------------------------------------------------------------------------- committing
    def flush(self) -> None:
        """Commit every non-empty buffer as one part per table, then the manifest."""
        self._check_open()
        pending: dict[str, pa.Table] = {}
        if self._frames:
            pending["frames"] = _concat(self._frames).sort_by([("step", "ascending"), ("id", "ascending")])
        if self._globals:
            pending["globals"] = self._globals_table().sort_by("step")
        for name, tables in self._rows.items():
            tbl = _concat(tables)
            keys = [(k, "ascending") for k in ("id", "step") if k in tbl.column_names]
            pending[name] = tbl.sort_by(keys) if keys else tbl
        if not pending:
            return
        written = {}
        for name, tbl in pending.items():
            row_group = None
            if name == "frames":
                row_group = max(1024, max(f.num_rows for f in self._frames))
            written[name] = self._write_part(name, tbl, row_group)
        # all parts renamed and their folders fsync'd: now list them, in a copy of the manifest that becomes
        # this recorder's only once it is on disk.  An exception in between (the SystemExit of a SIGTERM, a
        # KeyboardInterrupt) then leaves the rows buffered and unlisted, or listed and forgotten, never both:
        # close()'s flush used to commit them a second time (an interrupted store with duplicate rows).
        new = copy.deepcopy(self.manifest)
        for name, (part, rng) in written.items():
            new["parts"].setdefault(name, []).append(part)
            if rng is not None:
                last = new["last_committed_step"]
                new["last_committed_step"] = rng[1] if last is None else max(last, rng[1])
        new["frames"].extend(self._frame_index)
        try:
            self._write_manifest(new)
        except BaseException:
            if self._manifest_on_disk(new):  # interrupted after the rename: the rows are committed
                self._flushed(new)
            raise
        self._flushed(new)

    def _flushed(self, manifest: dict) -> None:
        """``manifest`` (on disk) lists every buffered row: adopt it and empty the buffers."""
        self.manifest = manifest
        self._frames, self._frame_index, self._globals, self._rows = [], [], [], {}
        self._buffered = 0

    def _manifest_on_disk(self, manifest: dict) -> bool:
        try:
            return (self.path / _MANIFEST).read_text(encoding="utf-8") == _manifest_text(manifest)
        except OSError:
            return False

    def _globals_table(self) -> pa.Table:
        names: dict[str, None] = {}
        for row in self._globals:
            names.update(dict.fromkeys(row))
        cols = {}
        for name in names:
            values = [row.get(name) for row in self._globals]
            if name == "step":
                cols[name] = pa.array(values, type=pa.int64())
            elif name in ("t", "dt"):
                cols[name] = pa.array(values, type=pa.float64())
            else:
                cols[name] = pa.array(values)
        return pa.table(cols)

    def _write_part(self, table: str, tbl: pa.Table, row_group: int | None = None, taken=None):
        """Write ``tbl`` as a new part of ``table`` (temp file, fsync, rename); returns (name, step range).

        The name avoids those in ``taken`` (default: the parts the manifest lists for ``table``).  Tables
        other than ``frames`` default to row groups of ``row_group_rows`` rows.
        """
        if row_group is None and table != "frames":
            row_group = self.row_group_rows
        name, rng = _part_name(tbl, self.manifest["parts"].get(table, []) if taken is None else taken)
        digest = _write_parquet_atomic(self.path / table / name, tbl, row_group)
        # in the manifest before the part is listed (a digest of an unlisted part is never looked at)
        self.manifest.setdefault("digests", {})[_digest_key(table, name)] = digest
        return name, rng

    def _write_manifest(self, manifest: dict | None = None) -> None:
        _write_text_atomic(self.path / _MANIFEST, _manifest_text(self.manifest if manifest is None else manifest))

    def write_geometry(self, record: dict) -> Path:
        """Write the geometry record (:mod:`hemosph.io.geometry`) as ``geometry.json`` (temp file, fsync,
        rename), then list it in the manifest.  A resumed store keeps the record it has (a warning when the
        new one differs)."""
        self._check_open()
        text = json.dumps(geometry.check(record), indent=1) + "\n"
        path = self.path / geometry.GEOMETRY_FILE
        if self.manifest.get("geometry") and path.exists():
            if path.read_text(encoding="utf-8") != text:
                warnings.warn(f"resuming {self.path} with a geometry that differs from its "
                              f"{geometry.GEOMETRY_FILE}; keeping the original", stacklevel=2)
            return path
        _write_text_atomic(path, text)
        self.manifest["geometry"] = path.name
        self._write_manifest()
        return path

    # ------------------------------------------------------------------------------- checkpoints
    def write_checkpoint(self, step: int, t: float, arrays: dict[str, np.ndarray], state: dict) -> Path:
        """Flush, then save ``checkpoints/ckpt-{step:010d}.npz`` atomically (its digest in the manifest);
        keep the newest few (their digests leave the manifest before the files are deleted)."""
        self._check_open()
        if _CKPT_META in arrays:
            raise ValueError(f"array name {_CKPT_META!r} is reserved")
        meta = json.dumps({"step": int(step), "t": float(t), "state": state})  # fails early if not json-able
        self.flush()
        path = self.path / _CKPT_DIR / f"ckpt-{int(step):010d}.npz"
        tmp = _tmp_name(path)
        with open(tmp, "wb") as f:  # a file object: np.savez must not append ".npz" to the temp name
            np.savez(f, **{_CKPT_META: np.array(meta)}, **arrays)
            f.flush()
            os.fsync(f.fileno())
        digest = _file_digest(tmp)
        _commit_tmp(tmp, path)
        _remember_verified(path, digest)
        digests = self.manifest.setdefault("digests", {})
        digests[_digest_key(_CKPT_DIR, path.name)] = digest
        old = [p for _, p in _checkpoints(self.path)[: -self.keep_checkpoints] if p != path]
        for p in old:
            digests.pop(_digest_key(_CKPT_DIR, p.name), None)
        self.manifest["last_checkpoint"] = path.name
        self._write_manifest()
        for p in old:
            p.unlink(missing_ok=True)
        return path

    def rewind(self, step: int, drop=()) -> None:
        """Forget everything recorded after ``step`` (call after resuming from a checkpoint at ``step``;
        ``step = -1`` forgets every row with a step).

        Parts wholly after ``step`` are dropped from the manifest, parts straddling it are rewritten
        without the later rows, frames after it are forgotten and later checkpoints deleted.  Tables
        without a ``step`` column are kept as they are, except those named in ``drop``, which lose every
        part (the solver's particles table, written again at the end of the run).
        """
        self.flush()
        step = int(step)
        digests = self.manifest.setdefault("digests", {})
        for table, names in self.manifest["parts"].items():  # what the rewind keeps must be good
            for name in names:
                rng = _part_range(name)
                if not (table in drop or (rng is not None and rng[0] > step)):
                    _check_part(self.path, table, name, digests.get(_digest_key(table, name)))
        dropped: list[Path] = []
        last = None
        for table, names in self.manifest["parts"].items():
            kept = []
            for name in names:
                rng = _part_range(name)
                if table in drop or (rng is not None and rng[0] > step):
                    dropped.append(self.path / table / name)
                    digests.pop(_digest_key(table, name), None)
                    continue
                if rng is not None and rng[1] > step:
                    tbl = pq.read_table(self.path / table / name, filters=[("step", "<=", step)])
                    digests.pop(_digest_key(table, name), None)
                    dropped.append(self.path / table / name)
                    name, rng = self._write_part(table, tbl, taken={*names, *kept})
                if rng is not None:
                    last = rng[1] if last is None else max(last, rng[1])
                kept.append(name)
            self.manifest["parts"][table] = kept
        self.manifest["frames"] = [f for f in self.manifest["frames"] if f[0] <= step]
        self.manifest["last_committed_step"] = last
        frames = self.manifest["frames"]
        self._last_frame_step = frames[-1][0] if frames else None
        later = [p for s, p in _checkpoints(self.path) if s > step]
        earlier = [p for s, p in _checkpoints(self.path) if s <= step]
        for p in later:
            digests.pop(_digest_key(_CKPT_DIR, p.name), None)
        # the newest checkpoint kept (also when a kill came between its rename and the manifest)
        self.manifest["last_checkpoint"] = earlier[-1].name if earlier else None
        self._write_manifest()
        for p in dropped + later:
            p.unlink(missing_ok=True)

    # ---------------------------------------------------------------------------------- closing
    def close(self, status: str = "finished", message: str | None = None) -> None:
        """Flush and record the final status; a second call does nothing."""
        if self._closed:
            return
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        try:
            try:
                self.flush()
            except BaseException as exc:
                if status != "failed":
                    status, message = "failed", f"final flush failed: {exc}"
                raise
            finally:
                self._closed = True
                self.manifest["status"] = status
                self.manifest["message"] = message
                self._write_manifest()
        finally:
            self._lock.release()  # also when the flush or the manifest write failed

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder for {self.path} is closed")

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is None:
            self.close()
            return False
        try:
            self.close(status="failed", message=str(exc) or exc_type.__name__)
        except Exception as close_exc:  # never mask the original error
            warnings.warn(f"could not close store {self.path} cleanly: {close_exc}", stacklevel=2)
        return False


def _part_problem(run_dir: Path, table: str, name: str, expect: dict | None) -> str | None:
    """What is wrong with a listed part (None: nothing); a part without a recorded digest must exist and have a
    readable Parquet footer."""
    path = run_dir / table / name
    why = file_problem(path, expect)
    if why is None and expect is None:
        try:
            pq.read_metadata(path)
        except (OSError, pa.ArrowException) as e:
            why = f"unreadable ({e})"
    return why


def _bad_part_error(run_dir: Path, table: str, name: str, why: str) -> StoreError:
    return StoreError(f"{run_dir / table / name}: {why} (a part listed in {run_dir / _MANIFEST}); "
                      f"'hemosph store verify {run_dir}' lists every bad file")


def _check_part(run_dir: Path, table: str, name: str, expect: dict | None) -> None:
    why = _part_problem(run_dir, table, name, expect)
    if why is not None:
        raise _bad_part_error(run_dir, table, name, why)


def _load_checkpoint(path: Path, expect: dict | None):
    """(problem, None) or (None, (step, t, arrays, state)): the digest checked, then every array read (the
    zip's CRCs checked too)."""
    why = file_problem(path, expect)
    if why is not None:
        return why, None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z[_CKPT_META]))
            arrays = {k: z[k] for k in z.files if k != _CKPT_META}
        step, t, state = int(meta["step"]), float(meta["t"]), meta["state"]
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as e:
        return f"unreadable ({type(e).__name__}: {e})", None
    m = _CKPT_RE.match(path.name)
    if m is None or int(m.group(1)) != step:
        return f"unreadable (it holds step {step}, its name another)", None
    return None, (step, t, arrays, state)


def _manifest_or_none(run_dir: Path) -> dict | None:
    try:
        return load_manifest(run_dir / _MANIFEST)
    except (OSError, StoreError):
        return None


def _checkpoint_candidates(run_dir: Path, manifest: dict | None) -> list[tuple[int, Path, dict | None]]:
    """(step, path, recorded digest) of every checkpoint on disk or named by the manifest, newest first."""
    digests = (manifest or {}).get("digests") or {}
    names = {p.name for _, p in _checkpoints(run_dir)}
    names |= {k.partition("/")[2] for k in digests if k.startswith(_CKPT_DIR + "/")}
    if manifest and manifest.get("last_checkpoint"):
        names.add(manifest["last_checkpoint"])
    out = [(int(_CKPT_RE.match(n).group(1)), run_dir / _CKPT_DIR / n, digests.get(_digest_key(_CKPT_DIR, n)))
           for n in names]
    return sorted(out, key=lambda c: c[0], reverse=True)


def read_checkpoint(run_dir, *, fallback: bool = False) -> tuple[int, float, dict[str, np.ndarray], dict] | None:
    """(step, t, arrays, state) of the newest checkpoint in ``run_dir``, or None if there is none.

    The checkpoint is checked against its digest in the manifest (when recorded) and read whole; a bad one
    (missing while the manifest names it, truncated, digest mismatch, unreadable) raises :class:`StoreError`
    naming its path, or with ``fallback=True`` is skipped with a warning naming it for the next older one
    (StoreError when none is good)."""
    run_dir = Path(run_dir)
    cands = _checkpoint_candidates(run_dir, _manifest_or_none(run_dir))
    bad = []
    for _, path, expect in cands:
        why, ck = _load_checkpoint(path, expect)
        if why is None:
            return ck
        if not fallback:
            raise StoreError(f"{path}: bad checkpoint: {why}")
        warnings.warn(f"{path}: bad checkpoint ({why}); trying an older one", stacklevel=2)
        bad.append(f"{path}: {why}")
    if bad:
        raise StoreError(f"{run_dir}: no good checkpoint ({'; '.join(bad)})")
    return None


def _resume_point(run_dir: Path, manifest: dict, drop=()):
    """Where a resumed run can continue: (checkpoint, skipped).  ``checkpoint`` is the newest checkpoint that
    is good (digest, read whole) and whose rewind keeps only good parts (every part of a table not in
    ``drop`` whose first step is at or before it; parts without steps always), or None when the store has no
    checkpoint at all (a rewind to -1 then keeps only the parts without steps).  ``skipped``: (path, problem)
    of each newer checkpoint passed over.  StoreError naming every problem when no checkpoint qualifies."""
    digests = manifest.get("digests") or {}
    stepped, plain = [], []
    for table, names in manifest["parts"].items():
        if table in drop:
            continue
        for name in names:
            rng = _part_range(name)
            (plain if rng is None else stepped).append((rng[0] if rng else -1, table, name))
    stepped.sort()
    problems: dict[tuple[str, str], str | None] = {}

    def problem(table, name):
        if (table, name) not in problems:
            problems[table, name] = _part_problem(run_dir, table, name, digests.get(_digest_key(table, name)))
        return problems[table, name]

    for _, table, name in plain:  # kept by every rewind: nothing to fall back to
        if (why := problem(table, name)) is not None:
            raise StoreError(f"cannot resume {run_dir}: {run_dir / table / name}: {why}, and a rewind keeps that "
                             "part (it has no steps); nothing was changed")
    cands = _checkpoint_candidates(run_dir, manifest)
    if not cands:
        return None, []
    skipped: list[tuple[Path, str]] = []
    limit, limit_path = math.inf, None  # the first step of the earliest bad part found
    for step, path, expect in cands:
        if step >= limit:
            skipped.append((path, f"lies after the bad part {limit_path}"))
            continue
        bad = None
        for lo, table, name in stepped:
            if lo > step:
                break
            if (why := problem(table, name)) is not None:
                bad = (lo, run_dir / table / name, why)
                break
        if bad is not None:
            limit, limit_path = bad[0], bad[1]
            skipped.append((path, f"a rewind to it would keep the bad part {bad[1]} ({bad[2]})"))
            continue
        why, ck = _load_checkpoint(path, expect)
        if why is not None:
            skipped.append((path, why))
            continue
        return ck, skipped
    raise StoreError(f"cannot resume {run_dir}: no good checkpoint to continue from ("
                     + "; ".join(f"{p.name}: {why}" for p, why in skipped)
                     + f"); nothing was changed. 'hemosph store verify {run_dir}' lists every bad file; start "
                     "a fresh run with another --out")


# --------------------------------------------------------------------------------------------- Store
def _id_stats(md: pq.FileMetaData, column: str = "id") -> list[tuple[int, int, int] | None]:
    """Per row group of a part: (min, max, rows) of ``column``, or None where no statistics were written."""
    names = md.schema.names
    if column not in names:
        return [None] * md.num_row_groups
    j = names.index(column)
    out = []
    for g in range(md.num_row_groups):
        rg = md.row_group(g)
        col = rg.column(j)
        st = col.statistics if col.path_in_schema == column else None
        if st is None or not st.has_min_max:
            out.append(None)
        else:
            out.append((int(st.min), int(st.max), rg.num_rows))
    return out


def _as_expression(filters):
    """None, a pyarrow compute Expression or DNF tuples (as for ``pq.read_table``) -> Expression or None."""
    if filters is None or isinstance(filters, pc.Expression):
        return filters
    return pq.filters_to_expression(filters)


_COUNT_IDS_ROWS = 20_000_000  # NotTracked counts the tracked ids exactly in stores of at most this many samples


class NoSamples(StoreError):
    """A reader was asked for samples of a store that holds none (the message names ``tracking.select``)."""


class NotTracked(StoreError):
    """:meth:`Store.history` was asked only for ids the store has no samples of (the message gives some it has)."""


class OutOfRange(StoreError):
    """:meth:`Store.snapshot` was asked for a time outside the stored frames (the message gives their range)."""


class Store:
    """Reads a run directory.  Only parts listed in the manifest are read.

    ``last_read`` holds what the latest :meth:`history` call read: ``parts`` and ``row_groups`` of the
    samples table, ``parts_read``, ``row_groups_read`` and ``rows_read`` (rows decoded before the id
    filter), so a caller can check that only row groups whose ``id`` statistics can hold the ids were read.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._meta_cache: dict[Path, tuple[tuple[int, int], pq.FileMetaData, pa.Schema]] = {}
        self.last_read: dict = {}
        self._geometry: dict | None = None
        self.refresh()
        scene = self.path / _SCENE
        self.scene_text = scene.read_text(encoding="utf-8") if scene.exists() else ""

    def scene(self) -> dict:
        """The resolved scene (``scene.toml``) as a dict; empty when the store has none.  Raises
        ``tomllib.TOMLDecodeError`` if the file is not valid TOML."""
        import tomllib

        return tomllib.loads(self.scene_text) if self.scene_text else {}

    def geometry(self) -> dict:
        """The geometry record (:mod:`hemosph.io.geometry`): ``geometry.json`` when the manifest lists it,
        else derived from scene.toml (``source = "scene.toml"``, what it cannot tell listed in ``missing``)."""
        if self._geometry is None:
            name = self.manifest.get("geometry")
            if name:
                path = self.path / name
                if not path.is_file():
                    raise FileNotFoundError(f"store {self.path}: the manifest lists the geometry record {name} "
                                            "but the file is missing")
                try:
                    self._geometry = geometry.check(json.loads(path.read_text(encoding="utf-8")))
                except ValueError as e:
                    raise ValueError(f"store {self.path}: {name}: {e}") from None
            else:
                self._geometry = geometry.from_scene(self.scene())
        return self._geometry

    def outline(self) -> np.ndarray | None:
        """The fluid-region polygon ((M, 2) array, m) of the geometry record (:meth:`geometry`), or None when
        the scene has none; :class:`hemosph.io.geometry.GeometryMissing` when the store does not record it
        (a store without ``geometry.json`` whose scene took the outline from a geometry builder)."""
        return geometry.outline(self.geometry(), self.path)

    def openings(self) -> list[dict]:
        """The openings of the geometry record, by index (kind, name, segment, normal, width, law, ...)."""
        return geometry.openings(self.geometry())

    def refresh(self) -> None:
        """Re-read the manifest (to follow a run still in progress)."""
        manifest_path = self.path / _MANIFEST
        if not manifest_path.is_file():
            raise FileNotFoundError(f"no hemosph store at {self.path}: {manifest_path} not found")
        self.manifest = load_manifest(manifest_path)
        version = self.manifest.get("schema_version")
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise ValueError(f"store {self.path} has unsupported schema_version {version!r}")
        self._geometry = None

    @property
    def status(self) -> str:
        return self.manifest["status"]

    @property
    def tables(self) -> list[str]:
        """Names of the tables with at least one committed part."""
        return [name for name, parts in self.manifest["parts"].items() if parts]

    def __repr__(self) -> str:
        return f"Store({str(self.path)!r}, status={self.status!r}, frames={len(self.manifest['frames'])})"

    def _parts(self, table: str) -> list[Path]:
        return [self.path / table / name for name in self.manifest["parts"].get(table, [])]

    def part_paths(self, table: str) -> list[Path]:
        """Paths of the committed parts of ``table``, in commit order (for DuckDB, Dask, Polars, ...), each
        checked against its digest first (:meth:`check_part`)."""
        paths = self._parts(table)
        for path in paths:
            self.check_part(path)
        return paths

    def check_part(self, path: Path) -> None:
        """Check a listed part before it is read: :class:`StoreError` naming it when it is missing, truncated
        or fails its digest (a part without a recorded digest, from a store written before digests, is only
        checked to exist).  A part verified before in this process, with the same size, mtime, inode and
        ctime, is not hashed again."""
        path = Path(path)
        expect = self.manifest.get("digests", {}).get(_digest_key(path.parent.name, path.name))
        why = file_problem(path, expect)
        if why is not None:
            raise _bad_part_error(self.path, path.parent.name, path.name, why)

    def _part_meta(self, path: Path, verify: bool = True) -> tuple[pq.FileMetaData, pa.Schema]:
        """Footer and Arrow schema of a part (checked first, :meth:`check_part`), cached (parts are immutable;
        keyed on size and mtime)."""
        if verify:
            self.check_part(path)
        st = path.stat()
        key = (st.st_size, st.st_mtime_ns)
        hit = self._meta_cache.get(path)
        if hit is None or hit[0] != key:
            try:
                hit = (key, pq.read_metadata(path), pq.read_schema(path))
            except (OSError, pa.ArrowException) as e:
                raise _bad_part_error(self.path, path.parent.name, path.name, f"unreadable ({e})") from None
            self._meta_cache[path] = hit
        return hit[1], hit[2]

    def _read_part(self, path: Path, **kw) -> pa.Table:
        self.check_part(path)
        try:
            return pq.read_table(path, **kw)
        except (OSError, pa.ArrowException) as e:
            raise _bad_part_error(self.path, path.parent.name, path.name, f"unreadable ({e})") from None

    def schema(self, table: str) -> pa.Schema:
        """The union of the parts' schemas (columns missing from a part read as nulls)."""
        schemas = [self._part_meta(p)[1] for p in self._parts(table)]
        if not schemas:
            return pa.schema([])
        return pa.unify_schemas(schemas, promote_options="permissive").remove_metadata()

    def dataset(self, table: str) -> pads.Dataset:
        """A ``pyarrow.dataset`` over the committed parts of ``table`` (unified schema).

        The documented entry point for other engines: ``duckdb.sql("select ... from ds")`` with
        ``ds = store.dataset("samples")``, ``ds.to_table(filter=...)``, or ``dask.dataframe.read_parquet``
        / ``duckdb read_parquet`` over :meth:`part_paths`.  Filters on ``id`` or ``step`` skip row groups
        by their statistics.
        """
        paths = [str(p) for p in self._parts(table)]
        return pads.dataset(paths, format="parquet", schema=self.schema(table))

    def _read(self, paths: list[Path], filters=None) -> pd.DataFrame:
        if not paths:
            return pd.DataFrame()
        tables = [self._read_part(p, filters=filters) for p in paths]
        return _concat(tables).to_pandas()

    def frames(self) -> pd.DataFrame:
        """One row per committed frame: step, t, sorted by step."""
        df = pd.DataFrame(self.manifest["frames"], columns=["step", "t"])
        df = df.astype({"step": np.int64, "t": np.float64})
        return df.sort_values("step", ignore_index=True)

    def frame(self, step: int, columns=None) -> pd.DataFrame:
        """All particles of the committed frame at exactly ``step``, sorted by id."""
        step = int(step)
        if step not in {int(f[0]) for f in self.manifest["frames"]}:
            raise KeyError(f"store {self.path} has no frame at step {step}")
        paths = self._parts("frames")
        holding = [p for p in paths if (r := _part_range(p.name)) is not None and r[0] <= step <= r[1]]
        tables = []
        for p in holding or paths:
            cols = None if columns is None else [c for c in columns if c in self._part_meta(p)[1].names]
            tables.append(self._read_part(p, columns=cols, filters=[("step", "==", step)]))
        return _concat(tables).to_pandas().sort_values("id", ignore_index=True)

    def snapshot(self, t: float, *, nearest: bool = False) -> pd.DataFrame:
        """All particles of the committed frame nearest to ``t`` (earlier one on a tie), sorted by id.

        ``t`` must lie within the time range of the stored frames, ``[t_first, t_last]`` (up to a rounding
        tolerance): outside it :class:`OutOfRange` (a :class:`StoreError`) names the range that exists, so a
        2 s run asked for ``t = 20`` does not silently answer with its frame at 2 s.  ``nearest=True`` takes
        the nearest frame wherever ``t`` lies (the first or the last one outside the range).
        """
        frames = self.frames()
        if frames.empty:
            raise StoreError(f"store {self.path} has no frames")
        times = frames["t"].to_numpy()
        t = float(t)
        lo, hi = float(times.min()), float(times.max())
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        if not nearest and not (lo - tol <= t <= hi + tol):
            raise OutOfRange(f"store {self.path} has frames for t in [{lo:.6g}, {hi:.6g}] s ({len(times)} frames, "
                             f"status {self.status}); t = {t:.6g} s lies outside that range: ask for a time "
                             "inside it, or pass nearest=True to take the nearest frame")
        step = int(frames["step"].iloc[int(np.argmin(np.abs(times - t)))])
        paths = self._parts("frames")
        holding = [p for p in paths if (r := _part_range(p.name)) is not None and r[0] <= step <= r[1]]
        df = self._read(holding or paths, filters=[("step", "==", step)])
        return df.sort_values("id", ignore_index=True)

    def globals(self) -> pd.DataFrame:
        """All globals rows, sorted by step."""
        df = self.table("globals")
        return df.sort_values("step", ignore_index=True, kind="stable") if not df.empty else df

    def particles(self) -> pd.DataFrame:
        return self.table("particles")

    def events(self) -> pd.DataFrame:
        return self.table("events")

    def samples(self, columns=None, filters=None) -> pd.DataFrame:
        """Samples as a DataFrame, in part order (each part sorted by (id, step)).

        ``columns``: names to read (default all); ``filters``: a pyarrow compute Expression or DNF tuples
        as for ``pyarrow.parquet.read_table``, e.g. ``[("t", ">=", 0.1), ("tau", ">", 1.0)]``.

        Raises :class:`NoSamples` (naming ``tracking.select``) when the store holds no samples at all; a
        filter that matches no row gives an empty DataFrame.
        """
        if not self._parts("samples"):
            raise self._no_samples()
        return self.dataset("samples").to_table(columns=columns, filter=_as_expression(filters)).to_pandas()

    def _rows_for_ids(self, table: str, ids, columns=None) -> pa.Table | None:
        """Rows of ``table`` whose ``id`` is in ``ids``, reading only the row groups whose id statistics can
        hold one of them; records what was read in :attr:`last_read`."""
        ids = np.unique(np.asarray(ids, dtype=np.int64))
        paths = self._parts(table)
        info = {"table": table, "parts": len(paths), "row_groups": 0, "parts_read": 0, "row_groups_read": 0,
                "rows_read": 0}
        self.last_read = info
        value_set = pa.array(ids, type=pa.int64())
        tables = []
        for path in paths:
            md, schema = self._part_meta(path)
            stats = _id_stats(md)
            info["row_groups"] += len(stats)
            if "id" not in schema.names or ids.size == 0:
                continue
            keep = []
            for g, st in enumerate(stats):
                if st is not None:
                    lo = np.searchsorted(ids, st[0], side="left")
                    hi = np.searchsorted(ids, st[1], side="right")
                    if lo >= hi:
                        continue
                keep.append(g)
            if not keep:
                continue
            cols = None if columns is None else [c for c in schema.names if c in set(columns) | {"id"}]
            tbl = pq.ParquetFile(path, metadata=md).read_row_groups(keep, columns=cols)
            info["parts_read"] += 1
            info["row_groups_read"] += len(keep)
            info["rows_read"] += tbl.num_rows
            tbl = tbl.filter(pc.is_in(tbl["id"], value_set=value_set))
            if tbl.num_rows:
                tables.append(tbl)
        return _concat(tables) if tables else None

    def history(self, ids, columns=None) -> pd.DataFrame:
        """Samples of the given particle ids, indexed by (id, t).

        Reads only the row groups whose ``id`` min/max statistics can hold one of the ids (see
        :attr:`last_read`); ``columns`` limits the columns read (``id``, ``step`` and ``t`` are always read).
        Ids without samples are left out; when none of them has any, :class:`NotTracked` says how many ids
        the store tracked and gives a few; a store without samples raises :class:`NoSamples`.  An empty
        ``ids`` gives an empty DataFrame.
        """
        if not self._parts("samples"):
            raise self._no_samples()
        ids = [int(i) for i in np.atleast_1d(np.asarray(ids))]
        cols = None if columns is None else list(dict.fromkeys(["id", "step", "t", *columns]))
        tbl = self._rows_for_ids("samples", ids, cols)
        if tbl is None and ids:
            raise self._not_tracked(ids)
        if tbl is None or "t" not in tbl.column_names:
            return pd.DataFrame(index=pd.MultiIndex.from_arrays([[], []], names=["id", "t"]))
        df = tbl.to_pandas()
        keys = [k for k in ("id", "step", "t") if k in df.columns]
        return df.sort_values(keys, kind="stable").set_index(["id", "t"])

    def _tracking_select(self) -> str:
        """The scene's ``tracking.select`` as the store's scene.toml records it (its default when unset)."""
        try:
            select = self.scene().get("tracking", {}).get("select", "none")
        except ValueError:  # tomllib.TOMLDecodeError
            return "unknown (scene.toml unreadable)"
        return repr(select)

    def _no_samples(self) -> NoSamples:
        """The error of a reader asked for samples of a store that holds none: why, and what to change."""
        select = self._tracking_select()
        if select == "'none'":
            why = (f"its scene tracked no particles (tracking.select = 'none' in {self.path / _SCENE}); run it "
                   "with tracking.select set, e.g. --set tracking.select=all (or entered, region, random)")
        else:
            why = (f"its scene has tracking.select = {select}, but no sample was committed"
                   + (" (the run is still going or was killed before its first flush)" if self.status == "running"
                      else f" (status {self.status}: no particle was selected, or the run ended before the "
                           "first sample time)"))
        return NoSamples(f"store {self.path} has no samples: {why}")

    def _not_tracked(self, ids: list[int]) -> NotTracked:
        """The error of :meth:`history` asked only for ids the store has no samples of."""
        asked = ", ".join(str(i) for i in sorted(set(ids))[:5]) + (", ..." if len(set(ids)) > 5 else "")
        parts = self._parts("samples")
        rows = sum(self._part_meta(p)[0].num_rows for p in parts)
        stats = [st for p in parts for st in _id_stats(self._part_meta(p)[0]) if st is not None]
        span = f" between {min(s[0] for s in stats)} and {max(s[1] for s in stats)}" if stats else ""
        if rows <= _COUNT_IDS_ROWS:  # small enough to count the tracked ids exactly
            tracked = np.unique(np.concatenate([pq.read_table(p, columns=["id"])["id"].to_numpy() for p in parts]))
            e = ", ".join(str(int(i)) for i in tracked[np.linspace(0, tracked.size - 1, min(tracked.size, 5),
                                                                    dtype=int)]) if tracked.size else ""
            have = f"it tracked {tracked.size} particles, ids{span} (e.g. {e})"
        else:
            have = f"it holds {rows} samples of ids{span}"
        return NotTracked(f"store {self.path} has no samples of id(s) {asked}: {have}; tracking.select = "
                          f"{self._tracking_select()} in its scene.toml chooses which particles are tracked")

    def table(self, name: str) -> pd.DataFrame:
        """Every committed row of a table, in part order; an empty DataFrame if it has none."""
        return self._read(self._parts(name))

    def info(self) -> dict:
        """Sizes of what the manifest lists: {table: {parts, row_groups, rows, bytes}}, plus ``checkpoints``."""
        out = {}
        for table, names in self.manifest["parts"].items():
            rec = {"parts": len(names), "row_groups": 0, "rows": 0, "bytes": 0}
            for path in self._parts(table):  # sizes checked, not digests (hemosph store verify hashes)
                why = file_problem(path, self.manifest.get("digests", {}).get(_digest_key(table, path.name)),
                                   content=False)
                if why is not None:
                    raise _bad_part_error(self.path, table, path.name, why)
                md, _ = self._part_meta(path, verify=False)
                rec["row_groups"] += md.num_row_groups
                rec["rows"] += md.num_rows
                rec["bytes"] += path.stat().st_size
            out[table] = rec
        ckpts = _checkpoints(self.path)
        out["checkpoints"] = {"parts": len(ckpts), "row_groups": 0, "rows": 0,
                              "bytes": sum(p.stat().st_size for _, p in ckpts)}
        return out


def open_store(path) -> Store:
    return Store(path)


# ------------------------------------------------------------------------------------------- compact
def _copy_checked(src: Path, dst: Path, expect: dict | None) -> dict:
    """Copy a committed file and return the copy's digest; StoreError naming ``src`` when the copy does not
    match the digest recorded for it."""
    shutil.copy2(src, dst)
    digest = _file_digest(dst)
    if expect is not None and (digest[DIGEST] != expect[DIGEST] or digest["size"] != expect["size"]):
        raise StoreError(f"{src}: digest mismatch while copying it to {dst}")
    return digest


def compact(run_dir, out_dir=None, *, part_rows: int = COMPACT_PART_ROWS,
            row_group_rows: int = ROW_GROUP_ROWS) -> Path:
    """Copy a store to ``out_dir`` (default ``RUN-compact``) with its samples sorted by (id, step).

    The samples are rewritten into parts of at most ``part_rows`` rows (more only for a single particle
    with more samples than that), each holding whole particles, so one particle's rows are contiguous in
    one part and one or two row groups.  The other tables, the scene, the checkpoints and the manifest are
    copied (the manifest lists the new samples parts and gains ``compacted``: {from, at}).  Memory stays
    bounded by one output part (plus the id column of the samples).  Every source part and checkpoint is
    checked against its digest (StoreError naming it) and the copy records the digests of what it wrote.
    The output directory's writer lock is held while it is written.  Returns the new run directory.
    """
    src = Store(run_dir)
    out = Path(out_dir) if out_dir is not None else src.path.with_name(src.path.name + "-compact")
    if out.resolve() == src.path.resolve():
        raise ValueError("compact needs an output directory other than the store itself")
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} exists and is not a directory; pass another --out")
    part_rows, row_group_rows = max(1, int(part_rows)), max(1, int(row_group_rows))
    out.mkdir(parents=True, exist_ok=True)
    lock = WriterLock(out, f"hemosph store compact {src.path}").acquire()  # a writer there: StoreLocked
    try:
        if (out / _MANIFEST).exists() or any(p.name != _LOCK for p in out.iterdir()):
            raise FileExistsError(f"{out} already exists and is not empty; pass another --out")
        _compact_into(src, out, part_rows, row_group_rows)
    finally:
        lock.release()
    return out


def _compact_into(src: Store, out: Path, part_rows: int, row_group_rows: int) -> None:
    manifest = copy.deepcopy(src.manifest)
    src_digests = src.manifest.get("digests", {})
    digests = manifest["digests"] = {}
    for table in (*TABLES, _CKPT_DIR):
        (out / table).mkdir(exist_ok=True)
    if (src.path / _SCENE).exists():
        shutil.copy2(src.path / _SCENE, out / _SCENE)
    if src.manifest.get("geometry"):
        shutil.copy2(src.path / src.manifest["geometry"], out / src.manifest["geometry"])
    if (src.path / RUN_LOG).is_file():  # the run's log (hemosph.app.runlog) travels with its store
        shutil.copy2(src.path / RUN_LOG, out / RUN_LOG)
    for table, names in src.manifest["parts"].items():
        if table == "samples":
            continue
        (out / table).mkdir(exist_ok=True)
        for name in names:
            key = _digest_key(table, name)
            src.check_part(src.path / table / name)
            digests[key] = _copy_checked(src.path / table / name, out / table / name, src_digests.get(key))
    for _, path in _checkpoints(src.path):
        key = _digest_key(_CKPT_DIR, path.name)
        why, _ = _load_checkpoint(path, src_digests.get(key))
        if why is not None:
            raise StoreError(f"{path}: bad checkpoint: {why}")
        digests[key] = _copy_checked(path, out / _CKPT_DIR / path.name, src_digests.get(key))

    written: list[str] = []
    paths = src.part_paths("samples")  # each checked against its digest
    if paths:
        id_cols = [src._read_part(p, columns=["id"])["id"].to_numpy() for p in paths]
        uid, counts = np.unique(np.concatenate(id_cols), return_counts=True)
        del id_cols
        cum = np.cumsum(counts)
        dataset = src.dataset("samples")
        start = 0
        while start < uid.size:
            before = cum[start] - counts[start]
            end = max(start + 1, int(np.searchsorted(cum, before + part_rows, side="right")))
            lo, hi = int(uid[start]), int(uid[end - 1])
            tbl = dataset.to_table(filter=(pc.field("id") >= lo) & (pc.field("id") <= hi))
            keys = [(k, "ascending") for k in ("id", "step") if k in tbl.column_names]
            tbl = tbl.sort_by(keys)
            name, _ = _part_name(tbl, written)
            digests[_digest_key("samples", name)] = _write_parquet_atomic(out / "samples" / name, tbl,
                                                                          row_group_rows)
            written.append(name)
            start = end
        manifest["parts"]["samples"] = written
    manifest["compacted"] = {"from": str(src.path), "at": datetime.now(UTC).isoformat(timespec="seconds"),
                             "part_rows": part_rows, "row_group_rows": row_group_rows}
    _write_text_atomic(out / _MANIFEST, json.dumps(manifest, indent=1) + "\n")


# ---------------------------------------------------------------------------------------------- verify
def verify_store(run_dir) -> dict:
    """Check every listed part and every checkpoint of a store, hashing each (no cache).

    Returns {"bad": [(path, problem)], "good": n, "unverified": [path], "checked": n}: a part or checkpoint
    is bad when it is missing, truncated, fails its digest or cannot be read; unverified when the manifest
    records no digest for it (a store written before digests) but it reads.  A checkpoint file on disk that
    the manifest does not name (a run killed between its rename and the manifest) is checked by reading it.
    StoreError when ``run_dir`` holds no readable manifest."""
    run_dir = Path(run_dir)
    manifest_path = run_dir / _MANIFEST
    if not manifest_path.is_file():
        raise FileNotFoundError(f"no hemosph store at {run_dir}: {manifest_path} not found")
    manifest = load_manifest(manifest_path)
    digests = manifest.get("digests") or {}
    report = {"bad": [], "good": 0, "unverified": [], "checked": 0}

    def note(path, why, expect):
        report["checked"] += 1
        if why is not None:
            report["bad"].append((path, why))
        elif expect is None:
            report["unverified"].append(path)
        else:
            report["good"] += 1

    for table, names in manifest["parts"].items():
        for name in names:
            path = run_dir / table / name
            expect = digests.get(_digest_key(table, name))
            why = file_problem(path, expect, cached=False)
            if why is None:
                try:
                    pq.read_table(path)  # digest ok: it reads; none recorded: the best check there is
                except (OSError, pa.ArrowException) as e:
                    why = f"unreadable ({e})"
            note(path, why, expect)
    for _, path, expect in _checkpoint_candidates(run_dir, manifest):
        why = file_problem(path, expect, cached=False)
        if why is None:
            why, _ = _load_checkpoint(path, None)
        note(path, why, expect)
    return report


# ----------------------------------------------------------------------------------------------- CLI
def _fmt_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"


def format_info(store: Store) -> str:
    """The manifest summary printed by ``hemosph store info``."""
    m = store.manifest
    frames = m.get("frames", [])
    lines = [f"store {store.path}", f"  status {m.get('status')}" + (f" ({m['message']})" if m.get("message") else ""),
             f"  schema_version {m.get('schema_version')}, hemosph {m.get('hemosph_version')}, created "
             f"{m.get('created')}"]
    if frames:
        lines.append(f"  frames {len(frames)} (steps {frames[0][0]}..{frames[-1][0]}, "
                     f"t {frames[0][1]:.6g}..{frames[-1][1]:.6g} s)")
    else:
        lines.append("  frames 0")
    lines.append(f"  last committed step {m.get('last_committed_step')}, last checkpoint {m.get('last_checkpoint')}")
    if m.get("compacted"):
        lines.append(f"  compacted from {m['compacted'].get('from')} at {m['compacted'].get('at')}")
    info = store.info()
    lines.append(f"  {'table':<12} {'parts':>6} {'row groups':>10} {'rows':>12} {'bytes':>12} {'bytes/row':>10}")
    total = 0
    for table, rec in info.items():
        total += rec["bytes"]
        per = f"{rec['bytes'] / rec['rows']:.1f}" if rec["rows"] else "-"
        lines.append(f"  {table:<12} {rec['parts']:>6} {rec['row_groups']:>10} {rec['rows']:>12} "
                     f"{_fmt_bytes(rec['bytes']):>12} {per:>10}")
    lines.append(f"  total {_fmt_bytes(total)}")
    samples = info.get("samples", {"rows": 0})
    if samples["rows"]:
        lines.append(f"  bytes per sample: {samples['bytes'] / samples['rows']:.1f} "
                     f"({samples['rows']} samples)")
    log = store.path / RUN_LOG
    if log.is_file():
        lines.append(f"  run log {log} ({_fmt_bytes(log.stat().st_size)})")
    return "\n".join(lines)


def _cmd_info(a) -> int:
    try:
        print(format_info(Store(a.run)))
    except (FileNotFoundError, ValueError) as e:
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    return 0


def _cmd_compact(a) -> int:
    try:
        out = compact(a.run, a.out)
    except (FileNotFoundError, FileExistsError, ValueError) as e:  # StoreError, StoreLocked included
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    print(f"compacted store: {out}")
    return 0


def _cmd_verify(a) -> int:
    """Exit 0: every part and checkpoint good (or unverified: no digest recorded); 1: something is bad (each
    printed by path with what is wrong); 2: RUN is not a store."""
    run = Path(a.run)
    try:
        report = verify_store(run)
    except FileNotFoundError as e:
        if run.is_dir() and (_checkpoints(run) or any((run / t).is_dir() for t in TABLES)):
            print(f"bad {run / _MANIFEST}: missing (the run directory holds a store's folders)")
            return 1  # a store that lost its manifest: damaged, not a usage error
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    except StoreError as e:  # a manifest that cannot be read: the store is damaged
        print(f"bad {run / _MANIFEST}: {e}")
        return 1
    holder = lock_holder(run)
    if holder is not None:
        print(f"note: {run} is being written by {_describe_holder(holder)}; what it commits after this check is "
              "not covered")
    for path, why in report["bad"]:
        print(f"bad {path}: {why}")
    if report["unverified"]:
        print(f"unverified (no digest recorded: written before digests): {len(report['unverified'])} files, "
              "each readable")
    print(f"{run}: {report['checked']} files checked: {report['good']} good, {len(report['unverified'])} "
          f"unverified, {len(report['bad'])} bad")
    return 1 if report["bad"] else 0


def add_store_cli(subparsers) -> argparse.ArgumentParser:
    """Add ``store compact RUN [--out DIR]``, ``store info RUN`` and ``store verify RUN`` to an argparse
    subparsers object."""
    p = subparsers.add_parser("store", help="inspect or compact a run directory (store)")
    sub = p.add_subparsers(dest="store_cmd", required=True)
    c = sub.add_parser("compact", help="copy the store with samples sorted by particle id")
    c.add_argument("run", help="run directory")
    c.add_argument("--out", help="output run directory (default: RUN-compact)")
    c.set_defaults(func=_cmd_compact)
    i = sub.add_parser("info", help="summary of the manifest: tables, parts, rows, bytes")
    i.add_argument("run", help="run directory")
    i.set_defaults(func=_cmd_info)
    v = sub.add_parser("verify", help="check every part and checkpoint against its digest (exit 1 if any is bad)")
    v.add_argument("run", help="run directory")
    v.set_defaults(func=_cmd_verify)
    return p
