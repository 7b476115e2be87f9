"""The gather rates loop of one variant (template): the equations and the contract are in
:mod:`hemosph.physics.rates`, whose :func:`~hemosph.physics.rates.make_rates` loads this module specialised for a
variant through :mod:`hemosph.physics.variants` (the block below holds the compile-time constants; numba folds
the branches they guard and drops the dead code).  Imported as it stands it is the default variant.

Each particle i reads its CSR neighbour list only and writes only its own slots (no scatter), so the result is
the same for any thread count; the pair terms are :mod:`hemosph.physics.pair_terms`' functions.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics import walls
from hemosph.physics._numba import PAIR_FASTMATH, pjit, prange
from hemosph.physics.pair_terms import (
    accumulate,
    clear_outputs,
    continuity,
    corrected_gradient,
    gradient_factors,
    kernel_factors,
    one_side,
    pair_constants,
    separation,
    shift_weight,
)
from hemosph.physics.walls import wall_or_ghost

# <variant>
kernel_name, wall_name, shift_r = "quartic", "morris", 0.2
with_diff, hydrostatic, with_grad, with_shift, tic, wrap = False, False, False, False, False, False
# </variant>

dwq, wq, norm, q_max, wall_velocity = walls.loop_functions(kernel_name, wall_name)


@pjit(cache=True, fastmath=PAIR_FASTMATH)
def rates(x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall, offset, index,
          h, nu, beta_max, gx, gy, period_x, alpha, c, rho0, delta, drho, ax, ay,
          dudx, dudy, dvdx, dvdy, w_dx, last_shift, shift_sums):
    if not wrap and period_x > 0.0:
        raise ValueError("period_x > 0 given to the non-periodic rates variant (make_rates(periodic=True))")
    n = x.shape[0]
    s2, eta2, dmin, dcoef, hcoef, ih, cdw, cw = pair_constants(q_max, norm, h, c, delta, rho0, w_dx)
    for i in prange(n):
        xi = x[i]
        yi = y[i]
        ui = u[i]
        vi = v[i]
        dr = 0.0
        if kind[i] == FLUID:
            iri = 1.0 / rho[i]
            sdxi = sdyi = 0.0
            if with_shift:  # the previous step's shift d_a
                sdxi = last_shift[0, i]
                sdyi = last_shift[1, i]
            # the sums: dd (diffusion), fx, fy, M11, M12, M22, L11, L12, L21, L22, grad C, grad rho, div d
            acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for k in range(offset[i], offset[i + 1]):
                j = np.uint32(index[k])  # unsigned: no negative-index wrap-around code per array read
                ddx, ddy, r2 = separation(xi, yi, x[j], y[j], period_x, wrap)
                if r2 >= s2:
                    continue
                r = np.sqrt(r2)
                dwr, fr, gxk, gyk = gradient_factors(ddx, ddy, r, r2, eta2, cdw * dwq(r * ih))
                irj = 1.0 / rho[j]  # one division per pair, shared by every term
                kj = kind[j]
                dux = ui - u[j]  # continuity: kinematic velocities (walls and ghosts are at rest)
                duy = vi - v[j]
                if wall_or_ghost(kj):  # viscosity: the wall treatment's relative velocity
                    bx, by = wall_velocity(xi, yi, ui, vi, x[j], y[j], nx[j], ny[j], dwall[j], uw[j], vw[j],
                                           beta_max, dmin)
                else:
                    bx = dux
                    by = duy
                dr += m[j] * continuity(dux, duy, gxk, gyk)
                sf = sdxj = sdyj = 0.0
                if with_shift:
                    sf = shift_weight(cw * wq(r * ih), shift_r)
                    sdxj = last_shift[0, j]
                    sdyj = last_shift[1, j]
                acc = accumulate(acc, one_side(i, j, ddx, ddy, r2, gxk, gyk, fr, sf, iri, irj, bx, by, kj == FLUID,
                                               rho, p, m, sdxi, sdyi, sdxj, sdyj, eta2, h, nu, alpha, c, gx, gy,
                                               hcoef, with_diff, hydrostatic, with_grad, with_shift, tic),
                                 with_diff, with_grad, with_shift)
            if with_diff:
                drho[i] = dr + dcoef * acc[0]
            else:
                drho[i] = dr
            ax[i] = acc[1] + gx
            ay[i] = acc[2] + gy
            if with_shift:
                for q in range(5):
                    shift_sums[q, i] = acc[10 + q]
            if with_grad:
                dudx[i], dudy[i], dvdx[i], dvdy[i] = corrected_gradient(*acc[3:10])
        else:
            # walls, ghosts, inlet and outlet buffers: density from the continuity equation with
            # kinematic velocities; their velocity is prescribed, so no momentum equation
            wall_i = wall_or_ghost(kind[i])
            for k in range(offset[i], offset[i + 1]):
                j = np.uint32(index[k])
                if wall_i and wall_or_ghost(kind[j]):
                    continue  # both at rest: no contribution
                ddx, ddy, r2 = separation(xi, yi, x[j], y[j], period_x, wrap)
                if r2 >= s2:
                    continue
                r = np.sqrt(r2)
                dwr, fr = kernel_factors(r, r2, eta2, cdw * dwq(r * ih))
                dr += m[j] * continuity(ui - u[j], vi - v[j], dwr * ddx, dwr * ddy)
            drho[i] = dr
            clear_outputs(i, ax, ay, shift_sums, dudx, dudy, dvdx, dvdy, with_shift, with_grad)
