"""Pair terms shared by the gather (:mod:`hemosph.physics.rates`) and the pair-once
(:mod:`hemosph.physics.rates_symmetric`) rates loops: small compiled functions that numba inlines.

Each function states its formula and reference; both loops call these, so a term is written once.
"""

from __future__ import annotations

from hemosph.physics._numba import PAIR_FASTMATH, jit


@jit(fastmath=PAIR_FASTMATH)
def corrected_gradient(m11, m12, m22, l11, l12, l21, l22):
    """(du/dx, du/dy, dv/dx, dv/dy) = L M^-1 with the symmetric M = [[m11, m12], [m12, m22]] and
    L = [[l11, l12], [l21, l22]] (Bonet & Lok 1999; Randles & Libersky 1996); zeros where |det M| < 1e-12."""
    det = m11 * m22 - m12 * m12
    if abs(det) < 1e-12:
        return 0.0, 0.0, 0.0, 0.0
    idet = 1.0 / det
    i11 = m22 * idet
    i12 = -m12 * idet
    i22 = m11 * idet
    return l11 * i11 + l12 * i12, l11 * i12 + l12 * i22, l21 * i11 + l22 * i12, l21 * i12 + l22 * i22


@jit
def pair_constants(q_max, norm, h, c, delta, rho0, w_dx):
    """The per-call constants of the pair loops: (q_max h)^2 (the support squared), eta^2 = 0.01 h^2,
    0.1 h (Morris' smallest wall distance), 2 delta h c (delta-SPH), rho0 / c^2 (the hydrostatic density),
    1/h, norm / h^3 (dW/dr = that times dwq(r/h)) and norm / (h^2 W(dx)) (W / W(dx) = that times wq(r/h))."""
    ih = 1.0 / h
    return ((q_max * h) ** 2, 0.01 * h * h, 0.1 * h, 2.0 * delta * h * c, rho0 / (c * c), ih, norm * ih * ih * ih,
            norm * ih * ih / w_dx)
