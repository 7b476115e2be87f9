"""Finite-time Lyapunov exponents (FTLE) and their ridges (Lagrangian coherent structures).

Contract
--------
* :class:`GridVelocity` is a velocity field u(x, y, t) given on a regular grid at a sequence of times:
  bilinear in space, linear in time, NaN outside the fluid (masked nodes).  :meth:`GridVelocity.from_store`
  builds it from a store's frames (SPH interpolation of each frame onto the grid, :func:`analysis.fields.to_grid`).
* :func:`flow_map` advects a grid of seeds from t0 over the signed time T (T < 0: backward) with the classical
  fourth-order Runge-Kutta scheme at a fixed step; a seed whose velocity becomes undefined (it left the fluid)
  stops where it was and is flagged.
* :func:`ftle` is the exponent of the flow map's right Cauchy-Green tensor:
  ``sigma = ln(lambda_max(C)) / (2 |T|)``, ``C = F^T F``, ``F = d phi_t0^T / d x0`` by central differences on the
  seed grid (Haller 2001; Shadden, Lekien & Marsden 2005, eq. 9).  Forward time (T > 0) gives repelling
  structures, backward time (T < 0) attracting ones.  NaN where the stencil touches a seed that left the fluid.
* :func:`ridges` marks second-derivative ridges of a field (Shadden et al. 2005, sec. 4.1; Eberly 1996): nodes
  where the field is at least the ``quantile``-th value, the Hessian's smallest eigenvalue is negative, and the
  field is a maximum along the corresponding eigenvector (checked against bilinear samples one node away).
* Plain numpy and scipy; the store pieces read through :mod:`hemosph.io` only.  Units SI; sigma in 1/s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Velocity = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]


@dataclass
class GridVelocity:
    """u(x, y, t) on a regular grid: ``x`` (nx,), ``y`` (ny,) increasing, ``t`` (nt,) increasing, ``U`` and ``V``
    of shape (nt, ny, nx), NaN where the grid is outside the fluid.  Bilinear in space, linear in time; outside
    the grid or the time range, and in a cell with a masked corner of nonzero weight, the velocity is NaN."""

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    U: np.ndarray
    V: np.ndarray

    def __post_init__(self):
        self.x, self.y, self.t = (np.asarray(a, dtype=np.float64) for a in (self.x, self.y, self.t))
        self.U = np.asarray(self.U, dtype=np.float64)
        self.V = np.asarray(self.V, dtype=np.float64)
        shape = (self.t.size, self.y.size, self.x.size)
        if self.U.shape != shape or self.V.shape != shape:
            raise ValueError(f"U and V must have shape (nt, ny, nx) = {shape}, got {self.U.shape}, {self.V.shape}")
        if self.x.size < 2 or self.y.size < 2:
            raise ValueError("the grid needs at least 2 nodes in x and in y")

    def _space(self, F: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        fx = (px - self.x[0]) / (self.x[-1] - self.x[0]) * (self.x.size - 1)
        fy = (py - self.y[0]) / (self.y[-1] - self.y[0]) * (self.y.size - 1)
        inside = (fx >= 0) & (fx <= self.x.size - 1) & (fy >= 0) & (fy <= self.y.size - 1)
        i = np.clip(np.floor(np.nan_to_num(fx)).astype(np.int64), 0, self.x.size - 2)
        j = np.clip(np.floor(np.nan_to_num(fy)).astype(np.int64), 0, self.y.size - 2)
        a = fx - i
        b = fy - j
        out = np.zeros(np.shape(px))
        for w, Fc in (((1 - a) * (1 - b), F[j, i]), (a * (1 - b), F[j, i + 1]), ((1 - a) * b, F[j + 1, i]),
                      (a * b, F[j + 1, i + 1])):
            out = out + np.where(w <= 1e-9, 0.0, w * Fc)  # a corner of zero weight (a point on a grid line, to
            # round-off) that is masked (NaN) does not mask the point: a fluid node next to a masked one keeps
            # its own value
        return np.where(inside, out, np.nan)

    def __call__(self, px, py, t: float):
        px = np.asarray(px, dtype=np.float64)
        py = np.asarray(py, dtype=np.float64)
        if self.t.size == 1:
            return self._space(self.U[0], px, py), self._space(self.V[0], px, py)
        if t < self.t[0] - 1e-12 or t > self.t[-1] + 1e-12:
            nan = np.full(px.shape, np.nan)
            return nan, nan.copy()
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2))
        w = (t - self.t[k]) / (self.t[k + 1] - self.t[k])
        u = (1 - w) * self._space(self.U[k], px, py) + w * self._space(self.U[k + 1], px, py)
        v = (1 - w) * self._space(self.V[k], px, py) + w * self._space(self.V[k + 1], px, py)
        return u, v

    @classmethod
    def from_store(cls, store, t0: float, t1: float, h: float, nx: int, ny: int,
                   bounds: tuple[float, float, float, float], kernel: str = "quartic") -> GridVelocity:
        """The velocity of ``store``'s frames with t0 <= t <= t1, each interpolated onto an (ny, nx) grid over
        ``bounds = (xmin, xmax, ymin, ymax)`` with smoothing length ``h`` (fluid particles, Shepard-normalised,
        NaN outside the fluid)."""
        from analysis import fields

        frames = store.frames()
        sel = frames[(frames["t"] >= t0 - 1e-12) & (frames["t"] <= t1 + 1e-12)]
        if len(sel) < 2:
            raise ValueError(f"store {store.path} has {len(sel)} frame(s) in [{t0:g}, {t1:g}] s; the flow map "
                             "needs at least two (set output.frame_interval smaller)")
        Us, Vs, ts = [], [], []
        X = Y = None
        for step, t in zip(sel["step"], sel["t"]):
            snap = store.frame(int(step))
            X, Y, q = fields.to_grid(snap, ["u", "v"], h, nx, ny, bounds=bounds, kernel=kernel)
            Us.append(q["u"])
            Vs.append(q["v"])
            ts.append(float(t))
        return cls(X[0], Y[:, 0], np.array(ts), np.array(Us), np.array(Vs))


def flow_map(velocity: Velocity, X0: np.ndarray, Y0: np.ndarray, t0: float, T: float, dt: float):
    """Positions at t0 + T of seeds starting at (X0, Y0) at t0: fourth-order Runge-Kutta with a step of
    |dt| (the last one shortened to land on t0 + T).  Returns ``(XT, YT, left)``: ``left`` is True for seeds
    whose velocity became undefined (outside the fluid or the field's time range); they stay where they were
    at the last good step."""
    if dt <= 0:
        raise ValueError("dt must be > 0")
    if T == 0:
        raise ValueError("the integration time T must not be 0")
    shape = np.shape(X0)
    x = np.array(X0, dtype=np.float64).ravel()
    y = np.array(Y0, dtype=np.float64).ravel()
    left = ~(np.isfinite(x) & np.isfinite(y))
    n = int(np.ceil(abs(T) / dt - 1e-9))
    h = T / n
    t = float(t0)
    for _ in range(n):
        act = ~left
        xa, ya = x[act], y[act]
        k1u, k1v = velocity(xa, ya, t)
        k2u, k2v = velocity(xa + 0.5 * h * k1u, ya + 0.5 * h * k1v, t + 0.5 * h)
        k3u, k3v = velocity(xa + 0.5 * h * k2u, ya + 0.5 * h * k2v, t + 0.5 * h)
        k4u, k4v = velocity(xa + h * k3u, ya + h * k3v, t + h)
        nx_ = xa + h / 6.0 * (k1u + 2 * k2u + 2 * k3u + k4u)
        ny_ = ya + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        ok = np.isfinite(nx_) & np.isfinite(ny_)
        xa[ok] = nx_[ok]
        ya[ok] = ny_[ok]
        x[act] = xa
        y[act] = ya
        lost = np.flatnonzero(act)[~ok]
        left[lost] = True
        t += h
    return x.reshape(shape), y.reshape(shape), left.reshape(shape)


def ftle(X0: np.ndarray, Y0: np.ndarray, XT: np.ndarray, YT: np.ndarray, T: float,
         left: np.ndarray | None = None) -> np.ndarray:
    """sigma = ln(lambda_max(F^T F)) / (2 |T|) on the seed grid (Shadden et al. 2005, eq. 9), F by second-order
    differences of the flow map over the grid's coordinates ``X0[0, :]``, ``Y0[:, 0]`` (an ``indexing='xy'``
    meshgrid); NaN where a stencil touches a seed in ``left``."""
    X0, Y0, XT, YT = (np.asarray(a, dtype=np.float64) for a in (X0, Y0, XT, YT))
    if not (X0.shape == Y0.shape == XT.shape == YT.shape) or X0.ndim != 2:
        raise ValueError("X0, Y0, XT, YT must be 2-D arrays of one shape (a meshgrid of seeds)")
    xs, ys = X0[0, :], Y0[:, 0]
    XT = XT.copy()
    YT = YT.copy()
    if left is not None:
        XT[left] = np.nan
        YT[left] = np.nan
    dXdx = np.gradient(XT, xs, axis=1)
    dXdy = np.gradient(XT, ys, axis=0)
    dYdx = np.gradient(YT, xs, axis=1)
    dYdy = np.gradient(YT, ys, axis=0)
    c11 = dXdx**2 + dYdx**2
    c12 = dXdx * dXdy + dYdx * dYdy
    c22 = dXdy**2 + dYdy**2
    tr = c11 + c22
    disc = np.sqrt(np.maximum(0.25 * (c11 - c22) ** 2 + c12**2, 0.0))
    lam = 0.5 * tr + disc
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(lam) / (2.0 * abs(T))


def ridges(field: np.ndarray, X: np.ndarray, Y: np.ndarray, quantile: float = 0.9) -> np.ndarray:
    """Boolean mask of second-derivative ridge nodes of ``field`` (Shadden et al. 2005, sec. 4.1): at or above
    its ``quantile`` (of the finite values), smallest Hessian eigenvalue < 0, and not below the bilinear samples
    one grid spacing away on either side along that eigenvalue's eigenvector."""
    F = np.asarray(field, dtype=np.float64)
    xs = np.asarray(X, dtype=np.float64)[0, :]
    ys = np.asarray(Y, dtype=np.float64)[:, 0]
    finite = np.isfinite(F)
    if not finite.any():
        return np.zeros(F.shape, bool)
    thr = np.quantile(F[finite], quantile)
    Fx = np.gradient(F, xs, axis=1)
    Fy = np.gradient(F, ys, axis=0)
    Fxx = np.gradient(Fx, xs, axis=1)
    Fxy = np.gradient(Fx, ys, axis=0)
    Fyy = np.gradient(Fy, ys, axis=0)
    # smallest eigenvalue of [[Fxx, Fxy], [Fxy, Fyy]] and its unit eigenvector (nx, ny)
    half = 0.5 * (Fxx - Fyy)
    root = np.sqrt(half**2 + Fxy**2)
    lam_min = 0.5 * (Fxx + Fyy) - root
    ex = np.where(np.abs(Fxy) > 1e-300, Fxy, np.where(Fxx <= Fyy, 1.0, 0.0))
    ey = np.where(np.abs(Fxy) > 1e-300, lam_min - Fxx, np.where(Fxx <= Fyy, 0.0, 1.0))
    norm = np.hypot(ex, ey)
    norm[norm == 0] = 1.0
    ex, ey = ex / norm, ey / norm
    dx, dy = xs[1] - xs[0], ys[1] - ys[0]
    grid = GridVelocity(xs, ys, np.array([0.0]), F[None], F[None])
    low = np.where(finite, F, np.min(F[finite]) - 1.0 - abs(np.min(F[finite])))  # masked nodes never win
    fp = grid._space(low, X + ex * dx, Y + ey * dy)
    fm = grid._space(low, X - ex * dx, Y - ey * dy)
    fp = np.where(np.isfinite(fp), fp, -np.inf)  # beyond the grid's edge: no comparison
    fm = np.where(np.isfinite(fm), fm, -np.inf)
    return finite & (F >= thr) & (lam_min < 0) & (F >= fp) & (F >= fm)
