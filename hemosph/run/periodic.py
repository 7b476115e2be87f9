"""The periodic-state criterion of a cyclic scene: is cycle k the same flow as cycle k - 1?

Contract
--------
* :class:`PeriodicMonitor` is fed the frames of a run (:meth:`PeriodicMonitor.observe`: the frame's time and
  its arrays, as the store records them) and, after the last frame of each cycle, compares that cycle with
  the one before over the chamber (``periodic.region``, or every fluid particle when it is empty): it returns
  the cycle's row (:data:`COLUMNS`) and says whether the periodic state is reached.  It never touches the
  solver: a resumed run primes it again from the frames its store kept (:meth:`PeriodicMonitor.observe` on
  each of them, in order).
* Cycle k spans [t0 + k T, t0 + (k + 1) T) with t0 the scene's cycle origin (:attr:`hemosph.config.scene.Scene.cycle`)
  and T its period; a frame's phase is j = round((t - t0) / dt_f) mod M with
  dt_f = ``output.frame_interval`` and M = T / dt_f frames per cycle (a whole number: checked by the scene).
* Per frame, over the fluid particles inside the region: the velocity binned on a grid of cells of
  ``periodic.grid`` dx (the cell mean of u and v), its kinetic energy sum(m |u|^2) / 2 (J/m), the positive and
  negative circulations Gamma+- = sum over cells of max(+-omega, 0) A_cell, omega = dv/dx - du/dy by central
  differences of the binned field where all four neighbours hold particles, and the main vortex's centre (the
  |omega|-weighted centroid of the cells of the dominant sign whose |omega| exceeds half that sign's
  largest).  Each quantity is also formed from the particles of even and of odd id alone.
* Per cycle k >= 1 (the metrics of :data:`COLUMNS`):
    - ``field_diff``: the phase-by-phase RMS difference of the binned velocity of cycles k and k - 1 over
      the cells that hold particles in both, sqrt(sum |u_k - u_{k-1}|^2 / sum |u_k|^2) over every phase and
      cell (space-time, as analysis.report's periodicity piece);
    - ``ke_change``, ``gamma_pos_change``, ``gamma_neg_change``: |I_k - I_{k-1}| / |I_k| of the cycle means;
    - ``centre_shift``: the median over phases of the distance between the vortex centres of the two cycles
      at equal phase, m.
  Each comes with its noise floor measured in the same frames: the even and odd halves are two independent
  estimates of the same field, so a difference of two full estimates has the standard deviation
  |q_even - q_odd| / sqrt(2) per value (for the field: sqrt(sum |u_even - u_odd|^2 / 2 / sum |u_k|^2)).  A
  metric passes when it is at most max(tolerance, ``periodic.noise_factor`` x its floor): a change the
  particle noise of the run itself cannot resolve is not held against the flow.  The tolerances are the
  scene's ``periodic.field_tol``, ``periodic.integral_tol`` and ``periodic.centre_tol`` (in dx).
* The periodic state is reached at cycle k when k + 1 >= ``periodic.min_cycles`` and every metric of cycle k
  passes; the run then stops at the end of cycle k (t0 + (k + 1) T), or at t0 + ``periodic.max_cycles`` T
  when it never does (``converged`` false in every row).
"""

from __future__ import annotations

import math

import numpy as np

from hemosph.config.kinds import Kind
from hemosph.run.tracking import inside_shape

#: the columns of a cycle's row (the store's ``periodic`` table), in order
COLUMNS = ("cycle", "step", "t", "frames", "ke", "ke_change", "ke_floor", "gamma_pos", "gamma_pos_change",
           "gamma_pos_floor", "gamma_neg", "gamma_neg_change", "gamma_neg_floor", "centre_x", "centre_y",
           "centre_shift", "centre_floor", "field_diff", "field_floor", "passes", "converged")


class _Frame:
    """The binned quantities of one frame (full set, even ids, odd ids)."""

    __slots__ = ("uv", "ke", "gp", "gn", "centre", "count")

    def __init__(self, uv, ke, gp, gn, centre, count):
        self.uv, self.ke, self.gp, self.gn, self.centre, self.count = uv, ke, gp, gn, centre, count


class PeriodicMonitor:
    """The periodic-state criterion of one run (see the module docstring)."""

    def __init__(self, scene, region=None):
        p = scene.periodic
        self.p = p
        self.t0, self.T = scene.cycle
        self.fi = float(scene.output.frame_interval)
        self.M = int(round(self.T / self.fi))
        self.dx = float(scene.numerics.dx)
        self.cell = float(p.grid) * self.dx
        self.region = tuple(region) if region else tuple(p.region)
        self.cycles: dict[int, dict[int, tuple]] = {}  # cycle -> phase -> (full, even, odd)
        self.converged_cycle: int | None = None
        self._origin = None  # the grid's lower-left corner, fixed by the run's first frame
        self._last = (-1, -1)

    # --- time -------------------------------------------------------------------------------------
    def cycle_phase(self, t: float) -> tuple[int, int]:
        """(k, j): the cycle and phase index of a frame at time t (k < 0 before the first cycle)."""
        n = int(round((t - self.t0) / self.fi))
        return n // self.M, n % self.M

    def stop_time(self, t_end: float) -> float:
        """When the run stops: the end of the converged cycle, else ``t_end`` (itself at most t0 + max_cycles T
        when the caller takes it from :meth:`max_time`)."""
        if self.converged_cycle is None:
            return t_end
        return min(t_end, self.t0 + (self.converged_cycle + 1) * self.T)

    def max_time(self) -> float:
        """t0 + periodic.max_cycles T: the end of the last cycle the criterion allows."""
        return self.t0 + self.p.max_cycles * self.T

    # --- frames -----------------------------------------------------------------------------------
    def observe(self, step: int, t: float, arrays: dict) -> dict | None:
        """Take one frame; after the last frame of a cycle return that cycle's row (else None)."""
        if self._origin is None:
            self.set_origin(arrays)
        k, j = self.cycle_phase(t)
        if k < 0 or (k, j) <= self._last:
            return None
        self._last = (k, j)
        sel = _fluid(arrays)
        x, y = np.asarray(arrays["x"])[sel], np.asarray(arrays["y"])[sel]
        if self.region:
            inside = inside_shape(self.region, x, y)
            sel = np.flatnonzero(sel)[inside]
            x, y = x[inside], y[inside]
        else:
            sel = np.flatnonzero(sel)
        ids = np.asarray(arrays["id"])[sel]
        u, v, m = (np.asarray(arrays[c], np.float64)[sel] for c in ("u", "v", "m"))
        even = ids % 2 == 0
        parts = tuple(self._bin(x[s], y[s], u[s], v[s], m[s], scale) for s, scale in
                      ((slice(None), 1.0), (even, 2.0), (~even, 2.0)))
        self.cycles.setdefault(k, {})[j] = parts
        for old in [c for c in self.cycles if c < k - 1]:
            del self.cycles[old]
        if j != self.M - 1:
            return None
        return self._row(k, step, t)

    def set_origin(self, arrays: dict) -> None:
        """Fix the grid's lower-left corner from a frame: 4 cells below the least x and y of its fluid particles.
        The run's first frame (t = 0) sets it, so a resumed run (which passes that frame first) bins alike."""
        sel = _fluid(arrays)
        x, y = np.asarray(arrays["x"])[sel], np.asarray(arrays["y"])[sel]
        self._origin = (float(np.min(x)) - 4 * self.cell, float(np.min(y)) - 4 * self.cell)

    def _bin(self, x, y, u, v, m, scale) -> _Frame:
        """Cell means of u, v on the grid, kinetic energy (scaled from a half set to the whole), circulations
        and vortex centre."""
        ox, oy = self._origin
        c = self.cell
        ix = np.floor((x - ox) / c).astype(np.int64)
        iy = np.floor((y - oy) / c).astype(np.int64)
        keep = (ix >= 0) & (iy >= 0)  # a particle below the first frame's margin (never in a closed chamber)
        if not keep.all():
            ix, iy, u, v, m = ix[keep], iy[keep], u[keep], v[keep], m[keep]
        nx = int(ix.max()) + 2 if ix.size else 1
        ny = int(iy.max()) + 2 if iy.size else 1
        nx, ny = max(nx, 3), max(ny, 3)
        flat = iy * nx + ix
        cnt = np.bincount(flat, minlength=nx * ny).astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            U = np.bincount(flat, u, nx * ny) / cnt
            V = np.bincount(flat, v, nx * ny) / cnt
        U, V, cnt = U.reshape(ny, nx), V.reshape(ny, nx), cnt.reshape(ny, nx)
        ke = scale * 0.5 * float(np.sum(m * (u * u + v * v)))
        om = np.full((ny, nx), np.nan)
        om[1:-1, 1:-1] = ((V[1:-1, 2:] - V[1:-1, :-2]) - (U[2:, 1:-1] - U[:-2, 1:-1])) / (2 * c)
        ok = np.isfinite(om)
        w = np.where(ok, om, 0.0)
        gp = float(np.sum(np.maximum(w, 0.0))) * c * c
        gn = float(np.sum(np.minimum(w, 0.0))) * c * c
        sign = 1.0 if gp >= -gn else -1.0
        s = sign * w
        centre = (math.nan, math.nan)
        if s.size and np.max(s) > 0:
            big = s >= 0.5 * np.max(s)
            yy, xx = np.mgrid[0:ny, 0:nx]
            wt = s[big]
            centre = (ox + (float(np.sum(wt * xx[big])) / float(wt.sum()) + 0.5) * c,
                      oy + (float(np.sum(wt * yy[big])) / float(wt.sum()) + 0.5) * c)
        return _Frame(np.stack([U, V]), ke, gp, gn, centre, cnt)

    # --- the comparison ---------------------------------------------------------------------------
    def _row(self, k: int, step: int, t: float) -> dict:
        cur = self.cycles.get(k, {})
        full = [f[0] for f in cur.values()]
        row = dict.fromkeys(COLUMNS, math.nan)
        row.update(cycle=k, step=int(step), t=float(t), frames=len(cur), passes="", converged=False)
        row["ke"] = float(np.mean([f.ke for f in full]))
        row["gamma_pos"] = float(np.mean([f.gp for f in full]))
        row["gamma_neg"] = float(np.mean([f.gn for f in full]))
        cx = [f.centre[0] for f in full]
        cy = [f.centre[1] for f in full]
        row["centre_x"], row["centre_y"] = float(np.nanmean(cx)), float(np.nanmean(cy))
        prev = self.cycles.get(k - 1)
        if not prev:
            return row
        phases = sorted(set(cur) & set(prev))
        p = self.p
        tests = {}
        for name, attr in (("ke", "ke"), ("gamma_pos", "gp"), ("gamma_neg", "gn")):
            a = np.mean([getattr(cur[j][0], attr) for j in phases])
            b = np.mean([getattr(prev[j][0], attr) for j in phases])
            ev = np.mean([getattr(cur[j][1], attr) for j in phases])
            od = np.mean([getattr(cur[j][2], attr) for j in phases])
            scale = abs(a) if a != 0 else math.inf
            row[f"{name}_change"] = float(abs(a - b) / scale)
            row[f"{name}_floor"] = float(abs(ev - od) / math.sqrt(2) / scale)
            tests[name] = row[f"{name}_change"] <= max(p.integral_tol, p.noise_factor * row[f"{name}_floor"])
        shifts, floors = [], []
        num = den = noise = 0.0
        for j in phases:
            a, b = cur[j][0], prev[j][0]
            shifts.append(math.hypot(a.centre[0] - b.centre[0], a.centre[1] - b.centre[1]))
            e, o = cur[j][1], cur[j][2]
            floors.append(math.hypot(e.centre[0] - o.centre[0], e.centre[1] - o.centre[1]) / math.sqrt(2))
            ua, ub = _common(a.uv, b.uv)
            ok = np.isfinite(ua).all(axis=0) & np.isfinite(ub).all(axis=0)
            num += float(np.sum((ua[:, ok] - ub[:, ok]) ** 2))
            den += float(np.sum(ua[:, ok] ** 2))
            ue, uo = _common(e.uv, o.uv)
            ok2 = np.isfinite(ue).all(axis=0) & np.isfinite(uo).all(axis=0)
            noise += float(np.sum((ue[:, ok2] - uo[:, ok2]) ** 2)) / 2.0  # var(halves' diff) / 2 = var(full's diff)
        row["centre_shift"] = float(np.nanmedian(shifts)) if shifts else math.nan
        row["centre_floor"] = float(np.nanmedian(floors)) if floors else math.nan
        tests["centre"] = bool(row["centre_shift"] <= max(p.centre_tol * self.dx,
                                                           p.noise_factor * row["centre_floor"]))
        if den > 0:
            row["field_diff"] = math.sqrt(num / den)
            row["field_floor"] = math.sqrt(noise / den)
        tests["field"] = bool(row["field_diff"] <= max(p.field_tol, p.noise_factor * row["field_floor"]))
        row["passes"] = ",".join(n for n, ok in tests.items() if ok)
        row["converged"] = bool(all(tests.values()) and k + 1 >= p.min_cycles)
        if row["converged"] and self.converged_cycle is None:
            self.converged_cycle = k
        return row


def _fluid(arrays: dict) -> np.ndarray:
    """The fluid mask of a frame whose kinds are codes (the solver's) or names (a store's)."""
    kind = np.asarray(arrays["kind"])
    return kind == Kind.fluid if kind.dtype.kind in "iu" else kind.astype(str) == "fluid"


def _common(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two binned fields (2, ny, nx) cut to their common grid (same origin, so same cell indices)."""
    ny, nx = min(a.shape[1], b.shape[1]), min(a.shape[2], b.shape[2])
    return a[:, :ny, :nx], b[:, :ny, :nx]
