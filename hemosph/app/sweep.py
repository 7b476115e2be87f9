"""Parameter sweeps: a grid or list of scene overrides run as independent tasks on Dask.

    hemosph sweep SWEEP.toml [--scheduler ADDRESS] [--out DIR] [--workers N] [--rerun] [--list] [--dashboard]

Contract
--------
* A sweep file (TOML) has a ``[sweep]`` table and exactly one of ``[grid]`` or ``[[tasks]]``::

      [sweep]
      name = "cavity_re1000"    # default: the file's stem; the default --out is runs/sweeps/NAME
      scene = "cavity"          # built-in scene name, or a TOML path (relative to the sweep file)
      t_end = 30.0              # simulated end time of every task, s (default: the scene's run.t_end)
      errors = ["ghia"]         # error figures per task (see FIGURES; default: none)
      average = 5.0             # figures from the frames of the last `average` s (0: last frame only)
      workers = 2               # local worker processes when no scheduler is given
      threads = 1               # numerics.threads of every task (1: one numba thread per worker process;
                                # 0: leave the scene's value)

      [base]                    # overrides applied to every task (dotted keys, quoted or as TOML tables)
      "fluid.nu" = 1e-3

      [grid]                    # the cartesian product of these lists, in the order written
      "numerics.dx" = [0.025, 0.0125]
      "numerics.eos" = ["absolute", "relative"]

  or, instead of ``[grid]``, an explicit list: ``[[tasks]]`` tables, each an override dict.
  A task's overrides are ``base``, then its grid point or list entry, then ``run.t_end`` (from
  ``t_end``), ``numerics.threads`` (from ``threads``) and ``output.progress = false``.
  A malformed file raises :class:`SweepError` naming the bad key (``sweep.errors``, ``grid.numerics.dx``,
  ``tasks[2]``); a *scene value* that the scene rejects (``numerics.dx = -1``) is not a file error: that
  task fails and its row says why.

* Every task runs :func:`hemosph.simulate` into its own run directory ``OUT/NNN_key-value_...`` and
  returns one row (:func:`run_task`); it never raises.  ``status`` is ``finished``, ``unstable`` (a
  guard stopped the run, ``message`` is the guard's text), ``bad_scene`` (the scene rejected an
  override; ``message`` names the key), ``error`` (any other exception: type and text) or ``lost``
  (the worker process died).  A task whose directory already holds a ``result.json`` with status
  ``finished`` is reused unless ``rerun``; an earlier failed or partial run there is replaced (a
  directory that is not a hemosph run is left alone and the task fails with ``error``).
* Error figures (``errors``), columns of the row: ``ghia`` (cavity scenes, Re = 100, 400 or 1000 from
  U L / nu): ``ghia_rms_u``, ``ghia_rms_v``, ``ghia_max_u``, ``ghia_max_v`` in units of U at Ghia's 17
  points per centreline (:func:`analysis.cavity.errors_at_ghia`, the paper's strip profiles averaged
  over the frames of the last ``average`` s), ``ghia_rms = sqrt((rms_u^2 + rms_v^2)/2)``,
  ``ghia_frames``; ``steadiness`` (any scene): ``ke_rel_change``, the relative change of the fluid's
  kinetic energy over the last second of simulated time.  A figure that cannot be computed leaves
  its columns empty and says why in ``message``; the task still counts as finished.
* :func:`run_sweep` submits the tasks to a Dask cluster: with ``scheduler=None`` the sweep's own cluster
  on this machine (``workers`` processes of one thread, :func:`hemosph.app.sweep_cluster.local_cluster`:
  loopback only, mutual TLS with one-off credentials, so no other client can connect, and no HTTP
  server unless ``dashboard``, ``--dashboard``: then the scheduler's on 127.0.0.1:8787), otherwise the
  cluster at that address, used unchanged (TLS there from dask's ``distributed.comm.tls`` config).  A
  scheduler that does not answer within ``connect_timeout`` (default :data:`CONNECT_TIMEOUT_S`) raises
  :class:`SchedulerUnreachable` naming ``--scheduler`` and the address; the CLI exits 2 with that
  line, no traceback.  A given cluster's workers must be able to import hemosph and see OUT, and
  should run one task at a time, ``dask worker ADDRESS --nthreads 1``: numba's parallel loops must not
  be launched from two threads of one process at once.  It prints a line as each task finishes and
  writes ``OUT/results.parquet`` and ``OUT/results.csv`` (rewritten, atomically,
  after every finished task, so a killed sweep keeps the rows it has): one row per task, sorted by
  task number, with the task's varying keys as columns, ``overrides`` (JSON of all of them), the
  error figures, ``wall_s`` (simulate's wall time, compile excluded: each worker process compiles
  or loads the numba cache once on a tiny cavity before its first task), ``cpu_s`` (the worker
  process's CPU time over the same call: steadier than the wall time on a shared machine), ``steps``, ``t``,
  ``n_particles``, ``n_fluid``, ``particle_steps_per_s``, ``status`` and ``message``.
* CLI exit codes: 0 every task finished, 1 the table was written but some task did not finish,
  2 a bad sweep file or arguments, or an unreachable ``--scheduler``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import shutil
import sys
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from hemosph.app.messages import fail

SWEEP_KEYS = {"name", "scene", "t_end", "errors", "average", "workers", "threads"}
TOP_KEYS = {"sweep", "base", "grid", "tasks"}
STATUSES = ("finished", "unstable", "bad_scene", "error", "lost")
RESULT_FILE = "result.json"
CONNECT_TIMEOUT_S = 10.0  # seconds to wait for a --scheduler before giving up (distributed's default: 30)


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the offending key."""


class SchedulerUnreachable(SweepError):
    """``--scheduler ADDRESS`` did not answer (or is not an address); the message names both."""


@dataclass
class Sweep:
    name: str
    scene: str
    tasks: list[dict]  # each task's own overrides (grid point or list entry), dotted keys
    base: dict = field(default_factory=dict)
    t_end: float | None = None
    errors: tuple[str, ...] = ()
    average: float = 0.0
    workers: int = 2
    threads: int = 1

    def overrides(self, i: int) -> dict:
        """All overrides of task ``i`` (see the module docstring for the order)."""
        ov = {**self.base, **self.tasks[i]}
        if self.t_end is not None:
            ov["run.t_end"] = self.t_end
        if self.threads:
            ov["numerics.threads"] = self.threads
        ov["output.progress"] = False
        return ov

    def varying_keys(self) -> list[str]:
        """The keys set by the grid or the task list, in first-seen order."""
        keys: dict[str, None] = {}
        for t in self.tasks:
            keys.update(dict.fromkeys(t))
        return list(keys)


# --- error figures ------------------------------------------------------------------------------
def _cavity_re(scene) -> int:
    re_ = abs(scene.lid.u) * scene.geometry.length / scene.fluid.nu if scene.fluid.nu > 0 else math.inf
    return int(round(re_))


def _ghia_figures(store, scene, average: float) -> dict:
    """RMS and max error of the centreline profiles at Ghia's 17 points (units of U).

    The paper's strip profiles (particles within dx/2 of the centreline, closed with the wall values)
    of every frame in the last ``average`` s are averaged on a common grid
    (:func:`analysis.cavity.averaged_profiles`, as validation/cavity_ghia.py and
    benchmarks/pysph_cavity.py do), then compared by :func:`analysis.cavity.errors_at_ghia`.
    ``ghia_rms = sqrt((rms_u^2 + rms_v^2) / 2)``.
    """
    from analysis import cavity as C

    re_ = _cavity_re(scene)
    if re_ not in C.GHIA_RE:
        raise ValueError(f"Ghia et al. tabulate Re in {C.GHIA_RE}; this scene has Re = U L / nu = {re_}")
    L, U, dx = scene.geometry.length, scene.lid.u, scene.numerics.dx
    fr = store.frames()
    t_last = float(fr.t.max())
    win = fr[fr.t >= t_last - average - 1e-9] if average > 0 else fr[fr.t == t_last]
    prof = C.averaged_profiles((store.snapshot(float(t)) for t in win.t), L, U, dx)
    e = C.errors_at_ghia(*prof["strip"], re_)
    return {"ghia_re": re_, "ghia_rms_u": e["rms_u"], "ghia_rms_v": e["rms_v"], "ghia_max_u": e["max_u"],
            "ghia_max_v": e["max_v"], "ghia_rms": math.sqrt(0.5 * (e["rms_u"] ** 2 + e["rms_v"] ** 2)),
            "ghia_frames": len(win)}


def _steadiness(store, scene, average: float) -> dict:
    """Relative change of the fluid's kinetic energy over the last time unit (or the whole run)."""
    import numpy as np

    g = store.globals()
    t, ke = g.t.to_numpy(float), g.kinetic_energy.to_numpy(float)
    if t.size < 2 or ke[-1] == 0:
        return {"ke_rel_change": math.nan}
    prev = float(np.interp(max(t[-1] - 1.0, t[0]), t, ke))
    return {"ke_rel_change": abs(ke[-1] - prev) / abs(ke[-1])}


#: name -> (function(store, scene, average) -> dict of figures, scene types it applies to)
FIGURES = {"ghia": (_ghia_figures, ("cavity",)), "steadiness": (_steadiness, None)}


# --- reading a sweep file -----------------------------------------------------------------------
def _flatten(d: dict, where: str, prefix: str = "") -> dict:
    """Nested TOML tables -> dotted keys: {"numerics": {"dx": 1}} and {"numerics.dx": 1} alike."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, where, key + "."))
        else:
            if "." not in key:
                raise SweepError(f"{where}.{key}: an override must be a dotted scene key like numerics.dx")
            out[key] = v
    return out


def _grid_tasks(grid: dict) -> list[dict]:
    flat = _flatten(grid, "grid")
    if not flat:
        raise SweepError("grid: is empty; give at least one key with a list of values")
    for k, vals in flat.items():
        if not isinstance(vals, list) or not vals:
            raise SweepError(f"grid.{k}: must be a non-empty list of values, got {vals!r}")
    keys = list(flat)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(flat[k] for k in keys))]


def _list_tasks(tasks) -> list[dict]:
    if not isinstance(tasks, list) or not tasks:
        raise SweepError("tasks: must be a non-empty array of tables ([[tasks]])")
    out = []
    for i, t in enumerate(tasks):
        if not isinstance(t, dict):
            raise SweepError(f"tasks[{i}]: must be a table of overrides, got {t!r}")
        out.append(_flatten(t, f"tasks[{i}]"))
    return out


def _check_type(key: str, val, types, what: str):
    if isinstance(val, bool) or not isinstance(val, types):
        raise SweepError(f"sweep.{key}: must be {what}, got {val!r}")
    return val


def _scene_of(sw: dict, origin: Path | None) -> str:
    if "scene" not in sw:
        raise SweepError("sweep.scene: missing (a built-in scene name or a TOML path)")
    scene = _check_type("scene", sw["scene"], str, "a scene name or path")
    if origin is not None and scene.endswith(".toml") and not Path(scene).is_absolute():
        scene = str((origin.parent / scene).resolve())
    return scene


def _name_of(sw: dict, default: str) -> str:
    """sweep.name (default: the file's stem): a plain name, since the default --out is runs/sweeps/NAME."""
    from hemosph.config.scene import plain_name_problem

    name = _check_type("name", sw.get("name", default), str, "a string")
    why = plain_name_problem(name)
    if why:
        raise SweepError(f"sweep.name: {why}, got {name!r}")
    return name


def _tasks_of(data: dict) -> list[dict]:
    if ("grid" in data) == ("tasks" in data):
        raise SweepError("grid/tasks: give exactly one of [grid] (a cartesian product) or [[tasks]] (a list)")
    if "tasks" in data:
        return _list_tasks(data["tasks"])
    if not isinstance(data["grid"], dict):
        raise SweepError("grid: must be a table of lists")
    return _grid_tasks(data["grid"])


def _options(sw: dict) -> dict:
    """The [sweep] settings other than scene and name, checked."""
    t_end = sw.get("t_end")
    if t_end is not None and not (_check_type("t_end", t_end, int | float, "a number of seconds") > 0):
        raise SweepError(f"sweep.t_end: must be > 0, got {t_end!r}")
    errors = sw.get("errors", [])
    errors = [errors] if isinstance(errors, str) else errors
    if not isinstance(errors, list) or any(e not in FIGURES for e in errors):
        raise SweepError(f"sweep.errors: must be a list of {sorted(FIGURES)}, got {sw.get('errors')!r}")
    average = float(_check_type("average", sw.get("average", 0.0), int | float, "a number of seconds"))
    workers = _check_type("workers", sw.get("workers", 2), int, "an integer >= 1")
    threads = _check_type("threads", sw.get("threads", 1), int, "an integer >= 0")
    for key, val, lo in (("average", average, 0), ("workers", workers, 1), ("threads", threads, 0)):
        if val < lo:
            raise SweepError(f"sweep.{key}: must be >= {lo}, got {val}")
    return {"t_end": t_end, "errors": tuple(errors), "average": average, "workers": workers, "threads": threads}


def _check_base(scene: str, base: dict, errors) -> None:
    """The base scene must load, and each error figure must apply to its type (task values: per task)."""
    from hemosph.config.scene import SceneError, load_scene

    try:
        s = load_scene(scene, base)
    except SceneError as e:
        raise SweepError(f"sweep.scene / base: the base scene does not load: {e}") from None
    for e in errors:
        types = FIGURES[e][1]
        if types is not None and s.scene.type not in types:
            raise SweepError(f"sweep.errors: {e!r} applies to scenes of type {types}, not {s.scene.type!r} ({scene})")


def parse_sweep(data: dict, *, name: str = "sweep", origin: Path | None = None) -> Sweep:
    """A validated :class:`Sweep` from the parsed TOML ``data`` (see the module docstring)."""
    bad = set(data) - TOP_KEYS
    if bad:
        raise SweepError(f"{sorted(bad)[0]}: unknown table; a sweep file has {sorted(TOP_KEYS)}")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise SweepError("sweep: missing [sweep] table (it names at least the scene)")
    bad = set(sw) - SWEEP_KEYS
    if bad:
        raise SweepError(f"sweep.{sorted(bad)[0]}: unknown key; allowed: {sorted(SWEEP_KEYS)}")
    name = _name_of(sw, name)
    scene = _scene_of(sw, origin)
    tasks = _tasks_of(data)
    if not isinstance(data.get("base", {}), dict):
        raise SweepError("base: must be a table of overrides")
    base = _flatten(data.get("base", {}), "base")
    opts = _options(sw)
    _check_base(scene, base, opts["errors"])
    return Sweep(name=name, scene=scene, tasks=tasks, base=base, **opts)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{path}: not valid TOML: {e}") from None
    return parse_sweep(data, name=path.stem, origin=path)


# --- one task (runs on a worker) ----------------------------------------------------------------
_WARMED: set = set()


def _warm(scene) -> None:
    """Compile (or load from numba's cache) this scene's numerics once per process on a tiny cavity,
    so a task's wall time excludes it.  Best effort: a failure here shows up in the task itself."""
    import dataclasses

    from hemosph.config.scene import load_scene
    from hemosph.run.solver import Simulation

    num = {f"numerics.{k}": v for k, v in dataclasses.asdict(scene.numerics).items() if k not in ("dx", "u_max")}
    sig = json.dumps({**num, "tracking.select": scene.tracking.select}, sort_keys=True, default=str)
    if sig in _WARMED:
        return
    _WARMED.add(sig)
    try:
        tiny = load_scene("cavity", {**num, "numerics.dx": 0.1, "fluid.nu": 0.01,
                                     "tracking.select": scene.tracking.select})
        sim = Simulation(tiny)
        sim.step()
        sim.step()
    except Exception:  # noqa: BLE001 - warm-up only
        pass


def _slug(i: int, task: dict) -> str:
    parts = [f"{k.rsplit('.', 1)[-1]}-{v:.6g}" if isinstance(v, float) else f"{k.rsplit('.', 1)[-1]}-{v}"
             for k, v in task.items()]
    s = re.sub(r"[^A-Za-z0-9.+-]+", "_", "_".join(parts))[:80]
    return f"{i:03d}_{s}" if s else f"{i:03d}"


def _row_base(spec: dict) -> dict:
    return {"task": spec["task"], "run_dir": spec["run_dir"], **spec["task_overrides"],
            "overrides": json.dumps(spec["overrides"], sort_keys=True, default=str)}


def _reused(run_dir: Path) -> dict | None:
    f = run_dir / RESULT_FILE
    if not f.is_file():
        return None
    try:
        row = json.loads(f.read_text())
    except (OSError, ValueError):
        return None
    return row if row.get("status") == "finished" else None


def _clear(run_dir: Path) -> None:
    """Remove a previous attempt: only a directory that is a hemosph store or empty."""
    if not run_dir.exists():
        return
    if (run_dir / "manifest.json").exists() or (run_dir / RESULT_FILE).exists() or not any(run_dir.iterdir()):
        shutil.rmtree(run_dir)
    else:
        raise FileExistsError(f"{run_dir} exists and is not a hemosph run directory; remove it or choose --out")


def _simulate(spec: dict, row: dict) -> None:
    """Load, run and analyse one task, filling ``row`` (raises on failure)."""
    from hemosph.app.simulate import simulate
    from hemosph.config.scene import load_scene
    from hemosph.io.store import open_store

    scene = load_scene(spec["scene"], spec["overrides"])
    _warm(scene)
    c0 = time.process_time()
    res = simulate(scene, out=spec["run_dir"], progress=False, meta={"sweep": spec["sweep"], "task": spec["task"]})
    row.update(status="finished", message="", wall_s=res.wall_s, cpu_s=time.process_time() - c0, steps=res.steps,
               t=res.t, n_particles=res.n_particles, n_fluid=res.n_fluid, particle_steps_per_s=res.particle_steps_per_s)
    if spec["errors"]:
        store = open_store(spec["run_dir"])
        for name in spec["errors"]:
            try:
                row.update(FIGURES[name][0](store, scene, spec["average"]))
            except Exception as e:  # noqa: BLE001 - a figure that cannot be computed is reported, not fatal
                row["message"] += f"{name}: {type(e).__name__}: {e}; "


def run_task(spec: dict) -> dict:
    """Run one task (a dict made by :func:`task_specs`) and return its row; never raises."""
    from hemosph.config.scene import SceneError
    from hemosph.run.diagnostics import Unstable

    run_dir = Path(spec["run_dir"])
    if not spec.get("rerun") and (old := _reused(run_dir)) is not None:
        return {**old, "message": (old.get("message") or "") + "reused from an earlier sweep; "}
    row = _row_base(spec)
    t0 = time.perf_counter()
    owned = False  # True once run_dir is ours to write (never a foreign directory)
    try:
        _clear(run_dir)
        owned = True
        _simulate(spec, row)
    except Unstable as e:
        row.update(status="unstable", message=str(e), steps=e.step, t=e.t)
    except SceneError as e:
        row.update(status="bad_scene", message=str(e))
    except Exception as e:  # noqa: BLE001 - a task never takes the sweep down
        last = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
        where = f" (at {Path(last.filename).name}:{last.lineno})" if last else ""
        row.update(status="error", message=f"{type(e).__name__}: {e}{where}")
    row.setdefault("wall_s", time.perf_counter() - t0)
    row["worker_pid"] = os.getpid()
    if owned:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / RESULT_FILE).write_text(json.dumps(row, indent=1, default=_json_default))
    return row


def _json_default(v):
    if hasattr(v, "item"):
        return v.item()
    return str(v)


def task_specs(sweep: Sweep, out: Path, rerun: bool = False) -> list[dict]:
    """One plain dict per task (picklable, no hemosph objects) for :func:`run_task`."""
    return [{"sweep": sweep.name, "task": i, "scene": sweep.scene, "task_overrides": t,
             "overrides": sweep.overrides(i), "run_dir": str(out / _slug(i, t)), "errors": list(sweep.errors),
             "average": sweep.average, "rerun": rerun} for i, t in enumerate(sweep.tasks)]


# --- the results table --------------------------------------------------------------------------
def results_frame(rows: list[dict], keys: list[str]):
    """The results table: rows sorted by task, varying keys first; mixed-type columns become text."""
    import pandas as pd

    df = pd.DataFrame(rows).sort_values("task", ignore_index=True)
    lead = ["task", *[k for k in keys if k in df.columns]]
    tail = ["status", "message"]
    df = df[lead + [c for c in df.columns if c not in lead + tail] + [c for c in tail if c in df.columns]]
    for c in df.columns:
        if df[c].dtype == object:
            kinds = {type(v) for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))}
            if len(kinds) > 1 or kinds - {str}:
                df[c] = df[c].map(lambda v: None if v is None else (v if isinstance(v, str) else json.dumps(v)))
    return df


def write_results(df, out: Path) -> tuple[Path, Path]:
    """Write results.parquet and results.csv under ``out``, each atomically (temp file + rename)."""
    out.mkdir(parents=True, exist_ok=True)
    pq, csv = out / "results.parquet", out / "results.csv"
    for path, write in ((pq, lambda p: df.to_parquet(p, index=False)), (csv, lambda p: df.to_csv(p, index=False))):
        tmp = path.with_name(f".{path.name}.tmp")
        write(tmp)
        os.replace(tmp, path)
    return pq, csv


def _lost_row(spec: dict, exc: BaseException) -> dict:
    return {**_row_base(spec), "status": "lost", "message": f"{type(exc).__name__}: {exc}"}


def _progress_line(k: int, n: int, row: dict, task: dict) -> str:
    vals = ", ".join(f"{key}={v}" for key, v in task.items())
    s = f"[{k}/{n}] task {row['task']:03d} ({vals}): {row['status']}"
    if row["status"] == "finished":
        s += f" in {row.get('wall_s', math.nan):.1f} s, {row.get('particle_steps_per_s', math.nan) / 1e6:.2f} Mpps"
        if "ghia_rms" in row:
            s += f", RMS u {row['ghia_rms_u']:.4f} v {row['ghia_rms_v']:.4f}"
    else:
        s += ": " + " ".join(str(row.get("message", "")).split())[:300]
    return s


def connect(scheduler: str, timeout: float = CONNECT_TIMEOUT_S):
    """A ``distributed.Client`` for the scheduler at ``scheduler``, or :class:`SchedulerUnreachable`."""
    from distributed import Client

    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        why = " ".join(str(e).split())[:300] or type(e).__name__
        raise SchedulerUnreachable(f"--scheduler {scheduler}: no Dask scheduler answered there within {timeout:g} s "
                                   f"({type(e).__name__}: {why})") from None


def run_sweep(sweep: Sweep, out: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              rerun: bool = False, client=None, echo=print, dashboard: bool = False,
              connect_timeout: float = CONNECT_TIMEOUT_S):
    """Run every task of ``sweep`` on Dask and return the results table (pandas DataFrame).

    ``client``: an existing ``distributed.Client`` to submit to (left open); otherwise one is made for
    ``scheduler`` (:func:`connect`) or for the sweep's own cluster, and closed at the end.
    """
    from distributed import Client, as_completed

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = task_specs(sweep, out, rerun)
    keys = sweep.varying_keys()
    cluster = None
    own = client is None
    if client is not None:
        where = f"the cluster of the given client ({getattr(client.scheduler, 'address', '?')})"
    elif scheduler is None:
        from hemosph.app.sweep_cluster import DASHBOARD_ADDRESS, local_cluster

        cluster = local_cluster(workers or sweep.workers, dashboard=dashboard)
        client = Client(cluster)  # takes cluster.security
        where = (f"a local cluster of {workers or sweep.workers} worker processes (TLS on 127.0.0.1, "
                 + (f"dashboard on http://{DASHBOARD_ADDRESS} or the next free port)" if dashboard
                    else "no HTTP server)"))
    else:
        client = connect(scheduler, connect_timeout)
        where = f"the cluster at {scheduler}"
    rows: list[dict] = []
    try:
        echo(f"sweep {sweep.name}: {len(specs)} tasks of scene {sweep.scene} on {where}; results in {out}")
        futures = {client.submit(run_task, s, key=f"hemosph-sweep-{sweep.name}-{s['task']}-{time.time_ns()}",
                                 pure=False): s for s in specs}
        for k, fut in enumerate(as_completed(futures), 1):
            try:
                row = fut.result()
            except Exception as e:  # noqa: BLE001 - the worker died (KilledWorker) or the task was cancelled
                row = _lost_row(futures[fut], e)
            rows.append(row)
            echo(_progress_line(k, len(specs), row, futures[fut]["task_overrides"]))
            write_results(results_frame(rows, keys), out)
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
    df = results_frame(rows, keys)
    pq, csv = write_results(df, out)
    n_ok = int((df.status == "finished").sum())
    echo(f"sweep {sweep.name}: {n_ok} of {len(df)} tasks finished; table: {pq} and {csv}")
    return df


# --- command line -------------------------------------------------------------------------------
def cmd_sweep(a) -> int:
    try:
        sweep = load_sweep(a.file)
    except SweepError as e:
        return fail(str(e))
    if a.workers is not None and a.workers < 1:
        return fail(f"--workers must be >= 1, got {a.workers}")
    out = Path(a.out) if a.out else Path("runs") / "sweeps" / sweep.name
    if a.list:
        for spec in task_specs(sweep, out):
            print(f"{spec['run_dir']}  {json.dumps(spec['overrides'], default=str)}")
        return 0
    try:
        df = run_sweep(sweep, out, scheduler=a.scheduler, workers=a.workers, rerun=a.rerun, dashboard=a.dashboard)
    except SchedulerUnreachable as e:
        return fail(str(e))
    except KeyboardInterrupt:
        print(f"hemosph: interrupted; {out}/results.* hold the rows finished so far.", file=sys.stderr)
        return 130
    return 0 if (df.status == "finished").all() else 1


def add_cli(subparsers) -> argparse.ArgumentParser:
    """Register ``hemosph sweep`` on the CLI's subparsers."""
    p = subparsers.add_parser("sweep", help="run a grid or list of scene overrides on Dask",
                              description=__doc__.split("Contract")[0].strip(),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", help="sweep file (TOML)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="use the Dask cluster at this address (default: a "
                   "LocalCluster on this machine)")
    p.add_argument("--out", help="directory for the run directories and results (default: runs/sweeps/NAME)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: sweep.workers)")
    p.add_argument("--dashboard", action="store_true", help="serve the local cluster's Dask dashboard on "
                   "127.0.0.1:8787 (default: the local cluster runs no HTTP server)")
    p.add_argument("--rerun", action="store_true", help="rerun tasks that finished in an earlier sweep")
    p.add_argument("--list", action="store_true", help="print each task's run directory and overrides, run nothing")
    p.set_defaults(func=cmd_sweep)
    return p


__all__ = ["Sweep", "SweepError", "SchedulerUnreachable", "CONNECT_TIMEOUT_S", "connect", "FIGURES", "STATUSES",
           "load_sweep", "parse_sweep", "run_sweep", "run_task", "task_specs", "results_frame", "write_results",
           "add_cli"]
