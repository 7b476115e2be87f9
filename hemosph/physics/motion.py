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
* :class:`Rotation`: x = c + R(theta(t)) (X - c), theta(t) = Omega S(t) (a rotating cylinder);
* :class:`LVContraction`: the beating left ventricle, a tapered affine contraction below a fixed base
  driven by the cardiac cycle's contraction c(t) (:mod:`hemosph.config.cardiac`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hemosph.config.cardiac import contraction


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


def taper_weight(Y, base_y: float, depth: float):
    """w(Y) = sin^2((pi/2) min(1, (y_b - Y) / depth)) below the base y_b, 0 on and above it: C^1 in Y, 0 at
    the base (the annulus keeps its width), 1 from ``depth`` below it."""
    q = np.clip((base_y - np.asarray(Y, float)) / depth, 0.0, 1.0)
    return np.sin(0.5 * np.pi * q) ** 2


@dataclass(frozen=True)
class LVContraction:
    """The beating left ventricle in the frame of its base (the line y = y_b, fixed; the apex moves towards
    it).  Below the base, with e(t) in [0, 1] the contraction's extent (0 at end diastole, 1 at end systole),

        x = x_c + (X - x_c) (1 - k_s e w(Y)),     y = y_b + (Y - y_b) (1 - k_l e),

    k_l = ``long_axis`` (long-axis shortening at end systole, about 15 % in healthy adults: Carlhall et
    al. 2004, Am J Physiol Heart Circ Physiol 287:H1475), k_s the short-axis shortening (25-45 % fractional
    shortening: ASE/EACVI chamber quantification, Lang et al. 2015), tapered by :func:`taper_weight` w(Y)
    so that the annulus keeps its width (the valves stay open at their widths); on and above the base x =
    X.  J = (1 - k_l e)(1 - k_s e w(Y)) (dy/dX = 0), so the chamber's area is A_ED g(e), g(e) = (1 - k_l e)
    (1 - k_s W e) with W = the mean of w over the end-diastolic chamber.  The scene gives the area fraction
    EF ejected per beat; k_s = (1 - (1 - EF)/(1 - k_l)) / W makes g(1) = 1 - EF, and e(t) solves
    g(e) = 1 - EF c(t) for the cycle's contraction c (:func:`hemosph.config.cardiac.contraction`):
    A(t) = A_ED (1 - EF c(t)), dA/dt = -A_ED EF dc/dt.  de/dt = -EF c' / g'(e) and d^2e/dt^2 =
    (-EF c'' - g''(e) (de/dt)^2) / g'(e).  In the base's frame the base's real descent (~1-1.5 cm per beat)
    becomes the apex's rise; the frame's acceleration (a few m/s^2 at most) is not applied as a body force.
    """

    cycle: object  # the scene's [motion] table (hemosph.config.scene.Motion)
    x_c: float
    base_y: float
    area_ed: float  # A_ED, m^2
    w_mean: float  # W

    @property
    def k_l(self) -> float:
        return self.cycle.long_axis

    @property
    def k_s(self) -> float:
        ef = self.cycle.ejection_fraction
        return (1.0 - (1.0 - ef) / (1.0 - self.k_l)) / self.w_mean

    def extent(self, t: float) -> tuple[float, float, float]:
        """(e, de/dt, d^2e/dt^2) at t."""
        ef = self.cycle.ejection_fraction
        c, dc, ddc = contraction(self.cycle, t)
        kl, k = self.k_l, self.k_s * self.w_mean
        b = kl + k
        e = 2.0 * ef * c / (b + math.sqrt(max(b * b - 4.0 * kl * k * ef * c, 0.0)))
        g1 = -b + 2.0 * kl * k * e
        de = -ef * dc / g1
        dde = (-ef * ddc - 2.0 * kl * k * de * de) / g1
        return e, de, dde

    def area(self, t: float) -> float:
        """A(t) = A_ED (1 - EF c(t)), m^2."""
        return self.area_ed * (1.0 - self.cycle.ejection_fraction * contraction(self.cycle, t)[0])

    def area_rate(self, t: float) -> float:
        """dA/dt = -A_ED EF dc/dt, m^2/s."""
        return -self.area_ed * self.cycle.ejection_fraction * contraction(self.cycle, t)[1]

    def state(self, X, Y, t):
        e, de, dde = self.extent(t)
        below = Y < self.base_y
        w = taper_weight(Y, self.base_y, self.cycle.taper)
        rx = X - self.x_c
        ry = np.where(below, Y - self.base_y, 0.0)
        ks, kl = self.k_s * w, self.k_l * below
        x = self.x_c + rx * (1.0 - ks * e)
        y = self.base_y + ry * (1.0 - kl * e) + np.where(below, 0.0, Y - self.base_y)
        return (x, y, -rx * ks * de, -ry * kl * de, -rx * ks * dde, -ry * kl * dde,
                (1.0 - kl * e) * (1.0 - ks * e))


@dataclass(frozen=True)
class Chamber:
    """The area a beating chamber's fluid fills: the wall surface's area less the band between the wall
    particles and the no-slip surface.

    The vessel layout puts wall particles on the outline and the fluid from one spacing inside it, so with
    Adami's dummies the no-slip surface lies dx/2 inside the outline (:mod:`hemosph.physics.walls`).  For a
    simple closed curve of area A and perimeter P, the parallel curve at distance s inside encloses
    A - P s + pi s^2 (Steiner's formula; for a polygon with convex and concave corners the corners' terms
    differ at O(s^2)), so the chamber is

        A_c(t) = A(t) - P(t) dx/2 + pi dx^2/4,

    with A(t), P(t) the area and perimeter of the outline mapped by the motion at t (``outline`` in the
    reference configuration, the openings' edges included: a shut valve is a wall of the base, an open one
    the plane its buffer starts from).  ``rate(t)`` = dA_c/dt by a central difference over +-1e-5 s (the
    motion is smooth; its area's own rate is analytic, the perimeter's is not)."""

    motion: object
    outline: np.ndarray  # (N, 2), reference configuration
    dx: float

    def _ap(self, t: float) -> tuple[float, float]:
        x, y = self.motion.state(self.outline[:, 0], self.outline[:, 1], t)[:2]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        return 0.5 * abs(float(np.sum(x * yn - xn * y))), float(np.sum(np.hypot(xn - x, yn - y)))

    def area(self, t: float) -> float:
        """A_c(t), m^2."""
        a, p = self._ap(t)
        return a - 0.5 * p * self.dx + 0.25 * math.pi * self.dx * self.dx

    def rate(self, t: float) -> float:
        """dA_c/dt, m^2/s."""
        e = 1e-5
        return (self.area(t + e) - self.area(t - e)) / (2 * e)
