"""The pair-once rates of :mod:`hemosph.physics.rates_symmetric` with the common pairs in vector lanes
(``numerics.pair_loop = "simd"``).

Contract: the template of the chunked pair-once loop; :func:`hemosph.physics.rates.make_rates` loads it
specialised for a variant through :mod:`hemosph.physics.variants` (the ``# <variant>`` block, as in
rates_symmetric).  ``rates`` has the positional arguments, the outputs, the blocks and the optional ``work``
buffer of :func:`hemosph.physics.rates_symmetric.rates`, and one more optional argument, ``split``: the half
list's split, (2, n) int64, from :func:`hemosph.physics.neighbors.halve` called with the kinds (the solver
does).  It reads the same half lists (any order of a list's entries).  Its results equal the pair-once loop's to
round-off (a particle's sums are taken in another order: its common pairs first, and j's diffusion and
continuity terms are added to j's row as one sum) and are the same for any thread count (the blocks are the
pair-once loop's; the order of every sum depends on n, the lists and the kinds only).

Why: the pair-once loop is scalar: per pair a square root, a division, the kernel's range branches and some
60 floating-point operations in one lane of a CPU that has eight (AVX-512).  LLVM vectorises a loop only where
it can prove that its stores do not alias its loads; an indexed read (``u[index[k]]``) next to any store into
a numba array defeats that, and so do the branches.  So the common case, two fluid particles of one block
(``j > i``; 80 % of the half list's entries in the cavity), is taken out of the scalar loop:

0. i's common pairs: with a valid split, the first entries of i's list (``halve`` put them there, and
   ``split[0, i]`` is where they end).  The split is valid for a block while every kind in it is the one it
   was made with (``split[1]``; the open boundaries turn buffers into fluid between two neighbour builds);
   otherwise, or without a split, the loop compacts i's list itself (branch-free: each entry appended at two
   counters that advance by the test's 0 or 1), into the common pairs and the rest.
1. per chunk of ``CH`` = 16 common pairs, a gather (scalar): j's position, velocity, density, 1/density,
   pressure, mass (and previous shift) copied from the block's particles, packed in rows once a call, into a
   small buffer, ``st``, one column of CH lanes a quantity;
2. the pair terms: a loop that reads and writes only ``st``, at compile-time offsets, without branches (the
   kernel's ranges as clamps at zero and selects, the artificial viscosity's "approaching" test as a select,
   pairs beyond the support as exact zeros of the kernel, so that they need no test and the chunk's padding
   lanes, moved beyond the support, add nothing): LLVM vectorises it, 8 doubles a zmm register;
3. the scatter (scalar): j's terms added into j's accumulator row, i's into i's sums, in the list's order.

The rest of i's list (pairs with a wall, ghost or buffer particle, pairs across two blocks) goes through the
pair-once loop's scalar code, unchanged.  The pair terms are the pair-once loop's pair-factored form
(:mod:`hemosph.physics.pair_terms`), operation for operation.

Measured (benchmarks/results/simd.md; the packed instructions: benchmarks/results/simd_asm.md,
benchmarks/simd_asm.py): the vector loop costs about a sixth of the instructions a pair costs; the gather and
the scatter, scalar indexed loads and stores, cost the rest.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics import walls
from hemosph.physics._numba import PAIR_FASTMATH, jit, pjit, prange
from hemosph.physics.pair_terms import (
    INLINE,
    accumulate,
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
from hemosph.physics.rates_symmetric import WORK_COLUMNS, n_blocks
from hemosph.physics.walls import wall_or_ghost

_INLINE = dict(INLINE, cache=False)  # inlined only: no cache files of their own (variants._cached looks for them)
CH = 16  # lanes of a chunk (two zmm registers of doubles); 8 measured slower (more chunks a particle)


# <variant>
kernel_name, wall_name, shift_r = "quartic", "morris", 0.2
with_diff, hydrostatic, with_grad, with_shift, tic, wrap = False, False, False, False, False, False
# </variant>

dwq, wq, norm, q_max, wall_velocity = walls.loop_functions(kernel_name, wall_name)

g0 = 8 if with_shift else 3  # first column of the gradient's sums in the accumulator rows
width = g0 + (7 if with_grad else 0)
assert width <= WORK_COLUMNS

# the columns of the chunk buffer ``st`` (each CH lanes): j's inputs; j's terms (the accumulator row's columns);
# i's terms (the accumulator row's columns, then the diffusion sum)
C_X, C_Y, C_U, C_V, C_RHO, C_IR, C_P, C_M, C_SX, C_SY = range(10)
N_IN = 10 if with_shift else 8
C_OUT = N_IN
C_I = C_OUT + width
C_DD = C_I + width
N_COL = C_DD + 1


# branch-free kernel shapes (the range tests as clamps at 0, selects where the pieces differ): the same values
# as the kernels' wq / dwq (hemosph.physics.kernels), which inside a range compute the same operations
@jit(**_INLINE)
def _pos(a):
    return a if a > 0.0 else 0.0


if kernel_name == "quartic":
    @jit(**_INLINE)
    def dwq_v(q):
        a = _pos(2.5 - q)
        b = _pos(1.5 - q)
        c = _pos(0.5 - q)
        s = -4.0 * a * a * a
        s += 20.0 * b * b * b
        s -= 40.0 * c * c * c
        return s

    @jit(**_INLINE)
    def wq_v(q):
        a = _pos(2.5 - q)
        b = _pos(1.5 - q)
        c = _pos(0.5 - q)
        s = a * a * a * a
        s -= 5.0 * b * b * b * b
        s += 10.0 * c * c * c * c
        return s
elif kernel_name == "wendland_c2":
    @jit(**_INLINE)
    def dwq_v(q):
        a = _pos(1.0 - 0.5 * q)
        return (-5.0 * q) * a * a * a

    @jit(**_INLINE)
    def wq_v(q):
        a = _pos(1.0 - 0.5 * q)
        return a * a * a * a * (2.0 * q + 1.0)
elif kernel_name == "cubic_spline":
    @jit(**_INLINE)
    def dwq_v(q):
        a = _pos(2.0 - q)
        inner = -3.0 * q + 2.25 * q * q
        outer = -0.75 * a * a
        return inner if q < 1.0 else outer

    @jit(**_INLINE)
    def wq_v(q):
        a = _pos(2.0 - q)
        inner = 1.0 - 1.5 * q * q + 0.75 * q * q * q
        outer = 0.25 * a * a * a
        return inner if q < 1.0 else outer
else:
    raise ValueError(f"no branch-free kernel for {kernel_name!r} in hemosph.physics.rates_simd")


@jit(**_INLINE)
def artificial_viscosity_v(bx, by, ddx, ddy, rho_a, rho_b, r2, eta2, alpha, c, h):
    """:func:`hemosph.physics.pair_terms.artificial_viscosity` without its branch: Pi_ab for approaching pairs,
    an exact zero (-alpha c h 0 / ...) for the others."""
    vr = bx * ddx + by * ddy
    vr = vr if vr < 0.0 else 0.0
    return -alpha * c * h * vr / (0.5 * (rho_a + rho_b) * (r2 + eta2))


@pjit(cache=True, fastmath=PAIR_FASTMATH)
def rates(x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall, offset, index,
          h, nu, beta_max, gx, gy, period_x, alpha, c, rho0, delta, drho, ax, ay,
          dudx, dudy, dvdx, dvdy, w_dx, last_shift, shift_sums, work=None, split=None):
    if not wrap and period_x > 0.0:
        raise ValueError("period_x > 0 given to the non-periodic rates variant (make_rates(periodic=True))")
    n = x.shape[0]
    if split is not None and (split.shape[0] != 2 or split.shape[1] != n):
        raise ValueError("split of another shape than (2, n) given to the simd rates (neighbors.halve(..., kind))")
    s2, eta2, dmin, dcoef, hcoef, ih, cdw, cw = pair_constants(q_max, norm, h, c, delta, rho0, w_dx)
    far = 3.0 * np.sqrt(s2)  # y offset of a padding lane: beyond the support, so that its terms are exact zeros
    nb = n_blocks(n)
    if work is None:
        acc = np.empty((n, width))
    else:
        if work.shape[0] < n or work.shape[1] < width:
            raise ValueError("work array too small for the pair-once rates: needs (n, WORK_COLUMNS)")
        acc = work
    for blk in prange(nb):
        lo = (blk * n) // nb
        hi = ((blk + 1) * n) // nb
        longest = 0
        for i in range(lo, hi):
            for q in range(width):
                acc[i, q] = 0.0
            longest = max(longest, offset[i + 1] - offset[i])
        # the block's buffers: i's common pairs and the rest of its list where no valid split is given, and
        # the chunk buffer
        common_j = np.empty(longest + 1, index.dtype)
        rest = np.empty(longest + 1, np.int64)
        st = np.ones(N_COL * CH)
        # the split holds for the block while every kind in it is the one it was made with
        split_ok = split is not None
        if split is not None:
            for i in range(lo, hi):
                split_ok = split_ok and kind[i] == split[1, i]
        # the block's particles packed in rows (the chunks' gathers: one row a pair); j of a common pair is in it
        pk = np.empty((hi - lo, N_IN))
        for i in range(lo, hi):
            r = i - lo
            pk[r, C_X] = x[i]
            pk[r, C_Y] = y[i]
            pk[r, C_U] = u[i]
            pk[r, C_V] = v[i]
            pk[r, C_RHO] = rho[i]
            pk[r, C_IR] = 1.0 / rho[i]  # the same quotient as the pair's 1 / rho_j, once a particle
            pk[r, C_P] = p[i]
            pk[r, C_M] = m[i]
            if with_shift:
                pk[r, C_SX] = last_shift[0, i]
                pk[r, C_SY] = last_shift[1, i]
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
            # 0. i's common pairs (fluid i and j, j > i in i's block): jl[j0:j0 + nf]; the rest: k in [r0, r1),
            # entries of ``index`` (a split list) or of ``rest`` (compacted here)
            valid = split_ok  # the list's own split (neighbors.halve with kinds)
            j0 = offset[i]
            nf = 0
            r0 = r1 = 0
            jl = index
            if split is not None:
                if valid:
                    nf = split[0, i] - j0
                    r0 = j0 + nf
                    r1 = offset[i + 1]
            if not valid:  # compaction, branch-free: appended at counters advancing by the test's 0/1
                jl = common_j
                j0 = 0
                nf = 0
                nr = 0
                for k in range(offset[i], offset[i + 1]):
                    jj = np.int64(index[k])
                    inside = jj >= lo and jj < hi
                    common = fluid_i and inside and jj > i and kind[np.uint32(jj)] == FLUID
                    common_j[nf] = index[k]
                    nf += 1 if common else 0
                    rest[nr] = k
                    nr += 0 if common or (inside and jj < i) else 1  # j < i in i's block: in j's loop
                r0 = 0
                r1 = nr
            # 1.-3. the common pairs in chunks of CH lanes
            dr = dd = fx = fy = 0.0
            m11 = m12 = m22 = l11 = l12 = l21 = l22 = 0.0
            scx = scy = sgx = sgy = sdiv = 0.0
            for c0 in range(0, nf, CH):
                mc = min(CH, nf - c0)  # the chunk's pairs; its other lanes pad
                for ln in range(mc):  # 1. gather, from the block's packed rows
                    b = np.uint32(np.int64(jl[j0 + c0 + ln]) - lo)
                    for f in range(N_IN):
                        st[np.uint64(f * CH + ln)] = pk[b, f]
                for ln in range(mc, CH):  # a padding lane: beyond the support (its other columns: earlier values)
                    st[np.uint64(C_X * CH + ln)] = xi
                    st[np.uint64(C_Y * CH + ln)] = yi + far
                for ln in range(CH):  # 2. the pair terms: the vector loop (only st, fixed offsets, no branches)
                    ddx, ddy, r2 = separation(xi, yi, st[C_X * CH + ln], st[C_Y * CH + ln], period_x, wrap)
                    r = np.sqrt(r2)
                    # beyond the support dwq_v = 0: every term below is then an exact zero
                    dwr, fr, gxk, gyk = gradient_factors(ddx, ddy, r, r2, eta2, cdw * dwq_v(r * ih))
                    dux = ui - st[C_U * CH + ln]
                    duy = vi - st[C_V * CH + ln]
                    rhoj = st[C_RHO * CH + ln]
                    pj = st[C_P * CH + ln]
                    mj = st[C_M * CH + ln]
                    cont = continuity(dux, duy, gxk, gyk)
                    irj = st[C_IR * CH + ln]
                    st[C_I * CH + ln] = mj * cont
                    oj0 = mi * cont
                    if with_diff:
                        dfa = density_diffusion(rhoi, rhoj, fr, ddx, ddy, gx, gy, hcoef, hydrostatic)
                        st[C_DD * CH + ln] = dfa * (mj * irj)
                        oj0 -= dcoef * dfa * (mi * iri)
                    st[C_OUT * CH + ln] = oj0
                    bri = pressure_bracket(pri, pj, irj)
                    brj = pressure_bracket(psi, abs(pj), irj) if tic else bri
                    if alpha > 0.0:
                        pia = artificial_viscosity_v(dux, duy, ddx, ddy, rhoi, rhoj, r2, eta2, alpha, c, h)
                        bri += pia
                        brj += pia
                    kv = viscous_factor(nu, iri, irj, fr)
                    st[(C_I + 1) * CH + ln] = mj * (kv * dux - bri * gxk)
                    st[(C_I + 2) * CH + ln] = mj * (kv * duy - bri * gyk)
                    st[(C_OUT + 1) * CH + ln] = mi * (brj * gxk - kv * dux)
                    st[(C_OUT + 2) * CH + ln] = mi * (brj * gyk - kv * duy)
                    if with_grad or with_shift:
                        volj = mj * irj
                        voli = mi * iri
                        if with_shift:
                            sf = shift_weight(cw * wq_v(r * ih), shift_r)
                            sx = sf * gxk
                            sy = sf * gyk
                            dro = rhoj - rhoi
                            sdv = shift_divergence(st[C_SX * CH + ln] - sdxi, st[C_SY * CH + ln] - sdyi, gxk, gyk)
                            st[(C_I + 3) * CH + ln] = volj * sx
                            st[(C_I + 4) * CH + ln] = volj * sy
                            st[(C_I + 5) * CH + ln] = volj * dro * gxk
                            st[(C_I + 6) * CH + ln] = volj * dro * gyk
                            st[(C_I + 7) * CH + ln] = volj * sdv
                            st[(C_OUT + 3) * CH + ln] = -(voli * sx)
                            st[(C_OUT + 4) * CH + ln] = -(voli * sy)
                            st[(C_OUT + 5) * CH + ln] = voli * dro * gxk
                            st[(C_OUT + 6) * CH + ln] = voli * dro * gyk
                            st[(C_OUT + 7) * CH + ln] = voli * sdv
                        if with_grad:
                            gq = gradient_sums(ddx, ddy, dux, duy, gxk, gyk)
                            for e in range(7):
                                st[(C_I + g0 + e) * CH + ln] = volj * gq[e]
                                st[(C_OUT + g0 + e) * CH + ln] = voli * gq[e]
                for ln in range(mc):  # 3. j's terms into its row, i's into its sums (pair order)
                    j = np.uint32(jl[j0 + c0 + ln])
                    for q in range(width):
                        acc[j, q] += st[np.uint64((C_OUT + q) * CH + ln)]
                    dr += st[np.uint64(C_I * CH + ln)]
                    fx += st[np.uint64((C_I + 1) * CH + ln)]
                    fy += st[np.uint64((C_I + 2) * CH + ln)]
                    if with_diff:
                        dd += st[np.uint64(C_DD * CH + ln)]
                    if with_shift:
                        scx += st[np.uint64((C_I + 3) * CH + ln)]
                        scy += st[np.uint64((C_I + 4) * CH + ln)]
                        sgx += st[np.uint64((C_I + 5) * CH + ln)]
                        sgy += st[np.uint64((C_I + 6) * CH + ln)]
                        sdiv += st[np.uint64((C_I + 7) * CH + ln)]
                    if with_grad:
                        m11 += st[np.uint64((C_I + g0) * CH + ln)]
                        m12 += st[np.uint64((C_I + g0 + 1) * CH + ln)]
                        m22 += st[np.uint64((C_I + g0 + 2) * CH + ln)]
                        l11 += st[np.uint64((C_I + g0 + 3) * CH + ln)]
                        l12 += st[np.uint64((C_I + g0 + 4) * CH + ln)]
                        l21 += st[np.uint64((C_I + g0 + 5) * CH + ln)]
                        l22 += st[np.uint64((C_I + g0 + 6) * CH + ln)]
            # the rest of i's list: the pair-once loop's scalar code (hemosph.physics.rates_symmetric)
            for kr in range(r0, r1):
                k = kr if valid else rest[kr]
                jj = np.int64(index[k])
                inside = jj >= lo and jj < hi
                if inside and jj < i:
                    continue  # evaluated in jj's own loop (a full list with a split: not from neighbors.halve)
                j = np.uint32(jj)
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
                cont = continuity(dux, duy, gxk, gyk)
                fluid_j = kj == FLUID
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

