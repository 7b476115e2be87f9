"""Open boundaries: velocity inlets and pressure outlets with buffer layers, and the mass ledger.

Contract
--------
An :class:`Opening` is a straight segment of the outline with its inward unit normal ``n`` (into the
fluid) and a buffer strip outside it, ``layers`` rows deep (at least one kernel support).  In the
opening's frame a point has the tangential coordinate s = (r - p0).t in [0, W] and the normal
coordinate d = (r - p0).n: d > 0 inside the fluid, -D <= d <= 0 in the buffer.

Velocity inlet (kind ``inlet``):
  buffer particles move with the prescribed velocity U(t) f(s) n, where U(t) is the scene's mean
  inflow speed (:func:`inlet_speed`) and f(s) the profile (uniform or parabolic) scaled so that the
  buffer's volume flux, sum over its columns of u dx, equals U(t) W exactly: the columns sit on lattice
  nodes s = dx, 2 dx, ..., W - dx, and the wall particles at the opening's edges carry no flux.
  A buffer particle that crosses into the fluid (d > 0) becomes fluid, and a new buffer particle
  with a fresh id is created one buffer depth D behind it in the same column.  Buffer densities
  follow the continuity equation, so the pressure at the inlet is free.

Pressure outlet (kind ``outlet``): the buffer is a set of fluid plugs driven by the pressure
difference across them.
  A fluid particle that crosses the opening (d < 0) becomes outlet buffer.  Buffer densities are held
  at rho0 + p_out / c^2, so their pressure is the outlet pressure (plus the background p_b); with
  ``inflow = "total"`` a column that moves inwards (reverse flow, inward speed u_n > 0) holds the total
  pressure p_out instead, i.e. the static pressure p_out - rho0 u_n^2 / 2 (fluid drawn in from a reservoir
  at p_out, Bernoulli; OpenFOAM's totalPressure condition).  Static holding lets a column at a convex
  corner run away: the corner's suction pulls it in, and the faster it enters the deeper the suction
  below it (lv_simplified at the outlet's corner next to the wall segment, 0.27 -> 2.5 m/s within 0.02 s
  at t = 0.565 s with p_b = 0); under the total pressure its pull falls as it speeds up.  Buffer
  particles are grouped in columns (bins of 2 dx along s); every particle of a column moves along the
  normal n with the column's mean normal velocity and mean normal acceleration (a plug in a straight
  tract), where each particle's acceleration is the difference-form SPH pressure gradient
  (:func:`make_outlet_acceleration`)

      a_i = - sum_j m_j (P_j - P_i) / (rho_i rho_j) grad_i W_ij + g.

  Inside the buffer P_j = P_i, so only the fluid next to the buffer pushes (or, where its pressure is
  below the outlet's, pulls) a column: the column mean is the momentum balance of a plug of depth D,
  rho D du/dt = P_fluid - P_out, the inertance of a short outflow tract.  The buffer therefore opens
  as the ventricle's pressure rises and lets fluid back in when it falls; with a velocity merely
  extrapolated from the fluid it stays closed from rest (the fluid, repelled by the buffer through
  the symmetric pressure term, never starts to move out).  Past the buffer (d < -D) a particle is
  deleted.  In reverse flow buffer particles move inwards and become fluid again when d > 0; the
  inflow through the back of the buffer is accumulated per column and a buffer particle with a fresh
  id and the column's velocity is created there once a column has advanced one spacing.

Mass ledger: fluid mass changes only when a particle changes kind, so the solver counts
``mass_in`` (buffer -> fluid) and ``mass_out`` (fluid -> buffer or deleted) and the identity
M_fluid(t) - M_fluid(0) = mass_in - mass_out holds to round-off.

The openings' boundaries (:mod:`hemosph.run.boundaries.inlet`, :mod:`hemosph.run.boundaries.outlet`) do the
above; this module holds what they share: the ledger, the column bins, the outlet's compiled acceleration
and the kind changes :func:`to_fluid` and :func:`leave` (ledger and life records, :mod:`hemosph.run.lives`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hemosph.physics import kernels, variants
from hemosph.setup.openings import Opening
from hemosph.setup.particles import Kind


@dataclass
class Ledger:
    """Fluid mass bookkeeping, kg per unit depth: M(t) - M(0) = mass_in - mass_out."""

    mass0: float = 0.0
    mass_in: float = 0.0
    mass_out: float = 0.0
    n_in: int = 0
    n_out: int = 0
    created: int = 0
    deleted: int = 0
    inlet_volume: float = 0.0  # volume that entered through the inlets, m^2

    def error(self, mass_now: float) -> float:
        return mass_now - self.mass0 - (self.mass_in - self.mass_out)


_OUTLET_CACHE: dict = {}


def make_outlet_acceleration(kernel_name: str):
    """Compile (once per kernel) ``outlet_acceleration(sel, x, y, rho, p, m, offset, index, h, period_x,
    gx, gy, ax, ay)``, which writes for every particle i in ``sel`` the difference-form pressure
    acceleration

        a_i = - sum_j m_j (P_j - P_i) / (rho_i rho_j) grad_i W_ij + g

    (the SPH gradient with the particle's own pressure subtracted; Monaghan 2005, eq. 2.13), over all
    of its neighbours.  It vanishes where the pressure is uniform, also where the kernel support is
    cut off (the back of the buffer), which is why the outlet uses it instead of the symmetric form."""
    if kernel_name in _OUTLET_CACHE:
        return _OUTLET_CACHE[kernel_name]
    kernels.get(kernel_name)  # ValueError for an unknown kernel
    outlet_acceleration = variants.load("hemosph.run.outlet_acceleration", dict(kernel_name=kernel_name),
                                        f"outlet-{kernel_name}").outlet_acceleration
    _OUTLET_CACHE[kernel_name] = outlet_acceleration
    return outlet_acceleration


def column_bins(op: Opening, s: np.ndarray) -> tuple[np.ndarray, int]:
    """Column index (bins of about 2 dx along the opening) of points with tangential coordinate s."""
    nb = max(int(op.width / (2.0 * op.dx)), 1)
    return np.clip((s / op.width * nb).astype(np.int64), 0, nb - 1), nb


def column_mean(b: np.ndarray, nb: int, values: np.ndarray) -> np.ndarray:
    """Per-column mean of ``values`` (0 for an empty column), length nb."""
    cnt = np.bincount(b, minlength=nb)
    return np.bincount(b, values, minlength=nb) / np.maximum(cnt, 1)


def to_fluid(sim, idx: np.ndarray, op: Opening) -> None:
    """Buffer particles ``idx`` of ``op`` become fluid: mass_in, an ``entered`` event, not exited any more."""
    P, L = sim.P, sim.ledger
    P.kind[idx] = Kind.fluid
    P.tag[idx] = -1
    L.mass_in += float(np.sum(P.m[idx]))
    L.n_in += idx.size
    sim.lives.record(P.id[idx], P.x[idx], P.y[idx], "entered", op.index, sim.t, sim.step_count)
    sim.lives.entered(P.id[idx])


def leave(sim, idx: np.ndarray, op: Opening, what: str) -> None:
    """Fluid particles ``idx`` leave the fluid through ``op``: mass_out, a ``what`` event, their exit and
    final age and integrals (the caller changes their kind or deletes them)."""
    P, L = sim.P, sim.ledger
    L.mass_out += float(np.sum(P.m[idx]))
    L.n_out += idx.size
    sim.lives.record(P.id[idx], P.x[idx], P.y[idx], what, op.index, sim.t, sim.step_count)
    sim.lives.left(P.id[idx], P.age[idx], P.sacc[idx], P.dose[idx], sim.t, op.index)
