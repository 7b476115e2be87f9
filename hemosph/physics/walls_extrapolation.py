"""The wall extrapolation loop of one variant (template): the equations and the contract are in
:func:`hemosph.physics.walls.make_wall_extrapolation`, which loads this module specialised for a variant through
:mod:`hemosph.physics.variants` (the block below holds the compile-time constants).  Imported as it stands it
is the default variant.
"""

from __future__ import annotations

import numpy as np

from hemosph.physics import kernels
from hemosph.physics._numba import PAIR_FASTMATH, pjit, prange
from hemosph.physics.walls import wall_or_ghost

# <variant>
kernel_name = "quartic"
with_velocity = False
wrap = False
# </variant>

_kern = kernels.get(kernel_name)
wq = _kern.wq_s  # W = norm / h^2 wq(r / h); the norm cancels in the Shepard ratios below
q_max = _kern.q_max


@pjit(cache=True, fastmath=PAIR_FASTMATH)
def extrapolate(x, y, u, v, rho, p, kind, uw, vw, awx, awy, offset, index, h, gx, gy, rho0, c, p_ref,
                period_x, ug, vg):
    if not wrap and period_x > 0.0:
        raise ValueError("period_x > 0 given to the non-periodic wall extrapolation (periodic=True)")
    n = x.shape[0]
    s2 = (q_max * h) ** 2
    c2 = c * c
    ih = 1.0 / h
    for i in prange(n):
        if not wall_or_ghost(kind[i]):
            continue
        ex = gx - awx[i]
        ey = gy - awy[i]
        sw = 0.0
        sp = 0.0
        su = 0.0
        sv = 0.0
        for k in range(offset[i], offset[i + 1]):
            j = np.uint32(index[k])  # unsigned: no negative-index wrap-around code per read
            if wall_or_ghost(kind[j]):  # fluid and open-boundary buffers contribute
                continue
            ddx = x[i] - x[j]
            if wrap:
                ddx -= period_x * np.rint(ddx / period_x)
            ddy = y[i] - y[j]
            r2 = ddx * ddx + ddy * ddy
            if r2 >= s2:
                continue
            wij = wq(np.sqrt(r2) * ih)
            sw += wij
            sp += (p[j] + rho[j] * (ex * ddx + ey * ddy)) * wij
            if with_velocity:
                su += u[j] * wij
                sv += v[j] * wij
        if sw > 0.0:
            pw = sp / sw
        else:
            pw = p_ref
        p[i] = pw
        rho[i] = rho0 + (pw - p_ref) / c2
        if with_velocity:
            if sw > 0.0:
                ug[i] = 2.0 * uw[i] - su / sw
                vg[i] = 2.0 * vw[i] - sv / sw
            else:
                ug[i] = uw[i]
                vg[i] = vw[i]
