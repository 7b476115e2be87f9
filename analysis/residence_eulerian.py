"""Eulerian residence time: the transport equation dT/dt + u . grad T = 1 on a grid, the cross-check of the
particles' ages.

Contract
--------
* :func:`solve` integrates dT/dt + u . grad T = 1 (Ghirelli & Leckner 2004; Esmaily-Moghadam et al. 2013 for
  cardiovascular flows) over [t0, t1] on the nodes of a :class:`analysis.ftle.GridVelocity`, semi-Lagrangian:
  T(x, t + dt) = T(x - dt u*, t) + dt, with the departure point x - dt u* from a midpoint (second-order) trace
  and T at it by bilinear interpolation.  A departure point outside the fluid (the velocity undefined there,
  or outside the grid) is fluid that has just come in: T = 0 there plus the part of dt spent inside, which
  makes the residence time zero at an inlet, as the particles' age is reset when they enter.  The initial
  field is ``T0`` (default: the fluid's age at t0, zero: everything counts from t0).  Masked nodes stay NaN.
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


def solve(velocity: GridVelocity, t0: float, t1: float, dt: float, T0: np.ndarray | None = None
          ) -> EulerianResidence:
    """dT/dt + u . grad T = 1 from t0 to t1 with steps of at most ``dt`` (see the module docstring)."""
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
        inflow = fluid & ~np.isfinite(Td)  # traced back out of the fluid: came in during this step
        Tn = Td + h
        if inflow.any():  # the departure point's share of the step that was inside: the midpoint trace's
            Tm = grid._space(T, xm, ym)  # half step, if the midpoint is still inside, else nothing
            Tn[inflow] = np.where(np.isfinite(Tm[inflow]), 0.5 * h, 0.0)
        T = np.where(fluid, Tn, np.nan)
        t += h
    return EulerianResidence(X, Y, T, t, n)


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
