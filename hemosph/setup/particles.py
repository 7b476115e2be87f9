"""Particle state as a struct of 1-D float64/int arrays, the Kind enum, and lattice generation.

Contract
--------
* :class:`Particles` holds one slot per particle: ``id`` (int64, unique for the whole run, never
  reused), ``kind`` (int8, a :class:`Kind` code), ``tag`` (int16: the opening a buffer particle
  belongs to, -1 otherwise), ``x, y, u, v, rho, p, m`` (float64) and, for wall
  and ghost particles, ``uw, vw`` (prescribed wall velocity) plus ``nx, ny, dwall`` (outward wall
  normal and signed distance to the wall surface: 0 on the wall, > 0 outside the fluid), and ``age``
  (residence time in the fluid, s: accumulated by the solver at every step, reset to 0 when a
  particle enters through an inlet); with tracking on, the shear history: ``tau`` (Pa), ``omega``
  (1/s) and the along-path integrals ``sacc`` (int tau dt), ``dose`` (int tau^(alpha/beta) dt),
  ``above1``/``above2`` (time above the two stress thresholds).
* Numba kernels take these arrays, never the object.
* :func:`fill_box` fills an axis-aligned rectangle with a square lattice whose nodes continue the
  wall lattice: the first fluid row lies one spacing from the wall particles.  A half-spacing gap
  would leave the kernel sums near the wall unbalanced, and with P = c^2 rho the whole background
  pressure would push those particles off the wall.
* :func:`box_walls` places particles on the edges of a rectangle plus ``layers`` ghost layers outside
  it (the paper's Fig. 1).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, make_dataclass

import numpy as np

from hemosph.config.fields import PARTICLE_ARRAYS
from hemosph.config.kinds import KIND_NAMES, Kind

__all__ = ["KIND_NAMES", "Kind", "Particles", "box_walls", "fill_box"]

# the float64 arrays: the engine's own (declared on the class below), then one per array that a stored
# per-particle field reads and the engine does not declare (hemosph.config.fields.PARTICLE_ARRAYS: the shear
# history tau, omega, sacc, dose, above1, above2), added to the class from the schema, so a new per-particle
# output needs no slot here
_ENGINE_ARRAYS = ("x", "y", "u", "v", "rho", "p", "m", "uw", "vw", "nx", "ny", "dwall", "age")
_OUTPUT_ARRAYS = tuple(a for a in dict.fromkeys(PARTICLE_ARRAYS) if a not in _ENGINE_ARRAYS)
_FLOAT_FIELDS = _ENGINE_ARRAYS + _OUTPUT_ARRAYS


@dataclass
class _EngineParticles:
    """Struct of arrays.  Build with :meth:`concat` of pieces; all arrays have the same length.  The arrays of
    the stored outputs (``tau``, ``omega``, ``sacc``, ``dose``, ``above1``, ``above2``, ...) are added from the
    field schema by :class:`Particles`."""

    id: np.ndarray
    kind: np.ndarray
    tag: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    m: np.ndarray
    uw: np.ndarray
    vw: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    dwall: np.ndarray
    age: np.ndarray

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @classmethod
    def empty(cls, n: int = 0):
        arrays = {name: np.zeros(n) for name in _FLOAT_FIELDS}
        return cls(id=np.zeros(n, np.int64), kind=np.zeros(n, np.int8), tag=np.full(n, -1, np.int16), **arrays)

    @classmethod
    def make(cls, x, y, kind, rho0, m, **kw):
        """Particles at (x, y) of one kind, at rest, density rho0 and mass m (ids assigned later)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.shape[0]
        p = cls.empty(n)
        p.x[:] = x
        p.y[:] = np.asarray(y, dtype=np.float64)
        p.kind[:] = int(kind)
        p.rho[:] = rho0
        p.m[:] = m
        for k, val in kw.items():
            getattr(p, k)[:] = val
        return p

    @classmethod
    def concat(cls, parts: list, renumber: bool = True):
        """Join pieces; ``renumber`` gives ids 0..n-1 (scene set-up), else ids are kept."""
        out = {}
        for f in fields(cls):
            out[f.name] = np.concatenate([getattr(q, f.name) for q in parts])
        res = cls(**out)
        if renumber:
            res.id[:] = np.arange(res.n, dtype=np.int64)
        return res

    def take(self, idx: np.ndarray):
        out = {f.name: getattr(self, f.name)[idx].copy() for f in fields(self)}
        return type(self)(**out)

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


Particles = make_dataclass("Particles", [(name, np.ndarray) for name in _OUTPUT_ARRAYS], bases=(_EngineParticles,),
                           namespace={"__doc__": _EngineParticles.__doc__, "__module__": __name__})


def fill_box(x0: float, y0: float, x1: float, y1: float, dx: float, *, nodes_x=True, nodes_y=True
             ) -> tuple[np.ndarray, np.ndarray]:
    """Square lattice of spacing dx inside [x0, x1] x [y0, y1].

    Along an axis with ``nodes_*=True`` the particles sit on the interior nodes x0 + i dx,
    i = 1 .. n-1, so that they continue the lattice of wall particles placed on the edges (the
    paper's walls: a particle on the wall, ghosts at dx, 2 dx, 3 dx outside).  With ``False`` they sit
    at cell centres x0 + (i + 1/2) dx, i = 0 .. n-1 (periodic directions).
    """
    nx = int(round((x1 - x0) / dx))
    ny = int(round((y1 - y0) / dx))
    xs = x0 + (np.arange(1, nx) * dx if nodes_x else (np.arange(nx) + 0.5) * dx)
    ys = y0 + (np.arange(1, ny) * dx if nodes_y else (np.arange(ny) + 0.5) * dx)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    return X.ravel(), Y.ravel()


def box_walls(x0, y0, x1, y1, dx, layers=3):
    """Wall particles on the edges of the rectangle and ``layers`` ghost layers outside it.

    Returns (x, y, is_ghost, nx, ny, dwall): outward normal of the nearest wall and the distance
    outside that wall (0 on the wall).  Corner regions take the diagonal normal and the Euclidean
    distance to the corner, so the mirror point of a corner ghost is inside the fluid.
    Layer k (k = 0 on the wall) lies at distance k dx outside.
    """
    nx_ = int(round((x1 - x0) / dx))
    ny_ = int(round((y1 - y0) / dx))
    xs = x0 + np.arange(-layers, nx_ + layers + 1) * dx
    ys = y0 + np.arange(-layers, ny_ + layers + 1) * dx
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    X = X.ravel()
    Y = Y.ravel()
    eps = 1e-9 * dx
    inside = (X > x0 + eps) & (X < x1 - eps) & (Y > y0 + eps) & (Y < y1 - eps)
    X, Y = X[~inside], Y[~inside]
    # distance outside along each axis (0 if within the slab)
    ox = np.maximum(x0 - X, 0.0) + np.maximum(X - x1, 0.0)
    oy = np.maximum(y0 - Y, 0.0) + np.maximum(Y - y1, 0.0)
    sx = np.where(X <= x0 + eps, -1.0, np.where(X >= x1 - eps, 1.0, 0.0))
    sy = np.where(Y <= y0 + eps, -1.0, np.where(Y >= y1 - eps, 1.0, 0.0))
    d = np.hypot(ox, oy)
    nrm_x = np.where(d > eps, ox * sx, sx)
    nrm_y = np.where(d > eps, oy * sy, sy)
    ln = np.hypot(nrm_x, nrm_y)
    nrm_x /= ln
    nrm_y /= ln
    is_ghost = d > eps
    return X, Y, is_ghost, nrm_x, nrm_y, d
