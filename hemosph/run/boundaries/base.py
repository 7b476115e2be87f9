"""The boundary interface of the step loop: :class:`Boundary`, its opening variant, and :class:`Changes`.

Contract
--------
A boundary is an object that owns some particles of the scene (the wall set: the wall and ghost
particles; an opening: its buffer) and prescribes what the integrator does not integrate.  The
:class:`hemosph.run.solver.Simulation` calls its hooks, every boundary in the order of
``sim.boundaries`` (the wall set, then the openings in the layout's order), at fixed points of a step;
every hook is a no-op here and a boundary overrides those it needs.  Predictor-corrector step from t:

    before_rates(t)                         the predictor's rates at t, after_rates
    predict                                 (fluid and buffers to t + dt/2)
    kinematics(t + dt/2), before_rates(t + dt/2), before_pressure(t + dt/2)
                                            pressure, the corrector's rates at t + dt/2, after_rates
    correct                                 (fluid and buffers to t + dt)
    kinematics(t + dt), before_pressure(t + dt)
                                            pressure; the clock moves to t + dt
    after_step(dt, changes)                 then the Simulation applies ``changes``

Kick-drift-kick (no openings): ``kinematics(t + dt)`` after the drift, before the neighbour check.  At
t = 0 the Simulation calls ``kinematics``, ``before_rates`` and ``before_pressure`` once.

* ``kinematics(sim, t)``: positions and velocities of the boundary's particles at t.  Wall and ghost
  particles move only here (the integrator moves fluid and buffer particles only); the continuity
  equation sees their ``u, v``, the viscous term their ``uw, vw``, so a moving wall sets both.
* The wall set also answers ``acceleration(sim, t) -> (a_x, a_y)``, per particle slot, which the Adami
  wall extrapolation subtracts from the body force (Adami, Hu & Adams 2012, eq. 27).
* ``state()`` / ``restore(arrays)``: the boundary's own checkpoint arrays (everything it keeps between
  steps outside ``sim.P``), named so that they do not collide with the other boundaries'.
* A boundary keeps no reference to ``sim.P`` or ``sim.ledger`` between calls: a restore and every
  creation or deletion replace them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Changes:
    """Creations and deletions that the boundaries ask for in ``after_step``; the Simulation applies them
    all at once after every boundary had its turn (new ids in the order of ``new``)."""

    new: list = field(default_factory=list)  # (Particles, origin) pairs; origin: the particles table's word
    delete: list = field(default_factory=list)  # slot-index arrays into sim.P


class Boundary:
    """One boundary of a scene (see the module docstring); ``opening`` is None for the wall set."""

    name = ""  # its registry key (hemosph.run.boundaries.REGISTRY)

    def __init__(self, sim, opening=None):
        self.op = opening

    def kinematics(self, sim, t: float) -> None:
        """Positions and velocities of its particles at time t."""

    def before_rates(self, sim, t: float) -> None:
        """The velocities it prescribes to its particles before a rates evaluation at time t."""

    def before_pressure(self, sim, t: float) -> None:
        """The densities it holds before the equation of state turns them into pressures at time t."""

    def after_rates(self, sim, gx: float, gy: float) -> None:
        """Its particles' accelerations (``sim.ax``, ``sim.ay``) after a rates evaluation with body force g."""

    def after_step(self, sim, dt: float, changes: Changes) -> None:
        """Kind changes at the end of a step (at the new time ``sim.t``); creations and deletions into
        ``changes``."""

    def ledger(self, sim) -> dict:
        """Its columns of the mass ledger row (the globals table)."""
        return {}

    def state(self) -> dict[str, np.ndarray]:
        """Its checkpoint arrays."""
        return {}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Continue from :meth:`state`'s arrays (among a checkpoint's others)."""


class OpeningBoundary(Boundary):
    """An opening's boundary: ``self.op`` (:class:`hemosph.setup.openings.Opening`) and its buffer, the
    particles tagged ``op.index``.  Its checkpoint arrays are every array of the opening, named
    ``sim_op{index}_{name}`` (e.g. the outlet's reverse-flow accumulators ``acc``)."""

    def state(self) -> dict[str, np.ndarray]:
        op = self.op
        return {f"sim_op{op.index}_{name}": val for name, val in vars(op).items() if isinstance(val, np.ndarray)}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        op = self.op
        for name in list(vars(op)):
            key = f"sim_op{op.index}_{name}"
            if key in arrays:
                setattr(op, name, np.array(arrays[key]))

    def buffer(self, sim) -> np.ndarray:
        """Slots of its buffer particles."""
        return np.flatnonzero(sim.P.tag == self.op.index)
