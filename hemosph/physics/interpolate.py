"""The SPH field at arbitrary points: first-order corrected (linear MLS) interpolation, and the nearest wall.

Contract
--------
* :func:`bin_points` sorts data points (particles) into square cells of side ``cs`` (a counting sort, as the
  neighbour search's cell list, :mod:`hemosph.physics.neighbors`) and returns a :class:`Grid`; a query point
  finds its candidates in its own and the eight surrounding cells, so ``cs`` must be at least the kernel's
  support; with a period in x the cells tile the period and separations in x take the minimum image.
* :func:`interpolate` evaluates, at every query point, the value and gradient of each row of ``f`` (one to
  four fields) from the
  data points ``use[b]`` with a linear moving-least-squares fit (formula on the function); it reproduces a
  linear field exactly (to round-off) wherever the 3 x 3 moment matrix is well conditioned, and falls back to
  the Shepard-normalised value (zero gradient) where it is not.  It returns the number of fallbacks.
* :func:`nearest_wall` gives, for every query point, the signed distance to the wall (positive outside the
  fluid) from the tangent lines of the wall-surface particles near it, and that wall's outward normal.
* Gather form, one query per iteration of a parallel loop; each sum runs in the grid's fixed order, so the
  results do not depend on the thread count.  Kernel codes: :data:`KERNEL_CODES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hemosph.config.kinds import WALL
from hemosph.physics._numba import jit, pjit, prange
from hemosph.physics.kernels import cubic_spline_wq, quartic_wq, wendland_c2_wq
from hemosph.physics.neighbors import _cells, _counting_sort

#: numerics.kernel -> the code :func:`interpolate` takes
KERNEL_CODES = {"quartic": 0, "wendland_c2": 1, "cubic_spline": 2}

#: a moment matrix whose scaled determinant det(M) / M_00^3 is below this is treated as singular
DET_MIN = 1e-6


@dataclass
class Grid:
    """Data points sorted into cells (csx wide, cs tall): the points of cell c are ``order[start[c]:start[c + 1]]``.
    With ``period`` > 0 the x cells tile one period from xmin (``ncx`` >= 3: the neighbours wrap; else one cell
    spans the period)."""

    xmin: float
    ymin: float
    cs: float
    ncx: int
    ncy: int
    start: np.ndarray
    order: np.ndarray
    csx: float = 0.0
    period: float = 0.0


def bin_points(x: np.ndarray, y: np.ndarray, cs: float, period_x: float = 0.0) -> Grid:
    """Sort the points (x, y) into cells of side >= cs (a counting sort by row-major cell index); with
    ``period_x`` > 0 the x cells tile the period (as the neighbour search's, hemosph.physics.neighbors)."""
    ymin = float(y.min()) - 1e-9
    if period_x > 0:
        xmin = float(x.min())
        ncx = max(int(period_x / cs), 1)
        if ncx < 3:
            ncx = 1
        csx = period_x / ncx * (1 + 1e-12)
        xs = xmin + (x - xmin) % period_x
    else:
        xmin = float(x.min()) - 1e-9
        ncx = int((float(x.max()) - xmin) / cs) + 1
        csx = cs
        xs = x
    ncy = int((float(y.max()) - ymin) / cs) + 1
    cell = _cells(xs, y, csx, cs, xmin, ymin, ncx)
    np.clip(cell, 0, ncx * ncy - 1, out=cell)
    start, order = _counting_sort(cell, ncx * ncy)
    return Grid(xmin, ymin, float(cs), ncx, ncy, start, order, float(csx), float(period_x))


@jit(inline="always")
def _cell_x(xq, xmin, csx, ncx, period):
    """The x cell of a query (wrapped into the period when there is one)."""
    if period > 0.0:
        return int(np.floor(((xq - xmin) % period) / csx))
    return int(np.floor((xq - xmin) / csx))


@jit(inline="always")
def _visit_x(cx, m, ncx, period):
    """The m-th (0, 1, 2) x cell around cx: -1 when outside the grid (or a repeat of a one-cell period)."""
    if period > 0.0:
        if ncx == 1:
            return 0 if m == 1 else -1
        return (cx + m - 1) % ncx
    jx = cx + m - 1
    return jx if 0 <= jx < ncx else -1


@jit(inline="always")
def _block_cell(cx, cy, b, ncx, ncy, period):
    """Cell b (0..8: rows dy = -1, 0, 1, each the x cells of :func:`_visit_x`) of the 3 x 3 block around column
    cx, row cy; -1 when outside the grid."""
    jy = cy + b // 3 - 1
    if jy < 0 or jy >= ncy:
        return -1
    jx = _visit_x(cx, b % 3, ncx, period)
    return -1 if jx < 0 else jy * ncx + jx


@jit(inline="always")
def _image(d, period):
    """The minimum image of a separation in x."""
    if period > 0.0:
        return d - period * np.rint(d / period)
    return d


@jit(inline="always")
def _wq(code, q):
    if code == 0:
        return quartic_wq(q)
    if code == 1:
        return wendland_c2_wq(q)
    return cubic_spline_wq(q)


@pjit
def _interpolate(xq, yq, x, y, vol, f, use, start, order, xmin, ymin, cs, csx, period, ncx, ncy, h, code, norm,
                 q_max, out, grad, fallback):
    """The sums of :func:`interpolate` for up to four fields (rows of f), with scalar accumulators."""
    nq = xq.shape[0]
    nf = f.shape[0]
    inv_h = 1.0 / h
    q2max = q_max * q_max
    for i in prange(nq):
        cx = _cell_x(xq[i], xmin, csx, ncx, period)
        cy = int(np.floor((yq[i] - ymin) / cs))
        m00 = m01 = m02 = m11 = m12 = m22 = 0.0
        a0 = a1 = a2 = b0 = b1 = b2 = c0 = c1 = c2 = e0 = e1 = e2 = 0.0
        for bb in range(9):
            c = _block_cell(cx, cy, bb, ncx, ncy, period)
            if c < 0:
                continue
            for k in range(start[c], start[c + 1]):
                b = order[k]
                if not use[b]:
                    continue
                dx = _image(x[b] - xq[i], period) * inv_h
                dy = (y[b] - yq[i]) * inv_h
                q2 = dx * dx + dy * dy
                if q2 >= q2max:
                    continue
                w = _wq(code, np.sqrt(q2))
                vw = vol[b] * norm * inv_h * inv_h * w
                vx = vw * dx
                vy = vw * dy
                m00 += vw
                m01 += vx
                m02 += vy
                m11 += vx * dx
                m12 += vx * dy
                m22 += vy * dy
                fb = f[0, b]
                a0 += fb * vw
                a1 += fb * vx
                a2 += fb * vy
                if nf > 1:
                    fb = f[1, b]
                    b0 += fb * vw
                    b1 += fb * vx
                    b2 += fb * vy
                if nf > 2:
                    fb = f[2, b]
                    c0 += fb * vw
                    c1 += fb * vx
                    c2 += fb * vy
                if nf > 3:
                    fb = f[3, b]
                    e0 += fb * vw
                    e1 += fb * vx
                    e2 += fb * vy
        # inverse of the symmetric 3 x 3 moment matrix by cofactors
        k00 = m11 * m22 - m12 * m12
        k01 = m02 * m12 - m01 * m22
        k02 = m01 * m12 - m02 * m11
        det = m00 * k00 + m01 * k01 + m02 * k02
        good = m00 > 0.0 and det > DET_MIN * m00 * m00 * m00
        fallback[i] = not good
        if good:
            k11 = m00 * m22 - m02 * m02
            k12 = m01 * m02 - m00 * m12
            k22 = m00 * m11 - m01 * m01
            inv = 1.0 / det
        for a in range(nf):
            if a == 0:
                r0, r1, r2 = a0, a1, a2
            elif a == 1:
                r0, r1, r2 = b0, b1, b2
            elif a == 2:
                r0, r1, r2 = c0, c1, c2
            else:
                r0, r1, r2 = e0, e1, e2
            if good:
                out[a, i] = (k00 * r0 + k01 * r1 + k02 * r2) * inv
                grad[a, 0, i] = (k01 * r0 + k11 * r1 + k12 * r2) * inv * inv_h
                grad[a, 1, i] = (k02 * r0 + k12 * r1 + k22 * r2) * inv * inv_h
            else:
                out[a, i] = r0 / m00 if m00 > 0.0 else np.nan
                grad[a, 0, i] = 0.0
                grad[a, 1, i] = 0.0


def interpolate(xq, yq, x, y, vol, f, use, grid: Grid, h: float, kernel: str):
    """Values and gradients at the points (xq, yq) of the fields ``f`` (shape (nf, n)) carried by the data points
    (x, y) of volume ``vol`` = m / rho, using those with ``use[b]``; returns (values (nf, nq), gradients
    (nf, 2, nq), number of fallbacks).

    Linear moving least squares with the SPH kernel as weight (the first-order consistent "corrected" SPH
    interpolation; Liu & Liu 2006, "Restoring particle consistency", Arch. Comput. Methods Eng. 13;
    Bonet & Lok 1999): with p_b = (1, (x_b - x) / h, (y_b - y) / h) and w_b = V_b W(|r_b - r|, h),

        M = sum_b w_b p_b p_b^T,   c = M^-1 sum_b w_b f_b p_b,   f(r) = c_0,   grad f(r) = (c_1, c_2) / h,

    which minimises sum_b w_b (f_b - f - grad f . (r_b - r))^2: a linear field is reproduced exactly.
    Where det(M) / M_00^3 < :data:`DET_MIN` (too few points around r, e.g. none on one side) the Shepard value
    f = sum_b w_b f_b / sum_b w_b is taken, with a zero gradient; without any point in the support, NaN.
    """
    nq = xq.shape[0]
    nf = f.shape[0]
    if not 1 <= nf <= 4:
        raise ValueError(f"interpolate takes one to four fields, got {nf}")
    out = np.empty((nf, nq))
    grad = np.empty((nf, 2, nq))
    fallback = np.zeros(nq, np.bool_)
    if nq:
        xq = np.asarray(xq, np.float64)
        yq = np.asarray(yq, np.float64)
        q = _query_order(xq, yq, grid)  # queries in cell order: neighbouring queries read the same cells
        o, g, fb = np.empty((nf, nq)), np.empty((nf, 2, nq)), np.zeros(nq, np.bool_)
        _interpolate(xq[q], yq[q], x, y, vol, np.ascontiguousarray(f, np.float64), use, grid.start, grid.order,
                     grid.xmin, grid.ymin, grid.cs, grid.csx or grid.cs, grid.period, grid.ncx, grid.ncy, float(h),
                     KERNEL_CODES[kernel], *_norm(kernel), o, g, fb)
        out[:, q], grad[:, :, q], fallback[q] = o, g, fb
    return out, grad, int(np.count_nonzero(fallback))


def _query_order(xq, yq, grid: Grid) -> np.ndarray:
    """A permutation of the query points sorting them by the grid's cells (stable)."""
    xs = xq - grid.xmin if grid.period <= 0 else (xq - grid.xmin) % grid.period
    cx = np.clip(np.floor(xs / (grid.csx or grid.cs)), -1, grid.ncx)
    cy = np.clip(np.floor((yq - grid.ymin) / grid.cs), -1, grid.ncy)
    return np.argsort(cy * (grid.ncx + 2) + cx, kind="stable")


def _norm(kernel: str) -> tuple[float, float]:
    """(norm, q_max) of the kernel: W = norm / h^2 wq(q), zero for q >= q_max."""
    from hemosph.physics.kernels import get

    k = get(kernel)
    return float(k.norm), float(k.q_max)


@pjit
def _nearest_wall(xq, yq, x, y, kind, nx, ny, dwall, start, order, xmin, ymin, cs, csx, period, ncx, ncy, r2max, d,
                  nxo, nyo):
    for i in prange(xq.shape[0]):
        cx = _cell_x(xq[i], xmin, csx, ncx, period)
        cy = int(np.floor((yq[i] - ymin) / cs))
        best = -np.inf
        bx = 0.0
        by = 0.0
        for bb in range(9):
            c = _block_cell(cx, cy, bb, ncx, ncy, period)
            if c < 0:
                continue
            for k in range(start[c], start[c + 1]):
                b = order[k]
                if kind[b] != WALL:
                    continue
                ex = _image(xq[i] - x[b], period)
                ey = yq[i] - y[b]
                if ex * ex + ey * ey >= r2max:
                    continue
                db = dwall[b] + nx[b] * ex + ny[b] * ey
                if db > best:
                    best = db
                    bx = nx[b]
                    by = ny[b]
        d[i] = best
        nxo[i] = bx
        nyo[i] = by


def nearest_wall(xq, yq, x, y, kind, nx, ny, dwall, grid: Grid, radius: float):
    """(d, nx, ny) at the query points: the signed distance to the wall (positive outside the fluid) and the
    outward normal of that wall, from the wall-surface particles b (kind wall) closer than ``radius`` (which must
    not exceed the grid's cell side):

        d = max_b [ dwall_b + n_b . (r - r_b) ],

    the distance to the nearest of their tangent lines (dwall_b: b's distance outside the wall surface, n_b its
    outward normal, :func:`hemosph.setup.particles.box_walls`).  The maximum is the exact signed distance where
    the fluid region is locally convex (the intersection of the walls' half-planes: a corner's diagonal
    normal never wins over its two walls); d = -inf and n = 0 where no wall particle is that close."""
    nq = xq.shape[0]
    d = np.empty(nq)
    nxo = np.empty(nq)
    nyo = np.empty(nq)
    if nq:
        _nearest_wall(np.ascontiguousarray(xq, np.float64), np.ascontiguousarray(yq, np.float64), x, y, kind, nx,
                      ny, dwall, grid.start, grid.order, grid.xmin, grid.ymin, grid.cs, grid.csx or grid.cs,
                      grid.period, grid.ncx, grid.ncy, float(radius) ** 2, d, nxo, nyo)
    return d, nxo, nyo
