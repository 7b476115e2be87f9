"""A moving wall set: groups of wall and ghost particles that follow prescribed motions.

Contract
--------
* :class:`MovingWalls` is the wall set of a layout with ``layout.motions``, a list of ``(ids, motion)`` or
  ``(ids, motion, (XS, YS))``: the ids of wall or ghost particles (kinds 1, 2), a motion of
  :mod:`hemosph.physics.motion`, whose ``state(X, Y, t)`` gives positions, velocities, accelerations and area
  ratio J from reference positions (the particles' positions in the layout as built, t = 0), and optionally
  each particle's reference *surface point* (XS, YS): the point of the wall surface nearest to it.  Particles
  in no group stay as the static :class:`~hemosph.run.boundaries.walls.WallSet` keeps them.
* ``kinematics(sim, t)`` writes x_w(t) into ``x, y`` and the particle's own velocity u_w(X, t) into ``u, v``
  (the continuity equation's kinematic velocity: the normal component of a wall's velocity enters
  drho/dt = sum_b m_b (v_a - v_b) . grad_a W_ab), the velocity of its surface point u_w(XS, t) into ``uw, vw``
  (the no-slip velocity of the viscous term, Adami's 2 v_w - v~), and m_w = m_w0 J (a deforming wall's dummy
  volume; its density is extrapolated, Adami et al. 2012).  The two velocities differ where the motion is not
  a translation: a dummy k dx inside a cylinder rotating at Omega moves at Omega (r_1 - k dx), and with that
  as its v_w the fluid sees a wall slower by about Omega dx (measured: the circular Couette profile 3.9 % low
  at 16 particles across the gap); the surface's velocity Omega r_1 is the no-slip condition.  ``acceleration``
  returns a_w(t), subtracted from the body force in the pressure extrapolation (Adami, Hu & Adams 2012,
  eq. 27).  The motion is analytic, so nothing is integrated and nothing needs checkpointing: a restored
  run's walls are recomputed at its time.
* Particles move between slots (the solver's cell reordering, creations and deletions): the groups hold
  ids and find their slots again when ``sim.P`` no longer has those ids where they were.
* Only the Adami treatment is supported (``numerics.wall = "adami"``): Morris' ghost velocity needs wall
  normals and distances, which a deforming or rotating wall would have to carry; Adami's needs neither.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hemosph.config.kinds import FLUID, GHOST, WALL
from hemosph.run.boundaries.walls import WallSet


@dataclass
class _Group:
    ids: np.ndarray  # int64, the particles' ids
    X: np.ndarray  # reference positions
    Y: np.ndarray
    XS: np.ndarray  # reference surface points (the no-slip velocity's)
    YS: np.ndarray
    m0: np.ndarray  # reference masses
    motion: object
    slots: np.ndarray  # where the ids were last seen in sim.P
    acc: tuple = (None, None, None)  # (t, a_x, a_y) of the last kinematics, which acceleration(t) reuses


def _find_slots(P, ids: np.ndarray) -> np.ndarray:
    """Slots of ``ids`` in ``P`` (ValueError naming an id that is not there)."""
    order = np.argsort(P.id, kind="stable")
    pos = np.clip(np.searchsorted(P.id, ids, sorter=order), 0, max(P.n - 1, 0))
    slots = order[pos] if P.n else np.zeros(0, np.int64)
    bad = np.flatnonzero(P.id[slots] != ids) if P.n else np.arange(ids.size)
    if bad.size:
        raise ValueError(f"moving wall particle id {int(ids[bad[0]])} is not in the run")
    return slots


class MovingWalls(WallSet):
    """The wall set of a layout with prescribed wall motions (see the module docstring)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        if sim.scene.numerics.wall != "adami":
            raise ValueError(f"moving walls need numerics.wall = \"adami\" (got {sim.scene.numerics.wall!r}): "
                             "Morris' ghost velocity uses wall normals and distances that a moving wall would "
                             "have to carry")
        P = sim.P
        self.groups = []
        for entry in getattr(sim.layout, "motions", []):
            ids, motion = entry[0], entry[1]
            ids = np.array(ids, np.int64)  # a copy: a view of P.id would follow the cell reordering
            slots = _find_slots(P, ids)
            k = P.kind[slots]
            if not np.all((k == WALL) | (k == GHOST)):
                raise ValueError("a moving group holds particles that are not wall or ghost particles")
            X, Y = P.x[slots].copy(), P.y[slots].copy()
            XS, YS = (np.array(entry[2][0], float), np.array(entry[2][1], float)) if len(entry) > 2 else (X, Y)
            if XS.shape != X.shape or YS.shape != Y.shape:
                raise ValueError(f"a moving group's surface points: {XS.shape} for {X.shape} particles")
            self.groups.append(_Group(ids, X, Y, XS, YS, P.m[slots].copy(), motion, slots))
        self._acc = (np.zeros(0), np.zeros(0))

    def _slots(self, P, g: _Group) -> np.ndarray:
        s = g.slots
        if s.size and (s.max() >= P.n or not np.array_equal(P.id[s], g.ids)):
            g.slots = s = _find_slots(P, g.ids)
        return s

    def kinematics(self, sim, t: float) -> None:
        P = sim.P
        for g in self.groups:
            s = self._slots(P, g)
            x, y, u, v, ax, ay, J = g.motion.state(g.X, g.Y, t)
            g.acc = (t, ax, ay)
            P.x[s], P.y[s] = x, y
            P.u[s], P.v[s] = u, v
            if g.XS is not g.X:
                u, v = g.motion.state(g.XS, g.YS, t)[2:4]
            P.uw[s], P.vw[s] = u, v
            P.m[s] = g.m0 * J

    def ledger(self, sim) -> dict:
        """With a chamber (``sim.layout.chamber``, :class:`hemosph.physics.motion.Chamber`): the fluid's volume
        sum m / rho over the fluid particles and the chamber's area A_c(t) inside its no-slip surface, m^2 (per
        unit depth)."""
        chamber = getattr(sim.layout, "chamber", None)
        if chamber is None:
            return {}
        P = sim.P
        f = P.kind == FLUID
        return {"volume_fluid": float(np.sum(P.m[f] / P.rho[f])), "volume_chamber": chamber.area(sim.t)}

    def acceleration(self, sim, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(a_x, a_y) per slot: each group's a_w(t), zero elsewhere."""
        P = sim.P
        if self._acc[0].shape[0] != P.n:
            self._acc = (np.zeros(P.n), np.zeros(P.n))
        awx, awy = self._acc
        for g in self.groups:
            s = self._slots(P, g)
            t_k, ax, ay = g.acc
            if t_k != t:  # not the time of the last kinematics
                ax, ay = g.motion.state(g.X, g.Y, t)[4:6]
            awx[s], awy[s] = ax, ay
        return awx, awy
