"""The analysis report of a run with openings (the LV scenes): figures, tables and a summary.md.

Contract
--------
``make_report(run, out=None, *, cycle_period=None, cycle=None, ...)`` reads the store at ``run`` (a run
directory or a :class:`hemosph.io.store.Store`; read only, never the solver) and writes the report directory
``out`` (default ``RUN/report``)::

    summary.md              the run's parameters, every piece below with its figures embedded, and what
                            was skipped and why
    report.json             {"pieces": [{name, title, status, reason, files, seconds}], ...}
    velocity_maps.png       velocity vector maps at ``times`` [s] into the analysed cycle (the paper's
    velocity_t{t}s.png      Fig. 7; one panel, and one file per instant named by its absolute time t):
                            u, v interpolated (analysis.fields.to_grid) onto a grid masked to the fluid
                            (Shepard sum >= 0.5 and inside the outline), arrows coloured by speed on one
                            colour scale, over the outline; from the frame nearest each instant
    animation.gif           the particles moving over the analysed cycle, coloured by speed
                            (analysis.animation.short_gif: at most 60 frames and 2 MB)
    pathlines_t.png         pathlines of particles released at several locations at the start of the
    pathlines_tau.png       analysed cycle, followed until they leave (the paper's Fig. 8), coloured by
    pathlines.csv           time since release and by shear stress
    residence_map.png       Eulerian residence-time map at the end of the analysed cycle (or of the run)
    residence_km.png/.csv   residence-time distribution (first entry to final exit, one value per
                            particle): Kaplan-Meier survival per cohort (inflow through the inlet,
                            backflow through the outlet, initial), censored at t_end
    washout.png/.csv        washout from t = 0 over the complete cycles, with the well-mixed references:
                            through-flow exp(-n SV / V) (a rigid chamber) and batch (1 - EF)^n (a chamber
                            that fills, then ejects), EF = SV / V = net stroke volume / volume
    components.csv/.md      four-component volumes per cycle (Eriksson et al. 2010) by the inflow (inlet)
                            and outflow (outlet) openings, the backflow through the outlet apart, with the
                            prescribed inflow of each cycle beside the measured one
    residence_km_cycles.png/.csv
                            Kaplan-Meier of the inflow per cycle of entry and pooled from ``first_cycle``
                            (the periodic-state criterion, default 1: the start-up cycle 0 left out)
    residence_phase.png/.csv  residence-time maps at four phases, mean and std over the cycles >= first_cycle
    stagnant.csv            area with residence time > 2 T at the end of the window (grid and particles), m^2
                            and fraction of the chamber
    entry_phase_km.png/.csv residence time of the inflow by its phase of entry (the inlet law's waves: E, A)
    region_exposure.csv     mean exposure time per tracking region (the solver's region crossing events)
    residence_eulerian.png/.csv
                            dT/dt + u . grad T = 1 on a grid through the frames against the particle ages:
                            the fields, their difference map and the RMS
    ftle.png/.csv           forward and backward FTLE at the middle of the window with their ridges, and
                            their change at half the integration time and twice the seed spacing
    wall_shear.png/.csv, wall_shear_stats.csv
                            wall shear stress along the outline over the window (s-t map), TAWSS and OSI
    vortex_tracks.png/.csv  vortex-centre tracks over the analysed cycle (Graftieaux Gamma1/Gamma2), cores
                            smaller than the kernel-support disc or weaker than 5 % of the strongest and
                            tracks shorter than 3 frames dropped (analysis.vortex.cores_from_store); the
                            summary says how many
    shear_sacc.png, shear_hi.png, shear_joint.png, shear_stats.csv
                            shear-exposure distributions (stress accumulation, hemolysis index) per
                            cohort (initial, inflow) and the joint residence time / stress accumulation
    periodicity.csv         the velocity field of the analysed cycle against the cycle before, phase by phase
    periodic_state.png/.csv the run's periodic-state criterion per cycle (analysis.periodic_state), with each
                            metric's threshold and noise floor and the verdict
    uncertainty.csv         with ``uncertainty=`` a committed resolution study: each metric as value +- its
                            grid-convergence uncertainty (analysis.uncertainty)

* Cycles: cycle k is ``[k T, (k + 1) T]`` (``k = 0, 1, ...``, as in :mod:`analysis.residence`) with
  ``T = cycle_period`` or the scene's ``inlet.period``.  The analysed cycle is ``cycle`` or the last
  complete one (``(k + 1) T <= t_end``).  Without a period or a complete cycle the cycle-based pieces
  (washout, components) are skipped; the velocity maps, the pathlines and the vortex track then use the
  whole run (maps at up to four frames spread over it), and summary.md says so.
* Robustness: every piece runs on its own; an exception in one (an expected :class:`Skip`, e.g. "no
  vortex core found", or any error) is caught, the piece is listed as skipped with its reason in
  summary.md and report.json (its section reads "Not available: <reason>"), and the others are written.
  Only an unreadable store raises.
* Geometry (the outline, the inlet's segment and width, the inflow law) comes from the store's geometry
  record (:meth:`hemosph.io.store.Store.geometry`), never from the geometry builder or the solver.  An old
  store without the record is read from its scene.toml; what that does not hold (the outline and segments
  of a scene made by a geometry builder) is named in summary.md, and the pieces go on without it (no
  outline mask, no inlet release point, no prescribed inflow).
* The prescribed inflow (int U(t) W dt over the run and per cycle, summed over the inlets) uses the solver's
  own waveform, :func:`hemosph.config.inflow.inlet_volume`, with each inlet's recorded law and width W; the
  measured one is the globals' ``inlet_volume`` (else ``mass_in / rho0``).
* Progress messages go to stderr (``progress=False`` silences them).  SI units on every axis and in
  every table (2-D volumes are areas per unit depth, m^2); figures in the style of :mod:`analysis.plots`.
* ``python -m analysis.report RUN [--out DIR] [--cycle-period T] [--cycle K]`` and
  ``hemosph report RUN ...`` (:func:`cli_main`) run it; exit code 0 when summary.md was written (even
  with skipped pieces), 2 for bad input (no store at RUN, T <= 0, K < 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hemosph.config.inflow import inlet_volume, law_from
from hemosph.io import geometry
from hemosph.io.store import Store, open_store

from . import fields, ftle, pathlines, plots, residence, residence_cycles, residence_eulerian, shear, vortex, wall_shear

__all__ = ["DEFAULT_TIMES", "Skip", "Piece", "Report", "make_report", "velocity_figure", "add_arguments", "cli_main",
           "main"]

#: Instants of the velocity maps [s into the cycle]: the paper's Fig. 7 (Shahriari et al. 2010).
DEFAULT_TIMES = (0.2, 0.4, 0.5, 0.6)

_EPS = 1e-9


class Skip(Exception):  # noqa: N818 -- a reason, not an error
    """Raised by a piece that cannot be made for this run; its message is the reason shown in summary.md."""


@dataclasses.dataclass
class Piece:
    """One part of the report: ``status`` is ``'done'`` or ``'skipped'`` (``reason`` then says why)."""

    name: str
    title: str
    status: str = "done"
    reason: str | None = None
    files: list[str] = dataclasses.field(default_factory=list)
    markdown: str = ""
    seconds: float = 0.0


@dataclasses.dataclass
class Report:
    """What :func:`make_report` wrote: the directory, summary.md and the pieces in order."""

    out: Path
    summary: Path
    pieces: list[Piece]

    @property
    def skipped(self) -> dict[str, str]:
        return {p.name: p.reason or "" for p in self.pieces if p.status != "done"}

    @property
    def files(self) -> list[Path]:
        return [self.out / f for p in self.pieces for f in p.files]


# ------------------------------------------------------------------------------------------ formatting
def _g(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, int | np.integer):
        return str(int(v))
    return f"{float(v):.{digits}g}"


def _md_table(df: pd.DataFrame, digits: int = 4) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(str(c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, float | np.floating | int | np.integer) and not isinstance(v, bool | np.bool_):
                cells.append(_g(v, digits))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _img(name: str, alt: str) -> str:
    return f"![{alt}]({name})"


# ------------------------------------------------------------------------------------------- context
class _Context:
    """What the pieces share: the store, its scene, geometry, numerics, the cycle and cached tables."""

    def __init__(self, store: Store, out: Path, cycle_period, cycle, times, release_points, log, first_cycle=1):
        self.uncertainty: Path | None = None  # a resolution study's table (the uncertainty piece)
        self.store = store
        self.first_cycle = int(first_cycle)
        self._inflow_times = None
        self.out = out
        self.log = log
        self.scene = residence.scene_dict(store)
        num = self.scene.get("numerics", {})
        self.name = str(self.scene.get("scene", {}).get("name", store.path.name))
        self.dx = float(num["dx"]) if "dx" in num else None
        self.h = float(num.get("h_factor", 1.25)) * self.dx if self.dx else None
        self.kernel = str(num.get("kernel", "quartic"))
        self.rho0 = float(self.scene.get("fluid", {}).get("rho0", math.nan))
        try:
            self.t_end = residence.store_t_end(store)
        except ValueError:  # nothing committed yet: every piece skips, the summary says why
            self.t_end = 0.0
        self.frames = store.frames()
        self.times = tuple(float(t) for t in times)
        self.release_points = release_points
        self._outline = self._inlet_seg = None
        self._record: dict | None = None
        self.geometry_notes: list[str] = []  # what the store's geometry does not tell, for summary.md
        self._geometry_done = False
        self._stays = None
        self._openings = None
        self.has_samples = bool(store.part_paths("samples"))
        self._set_cycle(cycle_period, cycle)

    # geometry -------------------------------------------------------------------------------------
    def _geometry(self) -> None:
        """Outline and inlet segment from the store's geometry record; what it lacks goes to geometry_notes."""
        if self._geometry_done:
            return
        self._geometry_done = True
        try:
            self._record = self.store.geometry()
        except (OSError, ValueError) as e:  # an unreadable geometry.json or scene.toml
            self.geometry_notes.append(f"geometry unreadable: {e}")
            return
        try:
            self._outline = geometry.outline(self._record, self.store.path)
        except geometry.GeometryMissing as e:
            self.geometry_notes.append(str(e))
        inlets = geometry.inlets(self._record)
        if inlets:
            try:
                self._inlet_seg = geometry.segment(inlets[0], self._record, self.store.path)
            except geometry.GeometryMissing as e:
                self.geometry_notes.append(str(e))

    @property
    def inlets(self) -> list[dict]:
        """The inlet openings of the geometry record (kind, segment, width, law, ...)."""
        self._geometry()
        return geometry.inlets(self._record) if self._record is not None else []

    @property
    def outline(self):
        self._geometry()
        return self._outline

    @property
    def inlet_segment(self):
        self._geometry()
        return self._inlet_seg

    def bbox(self) -> tuple[float, float, float, float]:
        if self.outline is not None:
            o = self.outline
            return float(o[:, 0].min()), float(o[:, 0].max()), float(o[:, 1].min()), float(o[:, 1].max())
        snap = self.store.snapshot(float(self.frames["t"].iloc[0]))
        fl = snap[snap["kind"].astype(str) == "fluid"]
        return float(fl["x"].min()), float(fl["x"].max()), float(fl["y"].min()), float(fl["y"].max())

    def stays(self) -> pd.DataFrame:
        if self._stays is None:
            self._stays = residence.stays(self.store)
        return self._stays

    def openings(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(inflow, outflow) opening indices: the scene's inlets and outlets (:func:`residence.resolve_openings`)."""
        if self._openings is None:
            self._openings = residence.resolve_openings(self.store)
        return self._openings

    def opening_words(self) -> str:
        inflow, outflow = self.openings()
        return (f"inflow = opening{'s' if len(inflow) != 1 else ''} {', '.join(map(str, inflow)) or 'none'} (inlet), "
                f"outflow = opening{'s' if len(outflow) != 1 else ''} {', '.join(map(str, outflow)) or 'none'} "
                "(outlet)")

    # cycle ----------------------------------------------------------------------------------------
    def _set_cycle(self, cycle_period, cycle) -> None:
        period = float(self.scene.get("inlet", {}).get("period", 0.0) or 0.0)
        self.period_source = "scene inlet.period"
        motion = self.scene.get("motion", {})
        self.origin = 0.0  # the first cycle's start: 0, or a beating chamber's end of settling
        self.beat_origin = 0.0  # the four components' first beat
        if motion.get("law", "none") != "none":  # a beating chamber: its cardiac cycle (hemosph.config.cardiac)
            period, self.period_source = float(motion.get("period", 0.0)), "scene motion.period"
            self.origin = float(motion.get("settle", 0.0))
            # Eriksson et al.'s beat for the four components: from the mitral opening (the end of the IVR)
            self.beat_origin = self.origin + sum(float(motion.get(k, 0.0)) for k in ("ivc", "ejection", "ivr"))
        if cycle_period is not None:
            period, self.period_source = float(cycle_period), "--cycle-period"
        self.period = period if period > 0 else None
        span = self.t_end - self.origin
        self.n_complete = int(math.floor(span / self.period * (1 + _EPS) + _EPS)) if self.period and span > 0 else 0
        self.cycle_index = None
        self.window = None  # (a, b) of the analysed cycle
        self.no_cycle = None  # why there is no analysed cycle
        if self.period is None:
            self.no_cycle = ("no cycle period: the scene's inlet.period is 0 (not periodic) and --cycle-period "
                             "was not given")
        elif self.n_complete < 1:
            self.no_cycle = (f"no complete cycle: the store ends at t = {self.t_end:.4g} s, before the first "
                             f"cycle of T = {self.period:.4g} s ends")
        else:
            k = self.n_complete - 1 if cycle is None else int(cycle)
            if k >= self.n_complete:
                self.no_cycle = (f"cycle {k} ([{self.origin + k * self.period:.4g}, "
                                 f"{self.origin + (k + 1) * self.period:.4g}] s) is not "
                                 f"complete in the store (t_end = {self.t_end:.4g} s; complete cycles: 0.."
                                 f"{self.n_complete - 1})")
            else:
                self.cycle_index = k
                self.window = (self.origin + k * self.period, self.origin + (k + 1) * self.period)

    def require_samples(self) -> None:
        """Skip a piece that reads the tracked samples when the store has none."""
        if not self.has_samples:
            raise Skip("the store has no samples (no tracked particles: run with tracking.select = 'all')")

    def require_frames(self) -> tuple[float, float, str]:
        """Skip a piece that interpolates the frames when the store has none or the scene no numerics.dx (h);
        else the analysed window, :meth:`span`."""
        if self.frames.empty:
            raise Skip("the store has no frames")
        if self.h is None:
            raise Skip("the scene has no numerics.dx (needed for the grid spacing and the interpolation length h)")
        return self.span()

    def require_cycles(self) -> None:
        if self.period is None or self.n_complete < 1:
            raise Skip(self.no_cycle)

    def span(self) -> tuple[float, float, str]:
        """(a, b, words) of the analysed window: the cycle, else the whole run."""
        if self.window is not None:
            a, b = self.window
            return a, b, f"cycle {self.cycle_index}, t = {a:.4g}-{b:.4g} s"
        t0 = float(self.frames["t"].iloc[0]) if not self.frames.empty else 0.0
        return t0, self.t_end, f"the whole run, t = {t0:.4g}-{self.t_end:.4g} s, no analysed cycle"

    def frames_in(self, a: float, b: float) -> pd.DataFrame:
        ft = self.frames["t"].to_numpy(float)
        tol = _EPS * max(1.0, abs(b))
        return self.frames[(ft >= a - tol) & (ft <= b + tol)]

    def snapshot(self, t: float):
        return self.store.snapshot(t)


# --------------------------------------------------------------------------------------- velocity maps
def _vector_grid(ctx: _Context, snap, spacing: float, bbox):
    x0, x1, y0, y1 = bbox
    nx = max(2, int(round((x1 - x0) / spacing)))
    ny = max(2, int(round((y1 - y0) / spacing)))
    cx, cy = (x1 - x0) / nx, (y1 - y0) / ny
    X, Y, g = fields.to_grid(snap, ["u", "v"], ctx.h, nx, ny, bounds=(x0 + cx / 2, x1 - cx / 2, y0 + cy / 2,
                                                                       y1 - cy / 2), kernel=ctx.kernel)
    U, V = g["u"], g["v"]
    if ctx.outline is not None:
        from matplotlib.path import Path as MplPath

        inside = MplPath(ctx.outline).contains_points(np.column_stack([X.ravel(), Y.ravel()]), radius=1e-12)
        inside = inside.reshape(U.shape)
        U, V = np.where(inside, U, np.nan), np.where(inside, V, np.nan)
    return X, Y, U, V


def draw_vectors(fig, ax, X, Y, U, V, *, outline=None, vmax=None, spacing=None, title="", colorbar=True):
    """Quiver of the gridded field ``X, Y, U, V`` (NaN: no arrow) on ``ax``, coloured by speed on [0, vmax]
    (default: the largest), arrows scaled so that vmax spans 1.4 grid spacings; ``outline`` drawn closed."""
    ok = np.isfinite(U) & np.isfinite(V)
    speed = np.hypot(U, V)
    vmax = float(np.nanmax(speed[ok])) if vmax is None and ok.any() else (vmax or 1.0)
    vmax = vmax if vmax > 0 else 1.0
    spacing = spacing or float(np.ptp(X[0]) / max(X.shape[1] - 1, 1)) or 1.0
    if ok.any():
        q = ax.quiver(X[ok], Y[ok], U[ok], V[ok], speed[ok], cmap=plots.STYLE["cmap"], angles="xy",
                      scale_units="xy", scale=vmax / (1.4 * spacing), pivot="mid", width=0.004, clim=(0.0, vmax))
        if colorbar:
            fig.colorbar(q, ax=ax).set_label("speed |u| [m/s]", fontsize=plots.STYLE["axes.labelsize"])
    if outline is not None:
        ol = np.asarray(outline, float).reshape(-1, 2)
        ax.plot(np.r_[ol[:, 0], ol[0, 0]], np.r_[ol[:, 1], ol[0, 1]], "-", color="k", linewidth=1.0)
    ax.set_aspect("equal", adjustable="datalim")
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title, grid=False)


def velocity_figure(X, Y, U, V, path, *, outline=None, vmax: float | None = None, title: str = "") -> Path:
    """Velocity vectors of a gridded field (``X, Y, U, V`` as from :func:`analysis.fields.to_grid`, NaN
    outside the fluid) coloured by speed [m/s] on ``[0, vmax]``, over ``outline`` ((N, 2) [m], drawn
    closed); axes x, y [m], equal aspect.  Arrows are scaled so that ``vmax`` spans 1.4 grid cells.  Saves
    a PNG and returns its path."""
    w, hh = float(np.ptp(X)) or 1.0, float(np.ptp(Y)) or 1.0
    fig, axes = plots.new_figure(1, 1, size=(6.0, float(np.clip(5.0 * hh / w + 1.0, 2.4, 7.0))))
    draw_vectors(fig, axes[0, 0], X, Y, U, V, outline=outline, vmax=vmax, title=title)
    return plots.save(fig, path)


def _piece_velocity(ctx: _Context, piece: Piece) -> None:
    a, b, words = ctx.require_frames()
    ft = ctx.frames["t"].to_numpy(float)
    note = ""
    if ctx.window is not None:
        rel = [t for t in ctx.times if -_EPS <= t <= (b - a) * (1 + _EPS)]
        dropped = [t for t in ctx.times if t not in rel]
        if not rel:
            raise Skip(f"none of the instants {list(ctx.times)} s lies within the cycle of {b - a:.4g} s")
        wanted = [(f"t = {t:g} s into the cycle", a + t) for t in rel]
        if dropped:
            note = f" Instants {dropped} s lie beyond the cycle length and were left out."
    else:
        inside = ctx.frames_in(a, b)
        pick = np.unique(np.linspace(0, len(inside) - 1, min(4, len(inside))).round().astype(int))
        wanted = [(f"t = {inside['t'].iloc[i]:.4g} s", float(inside["t"].iloc[i])) for i in pick]
        note = f" No analysed cycle ({ctx.no_cycle}): frames spread over the run instead."
    x0, x1, y0, y1 = ctx.bbox()
    spacing = max(x1 - x0, y1 - y0) / 32.0
    if ctx.dx:
        spacing = max(spacing, ctx.dx)
    maps = []
    frame_dt = float(np.median(np.diff(ft))) if ft.size > 1 else 0.0
    for label, t in wanted:
        k = int(np.argmin(np.abs(ft - t)))
        tf = float(ft[k])
        snap = ctx.store.frame(int(ctx.frames["step"].iloc[k]))
        X, Y, U, V = _vector_grid(ctx, snap, spacing, (x0, x1, y0, y1))
        if not np.isfinite(U).any():
            raise Skip(f"the frame at t = {tf:.4g} s has no fluid to interpolate")
        off = f" (nearest frame t = {tf:.4g} s)" if abs(tf - t) > 1e-6 * max(1.0, abs(t)) else ""
        if frame_dt and abs(tf - t) > 0.51 * frame_dt:
            off += " -- far from the instant asked"
        maps.append((label, t, tf, off, X, Y, U, V))
    vmax = max(float(np.nanmax(np.hypot(m[6], m[7]))) for m in maps)
    rows = []
    for label, t, tf, off, X, Y, U, V in maps:
        name = f"velocity_t{t:.3f}s.png"
        velocity_figure(X, Y, U, V, ctx.out / name, outline=ctx.outline, vmax=vmax,
                        title=f"{ctx.name}: {label}{off}")
        piece.files.append(name)
        sp = np.hypot(U, V)
        rows.append({"instant": label, "t [s]": t, "frame t [s]": tf, "max speed [m/s]": float(np.nanmax(sp)),
                     "mean speed [m/s]": float(np.nanmean(sp)), "figure": f"[{name}]({name})"})
    # the panel of all instants (Fig. 7)
    n = len(maps)
    w, hh = x1 - x0 or 1.0, y1 - y0 or 1.0
    fig, axes = plots.new_figure(n, 1, size=(3.6, float(np.clip(3.2 * hh / w + 0.8, 2.0, 6.5))))
    for ax, (label, _t, tf, off, X, Y, U, V) in zip(axes[0], maps):
        draw_vectors(fig, ax, X, Y, U, V, outline=ctx.outline, vmax=vmax, spacing=spacing,
                      title=label + (f"\n(frame t = {tf:.4g} s)" if off else ""),
                      colorbar=ax is axes[0, -1])
    fig.suptitle(f"{ctx.name}: velocity, {words}", fontsize=plots.STYLE["axes.titlesize"])
    plots.save(fig, ctx.out / "velocity_maps.png")
    piece.files.insert(0, "velocity_maps.png")
    piece.markdown = (f"Velocity interpolated (SPH, Shepard-normalised, h = {_g(ctx.h)} m, {ctx.kernel} kernel) "
                      f"onto a grid of {spacing:.3g} m masked to the fluid; arrows coloured by speed on one "
                      f"scale, 0-{vmax:.3g} m/s. Window: {words}.{note}\n\n"
                      f"{_img('velocity_maps.png', 'velocity maps')}\n\n{_md_table(pd.DataFrame(rows))}")


# ------------------------------------------------------------------------------------------ pathlines
def _release_points(ctx: _Context) -> np.ndarray:
    if ctx.release_points is not None:
        return np.asarray(ctx.release_points, float).reshape(-1, 2)
    x0, x1, y0, y1 = ctx.bbox()
    pts = [(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)) for fy in (0.25, 0.5, 0.75) for fx in (0.25, 0.5, 0.75)]
    seg = ctx.inlet_segment
    if seg is not None and ctx.dx:
        mid = seg.mean(axis=0)
        t = seg[1] - seg[0]
        n = np.array([-t[1], t[0]]) / (np.hypot(*t) or 1.0)
        for sgn in (1, -1):  # the inward side: the one inside the outline
            p = mid + sgn * 4 * ctx.dx * n
            pts.insert(0, tuple(p))
    pts = np.asarray(pts, float)
    if ctx.outline is not None:
        from matplotlib.path import Path as MplPath

        pts = pts[MplPath(ctx.outline).contains_points(pts)]
    return pts


def _piece_pathlines(ctx: _Context, piece: Piece) -> None:
    if not ctx.has_samples:
        raise Skip("the store has no samples (run with tracking.select = 'all')")
    a, _b, words = ctx.span()
    pts = _release_points(ctx)
    if len(pts) == 0:
        raise Skip("no release point lies inside the fluid region")
    sel = pathlines.nearest_ids(ctx.store, pts, a, source="samples")
    tol = 2.0 * ctx.dx if ctx.dx else np.inf
    far = sel[sel["distance"] > tol]
    sel = sel[sel["distance"] <= tol].drop_duplicates("id")
    if sel.empty:
        raise Skip(f"no tracked fluid particle within {tol:.3g} m of the release points at t = {a:.4g} s")
    t0 = float(sel["t0"].iloc[0])
    cols = [c for c in ("tau", "age", "u", "v") if c in set(ctx.store.schema("samples").names)]
    ev = ctx.store.events()
    # (pathlines._append_exits needs an events table with an 'event' column: without one, no exit markers)
    with_exit = not ev.empty and "event" in ev.columns
    paths = pathlines.pathlines(ctx.store, sel["id"].to_numpy(), t_start=t0, columns=cols, include_exit=with_exit)
    if paths.empty:
        raise Skip(f"the released particles have no samples inside the fluid after t = {t0:.4g} s")
    paths.insert(1, "release", paths["id"].map(sel.set_index("id")["release"]).to_numpy())
    paths["t_since_release"] = paths["t"] - t0
    paths.to_csv(ctx.out / "pathlines.csv", index=False)
    title = f"{ctx.name}: pathlines released at t = {t0:.4g} s"
    pathlines.pathline_figure(paths, ctx.out / "pathlines_t.png", colour_by="t_since_release", outline=ctx.outline,
                              title=title)
    piece.files += ["pathlines_t.png", "pathlines.csv"]
    if "tau" in paths.columns and np.isfinite(paths["tau"].to_numpy(float)).any():
        pathlines.pathline_figure(paths, ctx.out / "pathlines_tau.png", colour_by="tau", outline=ctx.outline,
                                  title=title)
        piece.files.insert(1, "pathlines_tau.png")
    rows = []
    last = paths.groupby("id").tail(1).set_index("id")
    first = paths.groupby("id").head(1).set_index("id")
    for r in sel.itertuples():
        if r.id not in last.index:
            continue
        ex = bool(last.loc[r.id, "exit"]) if "exit" in last.columns else False
        rows.append({"release": int(r.release), "id": int(r.id), "x0 [m]": first.loc[r.id, "x"],
                     "y0 [m]": first.loc[r.id, "y"], "followed [s]": last.loc[r.id, "t"] - t0,
                     "fate": f"left at t = {last.loc[r.id, 't']:.4g} s" if ex else
                     f"inside at t = {last.loc[r.id, 't']:.4g} s (end of its samples)"})
    extra = f" {len(far)} release point(s) had no particle within {tol:.3g} m and were dropped." if len(far) else ""
    figs = "\n".join(_img(f, f) for f in piece.files if f.endswith(".png"))
    piece.markdown = (f"{len(rows)} particles, nearest to {len(pts)} release points at the start of the window "
                      f"({words}), followed from their samples until they leave (a cross marks the exit). "
                      f"Data: [pathlines.csv](pathlines.csv).{extra}\n\n{figs}\n\n{_md_table(pd.DataFrame(rows))}")


# ------------------------------------------------------------------------------------------ residence
def _piece_residence_map(ctx: _Context, piece: Piece) -> None:
    if not ctx.has_samples:
        raise Skip("the store has no samples (run with tracking.select = 'all')")
    _a, b, words = ctx.span()
    X, Y, T, ts = residence.residence_map(ctx.store, b, nx=80)
    if not np.isfinite(T).any():
        raise Skip(f"no fluid particle to interpolate at t = {ts:.4g} s")
    residence.residence_map_figure(X, Y, T, ctx.out / "residence_map.png", outline=ctx.outline,
                                   title=f"{ctx.name}: residence time at t = {ts:.4g} s")
    piece.files.append("residence_map.png")
    piece.markdown = (f"Particle ages (residence time since entry; a lower bound for blood present at t = 0) "
                      f"interpolated at t = {ts:.4g} s, the end of the window ({words}): mean "
                      f"{np.nanmean(T):.4g} s, max {np.nanmax(T):.4g} s.\n\n{_img('residence_map.png', 'map')}")


def _piece_residence_km(ctx: _Context, piece: Piece) -> None:
    st = ctx.stays()
    if st.empty:
        raise Skip("no particle stays in the fluid region (no frames, particles table or events)")
    res = residence.residence_times(ctx.store, "all", stays_table=st, t_end=ctx.t_end)
    inflow, outflow = ctx.openings()
    op = res["opening_in"].to_numpy()
    init = res["initial"].to_numpy(bool)
    curves, rows, tabs = {}, [], []
    for label, sel in (("inflow (inlet)", ~init & np.isin(op, inflow)),
                       ("backflow (outlet)", ~init & np.isin(op, outflow)),
                       ("initial (lower bounds)", init)):
        r = res[sel]
        if r.empty:
            continue
        km = residence.kaplan_meier(r["duration"].to_numpy(float), r["observed"].to_numpy(bool))
        curves[label] = km
        tabs.append(km.to_frame().assign(cohort=label))
        rows.append({"cohort": label, "particles": len(r), "left": int(r["observed"].sum()),
                     "censored (inside at t_end)": int((~r["observed"]).sum()), "median [s]": km.median(),
                     "mean observed [s]": float(r.loc[r["observed"], "duration"].mean())
                     if r["observed"].any() else math.nan,
                     "more than one stay": int((r["n_stays"] > 1).sum()), "most stays": int(r["n_stays"].max())})
    if not curves:
        raise Skip("no particle with a residence time")
    residence.km_figure(curves, ctx.out / "residence_km.png", title=f"{ctx.name}: residence-time distribution")
    pd.concat(tabs, ignore_index=True).to_csv(ctx.out / "residence_km.csv", index=False)
    piece.files += ["residence_km.png", "residence_km.csv"]
    multi = int((res["n_stays"] > 1).sum())
    srt = st.sort_values(["id", "t_in"], kind="stable")
    nxt = srt.groupby("id")[["t_in", "opening_in"]].shift(-1)
    exc = (srt["opening_out"] >= 0) & (srt["opening_out"] == nxt["opening_in"])
    gap = (nxt["t_in"] - srt["t_out"])[exc].to_numpy(float)
    excursions = (f"; {gap.size} exits followed by a re-entry through the same opening, a median "
                  f"{1e3 * np.median(gap):.3g} ms later" if gap.size else "")
    piece.markdown = (f"Kaplan-Meier survival S(t) = P(residence time > t). A particle's residence time runs from its "
                      f"first entry to its final exit, one value per particle: crossing an opening back and forth "
                      f"does not restart it ({multi} particles have more than one stay, at most "
                      f"{int(res['n_stays'].max())}{excursions}). Particles "
                      f"still inside at t_end = {ctx.t_end:.4g} s are right-censored; the blood present at t = 0 has "
                      f"unknown entry times (lower bounds). Cohorts by the opening of the first entry "
                      f"({ctx.opening_words()}). Data: [residence_km.csv](residence_km.csv).\n\n"
                      f"{_img('residence_km.png', 'Kaplan-Meier')}\n\n{_md_table(pd.DataFrame(rows))}")


def _piece_washout(ctx: _Context, piece: Piece) -> None:
    ctx.require_cycles()
    w = residence.washout(ctx.store, ctx.origin, ctx.period, rho0=ctx.rho0, t_end=ctx.t_end, stays_table=ctx.stays())
    residence.washout_figure(w, ctx.out / "washout.png", title=f"{ctx.name}: washout, T = {ctx.period:.4g} s")
    df = w.to_frame()
    df["ef_of_cycle"] = np.r_[w.ef_per_cycle, np.nan]
    df["stroke_volume_of_cycle"] = np.r_[w.stroke_volume, np.nan]
    df.to_csv(ctx.out / "washout.csv", index=False)
    piece.files += ["washout.png", "washout.csv"]
    tab = df.rename(columns={"n": "cycles n", "t": "t [s]", "remaining": "remaining (mass) [-]",
                             "remaining_number": "remaining (number) [-]",
                             "through_flow": "well mixed, through-flow exp(-n SV/V) [-]",
                             "well_mixed": "well mixed, batch (1 - EF)^n [-]",
                             "ef_of_cycle": "EF of cycle n [-]", "stroke_volume_of_cycle": "net SV of cycle n [m^2]"})
    last = len(w.n) - 1
    piece.markdown = (f"Mass fraction of the blood present at t = 0 that has not left after n cycles of "
                      f"T = {ctx.period:.4g} s ({ctx.period_source}), beside two well-mixed chambers with "
                      f"SV / V = EF = {w.ejection_fraction:.4g} (the net stroke volume over the volume at the cycle "
                      f"start, mean over the cycles; EF = net stroke volume / volume). With through-flow (inflow and "
                      f"outflow at once: a rigid chamber, its outlet always open) a well-mixed chamber "
                      f"keeps exp(-n SV / V) (the continuous stirred tank, Danckwerts 1953): "
                      f"**{100 * w.through_flow[last]:.3g} %** after {last} cycle(s), against "
                      f"**{100 * w.remaining[last]:.3g} %** in the run; the batch formula (1 - EF)^n "
                      f"({100 * w.well_mixed[last]:.3g} %) is the reference for a chamber that fills and then ejects "
                      f"(a beating ventricle with valves). The net stroke volume is the outflow through the outlet "
                      f"less the backflow through it (mean {np.mean(w.stroke_volume):.4g} m^2 per cycle, volume "
                      f"{w.volume_start:.4g} m^2 at t = 0; {ctx.opening_words()}). A particle that crosses an "
                      f"opening and comes back through it has not left. Data: [washout.csv](washout.csv).\n\n"
                      f"{_img('washout.png', 'washout')}\n\n{_md_table(tab)}")


def cycle_difference(ctx: _Context, spacing: float) -> pd.DataFrame:
    """Cycle-to-cycle change of the velocity field: for every frame of the analysed cycle k at phase
    phi, the frame at the same phase of cycle k - 1, both interpolated onto one grid (masked to the
    fluid); ``rel_rms = sqrt(mean |u_k - u_{k-1}|^2) / sqrt(mean |u_k|^2)`` over the grid points valid in
    both.  A periodic flow has rel_rms -> 0 as the cycles go on.  Frames are written at the first step at
    or after their scheduled time, so two frames "at equal phase" may differ in phase by up to one time
    step: the pair is taken when the phases agree within the largest step of the run (from the globals)."""
    a, b = ctx.window
    T = ctx.period
    ft = ctx.frames["t"].to_numpy(float)
    g = ctx.store.globals()
    tol = 1e-6 * max(1.0, T)
    if "dt" in g and len(g):
        tol = max(tol, 1.01 * float(np.nanmax(g["dt"].to_numpy(float))))
    rows = []
    for t in ctx.frames_in(a, b)["t"].to_numpy(float):
        j = int(np.argmin(np.abs(ft - (t - T))))
        if abs(ft[j] - (t - T)) > tol:
            continue
        _, _, U1, V1 = _vector_grid(ctx, ctx.snapshot(t), spacing, ctx.bbox())
        _, _, U0, V0 = _vector_grid(ctx, ctx.snapshot(ft[j]), spacing, ctx.bbox())
        ok = np.isfinite(U1) & np.isfinite(V1) & np.isfinite(U0) & np.isfinite(V0)
        num = np.mean((U1[ok] - U0[ok]) ** 2 + (V1[ok] - V0[ok]) ** 2)
        den = np.mean(U1[ok] ** 2 + V1[ok] ** 2)
        rows.append({"phase_s": t - a, "t": t, "t_previous": ft[j], "rms_diff_m_s": float(np.sqrt(num)),
                     "rms_speed_m_s": float(np.sqrt(den)), "rel_rms": float(np.sqrt(num / den)) if den > 0 else np.nan})
    return pd.DataFrame(rows)


def _piece_periodicity(ctx: _Context, piece: Piece) -> None:
    ctx.require_cycles()
    if ctx.window is None or ctx.cycle_index < 1:
        raise Skip("needs the analysed cycle and the one before it (cycle index >= 1)")
    if ctx.h is None:
        raise Skip("the scene has no numerics.dx (needed for the interpolation length h)")
    df = cycle_difference(ctx, 2 * ctx.dx)
    if df.empty:
        raise Skip("no frames at equal phases of two consecutive cycles (frame interval not a divisor of T?)")
    df.to_csv(ctx.out / "periodicity.csv", index=False)
    piece.files.append("periodicity.csv")
    k = ctx.cycle_index
    piece.markdown = (f"Velocity field of cycle {k} against cycle {k - 1} at equal phases (grid 2 dx, fluid "
                      f"only): over the whole cycle (space-time) the RMS difference is {cycle_rel_rms(df):.3g} of "
                      f"the RMS speed ({df['rms_diff_m_s'].mean():.3g} m/s on average, against "
                      f"{np.sqrt((df['rms_speed_m_s'] ** 2).mean()):.3g} m/s); frame by frame, RMS difference / RMS "
                      f"speed has mean {df['rel_rms'].mean():.3g} and largest {df['rel_rms'].max():.3g} (at phase "
                      f"{df.loc[df['rel_rms'].idxmax(), 'phase_s']:.3g} s), the largest where the flow is slow (the "
                      f"frame's RMS speed is the denominator). Data: [periodicity.csv](periodicity.csv).\n\n"
                      f"{_md_table(df)}")


def _piece_periodic_state(ctx: _Context, piece: Piece) -> None:
    from analysis import periodic_state as ps

    df = ps.criterion_table(ctx.store)
    if df.empty:
        raise Skip("the run did not use the periodic-state criterion (periodic.max_cycles = 0; hemosph run "
                   "--until-periodic N)")
    s = ps.settings(ctx.store)
    ps.criterion_figure(df, ctx.out / "periodic_state.png", s)
    df.to_csv(ctx.out / "periodic_state.csv", index=False)
    piece.files += ["periodic_state.png", "periodic_state.csv"]
    cols = ["cycle", "t", "field_diff", "field_floor", "ke_change", "gamma_pos_change", "gamma_neg_change",
            "centre_shift", "passes", "converged"]
    analysed = (f"The pieces of this report analyse cycle {ctx.cycle_index}." if ctx.cycle_index is not None
                else "No cycle is analysed.")
    where = f"the region {list(s['region'])}" if s.get("region") else "every fluid particle"
    piece.markdown = (f"The run's periodic-state criterion (hemosph.run.periodic, evaluated while it ran over "
                      f"{where}): "
                      f"{ps.verdict(df, s)}. {analysed} A metric passes at max(tolerance, {s['noise_factor']:g} x its "
                      f"noise floor); the floor comes from the particles of even and odd id as two independent "
                      f"estimates. Tolerances: field {s['field_tol']:g}, integrals {s['integral_tol']:g}, vortex "
                      f"centre {s['centre_tol']:g} dx. Residence-time statistics converge more slowly than the "
                      f"velocity field: see the per-cycle Kaplan-Meier piece. Data: "
                      f"[periodic_state.csv](periodic_state.csv).\n\n{_img('periodic_state.png', 'periodic state')}"
                      f"\n\n{_md_table(df[cols])}")


def _piece_uncertainty(ctx: _Context, piece: Piece) -> None:
    from analysis import uncertainty as U

    if ctx.uncertainty is None:
        raise Skip("no resolution study given (make_report(uncertainty=...), hemosph report --uncertainty FILE; the "
                   "main job passes validation/resolution/resolution.csv)")
    df = U.load_study(ctx.uncertainty)
    tab = U.value_table(df)
    tab.to_csv(ctx.out / "uncertainty.csv", index=False)
    piece.files.append("uncertainty.csv")
    h = ", ".join(f"{x:g}" for x in U.spacings(df))
    piece.markdown = (f"The main job's metrics with their grid-convergence uncertainty, from the committed resolution "
                      f"study `{Path(ctx.uncertainty).name}` (spacings {h} mm; validation/resolution_study.py: "
                      f"Roache's GCI where the values converge monotonically, else the larger of the bounded GCI and "
                      f"their spread).  They are the study's runs, not recomputed from this store; this run's dx is "
                      f"{ctx.dx * 1e3:g} mm.\n\n{_md_table(tab)}")


def cycle_rel_rms(df: pd.DataFrame) -> float:
    """Space-time cycle-to-cycle difference: sqrt(sum_frames rms_diff^2 / sum_frames rms_speed^2) over the
    frames of :func:`cycle_difference` (each frame weighs alike).  Unlike the mean of the frames' ratios it
    is not dominated by the slow phases, where a small absolute difference over a small speed reads large."""
    den = float((df["rms_speed_m_s"] ** 2).sum())
    return float(np.sqrt((df["rms_diff_m_s"] ** 2).sum() / den)) if den > 0 else float("nan")


def _prescribed_inflow(ctx: _Context, t0: float, t1: float) -> float:
    """Prescribed inflow volume int U(t) W dt over [t0, t1] [m^2], summed over the inlets of the geometry record
    (each with its recorded law and width); NaN without an inlet, :class:`hemosph.io.geometry.GeometryMissing`
    when the store does not record an inlet's width."""
    inlets = ctx.inlets
    if not inlets:
        return math.nan
    return sum(inlet_volume(law_from(op["law"]), geometry.width(op, ctx._record, ctx.store.path), t0, t1)
               for op in inlets)


def _piece_components(ctx: _Context, piece: Piece) -> None:
    ctx.require_cycles()
    df = residence.four_components(ctx.store, ctx.beat_origin, ctx.period, rho0=ctx.rho0, t_end=ctx.t_end,
                                   stays_table=ctx.stays())
    try:
        df["prescribed_inflow"] = [_prescribed_inflow(ctx, a, b) for a, b in zip(df["t_start"], df["t_end"])]
    except Exception as e:  # the table stands without it
        ctx.log(f"  prescribed inflow per cycle not available: {e}")
        df["prescribed_inflow"] = math.nan
    df.to_csv(ctx.out / "components.csv", index=False)
    tab = pd.DataFrame({"cycle": df["cycle"], "t [s]": [f"{a:.4g}-{b:.4g}" for a, b in zip(df["t_start"],
                                                                                            df["t_end"])]})
    for c in ("direct", "retained", "delayed", "residual"):
        tab[f"{c} [m^2]"] = df[c]
        tab[f"{c} [%]"] = 100 * df[f"{c}_fraction"]
    tab["inflow [m^2]"] = df["inflow"]
    tab["prescribed inflow [m^2]"] = df["prescribed_inflow"]
    tab["backflow [m^2]"] = df["backflow"]
    tab["outflow [m^2]"] = df["outflow"]
    tab["net outflow [m^2]"] = df["net_outflow"]
    tab["EF [-]"] = df["ejection_fraction"]
    md = _md_table(tab)
    (ctx.out / "components.md").write_text(
        f"# Four-component volumes per cycle: {ctx.name}, T = {ctx.period:.4g} s\n\n{md}\n", encoding="utf-8")
    piece.files += ["components.csv", "components.md"]
    rel = 100 * (df["inflow"] - df["prescribed_inflow"]) / df["prescribed_inflow"]
    rel_words = (f" The measured inflow is within {np.nanmax(np.abs(rel)):.2g} % of the prescribed one."
                 if np.isfinite(rel).any() else "")
    piece.markdown = (f"Each cycle's blood split as in Eriksson et al. (2010), by the inflow and the outflow openings "
                      f"({ctx.opening_words()}): direct flow (entered through the inlet and left in the cycle), "
                      f"retained inflow (entered through the inlet, still inside at its end), delayed ejection "
                      f"(present at its start, left during it), residual volume (present at start and end); "
                      f"percentages of the volume at the start plus the inflow. Blood that flows back in through "
                      f"the always-open outlet (backflow) is not inflow: it is counted apart (in the CSV split into "
                      f"backflow_ejected and backflow_retained). Outflow = everything that left through the outlet "
                      f"in the cycle; net outflow = outflow - backflow, the stroke volume; EF = net outflow / volume "
                      f"at the start. A particle that crosses an opening and comes back through it has not left. "
                      f"Identities: direct + retained = inflow, delayed + residual = volume at the start, direct + "
                      f"delayed + backflow_ejected = outflow + reflux (reflux: left back through the inlet), "
                      f"retained + residual + backflow_retained = volume at the end. Prescribed inflow = int U(t) W "
                      f"dt of the scene's inlet.{rel_words} Data: [components.csv](components.csv), "
                      f"[components.md](components.md).\n\n{md}")


# --------------------------------------------------------------------------------------------- vortex
def _piece_vortex(ctx: _Context, piece: Piece) -> None:
    a, b, words = ctx.require_frames()
    fr = ctx.frames_in(a, b)
    if fr.empty:
        raise Skip(f"no frame in the window ({words})")
    bbox = ctx.bbox()
    # grid spacing: dx, coarser when the grid would exceed ~40 000 nodes
    spacing = max(ctx.dx, math.sqrt((bbox[1] - bbox[0]) * (bbox[3] - bbox[2]) / 40_000.0))
    cores, tracks, info = vortex.cores_from_store(ctx.store, fr["t"].to_numpy(float), spacing=spacing, bounds=bbox,
                                                  h=ctx.h, kernel=ctx.kernel, return_info=True)
    if info["n_cores"] == 0:
        raise Skip(f"no vortex core (|Gamma2| > 2/pi over >= 4 grid cells) in the {len(fr)} frames of the "
                   f"window ({words})")
    filters = (f"Of the {info['n_cores']} cores found, {info['n_small']} are smaller than the kernel-support disc "
               f"(area < {info['min_area']:.3g} m^2 = {info['min_area'] / ctx.dx ** 2:.3g} dx^2) and {info['n_weak']} "
               f"weaker than {info['min_circulation_fraction']:g} of the strongest core (|circulation| < "
               f"{info['min_circulation']:.3g} m^2/s, strongest {info['strongest']:.3g} m^2/s); the "
               f"{info['n_kept']} kept link into {info['n_tracks']} tracks, of which {info['n_short']} last fewer "
               f"than {info['min_frames']} frames and are dropped")
    if tracks.empty:
        raise Skip(f"no vortex core left after the filters ({words}): {filters}")
    tracks.to_csv(ctx.out / "vortex_tracks.csv", index=False)
    mid = fr.iloc[len(fr) // 2]
    snap = ctx.store.frame(int(mid["step"]))
    X, Y, U, V = vortex.grid_snapshot(snap, spacing, bbox, ctx.h, ctx.kernel)
    om = vortex.vorticity(X, Y, U, V)
    vortex.track_figure(tracks, ctx.out / "vortex_tracks.png", outline=ctx.outline, field=(X, Y, om),
                        title=f"{ctx.name}: vortex centres, {a:.4g}-{b:.4g} s (vorticity at {mid['t']:.4g} s)")
    piece.files += ["vortex_tracks.png", "vortex_tracks.csv"]
    rows = []
    for k, tr in tracks.groupby("track"):
        g = tr["circulation"].to_numpy(float)
        rows.append({"track": int(k), "sign": "CCW" if int(tr["sign"].iloc[0]) > 0 else "CW", "frames": len(tr),
                     "t [s]": f"{tr['t'].min():.4g}-{tr['t'].max():.4g}", "start (x, y) [m]":
                     f"({tr['xc'].iloc[0]:.4g}, {tr['yc'].iloc[0]:.4g})", "end (x, y) [m]":
                     f"({tr['xc'].iloc[-1]:.4g}, {tr['yc'].iloc[-1]:.4g})",
                     "peak circulation [m^2/s]": float(g[np.argmax(np.abs(g))]),
                     "mean circulation [m^2/s]": float(g.mean()), "mean area [m^2]": float(tr["area"].mean())})
    rows.sort(key=lambda r: -abs(r["peak circulation [m^2/s]"]))
    shown = pd.DataFrame(rows[:8])
    piece.markdown = (f"Cores where |Gamma2| > 2/pi (Graftieaux et al. 2001) on a {spacing:.3g} m grid, centre at "
                      f"the |Gamma1| peak, in the {info['frames']} frames of the window ({words}). {filters}: "
                      f"{info['n_tracks_kept']} track(s) of {info['n_cores_in_tracks']} cores remain, the strongest "
                      f"first (the figure numbers the five strongest). Data: [vortex_tracks.csv](vortex_tracks.csv)."
                      f"\n\n{_img('vortex_tracks.png', 'tracks')}\n\n{_md_table(shown)}")


# ---------------------------------------------------------------------------------------------- shear
def _piece_shear(ctx: _Context, piece: Piece) -> None:
    if not ctx.has_samples and "final_sacc" not in set(ctx.store.schema("particles").names):
        raise Skip("the store has neither samples nor a particles table with final_sacc")
    ex = shear.exposure(ctx.store, stays_table=ctx.stays())
    if ex.empty:
        raise Skip("no particle with a shear exposure")
    inflow, outflow = ctx.openings()
    op = ex["opening_in"].to_numpy() if "opening_in" in ex.columns else np.full(len(ex), np.nan)
    init = ex["initial"].to_numpy(bool)
    cohorts = {}
    for label, m in (("inflow", ~init & np.isin(op, inflow)), ("backflow", ~init & np.isin(op, outflow)),
                     ("initial", init)):
        if m.any():
            cohorts[label] = m
    floor, floor_note = _shear_floor(ctx)
    rows = []
    for q in ("sacc", "hi", "tau_max", "age"):
        if q not in ex.columns:
            continue
        for label, m in cohorts.items():
            v = ex.loc[m, q].to_numpy(float)
            ok = np.isfinite(v)
            v = v[ok]
            if v.size:
                row = {"quantity": shear.LABELS.get(q, q), "cohort": label, "particles": v.size,
                       "median": float(np.median(v)), "95th percentile": float(np.percentile(v, 95)),
                       "max": float(v.max())}
                if floor is not None and "age" in ex.columns:
                    row.update(_floor_columns(v, shear.floor_values(q, floor, ex.loc[m, "age"].to_numpy(float)[ok])))
                rows.append(row)
    pd.DataFrame(rows).to_csv(ctx.out / "shear_stats.csv", index=False)
    for q, name, words in (("sacc", "shear_sacc.png", "stress accumulation"), ("hi", "shear_hi.png",
                                                                            "hemolysis index")):
        if q not in ex.columns:
            continue
        pos = ex[q].to_numpy(float)
        pos = pos[np.isfinite(pos) & (pos > 0)]
        log = pos.size > 1 and pos.max() > 100 * pos.min()
        d = shear.distributions(ex, q, cohorts, bins=40, log=log)
        shear.distribution_figure(d, ctx.out / name, title=f"{ctx.name}: {words}", log=log)
        piece.files.append(name)
    if {"age", "sacc"} <= set(ex.columns):
        joint = shear.joint_distribution(ex, "age", "sacc")
        shear.joint_figure(joint, ctx.out / "shear_joint.png", title=f"{ctx.name}: residence time vs stress")
        piece.files.append("shear_joint.png")
    piece.files.append("shear_stats.csv")
    figs = "\n".join(_img(f, f) for f in piece.files if f.endswith(".png"))
    thr = shear.store_thresholds(ctx.store)
    piece.markdown = (f"Per-particle exposure at the end of each particle's stay (the solver's integrals along the "
                      f"path): stress accumulation int tau dt [Pa s], Giersiepen hemolysis index HI = C D^beta [%] "
                      f"(C = 3.62e-5, alpha = 2.416, beta = 0.785), peak sampled tau [Pa]; thresholds "
                      f"{thr[0]:g} / {thr[1]:g} Pa. Cohorts: inflow (entered through the inlet), backflow (entered "
                      f"through the outlet), initial (present at t = 0). Data: [shear_stats.csv](shear_stats.csv)."
                      f"\n\n{floor_note}\n\n{figs}\n\n"
                      f"{_md_table(pd.DataFrame(rows))}")


def _shear_floor(ctx: _Context):
    """(the run's noise floor of tau, :func:`analysis.shear.noise_floor`, or None; the sentence that says it)."""
    try:
        floor = shear.noise_floor(ctx.store)
    except (KeyError, ValueError, TypeError, OSError) as e:
        return None, f"Noise floor: not available ({type(e).__name__}: {e}); no figure is compared with it."
    nf = floor["k"]
    return floor, (
        f"Noise floor (particle noise, where the exact tau is 0): tau_noise = k mu U / h with mu U / h = "
        f"{floor['scale']:.3g} Pa (mu = {floor['mu']:.3g} Pa s, U = {floor['U']:.3g} m/s the velocity that sets c, "
        f"h = {floor['h']:.3g} m) and, for the {floor['kernel']} kernel, k = {nf['median']:g} (median), "
        f"{nf['mean']:g} (mean), {nf['p99']:g} (99th percentile), measured on disordered, shifted particles in "
        f"rigid rotation and at rest "
        f"(validation/shear_noise/summary.md): tau_noise = {floor['tau_median']:.3g} / {floor['tau_mean']:.3g} / "
        f"{floor['tau_p99']:.3g} Pa. Each particle's floor: int tau dt >= tau_mean age, HI from the noise's dose "
        f"rate times age, peak tau >= the 99th percentile; the floor columns give the same statistic of the "
        f"cohort's floors, and 'below noise floor' names each figure at or below its floor (not "
        f"distinguishable from noise).")


def _floor_columns(v: np.ndarray, fv: np.ndarray) -> dict:
    """The noise-floor columns of one row of the shear statistics: the floors' median, 95th percentile and max
    beside the figures', and which figures are at or below their floor."""
    if not np.isfinite(fv).any():
        return {"floor median": math.nan, "floor 95th percentile": math.nan, "floor max": math.nan,
                "below noise floor": ""}
    fv = fv[np.isfinite(fv)]
    stats = {"median": (np.median(v), np.median(fv)), "95th percentile": (np.percentile(v, 95), np.percentile(fv, 95)),
             "max": (v.max(), fv.max())}
    below = [k for k, (a, b) in stats.items() if a <= b]
    return {**{f"floor {k}": float(b) for k, (_, b) in stats.items()},
            "below noise floor": ", ".join(below) if below else "none"}


# ----------------------------------------------------------------------- residence, cycle by cycle (issue 22)
def _inflow_times(ctx: _Context) -> pd.DataFrame:
    """Residence times of the inflow cohort (first entry through an inflow opening), cached."""
    if ctx._inflow_times is None:
        ctx._inflow_times = residence.residence_times(ctx.store, "inflow", stays_table=ctx.stays(), t_end=ctx.t_end)
    return ctx._inflow_times


def _cycle_words(ctx: _Context) -> str:
    return (f"cycles of entry k >= {ctx.first_cycle} (0-based; the periodic-state criterion, --first-cycle, "
            f"default 1: the start-up cycle 0 is left out)")


def _piece_km_cycles(ctx: _Context, piece: Piece) -> None:
    ctx.require_cycles()
    res = _inflow_times(ctx)
    if res.empty:
        raise Skip("no particle entered through an inflow opening")
    ck = residence_cycles.km_by_entry_cycle(res, ctx.period, t0=ctx.origin, first_cycle=ctx.first_cycle,
                                            t_end=ctx.t_end, weights=None)
    if ck.pooled is None:
        raise Skip(f"no complete cycle of entry from cycle {ctx.first_cycle} on ({ctx.n_complete} complete "
                   f"cycle(s) of T = {ctx.period:.4g} s; the start-up cycle(s) before cycle {ctx.first_cycle} are "
                   "not pooled)")
    keys = sorted(ck.curves)
    if len(keys) > 8:  # a legible figure: eight cycles spread over the run (the table has every one)
        keys = [keys[i] for i in np.unique(np.linspace(0, len(keys) - 1, 8).round().astype(int))]
    curves = {f"cycle {k} ({ctx.origin + k * ctx.period:.3g}-{ctx.origin + (k + 1) * ctx.period:.3g} s)"
              + ("" if k >= ctx.first_cycle else ", start-up"): ck.curves[k] for k in keys}
    curves[f"cycles {ctx.first_cycle}-{ctx.n_complete - 1} pooled"] = ck.pooled
    residence.km_figure(curves, ctx.out / "residence_km_cycles.png", band=False,
                        title=f"{ctx.name}: inflow residence time by cycle of entry")
    tab = ck.summary.copy()
    pooled = {"cycle": f"{ctx.first_cycle}-{ctx.n_complete - 1} pooled",
              "particles": int(ck.summary.loc[ck.summary["included"], "particles"].sum()),
              "left": int(ck.summary.loc[ck.summary["included"], "left"].sum()),
              "censored": int(ck.summary.loc[ck.summary["included"], "censored"].sum()),
              "median_s": ck.pooled.median(), "S_T": float(ck.pooled(ctx.period * (1 - 1e-12))),
              "rmst_T_s": residence_cycles.restricted_mean(ck.pooled, ctx.period), "included": True}
    tab = pd.concat([tab, pd.DataFrame([pooled])], ignore_index=True)
    tab.to_csv(ctx.out / "residence_km_cycles.csv", index=False)
    piece.files += ["residence_km_cycles.png", "residence_km_cycles.csv"]
    show = tab[["cycle", "particles", "left", "censored", "median_s", "S_T", "rmst_T_s", "included"]].rename(
        columns={"median_s": "median [s]", "S_T": "S(T) [-]", "rmst_T_s": "mean to T [s]"})
    piece.markdown = (f"Kaplan-Meier survival of the inflow's residence time (by particle, right-censored at t_end "
                      f"= {ctx.t_end:.4g} s) for the blood that entered in each complete cycle, and pooled over the "
                      f"{_cycle_words(ctx)}. S(T) is the fraction still inside one cycle after entry; 'mean to T' "
                      f"the restricted mean int_0^T S dt (Royston & Parmar 2013); both NaN where no entrant of the "
                      f"cycle could be followed for T. The censoring of the last cycle's entrants depends on their "
                      f"phase of entry (the late ones are followed least) and so does their residence time (see the "
                      f"entry-phase piece): beyond the shortest follow-up its curve describes the early entrants "
                      f"only, and the pooled curve leans on the cycles whose entrants are followed for a whole cycle. "
                      f"Data: [residence_km_cycles.csv](residence_km_cycles.csv).\n\n"
                      f"{_img('residence_km_cycles.png', 'Kaplan-Meier per cycle')}\n\n{_md_table(show)}")


def _piece_residence_phase(ctx: _Context, piece: Piece) -> None:
    ctx.require_samples()
    ctx.require_cycles()
    T = ctx.period
    phases = [0.0, 0.25 * T, 0.5 * T, 0.75 * T]
    try:
        pm = residence_cycles.phase_maps(ctx.store, T, phases, t0=ctx.origin, first_cycle=ctx.first_cycle, nx=60,
                                         t_end=ctx.t_end)
    except ValueError as e:
        raise Skip(str(e)) from e
    n = len(phases)
    X, Y = pm.X, pm.Y
    w, hh = float(np.ptp(X)) or 1.0, float(np.ptp(Y)) or 1.0
    fig, axes = plots.new_figure(n, 2, size=(3.2, float(np.clip(2.8 * hh / w + 0.8, 2.0, 5.5))))
    vmax = float(np.nanmax(pm.mean)) if np.isfinite(pm.mean).any() else 1.0
    smax = float(np.nanmax(pm.std)) if np.isfinite(pm.std).any() else 1.0
    rows = []
    for p, phi in enumerate(phases):
        for r, (F, lab, vm) in enumerate(((pm.mean[p], "mean RT [s]", vmax), (pm.std[p], "std over cycles [s]",
                                                                                  smax))):
            ax = axes[r, p]
            mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(F), shading="nearest", cmap=plots.STYLE["cmap"],
                                 vmin=0.0, vmax=vm or 1.0)
            if ctx.outline is not None:
                ol = np.vstack([ctx.outline, ctx.outline[:1]])
                ax.plot(ol[:, 0], ol[:, 1], "-", color="k", linewidth=0.8)
            ax.set_aspect("equal", adjustable="box")
            plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]" if p == 0 else None,
                              title=f"{lab}, phase {phi:.3g} s" if r == 0 else f"std, phase {phi:.3g} s", grid=False)
            if p == n - 1:
                fig.colorbar(mesh, ax=ax).set_label(lab, fontsize=plots.STYLE["axes.labelsize"])
        sa = residence_cycles.stagnant_area(X, Y, pm.mean[p], 2 * T)
        rows.append({"phase [s]": phi, "cycles": len(pm.times[p]), "mean RT [s]": float(np.nanmean(pm.mean[p])),
                     "mean std [s]": float(np.nanmean(pm.std[p])) if np.isfinite(pm.std[p]).any() else math.nan,
                     "RT > 2T area [m^2]": sa["area"], "RT > 2T fraction [-]": sa["fraction"]})
    fig.suptitle(f"{ctx.name}: residence time averaged over cycles {pm.cycles[0]}-{pm.cycles[-1]} at equal phase",
                 fontsize=plots.STYLE["axes.titlesize"])
    plots.save(fig, ctx.out / "residence_phase.png")
    tab = pd.DataFrame(rows)
    tab.to_csv(ctx.out / "residence_phase.csv", index=False)
    piece.files += ["residence_phase.png", "residence_phase.csv"]
    one = " With one cycle the spread is not defined (NaN)." if len(pm.cycles) < 2 else ""
    skipped = f" Left out: {'; '.join(pm.skipped)}." if pm.skipped else ""
    piece.markdown = (f"Particle ages interpolated on one {X.shape[1]} x {X.shape[0]} grid at phases "
                      f"{', '.join(f'{p:.3g}' for p in phases)} s of the cycles {list(pm.cycles)} "
                      f"({_cycle_words(ctx).replace('cycles of entry', 'cycles')}); node by node the mean and the "
                      f"sample standard deviation over the cycles (a node outside the fluid in any cycle is "
                      f"blank). Blood present at t = 0 has ages that are lower bounds and grow with the run, so "
                      f"until that blood has left the mean and the spread hold its ageing (the RT > 2 T area of a "
                      f"phase-mean map counts nodes whose mean over the cycles exceeds 2 T).{one}{skipped} Data: "
                      f"[residence_phase.csv](residence_phase.csv).\n\n{_img('residence_phase.png', 'phase maps')}"
                      f"\n\n{_md_table(tab)}")


def _piece_stagnant(ctx: _Context, piece: Piece) -> None:
    ctx.require_samples()
    ctx.require_cycles()
    T = ctx.period
    _a, b, words = ctx.span()
    X, Y, RT, ts = residence.residence_map(ctx.store, b, nx=80)
    if not np.isfinite(RT).any():
        raise Skip(f"no fluid particle to interpolate at t = {ts:.4g} s")
    grid = residence_cycles.stagnant_area(X, Y, RT, 2 * T)
    snap = residence.age_snapshot(ctx.store, b, stays_table=ctx.stays())
    part = residence_cycles.stagnant_volume(snap, 2 * T, ctx.rho0)
    tab = pd.DataFrame([{"from": "grid (80 columns)", **grid}, {"from": "particles", **part}])
    tab = tab[["from", "threshold", "area", "fluid_area", "fraction"]]
    tab.to_csv(ctx.out / "stagnant.csv", index=False)
    piece.files.append("stagnant.csv")
    young = ("" if ts >= 2 * T else f" The store's blood is at most {ts:.4g} s old at t = {ts:.4g} s, less than "
             f"2 T: nothing can be stagnant yet.")
    piece.markdown = (f"Stagnant region: residence time above 2 cycles (2 T = {2 * T:.4g} s) at t = {ts:.4g} s, the "
                      f"end of the window ({words}). From the age map (area = cell area x nodes above the threshold, "
                      f"fraction of the fluid nodes): **{grid['area']:.4g} m^2, {100 * grid['fraction']:.3g} %** of "
                      f"{grid['fluid_area']:.4g} m^2; from the particles (sum m / rho0 of those older than 2 T): "
                      f"{part['area']:.4g} m^2, {100 * part['fraction']:.3g} % of {part['fluid_area']:.4g} m^2. "
                      f"Blood present at t = 0 counts with its age since t = 0 (a lower bound).{young} Data: "
                      f"[stagnant.csv](stagnant.csv).\n\n{_md_table(tab)}")


def _inlet_law(ctx: _Context) -> dict | None:
    for op in ctx.inlets:
        if op.get("law"):
            return dict(op["law"])
    law = ctx.scene.get("inlet")
    return dict(law) if law else None


def _piece_entry_phase(ctx: _Context, piece: Piece) -> None:
    ctx.require_cycles()
    law = _inlet_law(ctx)
    if law is None:
        raise Skip("no inlet law in the store's geometry record or scene (no inflow phases)")
    waves = residence_cycles.waves_of(law, ctx.period)
    res = _inflow_times(ctx)
    if res.empty:
        raise Skip("no particle entered through an inflow opening")
    tab, curves = residence_cycles.entry_phase_split(res, ctx.period, waves, t0=ctx.origin,
                                                     first_cycle=ctx.first_cycle, t_end=ctx.t_end, weights=None)
    if tab.empty:
        raise Skip(f"no inflow entry in a complete cycle from cycle {ctx.first_cycle} on ({ctx.n_complete} complete "
                   f"cycle(s) of T = {ctx.period:.4g} s)")
    residence.km_figure(curves, ctx.out / "entry_phase_km.png",
                        title=f"{ctx.name}: residence time by entry phase")
    tab.to_csv(ctx.out / "entry_phase.csv", index=False)
    piece.files += ["entry_phase_km.png", "entry_phase.csv"]
    wv = "; ".join(f"{lab} {a:.3g}-{b:.3g} s" for lab, a, b in waves)
    how = ("the runs of u > 0 of the inlet's t_table / u_table" if law.get("waveform") == "table" else
           f"the halves of the cycle (the inlet's waveform is {law.get('waveform', 'unknown')!r}, not a table)")
    show = tab.drop(columns=["weight"]).rename(columns={"median_s": "median [s]", "S_T": "S(T) [-]",
                                                         "rmst_T_s": "mean to T [s]"})
    piece.markdown = (f"The inflow split by the phase of its entry into the cycle: {wv} ({how}; 'other': entries "
                      f"outside them). Kaplan-Meier per group (by particle, censored at t_end), {_cycle_words(ctx)}. "
                      f"S(T): still inside one cycle after entry; 'mean to T': the restricted mean int_0^T S dt. "
                      f"Data: [entry_phase.csv](entry_phase.csv).\n\n{_img('entry_phase_km.png', 'entry phase')}\n\n"
                      f"{_md_table(show)}")


def _piece_region_exposure(ctx: _Context, piece: Piece) -> None:
    ev = ctx.store.events()
    if ev.empty or "region" not in ev.columns or not ev["event"].astype(str).str.startswith("region_").any():
        raise Skip("the store records no region crossings (the scene declares no tracking.regions)")
    a, b, words = ctx.span()
    tab = residence_cycles.region_exposure(ev, t_end=ctx.t_end, window=(a, b))
    if tab.empty:
        raise Skip(f"no tracked particle inside a region in the window ({words})")
    tab.to_csv(ctx.out / "region_exposure.csv", index=False)
    piece.files.append("region_exposure.csv")
    show = tab.drop(columns=["window_start", "window_end"]).rename(columns={
        "total_s": "total [s]", "mean_exposure_s": "mean exposure [s]", "median_exposure_s": "median exposure [s]",
        "mean_visit_s": "mean visit [s]", "mean_inside": "mean number inside"})
    piece.markdown = (f"Time the tracked blood spends in each of the scene's regions (tracking.regions; the solver "
                      f"records every crossing), within the window ({words}): per particle the sum of its visits "
                      f"clipped to the window, averaged over the particles that were in the region; visits open at "
                      f"t_end end there (censored, lower bounds). Mean number inside = total / window length "
                      f"(Little's law). Data: [region_exposure.csv](region_exposure.csv).\n\n{_md_table(show)}")


# ------------------------------------------------------------------------- Eulerian cross-check, FTLE, WSS
def _frames_window(ctx: _Context, a: float, b: float) -> pd.DataFrame:
    """Frames in [a, b] give or take one solver step (a frame is written at the first step at or after its
    scheduled time, so the frame "at" b may lie up to a step after it)."""
    tol = _EPS * max(1.0, abs(b))
    try:
        g = ctx.store.globals()
        if "dt" in g and len(g):
            tol = max(tol, 1.01 * float(np.nanmax(g["dt"].to_numpy(float))))
    except Exception:  # no globals: the strict window
        pass
    ft = ctx.frames["t"].to_numpy(float)
    return ctx.frames[(ft >= a - tol) & (ft <= b + tol)]


def _grid_nodes(ctx: _Context, spacing: float):
    """(bounds, nx, ny) of a grid with nodes at both ends of the bounding box, about ``spacing`` apart."""
    x0, x1, y0, y1 = ctx.bbox()
    nx = max(2, int(round((x1 - x0) / spacing)) + 1)
    ny = max(2, int(round((y1 - y0) / spacing)) + 1)
    return (x0, x1, y0, y1), nx, ny


def _grid_velocity(ctx: _Context, a: float, b: float, spacing: float):
    bounds, nx, ny = _grid_nodes(ctx, spacing)
    vel = ftle.GridVelocity.from_store(ctx.store, a, b, ctx.h, nx, ny, bounds, kernel=ctx.kernel)
    if ctx.outline is not None:
        from matplotlib.path import Path as MplPath

        X, Y = np.meshgrid(vel.x, vel.y)
        inside = MplPath(ctx.outline).contains_points(np.column_stack([X.ravel(), Y.ravel()]), radius=1e-12)
        out = ~inside.reshape(X.shape)
        vel.U[:, out] = np.nan
        vel.V[:, out] = np.nan
    return vel, bounds, nx, ny


def _opening_segments(ctx: _Context, kind: str | None = None) -> list[np.ndarray]:
    ctx._geometry()
    if ctx._record is None:
        return []
    segs = []
    for op in geometry.openings(ctx._record):
        if kind is not None and op.get("kind") != kind:
            continue
        try:
            segs.append(geometry.segment(op, ctx._record, ctx.store.path))
        except geometry.GeometryMissing:
            pass
    return segs


def _eulerian_at(ctx: _Context, t0: float, b: float, spacing: float) -> dict:
    """The Eulerian residence time from t0 to b on a grid of ``spacing`` against the particle ages at b."""
    vel, bounds, nx, ny = _grid_velocity(ctx, t0, b, spacing)
    X, Y = np.meshgrid(vel.x, vel.y)
    # the initial field: the particles' ages at the first frame (0 everywhere when the run starts there)
    T0 = np.zeros(X.shape)
    if t0 > 0:
        _, _, A0, _ = residence.residence_map(ctx.store, t0, nx=nx, ny=ny, bounds=bounds)
        T0 = np.where(np.isfinite(A0), A0, 0.0)
    # fluid comes in with age 0 through every opening: the inlet, and the outlet when blood flows back in
    segs = _opening_segments(ctx)
    inflow = residence_eulerian.near_segments(X, Y, segs, 2.0 * spacing) if segs else None
    umax = float(np.nanmax(np.hypot(vel.U, vel.V))) if np.isfinite(vel.U).any() else 0.0
    frame_dt = float(np.median(np.diff(vel.t)))
    dt = min(0.5 * frame_dt, 2.0 * spacing / umax) if umax > 0 else 0.5 * frame_dt
    res = residence_eulerian.solve(vel, t0, b, dt, T0=T0, inflow=inflow)
    if not np.isfinite(res.T).any():
        raise Skip(f"the Eulerian field has no fluid node on the {spacing:.3g} m grid")
    parts, rms = residence_eulerian.compare_ages(ctx.store, res, b)
    _, _, TL, ts = residence.residence_map(ctx.store, b, nx=nx, ny=ny, bounds=bounds)
    D = res.T - TL
    ok = np.isfinite(D)
    # apart: the particles within two grid cells of the outline (the near-wall band, where the grid's velocity
    # falls to the wall's and the Eulerian clock runs on, while the particles' own layer slips)
    rms_in = rms_wall = math.nan
    n_wall = 0
    if ctx.outline is not None and len(parts):
        ol = np.vstack([ctx.outline, ctx.outline[:1]])
        band = residence_eulerian.near_segments(parts["x"].to_numpy()[None], parts["y"].to_numpy()[None],
                                                [ol[k:k + 2] for k in range(len(ol) - 1)], 2.0 * spacing)[0]
        dd = parts["diff"].to_numpy(float)
        n_wall = int(band.sum())
        rms_in = float(np.sqrt(np.mean(dd[~band] ** 2))) if (~band).any() else math.nan
        rms_wall = float(np.sqrt(np.mean(dd[band] ** 2))) if band.any() else math.nan
    row = {"t [s]": b, "grid spacing [m]": spacing, "nodes": int(np.isfinite(res.T).sum()), "steps": res.steps,
           "step [s]": (b - t0) / res.steps, "particles compared": len(parts), "RMS T - age, particles [s]": rms,
           "mean T - age, particles [s]": float(parts["diff"].mean()) if len(parts) else math.nan,
           "RMS > 2 cells from the wall [s]": rms_in, "particles within 2 cells": n_wall,
           "RMS within 2 cells [s]": rms_wall,
           "mean age [s]": float(parts["age"].mean()) if len(parts) else math.nan,
           "RMS (T - age map), grid [s]": float(np.sqrt(np.mean(D[ok] ** 2))) if ok.any() else math.nan}
    return {"X": X, "Y": Y, "T": res.T, "TL": TL, "D": D, "ts": ts, "row": row}


def _piece_eulerian(ctx: _Context, piece: Piece) -> None:
    if ctx.frames.empty or len(ctx.frames) < 2:
        raise Skip("the store has fewer than two frames (the transport equation needs the velocity fields)")
    if not ctx.has_samples:
        raise Skip("the store has no samples (no tracked particles' ages to compare with)")
    if ctx.h is None:
        raise Skip("the scene has no numerics.dx (needed for the interpolation length h)")
    _a, b, words = ctx.span()
    fr = _frames_window(ctx, float(ctx.frames["t"].iloc[0]), b)
    t0, b = float(fr["t"].iloc[0]), float(fr["t"].iloc[-1])  # from the first frame to the window's last
    if b <= t0:
        raise Skip(f"the window ends at t = {b:.4g} s, not after the first frame")
    x0, x1, y0, y1 = ctx.bbox()
    # 2 dx (coarser when the grid would exceed ~6000 nodes), at least 10 cells across the narrower side; and
    # half that where it is not finer than dx (the resolution's convergence: two grids)
    spacing = min(max(2 * ctx.dx, math.sqrt((x1 - x0) * (y1 - y0) / 6000.0)), min(x1 - x0, y1 - y0) / 10.0)
    spacings = [spacing] + ([0.5 * spacing] if 0.5 * spacing >= 0.99 * ctx.dx else [])
    runs = [_eulerian_at(ctx, t0, b, sp) for sp in spacings]
    fine = runs[-1]
    X, Y, T, TL, D = fine["X"], fine["Y"], fine["T"], fine["TL"], fine["D"]
    ok = np.isfinite(D)
    vmax = float(np.nanmax(np.r_[T[np.isfinite(T)], TL[np.isfinite(TL)]]))
    dmax = float(np.nanmax(np.abs(D))) if ok.any() else 1.0
    w, hh = float(np.ptp(X)) or 1.0, float(np.ptp(Y)) or 1.0
    fig, axes = plots.new_figure(3, 1, size=(3.4, float(np.clip(3.0 * hh / w + 0.9, 2.2, 6.0))))
    for ax, F, title, cmap, lo, hi, lab in (
            (axes[0, 0], T, "Eulerian T", plots.STYLE["cmap"], 0.0, vmax, "T [s]"),
            (axes[0, 1], TL, "particle ages", plots.STYLE["cmap"], 0.0, vmax, "age [s]"),
            (axes[0, 2], D, "T - age", "RdBu_r", -dmax, dmax, "difference [s]")):
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(F), shading="nearest", cmap=cmap, vmin=lo, vmax=hi or 1.0)
        fig.colorbar(mesh, ax=ax).set_label(lab, fontsize=plots.STYLE["axes.labelsize"])
        if ctx.outline is not None:
            ol = np.vstack([ctx.outline, ctx.outline[:1]])
            ax.plot(ol[:, 0], ol[:, 1], "-", color="k", linewidth=0.8)
        ax.set_aspect("equal", adjustable="box")
        plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title, grid=False)
    fsp = fine["row"]["grid spacing [m]"]
    fig.suptitle(f"{ctx.name}: residence time at t = {b:.4g} s, Eulerian ({fsp:.3g} m grid) against Lagrangian",
                 fontsize=plots.STYLE["axes.titlesize"])
    plots.save(fig, ctx.out / "residence_eulerian.png")
    tab = pd.DataFrame([r["row"] for r in runs])
    tab.to_csv(ctx.out / "residence_eulerian.csv", index=False)
    piece.files += ["residence_eulerian.png", "residence_eulerian.csv"]
    r = fine["row"]
    conv = (f" On the {spacings[0]:.3g} m grid the RMS is {runs[0]['row']['RMS T - age, particles [s]']:.3g} s."
            if len(runs) > 1 else "")
    piece.markdown = (f"The residence-time transport equation dT/dt + u . grad T = 1 (Ghirelli & Leckner 2004; "
                      f"Esmaily-Moghadam et al. 2013) solved semi-Lagrangian (analysis.residence_eulerian) from "
                      f"t = {t0:.4g} s to {b:.4g} s ({words}) through the stored frames (velocity linear in time "
                      f"between frames), T = 0 where fluid comes in through an opening (the inlet, and the outlet "
                      f"when blood flows back in: the particles created there start at age 0 too), a trace that "
                      f"grazes a wall keeps its T; compared with the solver's own particle ages at t = "
                      f"{fine['ts']:.4g} s. On the {fsp:.3g} m grid (the figure): RMS of T - age over "
                      f"{r['particles compared']} particles **{r['RMS T - age, particles [s]']:.3g} s** (mean age "
                      f"{r['mean age [s]']:.3g} s; {r['RMS > 2 cells from the wall [s]']:.3g} s more than two cells "
                      f"from the wall, {r['RMS within 2 cells [s]']:.3g} s over the {r['particles within 2 cells']} "
                      f"particles within them), RMS of the gridded difference map "
                      f"{r['RMS (T - age map), grid [s]']:.3g} s.{conv} The Eulerian field diffuses (bilinear "
                      f"interpolation at each of {r['steps']} steps) where the ages jump between blood of different "
                      f"cycles, and at the walls its clock runs on where the gridded velocity falls to the wall's "
                      f"while the particles next to the wall slip along it. Data: "
                      f"[residence_eulerian.csv](residence_eulerian.csv).\n\n"
                      f"{_img('residence_eulerian.png', 'Eulerian cross-check')}\n\n{_md_table(tab)}")


def _piece_ftle(ctx: _Context, piece: Piece) -> None:
    a, b, words = ctx.require_frames()
    fr = _frames_window(ctx, a, b)
    if len(fr) < 2:
        raise Skip(f"{len(fr)} frame(s) in the window ({words}); the flow maps need at least two")
    a, b = float(fr["t"].iloc[0]), float(fr["t"].iloc[-1])
    x0, x1, y0, y1 = ctx.bbox()
    # dx (coarser when the grid would exceed ~20000 nodes), at least 10 cells across the narrower side
    spacing = min(max(ctx.dx, math.sqrt((x1 - x0) * (y1 - y0) / 20000.0)), min(x1 - x0, y1 - y0) / 10.0)
    vel, _bounds, nx, ny = _grid_velocity(ctx, a, b, spacing)
    X, Y = np.meshgrid(vel.x, vel.y)
    t_mid, tau = 0.5 * (a + b), 0.5 * (b - a)
    umax = float(np.nanmax(np.hypot(vel.U, vel.V))) if np.isfinite(vel.U).any() else 0.0
    frame_dt = float(np.median(np.diff(vel.t)))
    dt = min(0.5 * frame_dt, spacing / umax) if umax > 0 else 0.5 * frame_dt
    u0, _ = vel(X, Y, t_mid)
    seeds = np.isfinite(u0)
    if not seeds.any():
        raise Skip(f"no fluid on the grid at t = {t_mid:.4g} s")
    X0, Y0 = np.where(seeds, X, np.nan), np.where(seeds, Y, np.nan)
    fields_, rows = {}, []
    for label, T_int in (("forward", tau), ("backward", -tau), ("forward, T/2", 0.5 * tau), ("backward, T/2",
                                                                                          -0.5 * tau)):
        XT, YT, left = ftle.flow_map(vel, X0, Y0, t_mid, T_int, dt)
        sig = ftle.ftle(X, Y, XT, YT, T_int, left=left)
        sig = np.where(seeds, sig, np.nan)
        rid = ftle.ridges(sig, X, Y, quantile=0.9)
        fields_[label] = (sig, rid)
        # resolution: the seeds of every second node, the same velocity
        sc = ftle.ftle(X[::2, ::2], Y[::2, ::2], XT[::2, ::2], YT[::2, ::2], T_int, left=left[::2, ::2])
        fine = sig[::2, ::2]
        both = np.isfinite(sc) & np.isfinite(fine)
        rel = float(np.sqrt(np.mean((sc[both] - fine[both]) ** 2)) / np.sqrt(np.mean(fine[both] ** 2))) \
            if both.any() else math.nan
        fin = sig[np.isfinite(sig)]
        rows.append({"map": label, "T [s]": T_int, "seeds": int(seeds.sum()),
                     "left the fluid [%]": 100.0 * float(left[seeds].mean()),
                     "median FTLE [1/s]": float(np.median(fin)) if fin.size else math.nan,
                     "90th pct [1/s]": float(np.percentile(fin, 90)) if fin.size else math.nan,
                     "max [1/s]": float(fin.max()) if fin.size else math.nan, "ridge nodes": int(rid.sum()),
                     "2x spacing: RMS diff / RMS": rel})
    w, hh = float(np.ptp(X)) or 1.0, float(np.ptp(Y)) or 1.0
    fig, axes = plots.new_figure(2, 1, size=(4.2, float(np.clip(3.6 * hh / w + 0.9, 2.4, 6.5))))
    for ax, label in zip(axes[0], ("forward", "backward")):
        sig, rid = fields_[label]
        hi = float(np.nanpercentile(sig, 99)) if np.isfinite(sig).any() else 1.0
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(sig), shading="nearest", cmap=plots.STYLE["cmap"],
                             vmin=0.0, vmax=hi if hi > 0 else 1.0)
        fig.colorbar(mesh, ax=ax).set_label("FTLE [1/s]", fontsize=plots.STYLE["axes.labelsize"])
        ax.plot(X[rid], Y[rid], ".", color="white" if label == "forward" else "red", markersize=1.5,
                label=("repelling" if label == "forward" else "attracting") + " ridges")
        if ctx.outline is not None:
            ol = np.vstack([ctx.outline, ctx.outline[:1]])
            ax.plot(ol[:, 0], ol[:, 1], "-", color="k", linewidth=0.8)
        ax.set_aspect("equal", adjustable="box")
        ax.legend(loc="upper right", fontsize=plots.STYLE["legend.fontsize"])
        plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", grid=False,
                          title=f"{label} FTLE, t = {t_mid:.4g} s, |T| = {tau:.3g} s")
    plots.save(fig, ctx.out / "ftle.png")
    tab = pd.DataFrame(rows)
    tab.to_csv(ctx.out / "ftle.csv", index=False)
    piece.files += ["ftle.png", "ftle.csv"]
    piece.markdown = (f"Finite-time Lyapunov exponent sigma = ln(lambda_max(F^T F)) / (2 |T|) (Haller 2001; Shadden, "
                      f"Lekien & Marsden 2005) of the flow map of a {nx} x {ny} grid of seeds ({spacing:.3g} m) at "
                      f"t = {t_mid:.4g} s, the middle of the window ({words}), advected by RK4 (step {dt:.3g} s) "
                      f"through the stored frames ({len(fr)}, {a:.4g}-{b:.4g} s) over T = +-{tau:.3g} s: forward "
                      f"(repelling structures, white) and backward (attracting, red); ridges: nodes in the top 10 % "
                      f"that are second-derivative maxima across the ridge. Seeds that leave the fluid (the outlet, "
                      f"the walls' masked band) stop, and the FTLE is blank where their stencil touches them. "
                      f"Convergence: the maps at half the integration time and, on every second seed, at twice the "
                      f"spacing (RMS difference over RMS value on the common nodes) in the table. Data: "
                      f"[ftle.csv](ftle.csv).\n\n{_img('ftle.png', 'FTLE')}\n\n{_md_table(tab)}")


def _walls_moved(ref: pd.DataFrame, cur: pd.DataFrame, dx: float) -> bool:
    """True when some wall particle of both frames (matched by id) is more than 1e-6 dx from where it was."""
    m = ref.set_index("id")[["x", "y"]].join(cur.set_index("id")[["x", "y"]], rsuffix="_c", how="inner")
    return bool(len(m) >= 3 and np.hypot(m["x"] - m["x_c"], m["y"] - m["y_c"]).max() > 1e-6 * dx)


def _piece_wall_shear(ctx: _Context, piece: Piece) -> None:
    ctx.require_frames()
    if ctx.outline is None:
        raise Skip("the store's geometry record has no outline (the wall polyline)")
    fl = ctx.scene.get("fluid", {})
    if "nu" not in fl or not math.isfinite(ctx.rho0):
        raise Skip("the scene has no fluid.nu or fluid.rho0 (the viscosity)")
    mu = ctx.rho0 * float(fl["nu"])
    a, b, words = ctx.span()
    fr = _frames_window(ctx, a, b)
    if fr.empty:
        raise Skip(f"no frame in the window ({words})")
    ol = np.asarray(ctx.outline, float)
    poly = np.vstack([ol, ol[:1]])
    area2 = float(np.sum(ol[:, 0] * np.roll(ol[:, 1], -1) - np.roll(ol[:, 0], -1) * ol[:, 1]))
    inward = "left" if area2 > 0 else "right"  # counter-clockwise: the fluid is on the left
    spacing = 2.0 * ctx.dx
    st0 = wall_shear.stations(poly, spacing)  # on the outline as recorded: the walls at the run's first frame
    first = ctx.store.frames()["step"].iloc[0]
    ref = wall_shear.wall_particles(ctx.store.frame(int(first), columns=["id", "kind", "x", "y", "u", "v"]))
    tabs, moving = [], False
    for step, t in zip(fr["step"], fr["t"]):
        snap = ctx.store.frame(int(step))
        at, uw = None, 0.0
        cur = wall_shear.wall_particles(snap) if ref is not None else None
        if cur is not None and _walls_moved(ref, cur, ctx.dx):  # a moving wall: the stations move with it
            s_, pos, tan, nor, uw = wall_shear.moving_stations(st0[0], st0[1], ref, cur)
            at, moving = (s_, pos, tan, nor), True
        ws = wall_shear.wall_shear(snap, poly, mu, ctx.h, spacing=spacing, inward=inward, kernel=ctx.kernel, at=at,
                                   wall_velocity=uw)
        tabs.append(ws.assign(t=float(t)))
    s0 = tabs[0]
    segs = _opening_segments(ctx)  # the openings as recorded: matched against the stations at the first frame
    near = residence_eulerian.near_segments(st0[1][:, 0][None], st0[1][:, 1][None], segs,
                                            2.5 * ctx.h)[0] if segs else np.zeros(len(s0), bool)
    tau = np.array([tb["tau_w"].to_numpy(float) for tb in tabs])
    tau[:, near] = np.nan
    if not np.isfinite(tau).any():
        raise Skip(f"no wall station has fluid at both probe points, 2.5 h and 5 h = {5 * ctx.h:.3g} m from the wall")
    ts = fr["t"].to_numpy(float)
    s = s0["s"].to_numpy(float)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the stations of an opening: all NaN
        tawss = np.nanmean(np.abs(tau), axis=0)
        osi = 0.5 * (1.0 - np.abs(np.nanmean(tau, axis=0)) / tawss)
    long = pd.concat([tb.assign(opening=near) for tb in tabs], ignore_index=True)
    long.loc[long["opening"], "tau_w"] = np.nan
    long[["t", "s", "x", "y", "tau_w", "opening"]].to_csv(ctx.out / "wall_shear.csv", index=False, float_format="%.6g")
    stats = pd.DataFrame({"s": s, "x": s0["x"], "y": s0["y"], "tawss_pa": tawss, "osi": osi, "opening": near})
    stats.to_csv(ctx.out / "wall_shear_stats.csv", index=False)
    fig, axes = plots.new_figure(1, 2, size=(8.0, 3.4))
    lim = float(np.nanpercentile(np.abs(tau), 99)) or 1.0
    mesh = axes[0, 0].pcolormesh(s, ts, np.ma.masked_invalid(tau), shading="nearest", cmap="RdBu_r", vmin=-lim,
                                 vmax=lim)
    fig.colorbar(mesh, ax=axes[0, 0]).set_label("tau_w [Pa]", fontsize=plots.STYLE["axes.labelsize"])
    plots.apply_style(axes[0, 0], xlabel="arc length along the outline s [m]", ylabel="t [s]", grid=False,
                      title=f"{ctx.name}: wall shear stress over {words}")
    ax = axes[1, 0]
    ax.plot(s, tawss, "-", label="time-averaged |tau_w| [Pa]")
    ax2 = ax.twinx()
    ax2.plot(s, osi, "-", color="C1", label="OSI [-]")
    ax2.set_ylim(0, 0.5)
    ax2.set_ylabel("OSI [-]", fontsize=plots.STYLE["axes.labelsize"])
    plots.apply_style(ax, xlabel="arc length along the outline s [m]", ylabel="TAWSS [Pa]")
    ax.legend(loc="upper left", fontsize=plots.STYLE["legend.fontsize"])
    ax2.legend(loc="upper right", fontsize=plots.STYLE["legend.fontsize"])
    plots.save(fig, ctx.out / "wall_shear.png")
    piece.files += ["wall_shear.png", "wall_shear.csv", "wall_shear_stats.csv"]
    fin = np.isfinite(tawss)
    k = int(np.nanargmax(tawss))
    tab = pd.DataFrame([{"stations": int(fin.sum()), "frames": len(ts), "mean TAWSS [Pa]": float(np.nanmean(tawss)),
                         "max TAWSS [Pa]": float(tawss[k]), "at (x, y) [m]": f"({s0['x'].iloc[k]:.4g}, "
                         f"{s0['y'].iloc[k]:.4g})", "max |tau_w| [Pa]": float(np.nanmax(np.abs(tau))),
                         "mean OSI [-]": float(np.nanmean(osi)), "stations with OSI > 0.2": int(np.sum(osi > 0.2))}])
    carried = (" The walls move: each station is carried with the wall particles nearest it at the first frame "
               "(their mean displacement; the tangent and the wall's own tangential velocity from the same "
               "particles), so the probes stay 2.5 h and 5 h from the moving wall; du_t/dn is taken relative to "
               "the wall's velocity." if moving else "")
    piece.markdown = (f"Wall shear stress tau_w = mu du_t/dn (mu = {mu:.3g} Pa s) at stations every {spacing:.3g} m "
                      f"along the outline (analysis.wall_shear: the SPH velocity at 2.5 h and 5 h from the wall, "
                      f"one-sided second-order difference, exact for a parabolic profile), in the {len(ts)} frames "
                      f"of the window ({words}); stations within 2.5 h of an opening (not a wall) are blank. Sign: "
                      f"positive where the near-wall flow runs along the outline's counter-clockwise direction. "
                      f"Time-averaged WSS TAWSS = mean |tau_w| and oscillatory shear index OSI = (1 - |mean tau_w| / "
                      f"mean |tau_w|) / 2 (He & Ku 1996) per station. Data: [wall_shear.csv](wall_shear.csv), "
                      f"[wall_shear_stats.csv](wall_shear_stats.csv).{carried}\n\n"
                      f"{_img('wall_shear.png', 'wall shear')}\n\n"
                      f"{_md_table(tab)}")


# ------------------------------------------------------------------------------------------ parameters
#: how far tracked histories stray from material paths: the median drift of a tracked path's stream-function value
#: over 10 turnovers of the steady cavity vortex (Re = 1000, dx = 1/40, the default numerics), in |psi_min|, for
#: each tracking.paths (validation/material_paths/material_paths.csv, run cavity-dx40-fickian-tracers-transport;
#: tests/test_report.py checks these against that table)
MATERIAL_PATH_DRIFT = {"particles": 0.084, "tracers": 0.047}


def _material_words(tracking: dict) -> str:
    paths = tracking.get("paths", "particles")
    d = MATERIAL_PATH_DRIFT.get(paths)
    if d is None:
        return f"{paths} (no measured bound)"
    return (f"{paths}: material to within a median stream-function drift of {100 * d:.2g} % of the vortex's psi_min "
            f"over 10 turnovers of the steady cavity vortex at dx = 1/40 (validation/material_paths; the 1 % target "
            f"is not met)")


def _parameters(ctx: _Context) -> tuple[list[tuple[str, str]], list[str]]:
    """(rows of the run-parameter table, notes on what could not be told)."""
    st, m = ctx.store, ctx.store.manifest
    meta = m.get("meta", {}) or {}
    notes = []
    rows = [("scene", f"`{ctx.name}`: {ctx.scene.get('scene', {}).get('description', '')}"),
            ("run directory", f"`{st.path}`"),
            ("status", str(m.get("status")) + (f" ({m['message']})" if m.get("message") else "")),
            ("hemosph version / created", f"{m.get('hemosph_version')} / {m.get('created')}")]
    if meta.get("synthetic"):
        rows.append(("synthetic store", f"{meta['synthetic']} (hemosph.app.testing.write_synthetic_store, not a run)"))
    tracking = ctx.scene.get("tracking", {})
    if tracking.get("select", "none") != "none":
        rows.append(("tracked paths", _material_words(tracking)))
    rows.append(("dx, h, kernel", f"{_g(ctx.dx)} m, {_g(ctx.h)} m, {ctx.kernel}"))
    fl = ctx.scene.get("fluid", {})
    rows.append(("rho0, nu", f"{_g(fl.get('rho0'))} kg/m^3, {_g(fl.get('nu'))} m^2/s"))
    g = pd.DataFrame()
    try:
        g = st.globals()
    except Exception as e:
        notes.append(f"globals unreadable: {e}")
    n_end = int(g["n_fluid"].iloc[-1]) if "n_fluid" in g.columns and len(g) else None
    rows.append(("particles", f"{meta.get('n_particles', 'n/a')} in all at the start, {meta.get('n_fluid', 'n/a')} "
                 f"fluid at the start, {_g(n_end)} fluid at the end"))
    steps = int(g["step"].max()) if "step" in g.columns and len(g) else m.get("last_committed_step")
    rows.append(("steps, simulated time", f"{_g(steps)} steps to t = {ctx.t_end:.6g} s"))
    rows.append(("frames", f"{len(ctx.frames)}" + (f", t = {ctx.frames['t'].iloc[0]:.4g}-"
                                                  f"{ctx.frames['t'].iloc[-1]:.4g} s" if len(ctx.frames) else "")))
    wall = float(g["wall_s"].max()) if "wall_s" in g.columns and len(g) else math.nan
    rows.append(("wall time", f"{wall:.1f} s" if math.isfinite(wall) else "n/a (not recorded)"))
    if "ledger_error" in g.columns and len(g):
        err = float(np.nanmax(np.abs(g["ledger_error"].to_numpy(float))))
        pm = math.nan
        try:
            parts = st.particles()
            if "m" in parts.columns and len(parts):
                pm = float(parts["m"].min())
        except Exception:
            pass
        rel = f" ({err / pm:.3g} particle masses)" if math.isfinite(pm) and pm > 0 else ""
        rows.append(("mass-ledger error, max over the run", f"{err:.3g} kg/m{rel}"))
    else:
        notes.append("no mass ledger in the globals (a scene without openings)")
    if len(g):
        t_last = float(g["t"].iloc[-1])
        if "inlet_volume" in g.columns:
            measured, how = float(g["inlet_volume"].iloc[-1]), "inlet_volume"
        elif "mass_in" in g.columns and math.isfinite(ctx.rho0):
            measured, how = float(g["mass_in"].iloc[-1]) / ctx.rho0, "mass_in / rho0"
        else:
            measured, how = math.nan, ""
        beating = ctx.scene.get("motion", {}).get("law", "none") != "none"
        try:
            presc = math.nan if beating else _prescribed_inflow(ctx, 0.0, t_last)
        except Exception as e:
            presc = math.nan
            notes.append(f"prescribed inflow not computed: {type(e).__name__}: {e}")
        if beating and math.isfinite(measured):  # the mitral valve follows the chamber: no inlet law to compare
            rows.append((f"inflow volume to t = {t_last:.4g} s", f"{_g(measured)} m^2 ({how}); a beating chamber's "
                         "mitral inflow follows its area rate (motion.law), no inlet law to compare with"))
        elif math.isfinite(measured) or math.isfinite(presc):
            diff = (f", {100 * (measured - presc) / presc:+.2f} %" if math.isfinite(measured) and
                    math.isfinite(presc) and presc > 0 else "")
            quantum = f"; one particle: {ctx.dx ** 2:.3g} m^2" if ctx.dx else ""
            rows.append((f"inflow volume to t = {t_last:.4g} s", f"{_g(measured)} m^2 ({how}) vs prescribed "
                         f"{_g(presc)} m^2 (int U(t) W dt){diff}{quantum}"))
    if ctx.period:
        cyc = (f"T = {ctx.period:.4g} s ({ctx.period_source}), {ctx.n_complete} complete cycle(s); analysed: "
               + (f"cycle {ctx.cycle_index}, {ctx.window[0]:.4g}-{ctx.window[1]:.4g} s" if ctx.window else
                  f"none ({ctx.no_cycle})"))
    else:
        cyc = f"none ({ctx.no_cycle})"
    rows.append(("cycle", cyc))
    ctx._geometry()
    notes += ctx.geometry_notes
    return rows, notes


# ---------------------------------------------------------------------------------------- animation
def _piece_animation(ctx: _Context, piece: Piece) -> None:
    """One short GIF of the analysed cycle (else the whole run), coloured by speed (analysis.animation)."""
    from . import animation

    a, b, words = ctx.span()
    if ctx.frames_in(a, b).empty:
        raise Skip(f"no frames in {words}")
    res = animation.short_gif(ctx.store, ctx.out / "animation.gif", t0=a, t1=b)
    piece.files.append("animation.gif")
    piece.markdown = _animation_words(res, words) + f"\n\n{_img('animation.gif', 'animation')}"


def _animation_words(res: dict, words: str) -> str:
    """The animation piece's sentence from :func:`analysis.animation.short_gif`'s result."""
    return (f"The fluid particles moving over {words}, coloured by speed on one scale ({res['vmin']:.3g}-"
            f"{res['vmax']:.3g} m/s, the 1st and 99th percentiles): {res['frames']} frames from t = "
            f"{res['t0']:.4g} to {res['t1']:.4g} s ({res['bytes'] / 1e6:.2f} MB).  `hemosph animate RUN` makes "
            "longer ones, of other fields (age, tau, ...).")


# ------------------------------------------------------------------------------------------- driver
_PIECES: list[tuple[str, str, Callable[[_Context, Piece], None]]] = [
    ("velocity", "Velocity vector maps (Fig. 7)", _piece_velocity),
    ("animation", "Animation of the cycle (speed)", _piece_animation),
    ("pathlines", "Pathlines (Fig. 8)", _piece_pathlines),
    ("residence_map", "Residence-time map", _piece_residence_map),
    ("residence_distribution", "Residence-time distribution", _piece_residence_km),
    ("washout", "Washout", _piece_washout),
    ("components", "Four components per cycle", _piece_components),
    ("residence_cycles", "Residence time per cycle of entry (Kaplan-Meier after the start-up)", _piece_km_cycles),
    ("residence_phase", "Residence-time maps averaged over phase, with their spread", _piece_residence_phase),
    ("stagnant", "Stagnant area (residence time > 2 cycles)", _piece_stagnant),
    ("entry_phase", "Residence time by entry phase (E wave, A wave)", _piece_entry_phase),
    ("region_exposure", "Mean exposure time per region", _piece_region_exposure),
    ("eulerian_residence", "Eulerian residence-time cross-check", _piece_eulerian),
    ("ftle", "Finite-time Lyapunov exponents (forward, backward, ridges)", _piece_ftle),
    ("wall_shear", "Wall shear stress along the wall", _piece_wall_shear),
    ("vortex", "Vortex-centre track", _piece_vortex),
    ("shear", "Shear exposure", _piece_shear),
    ("periodicity", "Cycle-to-cycle periodicity", _piece_periodicity),
    ("periodic_state", "Periodic state (the run's criterion per cycle)", _piece_periodic_state),
    ("uncertainty", "Uncertainty of the metrics (resolution study)", _piece_uncertainty),
]


def _log_fn(progress: bool):
    def log(msg: str) -> None:
        if progress:
            print(f"hemosph report: {msg}", file=sys.stderr, flush=True)

    return log


def make_report(run, out=None, *, cycle_period: float | None = None, cycle: int | None = None,
                times: Sequence[float] = DEFAULT_TIMES, release_points=None, progress: bool = True,
                pieces: Sequence[str] | None = None, first_cycle: int = 1, uncertainty=None) -> Report:
    """Write the report of the store ``run`` into ``out`` (default ``RUN/report``); see the module docstring.

    ``cycle_period`` [s] (default the scene's ``inlet.period``), ``cycle`` (the cycle k analysed, default
    the last complete one), ``times`` (instants of the velocity maps [s into the cycle]), ``release_points``
    ((N, 2) [m], default a 3 x 3 grid over the outline's bounding box kept inside it, plus a point 4 dx
    inside the inlet), ``pieces`` (names to make, default all: velocity, animation, pathlines, residence_map,
    residence_distribution, washout, components, residence_cycles, residence_phase, stagnant, entry_phase,
    region_exposure, eulerian_residence, ftle, wall_shear, vortex, shear, periodicity, periodic_state,
    uncertainty),
    ``first_cycle`` (the
    periodic-state criterion of the per-cycle residence pieces: cycles before it are the start-up, left out;
    default 1, i.e. without cycle 0), ``uncertainty`` (a resolution study's table, validation/resolution/
    resolution.csv, for the uncertainty piece).  Raises only when ``run`` holds no readable store or for a bad
    argument; returns a :class:`Report`.
    """
    store = run if isinstance(run, Store) else open_store(run)
    if cycle_period is not None and not (float(cycle_period) > 0 and math.isfinite(float(cycle_period))):
        raise ValueError(f"cycle_period must be > 0, got {cycle_period!r}")
    if cycle is not None and int(cycle) < 0:
        raise ValueError(f"cycle must be >= 0, got {cycle!r}")
    if int(first_cycle) < 0:
        raise ValueError(f"first_cycle must be >= 0, got {first_cycle!r}")
    known = [p[0] for p in _PIECES]
    if pieces is not None and set(pieces) - set(known):
        raise ValueError(f"unknown pieces {sorted(set(pieces) - set(known))}; known: {known}")
    out = Path(out) if out is not None else store.path / "report"
    out.mkdir(parents=True, exist_ok=True)
    log = _log_fn(progress)
    t_start = time.perf_counter()
    log(f"{store.path} -> {out}")
    ctx = _Context(store, out, cycle_period, cycle, times, release_points, log, first_cycle=first_cycle)
    ctx.uncertainty = Path(uncertainty) if uncertainty is not None else None
    todo = [p for p in _PIECES if pieces is None or p[0] in pieces]
    done: list[Piece] = []
    for i, (name, title, fn) in enumerate(todo, start=1):
        piece = Piece(name, title)
        log(f"[{i}/{len(todo)}] {title} ...")
        t0 = time.perf_counter()
        try:
            fn(ctx, piece)
        except Skip as e:
            piece.status, piece.reason = "skipped", str(e)
        except Exception as e:  # one piece failing must not stop the others
            piece.status, piece.reason = "skipped", f"failed: {type(e).__name__}: {e}"
            if progress:
                traceback.print_exc(file=sys.stderr)
        piece.seconds = time.perf_counter() - t0
        if piece.status != "done":
            for f in piece.files:  # a half-made piece leaves no file behind
                (out / f).unlink(missing_ok=True)
            piece.files = []
            log(f"[{i}/{len(todo)}] {title}: skipped -- {piece.reason}")
        else:
            log(f"[{i}/{len(todo)}] {title}: {len(piece.files)} file(s), {piece.seconds:.1f} s")
        done.append(piece)
    summary = _write_summary(ctx, done)
    (out / "report.json").write_text(json.dumps(
        {"run": str(store.path), "scene": ctx.name, "cycle_period": ctx.period, "cycle": ctx.cycle_index,
         "window": list(ctx.window) if ctx.window else None, "t_end": ctx.t_end,
         "pieces": [{k: v for k, v in dataclasses.asdict(p).items() if k != "markdown"} for p in done]},
        indent=1) + "\n", encoding="utf-8")
    log(f"wrote {summary} ({time.perf_counter() - t_start:.1f} s; "
        f"{sum(p.status == 'done' for p in done)} of {len(done)} pieces made)")
    return Report(out=out, summary=summary, pieces=done)


def _write_summary(ctx: _Context, pieces: list[Piece]) -> Path:
    try:
        rows, notes = _parameters(ctx)
    except Exception as e:
        rows, notes = [("scene", ctx.name)], [f"run parameters incomplete: {type(e).__name__}: {e}"]
    lines = [f"# Report: {ctx.name}", "", f"Made by `hemosph report` from the store `{ctx.store.path}`.", "",
             "## Run", "", "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    if notes:
        lines += ["", *[f"- {n}" for n in notes]]
    lines += ["", "## Contents", ""]
    for p in pieces:
        if p.status == "done":
            links = ", ".join(f"[{f}]({f})" for f in p.files)
            lines.append(f"- {p.title}: {links}")
        else:
            lines.append(f"- {p.title}: **skipped** -- {p.reason}")
    for p in pieces:
        if p.status == "done":
            lines += ["", f"## {p.title}", "", p.markdown.strip()]
        else:
            lines += ["", f"## {p.title}", "", f"Not available: {p.reason}"]
    skipped = [p for p in pieces if p.status != "done"]
    lines += ["", "## Skipped", ""]
    lines += [f"- {p.title} (`{p.name}`): {p.reason}" for p in skipped] if skipped else ["Nothing."]
    path = ctx.out / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------------------ CLI
def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``report`` arguments: RUN, --out, --cycle-period, --cycle (as ``hemosph report`` has them)."""
    p.add_argument("run", help="run directory (store)")
    p.add_argument("--out", help="report directory (default: RUN/report)")
    p.add_argument("--cycle-period", type=float, help="cycle length T, s (default: the scene's inlet.period)")
    p.add_argument("--cycle", type=int, help="cycle k analysed, [k T, (k+1) T] (default: the last complete one)")
    p.add_argument("--uncertainty", help="a resolution study's table (validation/resolution/resolution.csv): its "
                   "values +- uncertainty in the report")
    p.add_argument("--first-cycle", type=int, default=1,
                   help="first cycle of the periodic state for the per-cycle residence pieces (default 1: "
                        "the start-up cycle 0 left out)")
    return p


def cli_main(a) -> int:
    """Run :func:`make_report` for parsed arguments (``run``, ``out``, ``cycle_period``, ``cycle``)."""
    try:
        first = getattr(a, "first_cycle", None)
        rep = make_report(a.run, getattr(a, "out", None), cycle_period=getattr(a, "cycle_period", None),
                          cycle=getattr(a, "cycle", None), first_cycle=1 if first is None else first,
                          uncertainty=getattr(a, "uncertainty", None))
    except (FileNotFoundError, ValueError) as e:
        print(f"hemosph: error: {e}", file=sys.stderr)
        return 2
    print(f"report: {rep.summary}" + (f" ({len(rep.skipped)} piece(s) skipped: {', '.join(rep.skipped)})"
                                      if rep.skipped else ""))
    return 0


def main(argv=None) -> int:
    p = add_arguments(argparse.ArgumentParser(prog="python -m analysis.report",
                                              description="write the analysis report of a run"))
    return cli_main(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
