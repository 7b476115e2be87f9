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
    pathlines_t.png         pathlines of particles released at several locations at the start of the
    pathlines_tau.png       analysed cycle, followed until they leave (the paper's Fig. 8), coloured by
    pathlines.csv           time since release and by shear stress
    residence_map.png       Eulerian residence-time map at the end of the analysed cycle (or of the run)
    residence_km.png/.csv   residence-time distribution (first entry to final exit, one value per
                            particle): Kaplan-Meier survival per cohort (inflow through the inlet,
                            backflow through the outlet, initial), censored at t_end
    washout.png/.csv        washout from t = 0 over the complete cycles, with the well-mixed (1 - EF)^n,
                            EF = net stroke volume / volume
    components.csv/.md      four-component volumes per cycle (Eriksson et al. 2010) by the inflow (inlet)
                            and outflow (outlet) openings, the backflow through the outlet apart, with the
                            prescribed inflow of each cycle beside the measured one
    vortex_tracks.png/.csv  vortex-centre tracks over the analysed cycle (Graftieaux Gamma1/Gamma2), cores
                            smaller than the kernel-support disc or weaker than 5 % of the strongest and
                            tracks shorter than 3 frames dropped (analysis.vortex.cores_from_store); the
                            summary says how many
    shear_sacc.png, shear_hi.png, shear_joint.png, shear_stats.csv
                            shear-exposure distributions (stress accumulation, hemolysis index) per
                            cohort (initial, inflow) and the joint residence time / stress accumulation

* Cycles: cycle k is ``[k T, (k + 1) T]`` (``k = 0, 1, ...``, as in :mod:`analysis.residence`) with
  ``T = cycle_period`` or the scene's ``inlet.period``.  The analysed cycle is ``cycle`` or the last
  complete one (``(k + 1) T <= t_end``).  Without a period or a complete cycle the cycle-based pieces
  (washout, components) are skipped; the velocity maps, the pathlines and the vortex track then use the
  whole run (maps at up to four frames spread over it), and summary.md says so.
* Robustness: every piece runs on its own; an exception in one (an expected :class:`Skip`, e.g. "no
  vortex core found", or any error) is caught, the piece is listed as skipped with its reason in
  summary.md and report.json, and the others are written.  Only an unreadable store raises.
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
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hemosph.config.inflow import inlet_volume, law_from
from hemosph.io import geometry
from hemosph.io.store import Store, open_store

from . import fields, pathlines, plots, residence, shear, vortex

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

    def __init__(self, store: Store, out: Path, cycle_period, cycle, times, release_points, log):
        self.store = store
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
        if cycle_period is not None:
            period, self.period_source = float(cycle_period), "--cycle-period"
        self.period = period if period > 0 else None
        self.n_complete = int(math.floor(self.t_end / self.period * (1 + _EPS) + _EPS)) if self.period else 0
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
                self.no_cycle = (f"cycle {k} ([{k * self.period:.4g}, {(k + 1) * self.period:.4g}] s) is not "
                                 f"complete in the store (t_end = {self.t_end:.4g} s; complete cycles: 0.."
                                 f"{self.n_complete - 1})")
            else:
                self.cycle_index = k
                self.window = (k * self.period, (k + 1) * self.period)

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
    if ctx.frames.empty:
        raise Skip("the store has no frames")
    if ctx.h is None:
        raise Skip("the scene has no numerics.dx (needed for the interpolation length h)")
    a, b, words = ctx.span()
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
    w = residence.washout(ctx.store, 0.0, ctx.period, rho0=ctx.rho0, t_end=ctx.t_end, stays_table=ctx.stays())
    residence.washout_figure(w, ctx.out / "washout.png", title=f"{ctx.name}: washout, T = {ctx.period:.4g} s")
    df = w.to_frame()
    df["ef_of_cycle"] = np.r_[w.ef_per_cycle, np.nan]
    df["stroke_volume_of_cycle"] = np.r_[w.stroke_volume, np.nan]
    df.to_csv(ctx.out / "washout.csv", index=False)
    piece.files += ["washout.png", "washout.csv"]
    tab = df.rename(columns={"n": "cycles n", "t": "t [s]", "remaining": "remaining (mass) [-]",
                             "remaining_number": "remaining (number) [-]", "well_mixed": "well mixed [-]",
                             "ef_of_cycle": "EF of cycle n [-]", "stroke_volume_of_cycle": "net SV of cycle n [m^2]"})
    piece.markdown = (f"Mass fraction of the blood present at t = 0 that has not left after n cycles of "
                      f"T = {ctx.period:.4g} s ({ctx.period_source}), beside a well-mixed chamber with the mean "
                      f"ejection fraction EF = {w.ejection_fraction:.4g}: (1 - EF)^n. EF = net stroke volume / "
                      f"volume at the cycle start, the net stroke volume being the outflow through the outlet less "
                      f"the backflow through it (mean {np.mean(w.stroke_volume):.4g} m^2 per cycle, volume "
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
    df = residence.four_components(ctx.store, 0.0, ctx.period, rho0=ctx.rho0, t_end=ctx.t_end,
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
    if ctx.frames.empty:
        raise Skip("the store has no frames")
    if ctx.dx is None:
        raise Skip("the scene has no numerics.dx (grid spacing and h)")
    a, b, words = ctx.span()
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
    rows = []
    for q in ("sacc", "hi", "tau_max", "age"):
        if q not in ex.columns:
            continue
        for label, m in cohorts.items():
            v = ex.loc[m, q].to_numpy(float)
            v = v[np.isfinite(v)]
            if v.size:
                rows.append({"quantity": shear.LABELS.get(q, q), "cohort": label, "particles": v.size,
                             "median": float(np.median(v)), "95th percentile": float(np.percentile(v, 95)),
                             "max": float(v.max())})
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
                      f"\n\n{figs}\n\n"
                      f"{_md_table(pd.DataFrame(rows))}")


# ------------------------------------------------------------------------------------------ parameters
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
        try:
            presc = _prescribed_inflow(ctx, 0.0, t_last)
        except Exception as e:
            presc = math.nan
            notes.append(f"prescribed inflow not computed: {type(e).__name__}: {e}")
        if math.isfinite(measured) or math.isfinite(presc):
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


# ------------------------------------------------------------------------------------------- driver
_PIECES: list[tuple[str, str, Callable[[_Context, Piece], None]]] = [
    ("velocity", "Velocity vector maps (Fig. 7)", _piece_velocity),
    ("pathlines", "Pathlines (Fig. 8)", _piece_pathlines),
    ("residence_map", "Residence-time map", _piece_residence_map),
    ("residence_distribution", "Residence-time distribution", _piece_residence_km),
    ("washout", "Washout", _piece_washout),
    ("components", "Four components per cycle", _piece_components),
    ("vortex", "Vortex-centre track", _piece_vortex),
    ("shear", "Shear exposure", _piece_shear),
    ("periodicity", "Cycle-to-cycle periodicity", _piece_periodicity),
]


def _log_fn(progress: bool):
    def log(msg: str) -> None:
        if progress:
            print(f"hemosph report: {msg}", file=sys.stderr, flush=True)

    return log


def make_report(run, out=None, *, cycle_period: float | None = None, cycle: int | None = None,
                times: Sequence[float] = DEFAULT_TIMES, release_points=None, progress: bool = True,
                pieces: Sequence[str] | None = None) -> Report:
    """Write the report of the store ``run`` into ``out`` (default ``RUN/report``); see the module docstring.

    ``cycle_period`` [s] (default the scene's ``inlet.period``), ``cycle`` (the cycle k analysed, default
    the last complete one), ``times`` (instants of the velocity maps [s into the cycle]), ``release_points``
    ((N, 2) [m], default a 3 x 3 grid over the outline's bounding box kept inside it, plus a point 4 dx
    inside the inlet), ``pieces`` (names to make, default all: velocity, pathlines, residence_map,
    residence_distribution, washout, components, vortex, shear).  Raises only when ``run`` holds no
    readable store or for a bad argument; returns a :class:`Report`.
    """
    store = run if isinstance(run, Store) else open_store(run)
    if cycle_period is not None and not (float(cycle_period) > 0 and math.isfinite(float(cycle_period))):
        raise ValueError(f"cycle_period must be > 0, got {cycle_period!r}")
    if cycle is not None and int(cycle) < 0:
        raise ValueError(f"cycle must be >= 0, got {cycle!r}")
    known = [p[0] for p in _PIECES]
    if pieces is not None and set(pieces) - set(known):
        raise ValueError(f"unknown pieces {sorted(set(pieces) - set(known))}; known: {known}")
    out = Path(out) if out is not None else store.path / "report"
    out.mkdir(parents=True, exist_ok=True)
    log = _log_fn(progress)
    t_start = time.perf_counter()
    log(f"{store.path} -> {out}")
    ctx = _Context(store, out, cycle_period, cycle, times, release_points, log)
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
    return p


def cli_main(a) -> int:
    """Run :func:`make_report` for parsed arguments (``run``, ``out``, ``cycle_period``, ``cycle``)."""
    try:
        rep = make_report(a.run, getattr(a, "out", None), cycle_period=getattr(a, "cycle_period", None),
                          cycle=getattr(a, "cycle", None))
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
