"""The outlet's difference-form pressure acceleration of one kernel (template): the equation and the contract
are in :func:`hemosph.run.openbc.make_outlet_acceleration`, which loads this module specialised for a kernel
through :mod:`hemosph.physics.variants` (the block below).  Imported as it stands it is the quartic's.
"""

from __future__ import annotations

import numpy as np

from hemosph.physics import kernels
from hemosph.physics._numba import PAIR_FASTMATH, pjit, prange

# <variant>
kernel_name = "quartic"
# </variant>

_kern = kernels.get(kernel_name)
dw = _kern.dw_s
q_max = _kern.q_max


@pjit(cache=True, fastmath=PAIR_FASTMATH)
def outlet_acceleration(sel, x, y, rho, p, m, offset, index, h, period_x, gx, gy, ax, ay):
    s2 = (q_max * h) ** 2
    for a in prange(sel.shape[0]):
        i = sel[a]
        fx = 0.0
        fy = 0.0
        for k in range(offset[i], offset[i + 1]):
            j = index[k]
            ddx = x[i] - x[j]
            if period_x > 0.0:
                ddx -= period_x * np.rint(ddx / period_x)
            ddy = y[i] - y[j]
            r2 = ddx * ddx + ddy * ddy
            if r2 >= s2 or r2 == 0.0:
                continue
            r = np.sqrt(r2)
            f = m[j] * (p[j] - p[i]) / (rho[i] * rho[j]) * dw(r, h) / r
            fx -= f * ddx
            fy -= f * ddy
        ax[i] = fx + gx
        ay[i] = fy + gy
