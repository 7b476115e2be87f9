"""The pair terms of the rates loops, each written once: small compiled functions that numba inlines into
the gather loop (:mod:`hemosph.physics.rates`) and the pair-once loop (:mod:`hemosph.physics.rates_symmetric`).

Contract
--------
A pair (a, b) with r_ab = r_a - r_b (minimum image in x where periodic), W_ab the kernel, eta^2 = 0.01 h^2,
F_ab = r_ab . grad_a W_ab / (r_ab^2 + eta^2) (<= 0) and V_b = m_b / rho_b.  The pair factors (1/r, 1/rho_b,
grad_a W_ab, F_ab) are computed once per pair by the loop (:func:`separation`, :func:`kernel_factors`) and
handed to the term functions; every function here is ``inline="always"`` and compiled with the pair loops'
floating-point flags (``PAIR_FASTMATH``: multiply-adds may fuse), so that inlined it is the same arithmetic,
operation for operation, as the expression written in the loop.

The terms (the equations and references are in :mod:`hemosph.physics.rates`):

* :func:`continuity`: (v_a - v_b) . grad_a W_ab (Monaghan 1992), the same from both sides;
* :func:`density_diffusion`: (rho_a - rho_b - rho^H_ab) F_ab, delta-SPH (Molteni & Colagrossi 2009;
  Fourtakas et al. 2019), antisymmetric;
* :func:`own_pressure`, :func:`pressure_bracket`: P_a/rho_a^2 + P_b/rho_b^2, with Sun et al.'s (2017) tensile
  control |P_a| on a's own side;
* :func:`artificial_viscosity`: Monaghan's (1992) Pi_ab, the same from both sides;
* :func:`viscous_factor`: nu (1/rho_a + 1/rho_b) F_ab (Morris et al. 1997), the same from both sides;
* :func:`gradient_sums`: the summands of M_a and L_a of the corrected velocity gradient (Bonet & Lok 1999),
  :func:`corrected_gradient`: L M^-1;
* :func:`shift_weight`, :func:`shift_divergence`: the anti-clumping weight of the shifting concentration
  gradient (Lind et al. 2012) and the summand of the previous shift's divergence (Sun et al. 2019);
* :func:`one_side`: everything a fluid particle a gets from one neighbour b but continuity, in the per-side
  form (the gather loop, and the pair-once loop for pairs with a wall, ghost or buffer particle and pairs
  across two blocks).

Two association orders, on purpose.  The pair-once loop's common case, two fluid particles of one block,
factors each pair term once and weights it by m_b (V_b) for a and by m_a (V_a) for b: the momentum term as
m_b (K v_ab - B_a grad_a W_ab) with K = :func:`viscous_factor` and B_a the bracket plus Pi_ab, the gradient
and shifting sums as V_b times the unweighted summand.  :func:`one_side` weights first: m_b B_a, (m_b nu)
(1/rho_a + 1/rho_b) F_ab and V_b grad_a W_ab times the summand.  The two are the same formula and differ at
round-off (floating-point products do not associate), and both are what the golden stores were written with
(tests/test_golden_stores.py), so both stay; what the two share is written once below, and the two
combinations are the two functions :func:`one_side` and the pair-once loop's inside-pair block.
"""

from __future__ import annotations

import numpy as np

from hemosph.physics._numba import PAIR_FASTMATH, jit

INLINE = dict(fastmath=PAIR_FASTMATH, inline="always")


@jit(**INLINE)
def separation(xa, ya, xb, yb, period_x, wrap):
    """(x_ab, y_ab, r_ab^2) of r_ab = r_a - r_b; with ``wrap`` (a compile-time constant) the minimum image in x,
    x_ab -= L rint(x_ab / L) for the period L = ``period_x``."""
    ddx = xa - xb
    if wrap:
        ddx -= period_x * np.rint(ddx / period_x)
    ddy = ya - yb
    return ddx, ddy, ddx * ddx + ddy * ddy


@jit(**INLINE)
def kernel_factors(r, r2, eta2, dw):
    """(dW/dr / r, F_ab) from r = |r_ab|, r^2, eta^2 and dw = dW/dr(r), with one division for both
    1/r = rec (r^2 + eta^2) and 1/(r^2 + eta^2) = rec r, rec = 1 / (r (r^2 + eta^2)); grad_a W_ab = (dW/dr / r)
    r_ab and F_ab = r_ab . grad_a W_ab / (r^2 + eta^2) = (dW/dr / r) r^2 rec r."""
    e2 = r2 + eta2
    rec = 1.0 / (r * e2)
    dwr = dw * (rec * e2)
    return dwr, dwr * r2 * (rec * r)


@jit(**INLINE)
def gradient_factors(ddx, ddy, r, r2, eta2, dw):
    """(dW/dr / r, F_ab, grad_a W_ab) of a pair: :func:`kernel_factors` and grad_a W_ab = (dW/dr / r) r_ab."""
    dwr, fr = kernel_factors(r, r2, eta2, dw)
    return dwr, fr, dwr * ddx, dwr * ddy


@jit(**INLINE)
def continuity(dux, duy, gxk, gyk):
    """(v_a - v_b) . grad_a W_ab, the summand of drho_a/dt = sum_b m_b (v_a - v_b) . grad_a W_ab (Monaghan
    1992; Shahriari et al. 2010, eq. 5); the same from b's side (both factors change sign)."""
    return dux * gxk + duy * gyk


@jit(**INLINE)
def density_diffusion(rho_a, rho_b, fr, ddx, ddy, gx, gy, hcoef, hydrostatic):
    """(rho_a - rho_b - rho^H_ab) F_ab, the summand of the delta-SPH term D_a = 2 delta h c sum_b (...) V_b
    (Molteni & Colagrossi 2009); with ``hydrostatic`` (compile-time) rho^H_ab = rho0 g . r_ab / c^2 (Fourtakas
    et al. 2019; ``hcoef`` = rho0 / c^2).  Antisymmetric in a, b."""
    drh = rho_a - rho_b
    if hydrostatic:
        drh -= hcoef * (gx * ddx + gy * ddy)
    return drh * fr


@jit(**INLINE)
def own_pressure(p, ir, tic):
    """P_a / rho_a^2 as a's own side of the pressure bracket (``ir`` = 1/rho_a); with ``tic`` (compile-time)
    Sun et al.'s (2017, eq. 13) tensile control |P_a| / rho_a^2, so that where P_a < 0 the bracket is
    P_b/rho_b^2 - P_a/rho_a^2."""
    if tic:
        return abs(p) * ir * ir
    return p * ir * ir


@jit(**INLINE)
def pressure_bracket(pr_a, p_b, ir_b):
    """P_a/rho_a^2 + P_b/rho_b^2 from a's own side ``pr_a`` (:func:`own_pressure`) and P_b, 1/rho_b: the bracket of
    dv_a/dt = - sum_b m_b (P_a/rho_a^2 + P_b/rho_b^2 [+ Pi_ab]) grad_a W_ab (Monaghan 1992)."""
    return pr_a + p_b * ir_b * ir_b


@jit(**INLINE)
def artificial_viscosity(bx, by, ddx, ddy, rho_a, rho_b, r2, eta2, alpha, c, h):
    """Monaghan's (1992) artificial viscosity Pi_ab = -alpha c h (v_ab . r_ab) / (rho_ab (r_ab^2 + eta^2)),
    rho_ab = (rho_a + rho_b)/2, for approaching pairs (v_ab . r_ab < 0), else 0; added to the pressure bracket.
    The same from both sides."""
    vr = bx * ddx + by * ddy
    if vr < 0.0:
        return -alpha * c * h * vr / (0.5 * (rho_a + rho_b) * (r2 + eta2))
    return 0.0


@jit(**INLINE)
def viscous_factor(nu, ir_a, ir_b, fr):
    """K_ab = nu (1/rho_a + 1/rho_b) F_ab: Morris et al.'s (1997) viscous term sum_b m_b (mu_a + mu_b)
    F_ab v_ab / (rho_a rho_b) with mu = rho nu is sum_b m_b K_ab v_ab.  The same from both sides."""
    return nu * (ir_a + ir_b) * fr


@jit(**INLINE)
def gradient_sums(ddx, ddy, bx, by, gwx, gwy):
    """The summands of M_a = sum_b V_b (r_b - r_a) (x) grad_a W_ab (m11, m12, m22; M is symmetric) and
    L_a = sum_b V_b (v_b - v_a) (x) grad_a W_ab (l11, l12, l21, l22) of the corrected velocity gradient (Bonet &
    Lok 1999; Randles & Libersky 1996), for (gwx, gwy) = V_b grad_a W_ab (or grad_a W_ab, weighted by the caller),
    r_b - r_a = -(ddx, ddy) and v_b - v_a = -(bx, by).  The same from b's side (both factors change sign)."""
    return -ddx * gwx, -ddx * gwy, -ddy * gwy, -bx * gwx, -bx * gwy, -by * gwx, -by * gwy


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


@jit(**INLINE)
def shift_weight(w, shift_r):
    """1 + R (W_ab / W(dx))^4, Lind et al.'s (2012) anti-clumping weight (after Monaghan 2000, n = 4) of the
    shifting concentration gradient, from w = W_ab / W(dx)."""
    w *= w
    return 1.0 + shift_r * w * w


@jit(**INLINE)
def shift_divergence(dsx, dsy, gwx, gwy):
    """(d_b - d_a) . grad W, the summand of the previous shift's divergence div d_a = sum_b V_b (d_b - d_a) .
    grad_a W_ab (Sun et al. 2019), for (dsx, dsy) = d_b - d_a and (gwx, gwy) = V_b grad_a W_ab (or grad_a W_ab)."""
    return dsx * gwx + dsy * gwy


@jit(fastmath=PAIR_FASTMATH)
def one_side(a, b, ddx, ddy, r2, gxk, gyk, fr, sf, ira, irb, bx, by, fluid_b, rho, p, m, dxa, dya, dxb, dyb, eta2, h,
             nu, alpha, c, gx, gy, hcoef, with_diff, hydrostatic, with_grad, with_shift, tic):
    """The terms a fluid particle a gets from its neighbour b (all but continuity), per side: with ddx = x_a - x_b,
    (gxk, gyk) = grad_a W_ab, fr = F_ab, ira = 1/rho_a, irb = 1/rho_b, (bx, by) = the viscous term's relative
    velocity (v_a - v_b, or the wall treatment's for a wall or ghost b, :mod:`hemosph.physics.walls`), sf =
    :func:`shift_weight`, (dxa, dya), (dxb, dyb) the previous shifts d_a, d_b (read by the shifting variants only;
    the caller loads them, so that the other variants type no shift array) and ``fluid_b`` whether b is a fluid
    particle,

        dd   = (rho_a - rho_b - rho^H_ab) F_ab V_b                     (fluid b only; the caller adds 2 delta h c)
        f    = -m_b (B_ab + Pi_ab) grad_a W_ab + (m_b nu) (1/rho_a + 1/rho_b) F_ab v_ab
        M, L = V_b (r_b - r_a) (x) grad_a W_ab, V_b (v_b - v_a) (x) grad_a W_ab
        grad C, grad rho, div d = V_b [sf grad_a W_ab, (rho_b - rho_a) grad_a W_ab (fluid b), (d_b - d_a) . grad_a W_ab]

    (d_b = 0 for a non-fluid b; the equations and references in :mod:`hemosph.physics.rates`).  Returns
    (dd, fx, fy, m11, m12, m22, l11, l12, l21, l22, scx, scy, sgx, sgy, sdiv).  The flags are the caller's
    compile-time constants: inlined, the branches they guard fold away."""
    mb = m[b]
    dd = 0.0
    if with_diff:
        if fluid_b:  # delta-SPH, fluid-fluid pairs only
            dd = density_diffusion(rho[a], rho[b], fr, ddx, ddy, gx, gy, hcoef, hydrostatic) * (mb * irb)
    br = pressure_bracket(own_pressure(p[a], ira, tic), p[b], irb)
    if alpha > 0.0:  # Monaghan artificial viscosity, approaching pairs only
        br += artificial_viscosity(bx, by, ddx, ddy, rho[a], rho[b], r2, eta2, alpha, c, h)
    pf = mb * br
    vf = mb * nu * (ira + irb) * fr
    fx = -pf * gxk + vf * bx
    fy = -pf * gyk + vf * by
    m11 = m12 = m22 = l11 = l12 = l21 = l22 = 0.0
    scx = scy = sgx = sgy = sdiv = 0.0
    if with_grad or with_shift:
        vol = mb * irb
        gvx = vol * gxk
        gvy = vol * gyk
        if with_grad:
            m11, m12, m22, l11, l12, l21, l22 = gradient_sums(ddx, ddy, bx, by, gvx, gvy)
        if with_shift:  # concentration gradient sf V_b grad W; density gradient and shift divergence
            scx = sf * gvx
            scy = sf * gvy
            if fluid_b:
                dro = rho[b] - rho[a]
                sgx = dro * gvx
                sgy = dro * gvy
                sdiv = shift_divergence(dxb - dxa, dyb - dya, gvx, gvy)
            else:  # d_b = 0
                sdiv = -shift_divergence(dxa, dya, gvx, gvy)
    return dd, fx, fy, m11, m12, m22, l11, l12, l21, l22, scx, scy, sgx, sgy, sdiv


@jit(**INLINE)
def accumulate(s, t, with_diff, with_grad, with_shift):
    """s + t, summand by summand, for the 15 sums of :func:`one_side` a variant has (compile-time flags; the
    others stay as they are): (dd, fx, fy, M11, M12, M22, L11, L12, L21, L22, grad C_x, grad C_y, grad rho_x,
    grad rho_y, div d)."""
    dd = s[0] + t[0] if with_diff else s[0]
    fx = s[1] + t[1]
    fy = s[2] + t[2]
    if with_grad:
        m11, m12, m22, l11, l12, l21, l22 = (s[3] + t[3], s[4] + t[4], s[5] + t[5], s[6] + t[6], s[7] + t[7],
                                             s[8] + t[8], s[9] + t[9])
    else:
        m11, m12, m22, l11, l12, l21, l22 = s[3], s[4], s[5], s[6], s[7], s[8], s[9]
    if with_shift:
        scx, scy, sgx, sgy, sdiv = s[10] + t[10], s[11] + t[11], s[12] + t[12], s[13] + t[13], s[14] + t[14]
    else:
        scx, scy, sgx, sgy, sdiv = s[10], s[11], s[12], s[13], s[14]
    return dd, fx, fy, m11, m12, m22, l11, l12, l21, l22, scx, scy, sgx, sgy, sdiv


@jit(**INLINE)
def clear_shift(i, shift_sums):
    """Zero particle i's shifting sums (a non-fluid particle gets none)."""
    for q in range(shift_sums.shape[0]):
        shift_sums[q, i] = 0.0


@jit(**INLINE)
def clear_gradient(i, dudx, dudy, dvdx, dvdy):
    """Zero particle i's velocity gradient (a non-fluid particle gets none)."""
    dudx[i] = 0.0
    dudy[i] = 0.0
    dvdx[i] = 0.0
    dvdy[i] = 0.0


@jit(**INLINE)
def clear_outputs(i, ax, ay, shift_sums, dudx, dudy, dvdx, dvdy, with_shift, with_grad):
    """Zero what a non-fluid particle i gets from a rates pass: its acceleration, and (where the variant computes
    them) its shifting sums and velocity gradient."""
    ax[i] = 0.0
    ay[i] = 0.0
    if with_shift:
        clear_shift(i, shift_sums)
    if with_grad:
        clear_gradient(i, dudx, dudy, dvdx, dvdy)


@jit
def pair_constants(q_max, norm, h, c, delta, rho0, w_dx):
    """The per-call constants of the pair loops: (q_max h)^2 (the support squared), eta^2 = 0.01 h^2,
    0.1 h (Morris' smallest wall distance), 2 delta h c (delta-SPH), rho0 / c^2 (the hydrostatic density),
    1/h, norm / h^3 (dW/dr = that times dwq(r/h)) and norm / (h^2 W(dx)) (W / W(dx) = that times wq(r/h))."""
    ih = 1.0 / h
    return ((q_max * h) ** 2, 0.01 * h * h, 0.1 * h, 2.0 * delta * h * c, rho0 / (c * c), ih, norm * ih * ih * ih,
            norm * ih * ih / w_dx)
