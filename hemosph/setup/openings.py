"""Openings (inlets and outlets) as geometry: a segment, its inward normal, its buffer lattice.

Contract
--------
* :func:`make_opening` turns a segment of the outline into an :class:`Opening`: origin ``p0``, unit tangent
  ``t`` (p0 -> p1), unit inward normal ``n`` (towards the fluid), width, the buffer's ``layers`` rows of
  spacing ``dx``, and the lattice columns ``s`` (the segment's interior nodes).
* :func:`buffer_particles` places the buffer lattice (rows d = 0, -dx, ...) at rest.
* What an opening does while the run advances (inflow speed, outlet pressure, the ledger) lives in the run
  layer (:mod:`hemosph.run.openbc`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hemosph.setup.particles import Particles


@dataclass
class Opening:
    kind: int  # Kind.inlet or Kind.outlet
    index: int  # the tag of its buffer particles
    p0: np.ndarray
    t: np.ndarray  # unit tangent p0 -> p1
    n: np.ndarray  # unit inward normal
    width: float
    layers: int
    dx: float
    profile: str = "uniform"
    pressure: float = 0.0
    inflow: str = "static"  # outlet: "static" or "total" pressure where fluid comes back in
    columns: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s of the lattice columns
    acc: np.ndarray = field(default_factory=lambda: np.zeros(0))  # outlet: inward advance per column
    boundary: str = ""  # its boundary kind in hemosph.run.boundaries.REGISTRY ("": named like its particle kind)
    valve: str = ""  # a valve's name ("mitral", "aortic") when the opening is one (hemosph.setup.beating)
    valve_open: np.ndarray = field(default_factory=lambda: np.zeros(0))  # a valve's state, [1.0] open, [0.0] shut

    @property
    def depth(self) -> float:
        return self.layers * self.dx

    def frame(self, x, y):
        """(s, d) of points in the opening's frame."""
        rx = x - self.p0[0]
        ry = y - self.p0[1]
        return rx * self.t[0] + ry * self.t[1], rx * self.n[0] + ry * self.n[1]

    def point(self, s, d):
        return self.p0[0] + s * self.t[0] + d * self.n[0], self.p0[1] + s * self.t[1] + d * self.n[1]

    def profile_weights(self, s):
        """f(s) with sum over the columns of f dx = W (so that the flux is U W)."""
        if self.profile == "parabolic":
            xi = np.clip(s / self.width, 0.0, 1.0)
            f = 6.0 * xi * (1.0 - xi)
            fc = 6.0 * (self.columns / self.width) * (1.0 - self.columns / self.width)
        else:
            f = np.ones_like(s)
            fc = np.ones_like(self.columns)
        return f * self.width / (fc.sum() * self.dx)


def make_opening(kind, index, segment, inside, dx, layers, profile="uniform", pressure=0.0,
                 inflow="static") -> Opening:
    """An opening from its segment; ``inside(x, y) -> bool array`` decides which side is fluid."""
    p0 = np.asarray(segment[0], float)
    p1 = np.asarray(segment[1], float)
    w = float(np.hypot(*(p1 - p0)))
    t = (p1 - p0) / w
    n = np.array([-t[1], t[0]])
    mid = 0.5 * (p0 + p1)
    if not inside(np.array([mid[0] + 0.5 * dx * n[0]]), np.array([mid[1] + 0.5 * dx * n[1]]))[0]:
        n = -n
    ncol = int(round(w / dx))
    columns = np.arange(1, ncol) * (w / ncol)
    return Opening(int(kind), index, p0, t, n, w, int(layers), dx, profile, pressure, inflow, columns,
                   np.zeros(columns.size))


def buffer_particles(op: Opening, rho0: float, m: float) -> Particles:
    """The buffer lattice: rows d = 0, -dx, ..., -(layers - 1) dx on the opening's columns, at rest."""
    S, Dd = np.meshgrid(op.columns, -np.arange(op.layers) * op.dx)
    x, y = op.point(S.ravel(), Dd.ravel())
    P = Particles.make(x, y, op.kind, rho0, m)
    P.tag[:] = op.index
    return P
