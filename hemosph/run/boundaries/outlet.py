"""Pressure outlet: its buffer is a set of fluid plugs driven by the pressure difference across them.

Contract (the physics: :mod:`hemosph.run.openbc`)
--------
* ``before_rates(t)``: every particle of a buffer column moves along n with the column's mean normal velocity.
* ``before_pressure``: buffer densities rho0 + p_out / c^2; with ``inflow = "total"`` an inward-moving column
  (u_n > 0) holds rho0 + (p_out - rho0 u_n^2 / 2) / c^2.
* ``after_rates``: the difference-form pressure acceleration plus g, its normal component averaged per column
  (:func:`hemosph.run.openbc.make_outlet_acceleration`).
* ``after_step``: fluid that crossed the opening (d < 0, within half a spacing of its ends) becomes buffer
  (event ``exited``); a buffer particle back inside (d > 0) becomes fluid again; one past the buffer
  (d < -D) is deleted (event ``deleted``); in reverse flow a column's inflow through the back of the buffer
  is accumulated (``op.acc``) and a buffer particle with the column's velocity is created once it reaches
  one spacing.
"""

from __future__ import annotations

import numpy as np

from hemosph.run.boundaries.base import Changes, OpeningBoundary
from hemosph.run.openbc import column_bins, column_mean, leave, make_outlet_acceleration, to_fluid
from hemosph.setup.particles import Kind, Particles


class Outlet(OpeningBoundary):
    """A pressure outlet (see the module docstring)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        self._acc = make_outlet_acceleration(sim.scene.numerics.kernel)

    def before_rates(self, sim, t: float) -> None:
        P, op = sim.P, self.op
        sel = self.buffer(sim)
        if sel.size:  # a plug moves along the opening's axis: only the normal component is kept
            s, _ = op.frame(P.x[sel], P.y[sel])
            b, nb = column_bins(op, s)
            un = column_mean(b, nb, P.u[sel] * op.n[0] + P.v[sel] * op.n[1])[b]
            P.u[sel] = un * op.n[0]
            P.v[sel] = un * op.n[1]

    def before_pressure(self, sim, t: float) -> None:
        P, op = sim.P, self.op
        sel = self.buffer(sim)
        if op.inflow == "total":
            un = np.maximum(P.u[sel] * op.n[0] + P.v[sel] * op.n[1], 0.0)
            P.rho[sel] = sim.rho0 + (op.pressure - 0.5 * sim.rho0 * un * un) / sim.c**2
        else:
            P.rho[sel] = sim.rho0 + op.pressure / sim.c**2

    def after_rates(self, sim, gx: float, gy: float) -> None:
        P, op, nl = sim.P, self.op, sim.nl
        sel = self.buffer(sim)
        if not sel.size:
            return
        self._acc(sel, P.x, P.y, P.rho, P.p, P.m, nl.offset, nl.index, sim.h, sim.period_x, gx, gy, sim.ax, sim.ay)
        s, _ = op.frame(P.x[sel], P.y[sel])
        b, nb = column_bins(op, s)
        an = column_mean(b, nb, sim.ax[sel] * op.n[0] + sim.ay[sel] * op.n[1])[b]
        sim.ax[sel] = an * op.n[0]
        sim.ay[sel] = an * op.n[1]

    def column_velocity(self, sim) -> np.ndarray:
        """Normal velocity (inward positive) of the buffer at each lattice column, m/s."""
        P, op = sim.P, self.op
        sel = self.buffer(sim)
        s, _ = op.frame(P.x[sel], P.y[sel])
        b, nb = column_bins(op, s)
        un = column_mean(b, nb, P.u[sel] * op.n[0] + P.v[sel] * op.n[1])
        return un[column_bins(op, op.columns)[0]]

    def after_step(self, sim, dt: float, changes: Changes) -> None:
        P, op = sim.P, self.op
        buf = self.buffer(sim)
        s, d = op.frame(P.x[buf], P.y[buf])
        f = np.flatnonzero(P.kind == Kind.fluid)
        sf, df = op.frame(P.x[f], P.y[f])
        out = f[(df < 0) & (sf >= -0.5 * op.dx) & (sf <= op.width + 0.5 * op.dx)]
        if out.size:
            leave(sim, out, op, "exited")
            P.kind[out] = Kind.outlet
            P.tag[out] = op.index
        back_in = buf[d > 0]
        if back_in.size:
            to_fluid(sim, back_in, op)
        gone = buf[d < -op.depth]
        if gone.size:
            sim.lives.record(P.id[gone], P.x[gone], P.y[gone], "deleted", op.index, sim.t, sim.step_count)
            changes.delete.append(gone)
            sim.ledger.deleted += gone.size
        # reverse flow: fill the back of the buffer column by column
        un = self.column_velocity(sim)
        op.acc = np.where(un > 0, op.acc + np.maximum(un, 0.0) * dt, 0.0)
        k = np.flatnonzero(op.acc >= op.dx)
        if k.size:
            dpos = -op.depth + op.acc[k]
            op.acc[k] -= op.dx
            x, y = op.point(op.columns[k], dpos)
            q = Particles.make(x, y, Kind.outlet, sim.rho0, sim.rho0 * op.dx**2)
            q.u[:] = un[k] * op.n[0]
            q.v[:] = un[k] * op.n[1]
            q.tag[:] = op.index
            changes.new.append((q, "outlet"))
