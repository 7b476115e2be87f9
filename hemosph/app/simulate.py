"""``simulate``: run a scene into a store (the Python API behind ``hemosph run``).

Contract
--------
* :func:`simulate` builds a :class:`hemosph.run.solver.Simulation`, drives it to ``t_end`` and records
  frames, samples, globals, events, checkpoints and the particles table through
  :class:`hemosph.io.store.Recorder` at the scene's output intervals; ``resume=True`` continues a store from
  its newest checkpoint, bit for bit.
* The store is closed with the run's status (``finished``, ``failed``, ``interrupted``) and its message.
* With a run directory, ``RUN/run.log`` (:mod:`hemosph.app.runlog`) receives the start-of-run summary, the
  progress lines, a guard trip or other stop, and the end summary; ``progress="log"`` (``hemosph run
  --no-progress``) prints the progress lines on stderr as well, ``True`` draws a bar whose ETA excludes the
  compiling first step.
* This module joins the run layer (the solver) to the io layer (the store), so it sits above both.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hemosph.config.kinds import Kind
from hemosph.config.scene import Scene, SceneError, dump_scene
from hemosph.physics._numba import get_threads
from hemosph.run.diagnostics import Unstable
from hemosph.run.solver import Simulation

FLUSH_WALL_S = 20.0  # commit buffered output at least this often (wall-clock seconds)


@dataclass
class RunResult:
    out: Path | None
    steps: int
    t: float
    wall_s: float
    n_particles: int
    n_fluid: int
    status: str
    message: str | None = None
    resumed_from: int | None = None  # the checkpoint step a resumed run continued from
    skipped: tuple = ()  # (path, problem) of the newer checkpoints a resumed run passed over
    periodic_cycle: int | None = None  # the cycle the periodic-state criterion found periodic (None: not, or off)

    @property
    def particle_steps_per_s(self) -> float:
        return self.n_particles * self.steps / self.wall_s if self.wall_s > 0 else float("nan")


_RESUME_DROP = ("particles",)  # tables a resumed run writes again whole (the solver's particles table)
# scene keys that may differ when resuming: they do not change the results
_RESUME_FREE = {("numerics", "threads"), ("output", "progress"), ("run", "t_end")}


def _stored_scene_text(scene: Scene, out: Path) -> str:
    """The store's scene.toml, checked against ``scene`` (equal up to :data:`_RESUME_FREE`)."""
    from hemosph.config.scene import load_scene, to_dict

    path = out / "scene.toml"
    if not path.exists():
        return dump_scene(scene)
    stored, given = to_dict(load_scene(path)), to_dict(scene)
    diff = [f"{t}.{k}" for t, tab in given.items() for k, v in tab.items()
            if (t, k) not in _RESUME_FREE and stored.get(t, {}).get(k) != v]
    if diff:
        raise SceneError(f"cannot resume {out}: the scene differs from its scene.toml in {', '.join(diff)}")
    return path.read_text(encoding="utf-8")


def _prime_monitor(monitor, out: Path, t_ckpt: float) -> None:
    """Feed a resumed run's periodic-state monitor the frames its store kept of the cycle before the
    checkpoint's and of that cycle (what the monitor would hold had the run not stopped)."""
    from hemosph.io.store import Store

    st = Store(out)
    k, _ = monitor.cycle_phase(t_ckpt)
    start = monitor.t0 + (k - 1) * monitor.T - 0.5 * monitor.fi
    cols = ["id", "kind", "x", "y", "u", "v", "m"]
    frames = st.manifest["frames"]
    if frames:  # the run's first frame fixes the monitor's grid
        monitor.set_origin({c: v.to_numpy() for c, v in st.frame(int(frames[0][0]), columns=cols).items()})
    for step, t in frames:
        if start <= t <= t_ckpt + 1e-12:
            df = st.frame(int(step), columns=cols)
            monitor.observe(int(step), float(t), {c: df[c].to_numpy() for c in df.columns})


def _periodic_line(row: dict, monitor) -> str:
    """The run log's line for a cycle of the periodic-state criterion."""
    if not np.isfinite(row["field_diff"]):
        return f"periodic state: cycle {row['cycle']} done (the first: nothing to compare yet)"
    verdict = (f"periodic from cycle {row['cycle']}: the run stops at t = {monitor.stop_time(math.inf):.6g} s"
               if row["converged"] else "not periodic yet")
    return (f"periodic state: cycle {row['cycle']} against {row['cycle'] - 1}: field {row['field_diff']:.3g} "
            f"(floor {row['field_floor']:.3g}), kinetic energy {row['ke_change']:.3g}, circulation "
            f"{row['gamma_pos_change']:.3g} / {row['gamma_neg_change']:.3g}, vortex centre "
            f"{row['centre_shift'] * 1e3:.3g} mm; passes: {row['passes'] or 'none'}; {verdict}")


def simulate(scene: Scene, out: str | Path | None = None, t_end: float | None = None, *,
             progress: bool | str | None = None, meta: dict | None = None, resume: bool = False,
             start_if_missing: bool = False) -> RunResult:
    """Run ``scene`` to ``t_end`` (default ``run.t_end``), recording into ``out`` when given.

    ``resume=True`` continues the store at ``out`` from its newest good checkpoint (from the start when it has
    none): a checkpoint that fails its digest or does not load, or whose rewind would keep a bad part
    (missing, truncated, digest mismatch), is passed over for the next older one (:attr:`RunResult.skipped`);
    when none is good it refuses (StoreError) before the store is touched.  Where ``out`` holds no
    manifest.json it refuses (:class:`hemosph.io.store.StoreError`): always if checkpoints are there (a
    damaged store), else unless ``start_if_missing`` (then a fresh run).  What was recorded after that
    checkpoint is dropped
    (:meth:`hemosph.io.store.Recorder.rewind`, the particles table too) and recorded again, so the store ends
    holding the rows of an uninterrupted run, bit for bit.  The scene must equal the store's scene.toml up
    to numerics.threads, output.progress and run.t_end (else :class:`SceneError`).  Every checkpoint hands
    the pending events to the store and is followed by a neighbour-list rebuild, which the resumed run
    repeats (:meth:`Simulation.rebuild_neighbors`).

    With ``periodic.max_cycles`` > 0 (the default ``t_end`` is then t0 + max_cycles T) every frame goes to a
    :class:`hemosph.run.periodic.PeriodicMonitor`, each cycle's row to the store's ``periodic`` table and a
    line to the run log, and the run ends at the end of the first periodic cycle
    (:attr:`RunResult.periodic_cycle`); a resumed run primes the monitor from the frames its store kept.

    ``progress``: ``True`` a progress bar (its ETA measured from the end of the first step, which compiles;
    ``compiling`` until then), ``"log"`` periodic progress lines on stderr (every 10 s of wall time or 5 %
    of ``t_end``: step, t, particle-steps/s, ETA) for batch jobs, ``False`` nothing; default
    ``output.progress`` (a bar or nothing).  With ``out``, the run log ``out/run.log`` is written in every
    mode (:mod:`hemosph.app.runlog`).
    """
    from hemosph.app.runlog import Progress, RunLog, end_summary, start_summary
    from hemosph.io.geometry import geometry_record
    from hemosph.io.store import Recorder

    t_end = scene.end_time if t_end is None else float(t_end)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ValueError(f"t_end must be > 0, got {t_end!r}")
    if resume and out is None:
        raise ValueError("resume needs the run directory (out)")
    monitor = None
    if scene.periodic.max_cycles:
        if out is None:
            raise ValueError("periodic.max_cycles > 0 compares the frames a store records: give the run "
                             "directory (out)")
        from hemosph.run.periodic import PeriodicMonitor

        monitor = PeriodicMonitor(scene)
    show = scene.output.progress if progress is None else progress
    if show not in (True, False, "log"):
        raise ValueError(f"progress must be True, False or 'log', got {show!r}")
    mode = "log" if show == "log" else "bar" if show else "none"
    sim = Simulation(scene)
    rec = None
    ckpt = None
    if out is not None:
        info = {"threads": get_threads(), "n_particles": sim.P.n,
                "n_fluid": int(np.count_nonzero(sim.P.kind == 0)), "c": sim.c, "h": sim.h}
        info.update(meta or {})
        if resume and not (Path(out) / "manifest.json").exists():
            from hemosph.io.store import StoreError, list_checkpoints

            if list_checkpoints(out):  # a damaged store: starting afresh would throw its checkpoints away
                raise StoreError(f"cannot resume {out}: its manifest.json is missing but it holds checkpoints "
                                 f"({', '.join(p.name for p in list_checkpoints(out))}); restore the manifest or "
                                 "choose another --out")
            if not start_if_missing:
                raise StoreError(f"nothing to resume in {out}: no manifest.json there; run without --resume to "
                                 "start, or pass --start-if-missing with --resume")
            resume = False
        text = _stored_scene_text(scene, Path(out)) if resume else dump_scene(scene)
        # the Recorder takes the run directory's writer lock and, resuming, finds the newest good checkpoint
        # before it marks the store running (it refuses, leaving the store as it was, when there is none)
        rec = Recorder(Path(out), text, meta=info, resume=resume, resume_drop=_RESUME_DROP)
        try:
            rec.write_geometry(geometry_record(scene, sim.layout, sim.openings))  # the store is self-contained
            if resume:
                ckpt = rec.checkpoint
                if ckpt is not None:
                    sim.restore(ckpt[2], ckpt[3])
                # forget what the killed run recorded after the checkpoint (bad parts and newer checkpoints
                # included); the particles table is rewritten
                rec.rewind(ckpt[0] if ckpt is not None else -1, drop=_RESUME_DROP)
                if monitor is not None and ckpt is not None:
                    _prime_monitor(monitor, Path(out), ckpt[1])
        except BaseException as e:  # never leave the store "running" and locked
            try:
                rec.close(status="failed", message=f"{type(e).__name__}: {e} (while opening the store)")
            except Exception:  # the original error is the one to report; close released the lock
                pass
            raise
    fi, gi = scene.output.frame_interval, scene.output.globals_interval
    ci = scene.output.checkpoint_interval
    next_frame, next_glob = 0.0, 0.0
    next_ckpt = ci if ci > 0 else math.inf
    runlog = RunLog(out) if out is not None else None
    if runlog is not None:
        from hemosph import __version__

        try:
            runlog.write(start_summary(scene, sim, t_end, get_threads(), out=out, version=__version__,
                                       resumed=(ckpt[0], ckpt[1]) if ckpt is not None else None))
        except Exception as e:  # the log never stops a run (the store is open: it must be closed)
            runlog.write(f"start summary unavailable: {type(e).__name__}: {e}")
    prog = Progress(mode, t_end, scene.scene.name, t0=sim.t, log=runlog,
                    committed=(lambda: rec.manifest.get("last_committed_step")) if rec is not None else None)
    n_fluid = int(np.count_nonzero(sim.P.kind == 0))
    t_wall0 = time.perf_counter()
    status, message = "finished", None

    last = {"frame": -1, "glob": -1, "sample": -1}
    si = scene.tracking.interval
    next_sample = 0.0 if scene.tracking.select != "none" else math.inf
    if ckpt is not None:  # the output schedule as it was at the checkpoint
        sched = ckpt[3]["schedule"]
        next_frame, next_glob, next_ckpt, next_sample = (sched[k] for k in ("frame", "glob", "ckpt", "sample"))
        last.update(sched["last"])
    if rec is None:  # nothing to record: no output times to stop at (they would never move on)
        next_frame = next_glob = next_ckpt = next_sample = math.inf

    def record(force=False):
        nonlocal next_frame, next_glob, next_sample, t_end
        if rec is None:
            return
        if (sim.t >= next_sample - 1e-12 or (force and next_sample < math.inf)) and last["sample"] != sim.step_count:
            last["sample"] = sim.step_count
            rows = sim.sample_arrays()
            if rows is not None:
                rec.add_rows("samples", rows)
            while next_sample <= sim.t + 1e-12:
                next_sample += si
        if (sim.t >= next_glob - 1e-12 or force) and last["glob"] != sim.step_count:
            last["glob"] = sim.step_count
            row = {"step": sim.step_count, "t": sim.t, "dt": sim.last_dt,
                   "kinetic_energy": sim.kinetic_energy(),
                   "max_density_variation": float(getattr(sim, "max_density_variation", 0.0)),
                   "n_fluid": int(np.count_nonzero(sim.P.kind == Kind.fluid)),
                   "wall_s": time.perf_counter() - t_wall0}
            if sim.openings:
                row.update(sim.ledger_row())
            rec.add_globals(row)
            sim.flush_events(rec)
            while next_glob <= sim.t + 1e-12:
                next_glob += gi
        if (sim.t >= next_frame - 1e-12 or force) and last["frame"] != sim.step_count:
            last["frame"] = sim.step_count
            arrays = sim.snapshot_arrays()
            rec.add_frame(sim.step_count, sim.t, arrays)
            if monitor is not None:
                row = monitor.observe(sim.step_count, sim.t, arrays)
                if row is not None:
                    rec.add_rows("periodic", {k: np.array([v]) for k, v in row.items()})
                    runlog.write(_periodic_line(row, monitor))
                    t_end = monitor.stop_time(t_end)
            while next_frame <= sim.t + 1e-12:
                next_frame += fi

    try:
        sim.check_guards()
        record()
        max_steps = scene.run.max_steps
        last_flush = [time.perf_counter()]
        while sim.t < t_end - 1e-12:
            target = min(next_frame, next_glob, next_ckpt, next_sample, t_end)
            sim.advance(target, max_steps=(max_steps - sim.step_count) if max_steps else 0, on_step=prog.on_step)
            record()
            if rec is not None and time.perf_counter() - last_flush[0] > FLUSH_WALL_S:
                rec.flush()  # commit what is buffered: a killed run loses at most this much
                last_flush[0] = time.perf_counter()
            if rec is not None and sim.t >= next_ckpt - 1e-12:
                while next_ckpt <= sim.t + 1e-12:
                    next_ckpt += ci
                sim.flush_events(rec)  # every row up to this step is committed before the checkpoint
                arrays, state = sim.checkpoint_state()
                state["schedule"] = {"frame": next_frame, "glob": next_glob, "ckpt": next_ckpt,
                                     "sample": next_sample, "last": dict(last)}
                rec.write_checkpoint(sim.step_count, sim.t, arrays, state)
                sim.rebuild_neighbors()  # as the run resumed from this checkpoint does
            prog.update(sim)
            if max_steps and sim.step_count >= max_steps:
                break
        if rec is not None and sim.t > 0:
            record(force=True)
        if rec is not None:
            sim.flush_events(rec)
            rec.add_rows("particles", sim.particles_table())
    except Unstable as e:
        status, message = "failed", str(e)
        if runlog is not None:
            runlog.write(f"GUARD TRIP: {e}")
        raise
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted at step {sim.step_count}, t = {sim.t:.6g} s"
        raise
    except SystemExit as e:  # a signal turned into an exit (the CLI's SIGTERM handler)
        status, message = "interrupted", f"{e} at step {sim.step_count}, t = {sim.t:.6g} s"
        raise
    except BaseException as e:  # anything else (a full disk, out of memory, a bug): never "finished"
        status, message = "failed", f"{type(e).__name__}: {e} (at step {sim.step_count}, t = {sim.t:.6g} s)"
        raise
    finally:
        wall = time.perf_counter() - t_wall0
        prog.close()
        if runlog is not None:
            try:
                if status != "finished" and not (message or "").startswith("run stopped by guard"):
                    runlog.write(f"{status.upper()}: {message}")
                runlog.write(end_summary(sim, status, message, wall, prog))
            except Exception as e:  # never in the way of closing the store
                runlog.write(f"end summary unavailable: {type(e).__name__}: {e}")
            finally:
                runlog.close()
        if rec is not None:
            if status != "finished":  # a stop between outputs: the events of the steps done go with their rows
                try:
                    sim.flush_events(rec)
                except Exception:  # noqa: BLE001 -- never in the way of closing the store
                    pass
            try:
                rec.close(status=status, message=message)
            except OSError:
                if status == "finished":  # the run is done but its store could not be closed: say so
                    raise
    return RunResult(Path(out) if out is not None else None, sim.step_count, sim.t, wall, sim.P.n, n_fluid,
                     status, message, ckpt[0] if ckpt is not None else None,
                     tuple(rec.skipped) if rec is not None else (),
                     monitor.converged_cycle if monitor is not None else None)
