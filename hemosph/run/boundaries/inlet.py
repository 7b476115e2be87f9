"""Velocity inlet: its buffer moves with the prescribed inflow, and particles that cross become fluid.

Contract (the physics: :mod:`hemosph.run.openbc`)
--------
* ``before_rates(t)``: every buffer particle moves with U(t) f(s) n (:func:`hemosph.config.inflow.inlet_speed`,
  the opening's profile weights f).
* ``after_step``: a buffer particle that crossed into the fluid (d > 0) becomes fluid (its age starts at 0)
  and a new buffer particle, same mass and velocity, is created one buffer depth D behind it; fluid pushed
  back across the opening (d < 0, 0 <= s <= W) leaves the domain (event ``exited``, deleted).
* ``ledger``: the inflow volume so far and U(t).
"""

from __future__ import annotations

import numpy as np

from hemosph.config.inflow import inlet_speed
from hemosph.run.boundaries.base import Changes, OpeningBoundary
from hemosph.run.openbc import leave, to_fluid
from hemosph.setup.particles import Kind, Particles


class Inlet(OpeningBoundary):
    """A velocity inlet (see the module docstring)."""

    def before_rates(self, sim, t: float) -> None:
        P, op = sim.P, self.op
        sel = self.buffer(sim)
        s, _ = op.frame(P.x[sel], P.y[sel])
        U = inlet_speed(sim.scene.inlet, t) * op.profile_weights(s)
        P.u[sel] = U * op.n[0]
        P.v[sel] = U * op.n[1]

    def after_step(self, sim, dt: float, changes: Changes) -> None:
        P, op = sim.P, self.op
        buf = self.buffer(sim)
        s, d = op.frame(P.x[buf], P.y[buf])
        enter = buf[d > 0]
        if enter.size:
            P.age[enter] = 0.0  # residence time starts at the inlet
            to_fluid(sim, enter, op)
            # a new buffer particle one depth behind each that entered, same column
            q = Particles.make(P.x[enter] - op.depth * op.n[0], P.y[enter] - op.depth * op.n[1],
                               Kind.inlet, sim.rho0, P.m[enter])
            q.u[:] = P.u[enter]
            q.v[:] = P.v[enter]
            q.tag[:] = op.index
            changes.new.append((q, "inlet"))
            sim.ledger.inlet_volume += float(np.sum(P.m[enter])) / sim.rho0
        # fluid pushed back into an inlet buffer leaves the domain there
        f = np.flatnonzero(P.kind == Kind.fluid)
        sf, df = op.frame(P.x[f], P.y[f])
        back = f[(df < 0) & (sf >= 0) & (sf <= op.width)]
        if back.size:
            leave(sim, back, op, "exited")
            changes.delete.append(back)

    def ledger(self, sim) -> dict:
        return {"inlet_volume": sim.ledger.inlet_volume, "inlet_speed": inlet_speed(sim.scene.inlet, sim.t)}
