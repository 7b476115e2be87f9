"""The wall set: the scene's wall and ghost (dummy) particles, kinds 1 and 2.

Contract
--------
* :class:`WallSet` is the wall set as the scene builds it: positions fixed, each particle at rest or moving
  tangentially with its prescribed ``uw, vw`` (the cavity's lid, the channel's moving walls), so
  ``kinematics`` does nothing and ``acceleration`` is zero.
* ``acceleration(sim, t) -> (a_x, a_y)``: the wall accelerations a_w per particle slot (length ``sim.P.n``,
  read at wall and ghost slots only), which the Adami wall extrapolation subtracts from the body force,
  p_w = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf) / sum_f W_wf (Adami, Hu & Adams 2012,
  eq. 27; :func:`hemosph.physics.walls.make_wall_extrapolation`).  The Simulation asks for them at every
  extrapolation, at the time of the state it extrapolates from.
* A moving wall set subclasses it: ``kinematics(sim, t)`` writes x_w(t) into ``x, y`` and u_w(t) into
  ``u, v`` (continuity) and ``uw, vw`` (viscous term) of its particles; ``acceleration`` returns a_w(t).
"""

from __future__ import annotations

import numpy as np

from hemosph.run.boundaries.base import Boundary


class WallSet(Boundary):
    """The static wall set (see the module docstring)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        self._zeros = np.zeros(0)

    def acceleration(self, sim, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(a_x, a_y) per slot: zero (one array, reallocated when the particle count changes)."""
        if self._zeros.shape[0] != sim.P.n:
            self._zeros = np.zeros(sim.P.n)
        return self._zeros, self._zeros
