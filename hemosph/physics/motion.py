"""Prescribed wall motions: x_w(t) of a wall particle from its reference position X, with the analytic
velocity and acceleration.

Contract
--------
A motion is an object with ``state(X, Y, t) -> (x, y, u, v, a_x, a_y, J)`` for reference positions (X, Y)
(float64 arrays) at time t: the positions x_w(X, t), the velocity dx_w/dt, the acceleration d^2x_w/dt^2 and
the area ratio J = det(dx_w/dX) (1 for rigid motions), by which a wall particle's volume (and so its mass,
the Adami dummies' density being extrapolated) follows a deforming wall.  Everything is analytic: no time
integration, so a wall is where its law says at every stage of a step and after a restore.  Pure numpy
(called a few times per step on the wall particles only).

The laws here (each C^1 in time from rest when ``t_ramp`` > 0, so that a weakly compressible fluid sees
no impulsive start):

* :class:`Oscillation`: x = X + a sin(omega t) (Stokes' second problem: a wall oscillating in its plane);
* :class:`Translation`: x = X + V S(t) e, S(t) = int_0^t s, the ramp s of :func:`smooth_ramp` (a piston);
* :class:`Rotation`: x = c + R(theta(t)) (X - c), theta(t) = Omega S(t) (a rotating cylinder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def smooth_ramp(t: float, t_ramp: float) -> tuple[float, float, float]:
    """(s, ds/dt, S) of the C^1 ramp s(t) = (1 - cos(pi t / t_r)) / 2 for 0 <= t < t_r, 1 after (0 before),
    and its integral S(t) = int_0^t s = t/2 - t_r/(2 pi) sin(pi t/t_r) (t < t_r), t - t_r/2 (t >= t_r).
    ``t_ramp`` <= 0: an impulsive start, s = 1, S = t."""
    if t_ramp <= 0.0:
        return 1.0, 0.0, t
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= t_ramp:
        return 1.0, 0.0, t - 0.5 * t_ramp
    w = math.pi / t_ramp
    return 0.5 * (1.0 - math.cos(w * t)), 0.5 * w * math.sin(w * t), 0.5 * t - math.sin(w * t) / (2.0 * w)


@dataclass(frozen=True)
class Oscillation:
    """x = X + a sin(omega t), u = a omega cos(omega t), a_w = -a omega^2 sin(omega t) for the amplitude
    vector a = (ax, ay) (Stokes 1851, the oscillating plate: u_w = U cos(omega t) with U = |a| omega)."""

    ax: float
    ay: float
    omega: float

    def state(self, X, Y, t):
        s, c = math.sin(self.omega * t), math.cos(self.omega * t)
        w, w2 = self.omega, self.omega * self.omega
        one = np.ones_like(X)
        return (X + self.ax * s, Y + self.ay * s, self.ax * w * c * one, self.ay * w * c * one,
                -self.ax * w2 * s * one, -self.ay * w2 * s * one, one)


@dataclass(frozen=True)
class Translation:
    """x = X + (Vx, Vy) S(t), u = (Vx, Vy) s(t), a_w = (Vx, Vy) ds/dt with the ramp of :func:`smooth_ramp`
    (a rigid piston; a constant velocity after ``t_ramp``)."""

    vx: float
    vy: float
    t_ramp: float = 0.0

    def state(self, X, Y, t):
        s, ds, S = smooth_ramp(t, self.t_ramp)
        one = np.ones_like(X)
        return (X + self.vx * S, Y + self.vy * S, self.vx * s * one, self.vy * s * one, self.vx * ds * one,
                self.vy * ds * one, one)


@dataclass(frozen=True)
class Rotation:
    """Rigid rotation about c = (cx, cy) by theta(t) = Omega S(t) (counter-clockwise for Omega > 0):
    x = c + R(theta) (X - c), u = omega e_z x (x - c), a_w = -omega^2 (x - c) + (d omega/dt) e_z x (x - c)
    with omega = Omega s(t) (:func:`smooth_ramp`)."""

    cx: float
    cy: float
    omega: float
    t_ramp: float = 0.0

    def state(self, X, Y, t):
        s, ds, S = smooth_ramp(t, self.t_ramp)
        th = self.omega * S
        w, dw = self.omega * s, self.omega * ds
        ct, st = math.cos(th), math.sin(th)
        rx, ry = X - self.cx, Y - self.cy
        qx, qy = ct * rx - st * ry, st * rx + ct * ry
        return (self.cx + qx, self.cy + qy, -w * qy, w * qx, -w * w * qx - dw * qy, -w * w * qy + dw * qx,
                np.ones_like(X))
