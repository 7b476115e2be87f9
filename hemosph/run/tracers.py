"""Massless tracers: the material paths that the tracked histories report with ``tracking.paths = "tracers"``.

Contract
--------
* :class:`Tracers` is made by :class:`hemosph.run.tracking.Tracker` when ``tracking.paths = "tracers"``.
  When a particle becomes tracked (:meth:`Tracers.spawn`: at t = 0 for the cohorts fixed at the start, at
  the end of the step of its entry for the cohorts enrolled at an inlet), a tracer is born at its position
  carrying its id and its history (age, sacc, dose, time above the thresholds); from then on the tracer, not
  the particle, is what the samples table reports for that id: x, y, u, v, p, rho, age, tau, omega, sacc,
  dose, t_above_1, t_above_2 -- all of them the tracer's own, the SPH field interpolated at its position.
* :meth:`Tracers.advance` (after every solver step, the field at t^{n+1} in place): the variable-step
  Adams-Bashforth method of second order for dx/dt = u(x, t) through the interpolated field of
  :func:`hemosph.physics.interpolate.interpolate` (linear MLS; the data points are the fluid and buffer
  particles with their velocity and the wall-surface particles with the prescribed wall velocity, ghosts
  excluded), one interpolation per step, at the new position (Hairer, Norsett & Wanner 1993, III.5):

      u^n = u(x^n, t^n),   r = dt_n / dt_{n-1},
      x^{n+1} = x^n + dt_n [ (1 + r/2) u^n - (r/2) u^{n-1} ],

  forward Euler (r = 0) on a tracer's first step.  Its local error is O(dt^3); the solver's step is set by the
  sound speed (u dt ~ 10^-2 dx), so the time error is far below the interpolation's.
  The shear history along the tracer's path is integrated with the trapezoid rule from the interpolated
  velocity gradient L at x^n and x^{n+1}: tau = mu sqrt(2 D':D'), D' = D - (tr D / 2) I, D = (L + L^T) / 2 (as
  the fluid particles', :func:`hemosph.run.diagnostics.accumulate_shear`), omega = dv/dx - du/dy,
  sacc += dt (tau^n + tau^{n+1}) / 2, dose += dt (tau^n^e + tau^{n+1}^e) / 2 with e = alpha / beta
  (Giersiepen et al. 1990, accumulated as Grigioni et al. 2005), t_above_k += dt where tau^{n+1} > threshold_k,
  age += dt (the same definitions as the particles', hemosph.run.diagnostics.accumulate_shear).
* Walls: a tracer whose new position lies less than :data:`WALL_GAP` dx inside the wall (the signed distance
  from the tangent lines of the wall-surface particles within :data:`WALL_RADIUS` dx,
  :func:`hemosph.physics.interpolate.nearest_wall`) is moved back along that wall's normal to WALL_GAP dx
  inside, and counted (``clamped``, per tracer).
* Openings: a tracer whose new position lies beyond an opening's line (inside its width, on the buffer side)
  has left the fluid: it is ended (no longer sampled, never restarted; its id stays ended).
* :meth:`state` / :meth:`restore`: every array, so a resumed run continues bit for bit.
* Periodic scenes: the interpolation takes the minimum image in x and a tracer's x is wrapped into the period
  [x0, x0 + period) after each step, as the fluid's.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import GHOST, WALL
from hemosph.physics.interpolate import bin_points, interpolate, nearest_wall
from hemosph.run.diagnostics import GIERSIEPEN_EXPONENT

#: the least distance (in dx) that a tracer keeps from the line of the wall-surface particles: half a spacing, the
#: fluid region's edge (the first fluid row lies one spacing from the wall particles; the guards' tolerance too)
WALL_GAP = 0.5
#: the wall-surface particles within this distance (in dx) of a tracer give its distance to the wall
WALL_RADIUS = 2.0

#: the per-tracer float arrays; named like the Particles arrays the samples fields read (hemosph.config.fields)
FLOATS = ("x", "y", "u", "v", "p", "rho", "age", "tau", "omega", "sacc", "dose", "above1", "above2", "tau_pow",
          "u_prev", "v_prev", "dt_prev", "wu", "wv")
#: the history a tracer takes over from its particle at birth
INHERITED = ("age", "sacc", "dose", "above1", "above2")


class Tracers:
    """The tracers of one run, sorted by id (see the module docstring)."""

    def __init__(self, sim):
        self.period = float(sim.period_x)
        self.x0 = float(sim.layout.x0) if self.period > 0 else 0.0
        self.kernel = sim.scene.numerics.kernel
        self.h = sim.h
        self.cs = sim.support
        self.dx = sim.scene.numerics.dx
        self.mu = sim.rho0 * sim.nu
        self.thr = tuple(float(t) for t in sim.scene.tracking.thresholds)
        self.mode = sim.scene.tracking.tracer_velocity
        self.pid = np.zeros(0, np.int64)  # the particles' ids, sorted, and their positions after the last step
        self.px = np.zeros(0)
        self.py = np.zeros(0)
        self.ids = np.zeros(0, np.int64)
        self.a = {k: np.zeros(0) for k in FLOATS}
        self.alive = np.zeros(0, np.bool_)
        self.clamped = np.zeros(0, np.int64)
        self.fallbacks = 0  # interpolations that fell back to Shepard (diagnostic, not part of the results)

    # --- the field ----------------------------------------------------------------------------
    def _field(self, sim):
        """The data of the interpolation at the solver's current state, permuted into cell order (contiguous
        reads; each query's sums then run in that fixed order): (x, y, vol, f, use, kind, nx, ny, dwall, grid)."""
        P = sim.P
        grid = bin_points(P.x, P.y, self.cs, self.period)
        o = grid.order
        kind = P.kind[o]
        wall = kind == WALL
        f = np.empty((4, P.n))
        np.copyto(f[0], np.where(wall, P.uw[o], P.u[o]))
        np.copyto(f[1], np.where(wall, P.vw[o], P.v[o]))
        f[2] = P.p[o]
        f[3] = P.rho[o]
        grid.order = np.arange(P.n, dtype=np.int64)
        return (P.x[o], P.y[o], P.m[o] / P.rho[o], f, kind != GHOST, kind, P.nx[o], P.ny[o], P.dwall[o], grid)

    def _transport(self, sim, dt):
        """The particles' transport velocity over the last step, w_b = (x_b^{n+1} - x_b^n) / dt (shifting included),
        placed at the step's midpoints (x_b^n + x_b^{n+1}) / 2, as interpolation data; the wall-surface particles
        carry the wall velocity, a particle without a position at t^n its velocity u_b."""
        P = sim.P
        j = np.minimum(np.searchsorted(self.pid, P.id), max(self.pid.size - 1, 0))
        have = self.pid[j] == P.id if self.pid.size else np.zeros(P.n, np.bool_)
        ddx = np.where(have, P.x - self.px[j], P.u * dt) if self.pid.size else P.u * dt
        ddy = np.where(have, P.y - self.py[j], P.v * dt) if self.pid.size else P.v * dt
        if self.period > 0:
            ddx -= self.period * np.rint(ddx / self.period)
        wall = P.kind == WALL
        mx = np.where(wall, P.x, P.x - 0.5 * ddx)
        my = np.where(wall, P.y, P.y - 0.5 * ddy)
        grid = bin_points(mx, my, self.cs, self.period)
        o = grid.order
        f = np.empty((2, P.n))
        np.copyto(f[0], np.where(wall, P.uw, ddx / dt)[o])
        np.copyto(f[1], np.where(wall, P.vw, ddy / dt)[o])
        grid.order = np.arange(P.n, dtype=np.int64)
        return (mx[o], my[o], (P.m / P.rho)[o], f, P.kind[o] != GHOST, None, None, None, None, grid)

    def _remember(self, sim) -> None:
        """The particles' positions now, by id: the start of the next step's displacement."""
        P = sim.P
        order = np.argsort(P.id, kind="stable")
        self.pid, self.px, self.py = P.id[order], P.x[order], P.y[order]

    def _eval(self, data, x, y, rows=4):
        px, py, vol, f, use, _, _, _, _, grid = data
        val, grad, nfb = interpolate(x, y, px, py, vol, f[:rows], use, grid, self.h, self.kernel)
        self.fallbacks += nfb
        return val, grad

    def _set(self, idx, val, grad):
        a = self.a
        a["u"][idx], a["v"][idx], a["p"][idx], a["rho"][idx] = val[0], val[1], val[2], val[3]
        dudx, dudy = grad[0, 0], grad[0, 1]
        dvdx, dvdy = grad[1, 0], grad[1, 1]
        # mu sqrt(2 D':D') of the traceless strain rate, as the fluid particles' (hemosph.run.diagnostics)
        tau = self.mu * np.sqrt((dudx - dvdy) ** 2 + (dudy + dvdx) ** 2)
        a["tau"][idx] = tau
        a["omega"][idx] = dvdx - dudy
        a["tau_pow"][idx] = np.power(tau, GIERSIEPEN_EXPONENT)

    # --- life ---------------------------------------------------------------------------------
    def spawn(self, sim, slots: np.ndarray) -> None:
        """A tracer for each particle slot in ``slots`` whose id has none yet, at the particle's position."""
        P = sim.P
        ids = P.id[slots]
        new = ~np.isin(ids, self.ids)
        if not new.any():
            return
        slots = slots[new]
        n0 = self.ids.size
        self.ids = np.concatenate([self.ids, P.id[slots]])
        for k in FLOATS:
            src = getattr(P, k)[slots] if k in ("x", "y") or k in INHERITED else np.zeros(slots.size)
            self.a[k] = np.concatenate([self.a[k], src])
        self.alive = np.concatenate([self.alive, np.ones(slots.size, np.bool_)])
        self.clamped = np.concatenate([self.clamped, np.zeros(slots.size, np.int64)])
        idx = np.arange(n0, self.ids.size)
        val, grad = self._eval(self._field(sim), self.a["x"][idx], self.a["y"][idx])
        self._set(idx, val, grad)
        self.a["wu"][idx], self.a["wv"][idx] = self.a["u"][idx], self.a["v"][idx]
        if not self.pid.size:
            self._remember(sim)
        order = np.argsort(self.ids, kind="stable")
        self.ids = self.ids[order]
        self.alive, self.clamped = self.alive[order], self.clamped[order]
        for k in FLOATS:
            self.a[k] = self.a[k][order]

    def advance(self, sim) -> None:
        """One solver step (dt = sim.last_dt, the field at t^{n+1} = sim.t) of every live tracer."""
        idx = np.flatnonzero(self.alive)
        if not idx.size:
            return
        dt = sim.last_dt
        a = self.a
        x0, y0 = a["x"][idx], a["y"][idx]
        if self.mode == "transport":  # explicit midpoint through the particles' displacement of the step
            val, _ = self._eval(self._transport(sim, dt), x0 + 0.5 * dt * a["wu"][idx], y0 + 0.5 * dt * a["wv"][idx],
                                rows=2)
            a["wu"][idx], a["wv"][idx] = val[0], val[1]
            x1 = x0 + dt * val[0]
            y1 = y0 + dt * val[1]
        else:  # variable-step Adams-Bashforth 2; forward Euler where there is no previous step (dt_prev = 0)
            dtp = a["dt_prev"][idx]
            r = np.where(dtp > 0.0, dt / np.where(dtp > 0.0, dtp, 1.0), 0.0)
            c1, c0 = 1.0 + 0.5 * r, -0.5 * r
            x1 = x0 + dt * (c1 * a["u"][idx] + c0 * a["u_prev"][idx])
            y1 = y0 + dt * (c1 * a["v"][idx] + c0 * a["v_prev"][idx])
        self._remember(sim)
        if self.period > 0:  # into [x0, x0 + period), as the fluid (hemosph.physics.integrate.wrap_x)
            x1 = self.x0 + (x1 - self.x0) % self.period
        data = self._field(sim)
        x1, y1 = self._walls(data, idx, x1, y1)
        a["x"][idx], a["y"][idx] = x1, y1
        a["u_prev"][idx], a["v_prev"][idx] = a["u"][idx], a["v"][idx]
        a["dt_prev"][idx] = dt
        gone = self._left(sim, x1, y1)
        if gone.any():
            self.alive[idx[gone]] = False
            idx = idx[~gone]
            x1, y1 = x1[~gone], y1[~gone]
        if not idx.size:
            return
        tau0, pow0 = a["tau"][idx], a["tau_pow"][idx]
        val, grad = self._eval(data, x1, y1)
        self._set(idx, val, grad)
        tau1 = a["tau"][idx]
        a["sacc"][idx] += 0.5 * dt * (tau0 + tau1)
        a["dose"][idx] += 0.5 * dt * (pow0 + a["tau_pow"][idx])
        a["above1"][idx] += np.where(tau1 > self.thr[0], dt, 0.0)
        a["above2"][idx] += np.where(tau1 > self.thr[1], dt, 0.0)
        a["age"][idx] += dt

    def _walls(self, data, idx, x, y):
        """Positions less than WALL_GAP dx inside a wall moved back along its normal (and counted)."""
        px, py, _, _, _, kind, pnx, pny, pdw, grid = data
        d, nx, ny = nearest_wall(x, y, px, py, kind, pnx, pny, pdw, grid, WALL_RADIUS * self.dx)
        gap = -WALL_GAP * self.dx
        bad = d > gap
        if bad.any():
            shift = d[bad] - gap
            x = x.copy()
            y = y.copy()
            x[bad] -= shift * nx[bad]
            y[bad] -= shift * ny[bad]
            self.clamped[idx[bad]] += 1
        return x, y

    def _left(self, sim, x, y) -> np.ndarray:
        """The positions beyond an opening's line (within its width): those tracers left the fluid."""
        gone = np.zeros(x.size, np.bool_)
        for op in sim.openings:
            s, d = op.frame(x, y)
            gone |= (d < 0.0) & (s >= 0.0) & (s <= op.width)
        return gone

    # --- views --------------------------------------------------------------------------------
    def live(self) -> np.ndarray:
        """Indices of the live tracers, in id order."""
        return np.flatnonzero(self.alive)

    def column(self, attr: str, idx: np.ndarray) -> np.ndarray:
        """A sampled field's values (``attr``: the Particles array name it reads) for the tracers ``idx``."""
        return self.ids[idx] if attr == "id" else self.a[attr][idx]

    # --- checkpoints --------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        out = {f"tracer_{k}": v.copy() for k, v in self.a.items()}
        out.update({"tracer_ids": self.ids.copy(), "tracer_alive": self.alive.copy(),
                    "tracer_clamped": self.clamped.copy(), "tracer_pid": self.pid.copy(), "tracer_px": self.px.copy(),
                    "tracer_py": self.py.copy()})
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        self.ids = np.asarray(arrays["tracer_ids"], np.int64).copy()
        self.alive = np.asarray(arrays["tracer_alive"], np.bool_).copy()
        self.clamped = np.asarray(arrays["tracer_clamped"], np.int64).copy()
        self.a = {k: np.asarray(arrays[f"tracer_{k}"], np.float64).copy() for k in FLOATS}
        self.pid = np.asarray(arrays["tracer_pid"], np.int64).copy()
        self.px = np.asarray(arrays["tracer_px"], np.float64).copy()
        self.py = np.asarray(arrays["tracer_py"], np.float64).copy()
