"""Slow pure-Python reference implementations, written straight from the formulas, for the tests.

Nothing here is compiled or vectorised: each function loops over all particle pairs exactly as the
equations read, so a disagreement points at the fast code.
"""

from __future__ import annotations

import math

from hemosph.physics import kernels


def _separation(P, i, j):
    """(x_i - x_j, y_i - y_j, |r_i - r_j|)."""
    rx = P["x"][i] - P["x"][j]
    ry = P["y"][i] - P["y"][j]
    return rx, ry, math.hypot(rx, ry)

def neighbour_sets(x, y, radius, period_x=0.0):
    """{i: set of j != i with |r_i - r_j| < radius} by brute force (minimum image in x)."""
    n = len(x)
    out = {}
    for i in range(n):
        s = set()
        for j in range(n):
            if i == j:
                continue
            dx = x[i] - x[j]
            if period_x > 0:
                dx -= period_x * round(dx / period_x)
            if dx * dx + (y[i] - y[j]) ** 2 < radius * radius:
                s.add(j)
        out[i] = s
    return out


def morris_beta(xi, yi, xj, yj, nxj, nyj, dj, beta_max, dmin):
    if dj <= 0:
        return 1.0
    di = -((xi - xj) * nxj + (yi - yj) * nyj) - dj
    if di < dmin:
        return beta_max
    return min(beta_max, 1.0 + dj / di)


def rates(P, h, nu, kernel="quartic", beta_max=1.5, g=(0.0, 0.0), wall="morris", diffusion="none", delta=0.1,
          c=1.0, rho0=1.0, tensile="none"):
    """drho, ax, ay from the paper's eqs. (5) and (6) by double loop over all pairs, with the wall
    treatment ``wall`` and the density diffusion ``diffusion`` (hemosph.physics.rates' module docstring).

    P: dict of lists/arrays (x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall; for ``adami`` also
    ug, vg: the dummy velocity 2 v_w - v~ of the viscous term).

    Morris: a wall/ghost neighbour j enters the viscous term with beta (v_i - v_w,j); Adami with
    v_i - (ug_j, vg_j).  Diffusion, fluid-fluid pairs only (Molteni & Colagrossi 2009; Fourtakas et al.
    2019 with the hydrostatic density difference rho0 g . r_ij / c^2 removed):
        D_i = delta h c sum_j psi_ji . grad_i W_ij m_j/rho_j,
        psi_ji = 2 (rho_j - rho_i)^dyn (r_j - r_i)/(r^2 + 0.01 h^2)
    Tensile control ``sun2017`` (Sun et al. 2017): a fluid particle i with p_i < 0 takes the pressure
    bracket p_j/rho_j^2 - p_i/rho_i^2 instead of p_j/rho_j^2 + p_i/rho_i^2.
    """
    k = kernels.get(kernel)
    dw = k.dw_s.py_func
    n = len(P["x"])
    drho = [0.0] * n
    ax = [0.0] * n
    ay = [0.0] * n
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            rx, ry, r = _separation(P, i, j)
            if r >= k.q_max * h:
                continue
            gwx = dw(r, h) * rx / r
            gwy = dw(r, h) * ry / r
            fluid_i = P["kind"][i] == 0
            wall_j = P["kind"][j] in (1, 2)
            vx, vy = P["u"][i] - P["u"][j], P["v"][i] - P["v"][j]  # walls have u = v = 0
            if not fluid_i:  # walls, ghosts, buffers: continuity only
                if P["kind"][i] in (1, 2) and wall_j:
                    continue
                drho[i] += P["m"][j] * (vx * gwx + vy * gwy)
                continue
            if not wall_j:
                bx, by = vx, vy
            elif wall == "adami":
                bx, by = P["u"][i] - P["ug"][j], P["v"][i] - P["vg"][j]
            else:
                beta = morris_beta(P["x"][i], P["y"][i], P["x"][j], P["y"][j], P["nx"][j], P["ny"][j],
                                   P["dwall"][j], beta_max, 0.1 * h)
                bx, by = beta * (P["u"][i] - P["uw"][j]), beta * (P["v"][i] - P["vw"][j])
            drho[i] += P["m"][j] * (vx * gwx + vy * gwy)
            if diffusion != "none" and P["kind"][j] == 0:
                drho_ji = P["rho"][j] - P["rho"][i]
                if diffusion == "fourtakas":  # hydrostatic part: rho_H,j - rho_H,i = rho0 g . (r_j - r_i) / c^2
                    drho_ji -= rho0 * (g[0] * (-rx) + g[1] * (-ry)) / c**2
                psix = 2.0 * drho_ji * (-rx) / (r * r + 0.01 * h * h)
                psiy = 2.0 * drho_ji * (-ry) / (r * r + 0.01 * h * h)
                drho[i] += delta * h * c * (psix * gwx + psiy * gwy) * P["m"][j] / P["rho"][j]
            sign_i = -1.0 if (tensile == "sun2017" and P["p"][i] < 0) else 1.0
            pterm = sign_i * P["p"][i] / P["rho"][i] ** 2 + P["p"][j] / P["rho"][j] ** 2
            mu_i, mu_j = P["rho"][i] * nu, P["rho"][j] * nu
            visc = (mu_i + mu_j) * (rx * gwx + ry * gwy) / (P["rho"][i] * P["rho"][j] * (r * r + 0.01 * h * h))
            ax[i] += -P["m"][j] * pterm * gwx + P["m"][j] * visc * bx
            ay[i] += -P["m"][j] * pterm * gwy + P["m"][j] * visc * by
        if P["kind"][i] == 0:
            ax[i] += g[0]
            ay[i] += g[1]
    return drho, ax, ay


def wall_extrapolation(P, h, kernel="quartic", g=(0.0, 0.0), aw=None, rho0=1.0, c=1.0, p_ref=0.0):
    """Adami, Hu & Adams (2012) eqs. 22-28 for every wall/ghost particle w, by loops over all particles:

        p_w   = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf) / sum_f W_wf
        rho_w = rho0 + (p_w - p_ref) / c^2
        (ug, vg)_w = 2 v_w - sum_f v_f W_wf / sum_f W_wf

    over fluid particles f; without fluid neighbours p_ref, rho0 and v_w.  Returns {w: (p, rho, ug, vg)}.
    aw: {w: (awx, awy)} wall accelerations (default zero).
    """
    k = kernels.get(kernel)
    w = k.w_s.py_func
    out = {}
    for i in range(len(P["x"])):
        if P["kind"][i] not in (1, 2):
            continue
        a = (aw or {}).get(i, (0.0, 0.0))
        sw = sp = su = sv = 0.0
        for j in range(len(P["x"])):
            if P["kind"][j] in (1, 2):  # fluid and open-boundary buffers contribute
                continue
            rx, ry, r = _separation(P, i, j)
            if r >= k.q_max * h:
                continue
            wij = w(r, h)
            sw += wij
            sp += P["p"][j] * wij + ((g[0] - a[0]) * rx + (g[1] - a[1]) * ry) * P["rho"][j] * wij
            su += P["u"][j] * wij
            sv += P["v"][j] * wij
        if sw > 0:
            pw = sp / sw
            out[i] = (pw, rho0 + (pw - p_ref) / c**2, 2 * P["uw"][i] - su / sw, 2 * P["vw"][i] - sv / sw)
        else:
            out[i] = (p_ref, rho0, P["uw"][i], P["vw"][i])
    return out


def velocity_gradient(P, h, kernel="quartic", beta_max=1.5, wall="morris"):
    """Kernel-gradient-corrected velocity gradient of each fluid particle (hemosph.physics.rates' docstring;
    Bonet & Lok 1999) by double loop:

        L_i = [sum_j V_j (v_j - v_i) (x) grad_i W_ij] M_i^-1,   M_i = sum_j V_j (r_j - r_i) (x) grad_i W_ij

    with a wall/ghost neighbour's v_j - v_i = -beta (v_i - v_w,j) (Morris) or (ug_j, vg_j) - v_i (Adami).
    Returns four lists dudx, dudy, dvdx, dvdy (zero for non-fluid particles)."""
    k = kernels.get(kernel)
    dw = k.dw_s.py_func
    n = len(P["x"])
    out = [[0.0] * n for _ in range(4)]
    for i in range(n):
        if P["kind"][i] != 0:
            continue
        M = [[0.0, 0.0], [0.0, 0.0]]
        L = [[0.0, 0.0], [0.0, 0.0]]
        for j in range(n):
            if i == j:
                continue
            rx = P["x"][j] - P["x"][i]  # r_j - r_i
            ry = P["y"][j] - P["y"][i]
            r = math.hypot(rx, ry)
            if r >= k.q_max * h:
                continue
            gw = (-dw(r, h) * rx / r, -dw(r, h) * ry / r)  # grad_i W_ij
            vol = P["m"][j] / P["rho"][j]
            if P["kind"][j] not in (1, 2):
                dv = (P["u"][j] - P["u"][i], P["v"][j] - P["v"][i])
            elif wall == "adami":
                dv = (P["ug"][j] - P["u"][i], P["vg"][j] - P["v"][i])
            else:
                beta = morris_beta(P["x"][i], P["y"][i], P["x"][j], P["y"][j], P["nx"][j], P["ny"][j],
                                   P["dwall"][j], beta_max, 0.1 * h)
                dv = (-beta * (P["u"][i] - P["uw"][j]), -beta * (P["v"][i] - P["vw"][j]))
            for a in range(2):
                for b in range(2):
                    M[a][b] += vol * (rx, ry)[a] * gw[b]
                    L[a][b] += vol * dv[a] * gw[b]
        det = M[0][0] * M[1][1] - M[0][1] * M[1][0]
        if abs(det) < 1e-12:
            continue
        inv = [[M[1][1] / det, -M[0][1] / det], [-M[1][0] / det, M[0][0] / det]]
        for a in range(2):
            for b in range(2):
                out[2 * a + b][i] = L[a][0] * inv[0][b] + L[a][1] * inv[1][b]
    return out


def shifting_sums(P, h, kernel, w_dx, last, r_factor=0.2):
    """The particle-shifting sums of hemosph.physics.rates (``shifting=True``) for every fluid particle i, by loops
    over all particles (V_j = m_j / rho_j; ``last`` = (dx_j, dy_j) the previous step's shifts, zero for
    non-fluid j):

        grad C_i   = sum_j V_j [1 + R (W_ij / W(dx))^4] grad_i W_ij          (every neighbour; Lind et al. 2012)
        grad rho_i = sum_j V_j (rho_j - rho_i) grad_i W_ij                   (fluid neighbours)
        div d_i    = sum_j V_j (d_j - d_i) . grad_i W_ij                     (every neighbour)

    Returns a (5, n) list of lists: grad C x, y, grad rho x, y, div d (zero rows for non-fluid i)."""
    k = kernels.get(kernel)
    w, dw = k.w_s.py_func, k.dw_s.py_func
    n = len(P["x"])
    out = [[0.0] * n for _ in range(5)]
    for i in range(n):
        if P["kind"][i] != 0:
            continue
        for j in range(n):
            rx, ry, r = _separation(P, i, j)
            if i == j or r >= k.q_max * h:
                continue
            gwx, gwy = dw(r, h) * rx / r, dw(r, h) * ry / r
            vol = P["m"][j] / P["rho"][j]
            f = vol * (1.0 + r_factor * (w(r, h) / w_dx) ** 4)
            out[0][i] += f * gwx
            out[1][i] += f * gwy
            dj = (last[0][j], last[1][j]) if P["kind"][j] == 0 else (0.0, 0.0)
            if P["kind"][j] == 0:
                out[2][i] += vol * (P["rho"][j] - P["rho"][i]) * gwx
                out[3][i] += vol * (P["rho"][j] - P["rho"][i]) * gwy
            out[4][i] += vol * ((dj[0] - last[0][i]) * gwx + (dj[1] - last[1][i]) * gwy)
    return out


def mls_interpolate(xq, yq, x, y, vol, f, h, kernel="quartic"):
    """Linear moving-least-squares value and gradient of the field f at (xq, yq) from all points (x, y) of volume
    vol, straight from the formula (hemosph.physics.interpolate.interpolate): w_b = V_b W(|r_b - r|, h),
    p_b = (1, (x_b - x) / h, (y_b - y) / h), M = sum_b w_b p_b p_b^T, c = M^-1 sum_b w_b f_b p_b;
    value c_0, gradient (c_1, c_2) / h.  Returns (value, dfdx, dfdy)."""
    w_of = kernels.get(kernel).w_s.py_func
    M = [[0.0] * 3 for _ in range(3)]
    r = [0.0] * 3
    for b in range(len(x)):
        w = vol[b] * w_of(math.hypot(x[b] - xq, y[b] - yq), h)
        p = (1.0, (x[b] - xq) / h, (y[b] - yq) / h)
        for i in range(3):
            r[i] += w * f[b] * p[i]
            for j in range(3):
                M[i][j] += w * p[i] * p[j]
    c = _solve3(M, r)
    return c[0], c[1] / h, c[2] / h


def _solve3(M, r):
    """Gaussian elimination with partial pivoting of a 3 x 3 system."""
    A = [row[:] + [r[i]] for i, row in enumerate(M)]
    for k in range(3):
        piv = max(range(k, 3), key=lambda i: abs(A[i][k]))
        A[k], A[piv] = A[piv], A[k]
        for i in range(k + 1, 3):
            m = A[i][k] / A[k][k]
            for j in range(k, 4):
                A[i][j] -= m * A[k][j]
    c = [0.0] * 3
    for i in (2, 1, 0):
        c[i] = (A[i][3] - sum(A[i][j] * c[j] for j in range(i + 1, 3))) / A[i][i]
    return c
