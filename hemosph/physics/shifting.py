"""Fickian particle shifting: a small displacement of each fluid particle down its concentration gradient
after every step, which keeps the particle distribution regular where the Lagrangian motion alone lets
particles pair up (clumping under the lid of the cavity, validation/stability).

Contract: :func:`shift` moves fluid particles (kind 0) only, in place, by

    d_a = - D_a grad C_a,   D_a = A h |v_a| dt,   |d_a| <= cap        (Lind et al. 2012; Skillen et al. 2013)

with the sums of the corrector's rates pass (:mod:`hemosph.physics.rates`, ``shifting=True``): grad C_a =
sum_b V_b [1 + R (W_ab/W(dx))^4] grad_a W_ab, the density gradient and the divergence of the previous
step's shift.  A shift moves a particle relative to the flow, which the continuity equation does not see,
so the density is corrected in update form (the terms of Sun et al. 2019's consistent delta+-SPH):

    rho_a <- rho_a (1 - div d^{n-1}_a) + d_a . grad rho_a

the first term for the volume the previous step's shifts opened or closed around a (without it the mean
density of a closed cavity drifts by ~0.1 % per L/U: the fluid is shifted towards the walls and the pressure
pushes it back), the second a Taylor step of the density to the new position.  Velocity is not
re-interpolated (|d| is O(h |v| dt |grad C|), a small fraction of the step's own displacement); mass is
unchanged.  ``numerics.shift_velocity = "taylor"`` re-interpolates it, :func:`correct_velocity`:

    v_a <- v_a + (d_a . grad) v_a

with the corrected velocity gradient grad v_a = L_a M_a^-1 of the corrector's rates pass (Bonet & Lok 1999, the
``gradient=True`` variant of :mod:`hemosph.physics.rates`), the first-order Taylor step of the velocity to the
shifted position, exact for a linear velocity field (the velocity counterpart of the density step above; Xu et
al. 2009, Lind et al. 2012, Sun et al. 2019's delta+-SPH).  Without it a shifted particle carries its old
velocity to a new place: the momentum is transported with v + d/dt but sees only v in the advection, the
consistency term of the transport-velocity formulation (Adami et al. 2013) left out.  A shifted particle no
longer follows the flow exactly, so shifting is off by default
(``numerics.shifting = "none"``) and on only in scenes whose particles are not read as material paths (the
cavity, geometries/cavity.toml).  :func:`shift` returns the largest |d_a| (m)
and writes d into ``last`` for the next step; :func:`correct_velocity` reads it from there.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics._numba import jit


@jit
def shift(x, y, u, v, rho, kind, sums, last, h, dt, coefficient, cap):
    """d_a = -A h |v_a| dt grad C_a (|d_a| <= cap) and the density corrections above; returns max |d_a|."""
    big = 0.0
    for i in range(x.shape[0]):
        if kind[i] != FLUID:
            last[0, i] = 0.0
            last[1, i] = 0.0
            continue
        d = coefficient * h * np.sqrt(u[i] * u[i] + v[i] * v[i]) * dt
        sx = -d * sums[0, i]
        sy = -d * sums[1, i]
        s = np.sqrt(sx * sx + sy * sy)
        if s > cap:
            sx *= cap / s
            sy *= cap / s
            s = cap
        x[i] += sx
        y[i] += sy
        rho[i] += -rho[i] * sums[4, i] + sx * sums[2, i] + sy * sums[3, i]
        last[0, i] = sx
        last[1, i] = sy
        if s > big:
            big = s
    return big


@jit
def correct_velocity(u, v, kind, last, dudx, dudy, dvdx, dvdy):
    """v_a += (d_a . grad) v_a for the fluid particles (kind 0), d_a = ``last`` (the shift :func:`shift` just made),
    grad v_a = (dudx, dudy; dvdx, dvdy) (the corrected gradient of the corrector's rates pass); returns the largest
    |delta v_a|."""
    big = 0.0
    for i in range(u.shape[0]):
        if kind[i] != FLUID:
            continue
        sx = last[0, i]
        sy = last[1, i]
        du = sx * dudx[i] + sy * dudy[i]
        dv = sx * dvdx[i] + sy * dvdy[i]
        u[i] += du
        v[i] += dv
        s = du * du + dv * dv
        if s > big:
            big = s
    return np.sqrt(big)
