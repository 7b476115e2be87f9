"""Valves: an inlet and an outlet that open and close on the cardiac cycle's schedule.

Contract
--------
* :class:`ValvedInlet` (the mitral valve) and :class:`ValvedOutlet` (the aortic valve) are the velocity inlet
  and the pressure outlet of :mod:`.inlet` / :mod:`.outlet`, open while :func:`hemosph.config.cardiac.valve_open`
  says so for the scene's ``[motion]`` cycle.  Open, they are those boundaries; shut, the buffer's particles
  are wall particles at rest (kind 1, their tag kept), which the wall set's Adami extrapolation gives
  pressure and density like any wall: the annulus is a wall of the base.
* The mitral inflow speed is the chamber's area rate over the annulus width, U(t) = max(dA_c/dt, 0) / W
  (``sim.layout.chamber``, :class:`hemosph.physics.motion.Chamber`: the area inside the moving walls' no-slip
  surface), so that the fluid's volume follows the chamber's area in diastole: a velocity opening consistent
  with the wall motion.  The aortic valve is a
  pressure opening (``outlet.pressure``): the contraction drives the ejection.
* Switches happen at the end of a step (``after_step``), the first one at or after the scheduled instant,
  where the area rate is zero (the cycle's contraction is C^1, :mod:`hemosph.config.cardiac`); each is an
  event ``opened`` or ``closed`` (id -1, at the annulus's mid point, ``opening`` = the opening's index).
  The state is ``op.valve_open`` (checkpointed with the opening's arrays).
"""

from __future__ import annotations

import numpy as np

from hemosph.config.cardiac import valve_open
from hemosph.config.kinds import WALL
from hemosph.run.boundaries.base import Changes
from hemosph.run.boundaries.inlet import Inlet
from hemosph.run.boundaries.outlet import Outlet


class _Valve:
    """The schedule and the switch, shared by both valves."""

    op = None

    def is_open(self) -> bool:
        return bool(self.op.valve_open.size and self.op.valve_open[0] > 0.5)

    def buffer(self, sim) -> np.ndarray:
        """Slots of the buffer: the opening's tag, its own kind (a shut valve's are walls)."""
        P = sim.P
        return np.flatnonzero((P.tag == self.op.index) & (P.kind == self.op.kind))

    def switch(self, sim, t: float, record: bool = True) -> None:
        """Open or shut the valve to its schedule at t."""
        want = valve_open(sim.scene.motion, self.op.valve, t)
        if want == self.is_open():
            return
        P, op = sim.P, self.op
        sel = np.flatnonzero(P.tag == op.index)
        if want:
            P.kind[sel] = op.kind
        else:
            P.kind[sel] = WALL
            P.u[sel] = P.v[sel] = P.uw[sel] = P.vw[sel] = 0.0
        op.valve_open = np.array([1.0 if want else 0.0])
        if record:
            mid = op.p0 + 0.5 * op.width * op.t
            sim.lives.record([-1], [mid[0]], [mid[1]], "opened" if want else "closed", op.index, sim.t,
                             sim.step_count)


class ValvedInlet(_Valve, Inlet):
    """The mitral valve (see the module docstring)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        self.switch(sim, 0.0, record=False)

    def speed(self, sim, t: float) -> float:
        """U(t) = max(dA_c/dt, 0) / W, m/s."""
        return max(sim.layout.chamber.rate(t), 0.0) / self.op.width

    def before_rates(self, sim, t: float) -> None:
        if not self.is_open():
            return
        P, op = sim.P, self.op
        sel = self.buffer(sim)
        s, _ = op.frame(P.x[sel], P.y[sel])
        U = self.speed(sim, t) * op.profile_weights(s)
        P.u[sel] = U * op.n[0]
        P.v[sel] = U * op.n[1]

    def after_step(self, sim, dt: float, changes: Changes) -> None:
        if self.is_open():
            super().after_step(sim, dt, changes)
        self.switch(sim, sim.t)

    def ledger(self, sim) -> dict:
        return {"inlet_volume": sim.ledger.inlet_volume, "inlet_speed": self.speed(sim, sim.t) if self.is_open()
                else 0.0}


class ValvedOutlet(_Valve, Outlet):
    """The aortic valve (see the module docstring)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        self.switch(sim, 0.0, record=False)

    def before_rates(self, sim, t: float) -> None:
        if self.is_open():
            super().before_rates(sim, t)

    def before_pressure(self, sim, t: float) -> None:
        if self.is_open():
            super().before_pressure(sim, t)

    def after_rates(self, sim, gx: float, gy: float) -> None:
        if self.is_open():
            super().after_rates(sim, gx, gy)

    def after_step(self, sim, dt: float, changes: Changes) -> None:
        if self.is_open():
            super().after_step(sim, dt, changes)
        self.switch(sim, sim.t)
