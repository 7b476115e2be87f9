"""The run log and the progress a run shows (the app layer, beside :mod:`hemosph.app.simulate`).

Contract
--------
* :class:`RunLog` writes ``RUN/run.log`` (:data:`RUN_LOG`), plain text, one line per record, flushed as
  written and appended to on ``--resume``: the start-of-run summary (:func:`start_summary`: particles by
  kind, dx, h, c, the first time step, the steps estimate, threads, a memory estimate), the progress lines,
  a guard trip or any other stop, and the end summary (:func:`end_summary`).
* :class:`Progress` shows the run's progress in one of three modes: ``"bar"`` (a tqdm bar on stderr),
  ``"log"`` (``hemosph run --no-progress``: periodic lines on stderr for batch jobs, every
  :data:`LOG_EVERY_S` seconds of wall time or every :data:`LOG_EVERY_FRACTION` of ``t_end``, whichever comes
  first) or ``"none"``.  In every mode the same lines go into run.log when there is one.
* The ETA excludes compilation: the first step compiles (or loads) the numba code, so the rate is measured
  from the end of the first step of this session (:func:`eta_seconds`); until then the bar and the lines say
  ``compiling``.  The ETA is pure arithmetic on (wall clock, simulated time) pairs, so it is tested on
  synthetic timestamps.
"""

from __future__ import annotations

import math
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from hemosph.config.kinds import KIND_NAMES
from hemosph.io.store import (
    RUN_LOG,  # the log's file name, defined with the store's other files
    _fmt_bytes,
)

LOG_EVERY_S = 10.0  # a progress line at least this often (wall-clock seconds)
QUIET_S = 300.0  # wall seconds without a commit to the store after which the log says so (then as often again)
LOG_EVERY_FRACTION = 0.05  # ... and at every 5 % of t_end
BAR_REFRESH_S = 0.5  # the bar's postfix (ETA) is refreshed at most this often from inside a stretch of steps


# ------------------------------------------------------------------------------------------ arithmetic
def eta_seconds(t: float, t_end: float, wall: float, mark: tuple[float, float] | None) -> float | None:
    """Wall seconds left to reach ``t_end`` from simulated time ``t`` at wall clock ``wall``.

    ``mark`` is (wall clock, simulated time) at the end of the first step, when compilation is over; the
    rate is the simulated time advanced since the mark over the wall time since it, so the compilation
    never enters it.  None while compiling (``mark`` None) or when no time has passed since the mark."""
    if mark is None:
        return None
    w0, t0 = mark
    if not (wall > w0 and t > t0):
        return None
    rate = (t - t0) / (wall - w0)
    return max(0.0, (t_end - t) / rate)


def format_duration(s: float | None) -> str:
    """``s`` seconds as H:MM:SS (or M:SS under an hour); ``?`` for None or a non-finite value."""
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    h, rest = divmod(s, 3600)
    m, sec = divmod(rest, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


def next_fraction_time(t: float, t_end: float, fraction: float = LOG_EVERY_FRACTION) -> float:
    """The first multiple of ``fraction * t_end`` after ``t`` (where the next progress line is due)."""
    step = fraction * t_end
    return (math.floor(t / step + 1e-9) + 1) * step


def peak_rss() -> int | None:
    """This process's peak resident memory in bytes (None where the platform does not say)."""
    try:
        import resource
    except ImportError:  # Windows
        return None
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(r) if sys.platform == "darwin" else int(r) * 1024


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


# -------------------------------------------------------------------------------------------- summaries
def particles_by_kind(kind: np.ndarray) -> str:
    """``324 (fluid 100, wall 224)``: the particle count and the count of each kind present."""
    codes, counts = np.unique(np.asarray(kind), return_counts=True)
    parts = ", ".join(f"{KIND_NAMES[int(c)] if 0 <= c < len(KIND_NAMES) else c} {int(n)}"
                      for c, n in zip(codes, counts))
    return f"{int(counts.sum())} ({parts})"


def _array_bytes(obj) -> int:
    return sum(v.nbytes for v in vars(obj).values() if isinstance(v, np.ndarray))


def start_summary(scene, sim, t_end: float, threads: int, *, out=None, resumed: tuple[int, float] | None = None,
                  version: str = "unknown") -> list[str]:
    """The start-of-run lines: scene, particles by kind, dx, h, c, first time step, steps estimate, threads,
    memory estimate (the particle arrays and the neighbour lists at the scene's spacing)."""
    from hemosph.config import budget

    num = scene.numerics
    f = budget.first_step(scene)
    n_steps = budget.estimate_steps(scene, t_end)
    n = int(sim.P.n)
    # neighbour lists: about pi r^2 / dx^2 entries (int32) per particle within r = support + skin, and the
    # half lists of the symmetric pair loop as much again
    r = float(sim.support) + float(sim.skin)
    per = math.pi * r * r / (num.dx * num.dx)
    nl = n * per * 4 * 2
    arrays = _array_bytes(sim.P)
    limit = f"guards.max_steps_estimate = {scene.guards.max_steps_estimate:g}"
    if scene.run.max_steps:
        limit += f", run.max_steps = {scene.run.max_steps}"
    lines = [f"hemosph {version}: run of scene '{scene.scene.name}' started {_now()}"
             + (f", resumed from the checkpoint at step {resumed[0]}, t = {resumed[1]:.6g} s" if resumed else ""),
             f"  run directory: {Path(out).resolve() if out is not None else '(none: nothing recorded)'}",
             f"  particles: {particles_by_kind(sim.P.kind)}",
             f"  dx = {num.dx:.6g} m, h = {sim.h:.6g} m, c = {sim.c:.6g} m/s, first dt = {f.dt:.3g} s "
             f"(bound by the {f.bound}), t_end = {t_end:.6g} s",
             f"  steps estimate: about {n_steps:.3g} (limit {limit})",
             f"  threads: {threads}",
             f"  memory estimate: particle arrays {_fmt_bytes(arrays)}, neighbour lists about {_fmt_bytes(nl)} "
             f"(about {per:.0f} neighbours per particle)"
             + (f"; peak RSS so far {_fmt_bytes(rss)}" if (rss := peak_rss()) is not None else "")]
    return lines


def end_summary(sim, status: str, message: str | None, wall_s: float, progress: Progress | None) -> list[str]:
    """The end-of-run lines: status, steps, simulated time, wall time (the compiling first step apart),
    particle-steps/s after compilation, particles at the end, time per part of the step, peak memory."""
    lines = [f"run ended {_now()}: status {status}" + (f" ({message})" if message else "")]
    steps = int(sim.step_count)
    head = f"  {steps} steps to t = {sim.t:.6g} s in {wall_s:.1f} s wall"
    if progress is not None and progress.compile_s is not None:
        head += f" (first step, compiling: {progress.compile_s:.1f} s)"
        rate = progress.rate()
        if rate is not None:
            head += f", {rate / 1e6:.3g} M particle-steps/s after compilation"
    lines.append(head)
    fluid = int(np.count_nonzero(np.asarray(sim.P.kind) == 0))
    lines.append(f"  particles at the end: {particles_by_kind(sim.P.kind)}; {fluid} fluid")
    timers = getattr(sim, "timers", None) or {}
    if timers:
        lines.append("  time per part: " + ", ".join(f"{k} {v:.2f} s" for k, v in timers.items()))
    mem = []
    nl = getattr(sim, "nl", None)
    if nl is not None:
        mem.append(f"neighbour lists {_fmt_bytes(_array_bytes(nl))}")
    if (rss := peak_rss()) is not None:
        mem.append(f"peak RSS {_fmt_bytes(rss)}")
    if mem:
        lines.append("  memory: " + ", ".join(mem))
    return lines


# ------------------------------------------------------------------------------------------------ files
class RunLog:
    """``RUN/run.log``: lines appended and flushed as written (None path: a log that writes nothing)."""

    def __init__(self, run_dir=None):
        self.path = Path(run_dir) / RUN_LOG if run_dir is not None else None
        self._f = None
        if self.path is not None:
            try:
                self._f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (kept open for the run)
            except OSError as e:  # the run goes on without its log; say so once
                print(f"hemosph: warning: cannot write the run log {self.path}: {e}", file=sys.stderr)

    def write(self, lines) -> None:
        if self._f is None:
            return
        if isinstance(lines, str):
            lines = [lines]
        try:
            self._f.write("".join(f"{line}\n" for line in lines))
            self._f.flush()
        except OSError:  # a full disk must not stop the run over its log; the store reports its own errors
            pass

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


# --------------------------------------------------------------------------------------------- progress
class Progress:
    """The progress of one run: a bar, periodic lines, or nothing (``mode``), and the lines in the run log.

    :meth:`on_step` is the solver's per-step hook (``Simulation.advance(on_step=...)``); :meth:`update`
    follows each stretch of steps.  ``clock`` is the wall clock (``time.perf_counter``; a test passes its own).
    """

    def __init__(self, mode: str, t_end: float, name: str, *, t0: float = 0.0, log: RunLog | None = None,
                 stream=None, clock=time.perf_counter, committed=None):
        """``committed``: a callable giving the store's last committed step (None: no store); when it has not
        changed for :data:`QUIET_S` of wall time a line says so (issue 26: a run that commits nothing for a
        long time says so in its log), in every mode but ``"none"``, and in the run log."""
        if mode not in ("bar", "log", "none"):
            raise ValueError(f"progress mode must be 'bar', 'log' or 'none', got {mode!r}")
        self.mode, self.t_end, self.name = mode, float(t_end), name
        self.log, self.clock = log, clock
        self.stream = sys.stderr if stream is None else stream
        self.start = clock()
        self.mark: tuple[float, float] | None = None  # (wall, t) when the first step ended
        self.compile_s: float | None = None
        self._steps_after = 0  # steps since the mark
        self._psteps_after = 0  # particle-steps since the mark
        self._last_wall = self.start
        self._last_line = self.start
        self._next_t = next_fraction_time(t0, self.t_end)
        self._last_bar = self.start
        self.committed = committed
        self._commit_seen = committed() if committed is not None else None
        self._commit_wall = self.start
        self._last_quiet = self.start
        self._bar_n = min(t0, self.t_end)
        self.bar = None
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=self.t_end, initial=self._bar_n, unit="s(sim)", desc=name, dynamic_ncols=True,
                            file=self.stream, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s sim [{elapsed}"
                                                         "{postfix}]")
            self.bar.set_postfix_str("compiling", refresh=True)

    # -------------------------------------------------------------------- measures
    def rate(self) -> float | None:
        """Particle-steps per wall second since the end of the first step (None before it, or no time)."""
        if self.mark is None:
            return None
        dt = self._last_wall - self.mark[0]
        return self._psteps_after / dt if dt > 0 and self._steps_after else None

    def eta(self, t: float, wall: float) -> float | None:
        return eta_seconds(t, self.t_end, wall, self.mark)

    def status(self, sim, wall: float) -> str:
        """``compiling`` before the first step ends, else ``ETA 1:23``, the step and the density variation."""
        if self.mark is None:
            return "compiling"
        drho = getattr(sim, "max_density_variation", None)
        return (f"ETA {format_duration(self.eta(sim.t, wall))}, step {sim.step_count}"
                + (f", drho {drho:.2%}" if drho is not None else ""))

    def line(self, sim, wall: float) -> str:
        """One progress line: step, t (its fraction of t_end), particle-steps/s, ETA (or compiling)."""
        frac = min(sim.t, self.t_end) / self.t_end if self.t_end > 0 else 1.0
        head = (f"{self.name}: step {sim.step_count}, t = {sim.t:.6g} / {self.t_end:.6g} s ({frac:.1%}), "
                f"wall {format_duration(wall - self.start)}")
        if self.mark is None:
            return head + ", compiling"
        rate = self.rate()
        rate_s = f"{rate / 1e6:.3g} M particle-steps/s" if rate is not None else "? particle-steps/s"
        return f"{head}, {rate_s}, ETA {format_duration(self.eta(sim.t, wall))}"

    # -------------------------------------------------------------------- hooks
    def on_step(self, sim) -> None:
        """After every step: the first one ends the compilation; a line when one is due."""
        wall = self.clock()
        self._last_wall = wall
        if self.mark is None:
            self.mark = (wall, float(sim.t))
            self.compile_s = wall - self.start
            self._emit(f"{self.name}: first step done in {self.compile_s:.1f} s (compiling); "
                       f"step {sim.step_count}, t = {sim.t:.6g} s")
            self._refresh_bar(sim, wall)
            return
        self._steps_after += 1
        self._psteps_after += int(sim.P.n)
        if self.committed is not None:
            self._watch_commits(sim, wall)
        if wall - self._last_line >= LOG_EVERY_S or sim.t >= self._next_t - 1e-12:
            self._emit(self.line(sim, wall))
            self._last_line = wall
            self._next_t = next_fraction_time(sim.t, self.t_end)
        if self.bar is not None and wall - self._last_bar >= BAR_REFRESH_S:
            self._refresh_bar(sim, wall)

    def _watch_commits(self, sim, wall: float) -> None:
        c = self.committed()
        if c != self._commit_seen:
            self._commit_seen, self._commit_wall = c, wall
        elif wall - self._commit_wall >= QUIET_S and wall - self._last_quiet >= QUIET_S:
            self._last_quiet = wall
            text = (f"{self.name}: nothing committed to the store for {format_duration(wall - self._commit_wall)} "
                    f"of wall time (last committed step {c}); the run is at step {sim.step_count}, t = {sim.t:.6g} s")
            self._emit(text)
            if self.bar is not None:
                self.bar.write(f"hemosph: {text}", file=self.stream)

    def update(self, sim) -> None:
        """After each stretch of steps (an output time): move the bar."""
        if self.bar is not None:
            self._refresh_bar(sim, self.clock())

    def _refresh_bar(self, sim, wall: float) -> None:
        if self.bar is None:
            return
        n = min(sim.t, self.t_end)
        self.bar.update(n - self._bar_n)
        self._bar_n = n
        self.bar.set_postfix_str(self.status(sim, wall))
        self._last_bar = wall

    def _emit(self, text: str) -> None:
        if self.log is not None:
            self.log.write(f"[{_now()}] {text}")
        if self.mode == "log":
            print(f"hemosph: {text}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
