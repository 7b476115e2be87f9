"""Diagnostics and guards: energies, density variation, penetration, non-finite values, clumping.

Contract: :func:`guard_scan` returns in one pass over the fluid particles the quantities every guard
needs (non-finite index, max |rho - rho0|/rho0 and where, penetration index, kinetic energy);
:func:`closest_fluid_pair` the closest two fluid particles from the neighbour list (the clumping
guard, ``guards.min_pair_distance`` in units of dx); the solver turns a tripped guard into
:class:`Unstable` with step, time, particle id, guard and a hint (:data:`HINTS`).  Guards run every
``guards.check_every`` steps; their cost is measured in benchmarks/results/guards_cost.md.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics._numba import jit, pjit, pjit_light, prange

GIERSIEPEN_ALPHA = 2.416  # Giersiepen et al. (1990): HI = C tau^alpha t^beta, tau in Pa, t in s
GIERSIEPEN_BETA = 0.785
GIERSIEPEN_EXPONENT = GIERSIEPEN_ALPHA / GIERSIEPEN_BETA


class Unstable(RuntimeError):
    """The run went unstable and was stopped by a guard (see the message)."""

    def __init__(self, guard, step, t, pid, detail, hint):
        self.guard, self.step, self.t, self.pid = guard, step, t, pid
        super().__init__(
            f"run stopped by guard '{guard}' at step {step}, t = {t:.6g} s, particle id {pid}: {detail}. "
            f"Hint: {hint}"
        )


HINTS = {
    "non_finite": "the time step is too large for the sound speed or forces; lower numerics.cfl "
                  "or numerics.force_factor, or raise numerics.c_factor less aggressively",
    "density": "the flow is too compressible: raise numerics.c_factor (c / U_max) or lower numerics.cfl",
    "penetration": "particles crossed a wall: refine numerics.dx, lower numerics.cfl, or raise c_factor",
    "spread": "particles flew far outside the domain between two guard checks (the run blew up): lower "
              "numerics.cfl or numerics.force_factor, or check guards.check_every",
    "clumping": "particles pair up or clump (tensile instability where the pressure is negative, or a too "
                "large time step): raise numerics.background_pressure so that the pressure stays positive, "
                "add numerics.density_diffusion = molteni, use numerics.kernel = wendland_c2 (no pairing), "
                "or lower numerics.cfl",
}


@jit
def guard_scan(x, y, u, v, rho, m, kind, rho0, xlo, xhi, ylo, yhi, check_box):
    """One pass: (first non-finite index, max |rho-rho0|/rho0, its index, first index outside the box,
    kinetic energy sum 1/2 m |v|^2 over fluid).  -1 means none."""
    bad = -1
    out = -1
    dmax = 0.0
    imax = -1
    ke = 0.0
    for i in range(x.shape[0]):
        if kind[i] != FLUID:
            if not np.isfinite(rho[i]) and bad < 0:
                bad = i
            continue
        s = x[i] + y[i] + u[i] + v[i] + rho[i]
        if not np.isfinite(s):
            if bad < 0:
                bad = i
            continue
        d = abs(rho[i] - rho0) / rho0
        if d > dmax:
            dmax = d
            imax = i
        if check_box and out < 0:
            if x[i] < xlo or x[i] > xhi or y[i] < ylo or y[i] > yhi:
                out = i
        ke += 0.5 * m[i] * (u[i] * u[i] + v[i] * v[i])
    return bad, dmax, imax, out, ke


@pjit
def _closest_neighbour(x, y, kind, offset, index, period_x, d2min, jmin):
    """Gather form: for each fluid i, the squared distance to its closest fluid neighbour j > i."""
    for i in prange(x.shape[0]):
        best = np.inf
        bj = -1
        if kind[i] == FLUID:
            for k in range(offset[i], offset[i + 1]):
                j = index[k]
                if j <= i or kind[j] != FLUID:
                    continue
                ddx = x[i] - x[j]
                if period_x > 0.0:
                    ddx -= period_x * np.rint(ddx / period_x)
                ddy = y[i] - y[j]
                r2 = ddx * ddx + ddy * ddy
                if r2 < best:
                    best = r2
                    bj = j
        d2min[i] = best
        jmin[i] = bj


def closest_fluid_pair(x, y, kind, offset, index, period_x):
    """(d, i, j): the smallest distance min_{i != j fluid} |r_i - r_j| over the (symmetric) neighbour
    lists, and the two slots; (inf, -1, -1) without a fluid pair.  The clumping measure: a regular
    lattice gives d = dx, pairing/tensile instability d -> 0.  Parallel, same result for any thread count."""
    n = x.shape[0]
    d2 = np.empty(n)
    jm = np.empty(n, np.int64)
    _closest_neighbour(x, y, kind, offset, index, period_x, d2, jm)
    if n == 0:
        return np.inf, -1, -1
    i = int(np.argmin(d2))
    if not np.isfinite(d2[i]):
        return np.inf, -1, -1
    return float(np.sqrt(d2[i])), i, int(jm[i])


@jit
def outside_region(x, y, kind, mask, x0, y0, cell):
    """First fluid particle whose raster cell is not in the allowed region (-1: none)."""
    ny, nx = mask.shape
    for i in range(x.shape[0]):
        if kind[i] != FLUID:
            continue
        ix = int((x[i] - x0) / cell)
        iy = int((y[i] - y0) / cell)
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny or mask[iy, ix] == 0:
            return i
    return -1


def accumulate_shear(kind, dudx, dudy, dvdx, dvdy, mu, dt, exponent, thr1, thr2,
                     tau, omega, sacc, dose, above1, above2, work=None):
    """tau = mu sqrt(2 D':D') with D' = D - (tr D / 2) I the traceless (deviatoric) part of the strain rate
    D = (grad u + grad u^T) / 2, in 2-D tau = mu sqrt((du/dx - dv/dy)^2 + (du/dy + dv/dx)^2): the maximum shear
    stress of the Newtonian viscous stress 2 mu D' (Batchelor 1967, sec. 3.3), = Bludszuweit's scalar stress;
    von Mises is sqrt(3) tau.  The trace (the dilatation of the weakly compressible solver, zero in the
    incompressible fluid it models) carries no shear and is left out: with it, the density noise of the
    particles read as stress (issue 25; validation/shear_noise).  omega = dv/dx - du/dy, and the along-path
    integrals with the
    solver's step: sacc += tau dt, dose += tau^(alpha/beta) dt (Grigioni et al. 2005 accumulation of
    Giersiepen et al. 1990), above_k += dt where tau > threshold_k; fluid particles (kind 0) only.

    The power tau^(alpha/beta) is numpy's (``np.power`` over the whole array, into ``work`` when
    given): numpy evaluates it with SIMD instructions where the CPU has them (AVX-512: 16 us for 6,400
    values against 77 us for the scalar libm call inside a compiled loop; within 1 ulp of it), and it
    was half the cost of this function (benchmarks/results/recording_overhead.md)."""
    _stress(kind, dudx, dudy, dvdx, dvdy, mu, dt, thr1, thr2, tau, omega, sacc, above1, above2)
    _add_dose(kind, np.power(tau, exponent, out=work), dt, dose)


@pjit_light
def _stress(kind, dudx, dudy, dvdx, dvdy, mu, dt, thr1, thr2, tau, omega, sacc, above1, above2):
    """tau, omega, sacc and the time above the thresholds of :func:`accumulate_shear`."""
    for i in prange(kind.shape[0]):
        if kind[i] != FLUID:
            continue
        a = dudx[i] - dvdy[i]  # 2 D'_xx of the traceless strain rate; D'_yy = -D'_xx
        b = dudy[i] + dvdx[i]  # 2 D'_xy
        t = mu * np.sqrt(a * a + b * b)  # mu sqrt(2 D':D')
        tau[i] = t
        omega[i] = dvdx[i] - dudy[i]
        sacc[i] += t * dt
        if t > thr1:
            above1[i] += dt
        if t > thr2:
            above2[i] += dt


@pjit_light
def _add_dose(kind, tau_pow, dt, dose):
    """dose += tau^(alpha/beta) dt for the fluid particles (``tau_pow`` holds the power)."""
    for i in prange(kind.shape[0]):
        if kind[i] == FLUID:
            dose[i] += tau_pow[i] * dt
