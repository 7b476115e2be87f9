"""The rates of :mod:`hemosph.physics.rates` with each particle pair evaluated once (Newton's third law form).

Contract: this module is the template of the pair-once loop (``numerics.pair_loop = "symmetric"``):
:func:`hemosph.physics.rates.make_rates` loads it specialised for a variant through
:mod:`hemosph.physics.variants` (the ``# <variant>`` block holds the compile-time constants; imported as it
stands it is the default variant).  Its ``rates`` has exactly the signature and the
outputs of :func:`hemosph.physics.rates.make_rates` (same equations, same variants: kernel, wall treatment,
density diffusion, velocity gradient, shifting sums, minimum image, tensile control); the results agree
with the gather form to round-off (the sums are taken in another order), and they are the same for any
thread count.  One difference in what it accepts: an optional last argument ``work``, a float array of at
least (n, ``WORK_COLUMNS``) for its accumulators (scratch; the solver keeps one across steps so that the step allocates
nothing); without it the function allocates its own.

Why: the gather form evaluates every pair twice, once from each side (the kernel, its derivative, the
square root and the divisions), because a particle's loop may write only its own slot.  Here a pair
(a, b) is evaluated once and its contributions are added to both a and b:

    a gets  m_b (v_a - v_b) . grad_a W_ab  and its momentum, diffusion, gradient and shifting terms,
    b gets  the same expressions from b's side, with grad_b W_ba = -grad_a W_ab and r_ba = -r_ab

(each side's terms are written once, in :func:`hemosph.physics.pair_terms.one_side`, and called for a and
for b; two fluid particles of one block take the pair-factored form of the same terms, see there).  The pair force is
then antisymmetric by construction wherever the equations make it so (everything but the Sun et al.
tensile control, whose bracket differs on the two sides and is evaluated on each side).

Threads without races: the particles are split into ``n_blocks(n)`` contiguous index ranges (a power of
two chosen from n alone: at least ``BLOCK_PARTICLES`` particles a block, at most ``MAX_BLOCKS``).  The
solver keeps particles in cell order (:meth:`hemosph.run.solver.Simulation._reorder`), so a block is a band
of cells.  A pair inside one block is evaluated once, by the block's thread, which writes both sides; a
pair across two blocks is evaluated by each block for its own particle only (gather), so a thread writes
only into its own block.  The order of every sum depends on n and the neighbour lists only: the result is
bit-identical for 1, 2 or any number of threads.  The cost is one evaluation per pair inside a block and
two per pair across blocks (the pairs near a block's edge: a few per cent at 2-4 blocks).
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics import walls
from hemosph.physics._numba import PAIR_FASTMATH, jit, pjit, prange
from hemosph.physics.pair_terms import (
    accumulate,
    artificial_viscosity,
    clear_outputs,
    continuity,
    corrected_gradient,
    density_diffusion,
    gradient_factors,
    gradient_sums,
    one_side,
    own_pressure,
    pair_constants,
    pressure_bracket,
    separation,
    shift_divergence,
    shift_weight,
    viscous_factor,
)
from hemosph.physics.walls import wall_or_ghost

BLOCK_PARTICLES = 2048  # a block holds at least this many particles ...
MAX_BLOCKS = 64  # ... and there are at most this many blocks (a power of two, from n alone)
WORK_COLUMNS = 15  # columns of the accumulator rows (``work``) any variant needs: 3 + 5 shifting + 7 gradient


@jit
def n_blocks(n):
    """Blocks of the pair loop for n particles: the largest power of two B <= MAX_BLOCKS with
    B * BLOCK_PARTICLES <= n (1 for n < 2 * BLOCK_PARTICLES)."""
    b = 1
    while 2 * b <= MAX_BLOCKS and 2 * b * BLOCK_PARTICLES <= n:
        b *= 2
    return b


# <variant>
kernel_name, wall_name, shift_r = "quartic", "morris", 0.2
with_diff, hydrostatic, with_grad, with_shift, tic, wrap = False, False, False, False, False, False
# </variant>

dwq, wq, norm, q_max, wall_velocity = walls.loop_functions(kernel_name, wall_name)

g0 = 8 if with_shift else 3  # first column of the gradient's sums in the accumulator rows
width = g0 + (7 if with_grad else 0)



@pjit(cache=True, fastmath=PAIR_FASTMATH)
def rates(x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall, offset, index,
          h, nu, beta_max, gx, gy, period_x, alpha, c, rho0, delta, drho, ax, ay,
          dudx, dudy, dvdx, dvdy, w_dx, last_shift, shift_sums, work=None):
    if not wrap and period_x > 0.0:
        raise ValueError("period_x > 0 given to the non-periodic rates variant (make_rates(periodic=True))")
    n = x.shape[0]
    s2, eta2, dmin, dcoef, hcoef, ih, cdw, cw = pair_constants(q_max, norm, h, c, delta, rho0, w_dx)
    nb = n_blocks(n)
    # the sums while they accumulate, one row per particle (the terms a pair adds to j land in one
    # cache line): drho, ax, ay [, the five shifting sums] [, M11, M12, M22, L11, L12, L21, L22]; in ``work``
    # (at least n rows, WORK_COLUMNS columns, the solver's buffer) when given, else allocated per call
    if work is None:
        acc = np.empty((n, width))
    else:
        if work.shape[0] < n or work.shape[1] < width:
            raise ValueError("work array too small for the pair-once rates: needs (n, WORK_COLUMNS)")
        acc = work
    for blk in prange(nb):
        lo = (blk * n) // nb
        hi = ((blk + 1) * n) // nb
        for i in range(lo, hi):
            for q in range(width):
                acc[i, q] = 0.0
        for i in range(lo, hi):
            ki = kind[i]
            fluid_i = ki == FLUID
            wall_i = wall_or_ghost(ki)
            xi = x[i]
            yi = y[i]
            ui = u[i]
            vi = v[i]
            rhoi = rho[i]
            iri = 1.0 / rhoi
            mi = m[i]
            psi = own_pressure(p[i], iri, False)  # P_a / rho_a^2 as b's bracket sees it
            pri = own_pressure(p[i], iri, tic)  # ... and as a's own bracket does
            sdxi = sdyi = 0.0
            if with_shift:
                sdxi = last_shift[0, i]
                sdyi = last_shift[1, i]
            dr = 0.0
            dd = 0.0
            fx = 0.0
            fy = 0.0
            m11 = m12 = m22 = l11 = l12 = l21 = l22 = 0.0
            scx = scy = sgx = sgy = sdiv = 0.0
            for k in range(offset[i], offset[i + 1]):
                jj = np.int64(index[k])
                inside = jj >= lo and jj < hi
                if inside and jj < i:
                    continue  # evaluated in jj's own loop, which added this pair to i
                j = np.uint32(jj)  # unsigned: no negative-index wrap-around code per array read
                kj = kind[j]
                wall_j = wall_or_ghost(kj)
                if wall_i and wall_j:
                    continue  # both at rest: no contribution
                ddx, ddy, r2 = separation(xi, yi, x[j], y[j], period_x, wrap)
                if r2 >= s2:
                    continue
                r = np.sqrt(r2)
                dwr, fr, gxk, gyk = gradient_factors(ddx, ddy, r, r2, eta2, cdw * dwq(r * ih))
                dux = ui - u[j]
                duy = vi - v[j]
                cont = continuity(dux, duy, gxk, gyk)  # the same from both sides
                fluid_j = kj == FLUID
                if inside and fluid_i and fluid_j:
                    # the common case, two fluid particles of one block: the pair-factored form of
                    # pair_terms.one_side, each term's pair factor once, times m_b (or V_b) for a and m_a (V_a)
                    # for b, with the sign of grad_b W = -grad_a W: one_side() called twice here made the whole
                    # pass about 1.25x slower (cavity, dx = 1/80)
                    mj = m[j]
                    irj = 1.0 / rho[j]
                    dr += mj * cont
                    acc[j, 0] += mi * cont
                    if with_diff:
                        dfa = density_diffusion(rhoi, rho[j], fr, ddx, ddy, gx, gy, hcoef, hydrostatic)
                        dd += dfa * (mj * irj)
                        acc[j, 0] -= dcoef * dfa * (mi * iri)
                    bri = pressure_bracket(pri, p[j], irj)
                    # Sun et al. (2017): each side's own |P| / rho^2 (b's: |P_b|/rho_b^2 + P_a/rho_a^2)
                    brj = pressure_bracket(psi, abs(p[j]), irj) if tic else bri
                    if alpha > 0.0:  # Monaghan artificial viscosity, approaching pairs only
                        pia = artificial_viscosity(dux, duy, ddx, ddy, rhoi, rho[j], r2, eta2, alpha, c, h)
                        bri += pia
                        brj += pia
                    kv = viscous_factor(nu, iri, irj, fr)
                    fx += mj * (kv * dux - bri * gxk)
                    fy += mj * (kv * duy - bri * gyk)
                    acc[j, 1] += mi * (brj * gxk - kv * dux)
                    acc[j, 2] += mi * (brj * gyk - kv * duy)
                    if with_grad or with_shift:
                        volj = mj * irj
                        voli = mi * iri
                        if with_shift:
                            sf = shift_weight(cw * wq(r * ih), shift_r)
                            sx = sf * gxk
                            sy = sf * gyk
                            dro = rho[j] - rhoi
                            sdv = shift_divergence(last_shift[0, j] - sdxi, last_shift[1, j] - sdyi, gxk, gyk)
                            scx += volj * sx
                            scy += volj * sy
                            sgx += volj * dro * gxk
                            sgy += volj * dro * gyk
                            sdiv += volj * sdv
                            acc[j, 3] -= voli * sx
                            acc[j, 4] -= voli * sy
                            acc[j, 5] += voli * dro * gxk
                            acc[j, 6] += voli * dro * gyk
                            acc[j, 7] += voli * sdv
                        if with_grad:  # M and L summands: the same for b (both factors change sign)
                            gq = gradient_sums(ddx, ddy, dux, duy, gxk, gyk)
                            m11 += volj * gq[0]
                            m12 += volj * gq[1]
                            m22 += volj * gq[2]
                            l11 += volj * gq[3]
                            l12 += volj * gq[4]
                            l21 += volj * gq[5]
                            l22 += volj * gq[6]
                            for e in range(7):
                                acc[j, g0 + e] += voli * gq[e]
                    continue
                irj = 0.0
                sf = sdxj = sdyj = 0.0
                if fluid_i or (inside and fluid_j):
                    irj = 1.0 / rho[j]
                    if with_shift:
                        sf = shift_weight(cw * wq(r * ih), shift_r)
                        sdxj = last_shift[0, j]
                        sdyj = last_shift[1, j]
                dr += m[j] * cont
                if fluid_i:
                    if wall_j:  # viscosity: the wall treatment's relative velocity
                        bx, by = wall_velocity(xi, yi, ui, vi, x[j], y[j], nx[j], ny[j], dwall[j], uw[j], vw[j],
                                               beta_max, dmin)
                    else:
                        bx = dux
                        by = duy
                    t = one_side(i, j, ddx, ddy, r2, gxk, gyk, fr, sf, iri, irj, bx, by, fluid_j, rho, p, m, sdxi,
                                 sdyi, sdxj, sdyj, eta2, h, nu, alpha, c, gx, gy, hcoef, with_diff, hydrostatic,
                                 with_grad, with_shift, tic)
                    (dd, fx, fy, m11, m12, m22, l11, l12, l21, l22, scx, scy, sgx, sgy, sdiv) = accumulate(
                        (dd, fx, fy, m11, m12, m22, l11, l12, l21, l22, scx, scy, sgx, sgy, sdiv), t, True,
                        with_grad, with_shift)
                if inside:  # the other side of the pair, written into j's row (same block)
                    if fluid_j:
                        if wall_i:
                            bx, by = wall_velocity(x[j], y[j], u[j], v[j], xi, yi, nx[i], ny[i], dwall[i], uw[i],
                                                   vw[i], beta_max, dmin)
                        else:
                            bx = -dux
                            by = -duy
                        t = one_side(j, i, -ddx, -ddy, r2, -gxk, -gyk, fr, sf, irj, iri, bx, by, fluid_i, rho, p,
                                     m, sdxj, sdyj, sdxi, sdyi, eta2, h, nu, alpha, c, gx, gy, hcoef, with_diff,
                                     hydrostatic, with_grad, with_shift, tic)
                        if with_diff:
                            acc[j, 0] += mi * cont + dcoef * t[0]
                        else:
                            acc[j, 0] += mi * cont
                        acc[j, 1] += t[1]
                        acc[j, 2] += t[2]
                        if with_shift:
                            for q in range(5):
                                acc[j, 3 + q] += t[10 + q]
                        if with_grad:
                            for q in range(7):
                                acc[j, g0 + q] += t[3 + q]
                    else:
                        acc[j, 0] += mi * cont
            # every pair of i is in: finish i
            if with_diff:
                drho[i] = acc[i, 0] + (dr + dcoef * dd)
            else:
                drho[i] = acc[i, 0] + dr
            if fluid_i:
                ax[i] = acc[i, 1] + fx + gx
                ay[i] = acc[i, 2] + fy + gy
                if with_shift:
                    shift_sums[0, i] = acc[i, 3] + scx
                    shift_sums[1, i] = acc[i, 4] + scy
                    shift_sums[2, i] = acc[i, 5] + sgx
                    shift_sums[3, i] = acc[i, 6] + sgy
                    shift_sums[4, i] = acc[i, 7] + sdiv
                if with_grad:
                    dudx[i], dudy[i], dvdx[i], dvdy[i] = corrected_gradient(
                        acc[i, g0] + m11, acc[i, g0 + 1] + m12, acc[i, g0 + 2] + m22, acc[i, g0 + 3] + l11,
                        acc[i, g0 + 4] + l12, acc[i, g0 + 5] + l21, acc[i, g0 + 6] + l22)
            else:
                clear_outputs(i, ax, ay, shift_sums, dudx, dudy, dvdx, dvdy, with_shift, with_grad)

