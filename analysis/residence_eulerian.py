"""Eulerian residence time: the transport equation dT/dt + u . grad T = 1 on a grid, the cross-check of the
particles' ages.

Contract
--------
* :func:`solve` integrates dT/dt + u . grad T = 1 (Ghirelli & Leckner 2004; Esmaily-Moghadam et al. 2013 for
  cardiovascular flows) over [t0, t1] on the nodes of a :class:`analysis.ftle.GridVelocity`, semi-Lagrangian:
  T(x, t + dt) = T(x - dt u*, t) + dt, with the departure point x - dt u* from a midpoint (second-order) trace
  and T at it by bilinear interpolation.  A departure point outside the fluid (the velocity undefined there,
  or outside the grid) is fluid that has just come in: T = 0 there plus the part of dt spent inside, which
  makes the residence time zero at an inlet, as the particles' age is reset when they enter.  With ``inflow``
  (a boolean node mask, e.g. the nodes near the inlet: :func:`near_segments`) this reset applies only there;
  elsewhere a departure point outside the fluid is a trace that grazed a wall (the masked band next to it,
  where the bilinear interpolation is undefined) and T is the bilinear interpolation over the departure
  cell's fluid corners (weights renormalised), else the node's own T (no-slip: the fluid at a wall stays).
  The initial field is ``T0`` (default: the fluid's age at t0, zero: everything counts from t0).  Masked nodes
  stay NaN.
* :func:`compare_ages` samples the Eulerian T at the tracked particles sampled nearest to t and returns the
  per-particle difference against their own ``age`` with its RMS.
* Plain numpy; the store is read through :mod:`hemosph.io`.  Units SI: T in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.ftle import GridVelocity


@dataclass
class EulerianResidence:
    """T on the grid of ``velocity`` at time ``t`` (NaN outside the fluid), after ``steps`` steps."""

    X: np.ndarray
    Y: np.ndarray
    T: np.ndarray
    t: float
    steps: int


def solve(velocity: GridVelocity, t0: float, t1: float, dt: float, T0: np.ndarray | None = None,
          inflow: np.ndarray | None = None) -> EulerianResidence:
    """dT/dt + u . grad T = 1 from t0 to t1 with steps of at most ``dt`` (see the module docstring); ``inflow``:
    the nodes where a trace that leaves the fluid means fluid that came in (default: every node)."""
    if not (t1 > t0):
        raise ValueError("t1 must be > t0")
    if dt <= 0:
        raise ValueError("dt must be > 0")
    X, Y = np.meshgrid(velocity.x, velocity.y)
    n = int(np.ceil((t1 - t0) / dt - 1e-9))
    h = (t1 - t0) / n
    T = np.zeros(X.shape) if T0 is None else np.array(T0, dtype=np.float64)
    t = float(t0)
    for _ in range(n):
        u1, v1 = velocity(X, Y, t + h)
        fluid = np.isfinite(u1) & np.isfinite(v1)
        xm, ym = X - 0.5 * h * np.nan_to_num(u1), Y - 0.5 * h * np.nan_to_num(v1)
        um, vm = velocity(xm, ym, t + 0.5 * h)
        xd, yd = X - h * um, Y - h * vm
        grid = GridVelocity(velocity.x, velocity.y, np.array([0.0]), T[None], T[None])
        Td = grid._space(T, xd, yd)
        out = fluid & ~np.isfinite(Td)  # traced back out of the fluid
        came = out if inflow is None else out & inflow  # ... through an inflow: came in during this step
        Tn = Td + h
        if out.any():
            Tm = grid._space(T, xm, ym)
            # the departure point's share of the step that was inside: the midpoint trace's half step, if the
            # midpoint is still inside, else nothing
            Tn[came] = np.where(np.isfinite(Tm[came]), 0.5 * h, 0.0)
            wall = out & ~came  # grazed a wall: T of the departure cell's fluid corners, else at the node
            if wall.any():
                Tw = _bilinear_finite(velocity.x, velocity.y, T, xd[wall], yd[wall])
                Tw = np.where(np.isfinite(Tw), Tw, T[wall])
                Tn[wall] = np.where(np.isfinite(Tw), Tw, 0.0) + h
        T = np.where(fluid, Tn, np.nan)
        t += h
    return EulerianResidence(X, Y, T, t, n)


def _bilinear_finite(x, y, F, px, py) -> np.ndarray:
    """Bilinear interpolation of F at (px, py) over the finite corners of the cell only, the weights
    renormalised: ``sum_c w_c F_c / sum_c w_c`` (NaN where no corner is finite or the point is off the grid)."""
    fx = (px - x[0]) / (x[-1] - x[0]) * (x.size - 1)
    fy = (py - y[0]) / (y[-1] - y[0]) * (y.size - 1)
    on = (fx >= 0) & (fx <= x.size - 1) & (fy >= 0) & (fy <= y.size - 1)
    i = np.clip(np.floor(np.nan_to_num(fx)).astype(np.int64), 0, x.size - 2)
    j = np.clip(np.floor(np.nan_to_num(fy)).astype(np.int64), 0, y.size - 2)
    a, b = fx - i, fy - j
    num = np.zeros(px.shape)
    den = np.zeros(px.shape)
    for w, Fc in (((1 - a) * (1 - b), F[j, i]), (a * (1 - b), F[j, i + 1]), ((1 - a) * b, F[j + 1, i]),
                  (a * b, F[j + 1, i + 1])):
        ok = np.isfinite(Fc)
        num += np.where(ok, w * np.nan_to_num(Fc), 0.0)
        den += np.where(ok, w, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(on & (den > 1e-12), num / den, np.nan)


def near_segments(X: np.ndarray, Y: np.ndarray, segments, distance: float) -> np.ndarray:
    """Nodes within ``distance`` of any of ``segments`` (each ``[[x0, y0], [x1, y1]]``, m): the Euclidean
    distance to the segment, ``|p - (a + clip(((p - a) . (b - a)) / |b - a|^2, 0, 1) (b - a))|``."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    near = np.zeros(X.shape, bool)
    for seg in segments:
        a, b = np.asarray(seg, float)[0], np.asarray(seg, float)[1]
        d = b - a
        L2 = float(d @ d) or 1.0
        s = np.clip(((X - a[0]) * d[0] + (Y - a[1]) * d[1]) / L2, 0.0, 1.0)
        near |= np.hypot(X - a[0] - s * d[0], Y - a[1] - s * d[1]) <= distance
    return near


def compare_ages(store, result: EulerianResidence, t: float | None = None):
    """(DataFrame of id, x, y, age, T_euler, diff = T_euler - age for the tracked particles sampled nearest to
    ``t`` (default ``result.t``) where T is defined, RMS of diff in s).  The ages are the solver's own (the
    samples' ``age`` column, accumulated at every step and reset at an inlet)."""
    t = result.t if t is None else float(t)
    times = np.unique(store.samples(columns=["t"])["t"].to_numpy())
    if times.size == 0:
        raise ValueError(f"store {store.path} has no samples: the ages come from tracked particles "
                         "(set tracking.select)")
    ts = float(times[np.argmin(np.abs(times - t))])
    df = store.samples(columns=["id", "t", "x", "y", "age"], filters=[("t", "==", ts)])
    g = GridVelocity(result.X[0], result.Y[:, 0], np.array([0.0]), result.T[None], result.T[None])
    df = df.assign(T_euler=g._space(result.T, df["x"].to_numpy(), df["y"].to_numpy()))
    df = df[np.isfinite(df["T_euler"])].reset_index(drop=True)
    df["diff"] = df["T_euler"] - df["age"]
    rms = float(np.sqrt(np.mean(df["diff"] ** 2))) if len(df) else float("nan")
    return df, rms
