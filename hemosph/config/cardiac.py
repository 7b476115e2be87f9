"""The cardiac cycle of a beating ventricle: its phases and the normalised contraction c(t).

Contract
--------
A cycle of length T starts at end diastole and runs through six phases, each a duration in the scene's
``[motion]`` table (their sum must be T):

    isovolumic contraction (ivc) | ejection | isovolumic relaxation (ivr) | E filling | diastasis | A filling

The cycle's clock starts after ``motion.settle`` seconds of rest (walls still, both valves shut), in which
the fluid relaxes from its lattice into equilibrium with the walls (about 0.5 % of its volume at 1 mm,
measured on ``lv_beating``), so that the first contraction starts from a settled chamber; t_c = t - settle.

``contraction(m, t) -> (c, dc/dt, d^2c/dt^2)`` gives the normalised contraction, 0 at end diastole and 1 at
end systole, so that the chamber's area is A(t) = A_ED (1 - EF c(t)) with EF = ``motion.ejection_fraction``
(the area fraction ejected per beat):

    ivc, A-end:   c = 0                     ejection:  c = B(tau)
    ivr:          c = 1                     E filling: c = 1 - f_E B(tau)
    diastasis:    c = 1 - f_E               A filling: c = (1 - f_E) (1 - B(tau))

with tau the phase's own time over its duration and B(tau) = tau - sin(2 pi tau) / (2 pi), whose rate
B' = 1 - cos(2 pi tau) = 2 sin^2(pi tau) vanishes at both ends (the flow of each phase is a sin^2 pulse):
c is C^1 everywhere (zero area rate at every valve switch, so that a weakly compressible solver sees no
water hammer) and the E wave carries the fraction f_E = ``motion.e_fraction`` of the filling.  The valves:
the mitral (inlet) is open in E filling, diastasis and A filling, the aortic (outlet) in ejection; both
are closed in the isovolumic phases.  :func:`valve_open` says which at t.  Pure Python, no geometry: the
kinematics that turns c into wall positions is :class:`hemosph.physics.motion.LVContraction`.
"""

from __future__ import annotations

import math

PHASES = ("ivc", "ejection", "ivr", "e_wave", "diastasis", "a_wave")


def cycle_start(m, k: int) -> float:
    """The start (end diastole) of cycle k = 0, 1, ..., s."""
    return m.settle + k * m.period


def phase_bounds(m) -> list[tuple[str, float, float]]:
    """(name, start, end) of each phase within one cycle, from the cycle's start, s."""
    out, t = [], 0.0
    for name in PHASES:
        d = float(getattr(m, name))
        out.append((name, t, t + d))
        t += d
    return out


def _b(tau: float) -> tuple[float, float, float]:
    """B(tau) = tau - sin(2 pi tau)/(2 pi) and its first two derivatives in tau."""
    w = 2.0 * math.pi
    return tau - math.sin(w * tau) / w, 1.0 - math.cos(w * tau), w * math.sin(w * tau)


def contraction(m, t: float) -> tuple[float, float, float]:
    """(c, dc/dt, d^2c/dt^2) at time t (periodic with m.period after m.settle; see the module docstring)."""
    if t < m.settle:
        return 0.0, 0.0, 0.0
    tc = (t - m.settle) % m.period
    fe = m.e_fraction
    for name, t0, t1 in phase_bounds(m):
        if tc < t1 or name == "a_wave":
            d = t1 - t0
            tau = min(max((tc - t0) / d, 0.0), 1.0)
            b, db, ddb = _b(tau)
            if name == "ivc":
                return 0.0, 0.0, 0.0
            if name == "ejection":
                return b, db / d, ddb / d**2
            if name == "ivr":
                return 1.0, 0.0, 0.0
            if name == "e_wave":
                return 1.0 - fe * b, -fe * db / d, -fe * ddb / d**2
            if name == "diastasis":
                return 1.0 - fe, 0.0, 0.0
            return (1.0 - fe) * (1.0 - b), -(1.0 - fe) * db / d, -(1.0 - fe) * ddb / d**2
    raise AssertionError("unreachable")


def valve_open(m, which: str, t: float) -> bool:
    """Whether the ``"mitral"`` (inlet) or ``"aortic"`` (outlet) valve is open at t.  A phase's start opens
    its valve and its end closes it (at those instants the area rate is zero)."""
    if t < m.settle:
        return False
    tc = (t - m.settle) % m.period
    for name, t0, t1 in phase_bounds(m):
        if t0 <= tc < t1:
            if which == "mitral":
                return name in ("e_wave", "diastasis", "a_wave")
            return name == "ejection"
    return False


def switch_times(m, t_end: float) -> list[tuple[float, str, bool]]:
    """(t, valve, opens) of every valve switch in [0, t_end], in time order."""
    out = []
    n = int(math.ceil(t_end / m.period)) + 1
    bounds = {name: (t0, t1) for name, t0, t1 in phase_bounds(m)}
    for k in range(n):
        base = m.settle + k * m.period
        for t, valve, opens in ((bounds["ejection"][0], "aortic", True), (bounds["ejection"][1], "aortic", False),
                                (bounds["e_wave"][0], "mitral", True), (bounds["a_wave"][1], "mitral", False)):
            if base + t <= t_end:
                out.append((base + t, valve, opens))
    return sorted(out)
