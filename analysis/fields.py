"""SPH interpolation of particle snapshots onto arbitrary points and regular grids.

Contract
--------
* Input is a *snapshot*: a pandas DataFrame (or any mapping of equal-length 1-D arrays) with at
  least the columns ``x, y, m, rho`` and the requested quantities; a ``kind`` column (strings
  ``'fluid', 'wall', 'ghost', 'inlet', 'outlet'``) selects the particles that contribute
  (``kinds=None`` or a mapping without ``kind``: all particles).  SI units throughout.
* :func:`interpolate` returns, for every query point, the Shepard-normalised SPH estimate of each
  quantity; points whose kernel support holds no selected particle, or whose Shepard sum
  ``sum_b (m_b/rho_b) W_ab`` is below ``min_shepard`` (default 0.5, i.e. half of the full-support
  value 1), are NaN.  This masks everything outside (and within about h of the edge of) the
  fluid region.
* :func:`to_grid` does the same on a regular ``ny x nx`` grid (``X, Y`` from ``np.meshgrid``,
  ``indexing='xy'``: ``X[j, i] = x_i``, ``Y[j, i] = y_j``).
* :func:`vorticity_grid` differentiates gridded velocities by finite differences.

Kernels come from :mod:`hemosph.physics.kernels`, imported inside :func:`interpolate` (the one function that
evaluates them), so importing this module loads no numba; it never imports the solver.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

__all__ = ["interpolate", "to_grid", "vorticity_grid", "select_particles"]

_CHUNK = 16384  # query points per neighbour batch (bounds memory of the pair list)


def select_particles(snapshot, kinds: Iterable[str] | None = ("fluid",)) -> dict[str, np.ndarray]:
    """Return the snapshot's columns as float/obj numpy arrays, restricted to ``kind in kinds``.

    ``kinds=None`` (or a snapshot without a ``kind`` column) keeps every particle.
    """
    if isinstance(snapshot, pd.DataFrame):
        cols = {c: snapshot[c].to_numpy() for c in snapshot.columns}
    elif isinstance(snapshot, Mapping):
        cols = {c: np.asarray(v) for c, v in snapshot.items()}
    else:
        raise TypeError("snapshot must be a pandas DataFrame or a mapping of arrays")
    if kinds is not None and "kind" in cols:
        if isinstance(kinds, str):
            kinds = (kinds,)
        keep = np.isin(np.asarray(cols["kind"]).astype(str), list(kinds))
        cols = {c: v[keep] for c, v in cols.items()}
    return cols


def interpolate(
    snapshot_or_arrays,
    points,
    quantities: Sequence[str],
    h: float,
    kernel: str = "quartic",
    kinds: Iterable[str] | None = ("fluid",),
    shepard: bool = True,
    min_shepard: float = 0.5,
) -> dict[str, np.ndarray]:
    """SPH interpolation of particle quantities at arbitrary points.

    Formula (Monaghan 1992, eq. 2.5; Shepard 1968 normalisation)::

        A(r) = sum_b (m_b / rho_b) A_b W(|r - r_b|, h) / S(r),
        S(r) = sum_b (m_b / rho_b) W(|r - r_b|, h)

    with ``S = 1`` when ``shepard=False``.  Sums run over the particles of the selected ``kinds``
    within the kernel support ``q_max h``.

    Parameters
    ----------
    snapshot_or_arrays : DataFrame or mapping of arrays with ``x, y, m, rho`` and ``quantities``.
    points : array_like (M, 2) of query positions [m].
    quantities : column names to interpolate.
    h : smoothing length [m].
    kernel : name registered in :mod:`hemosph.physics.kernels`.
    kinds : particle kinds that contribute (None: all).
    shepard : divide by the Shepard sum S (recommended near free edges).
    min_shepard : points with ``S < min_shepard`` (or no neighbour) are returned as NaN; the value
        is relative to the full-support S = 1, so the default 0.5 masks points outside the fluid.

    Returns
    -------
    dict mapping each quantity name to an ``(M,)`` float64 array (NaN where masked).
    """
    if isinstance(quantities, str):
        quantities = [quantities]
    quantities = list(quantities)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    M = pts.shape[0]
    from hemosph.physics import kernels  # compiled kernels: loaded only by the SPH interpolation

    kern = kernels.get(kernel)
    h = float(h)
    if h <= 0.0:
        raise ValueError("h must be positive")

    cols = select_particles(snapshot_or_arrays, kinds)
    missing = [c for c in ("x", "y", "m", "rho", *quantities) if c not in cols]
    if missing:
        raise KeyError(f"snapshot lacks column(s) {missing}")

    out = {q: np.full(M, np.nan) for q in quantities}
    if M == 0 or len(cols["x"]) == 0:
        return out

    xy = np.column_stack([cols["x"], cols["y"]]).astype(np.float64)
    vol = np.asarray(cols["m"], dtype=np.float64) / np.asarray(cols["rho"], dtype=np.float64)
    vals = {q: np.asarray(cols[q], dtype=np.float64) for q in quantities}
    tree = cKDTree(xy)
    radius = kern.q_max * h

    ssum = np.zeros(M)
    acc = {q: np.zeros(M) for q in quantities}
    count = np.zeros(M, dtype=np.int64)
    for start in range(0, M, _CHUNK):
        chunk = pts[start : start + _CHUNK]
        pairs = cKDTree(chunk).sparse_distance_matrix(tree, radius, output_type="ndarray")
        if pairs.size == 0:
            continue
        i, j, r = pairs["i"], pairs["j"], pairs["v"]
        wv = kern.w(r, h) * vol[j]
        n = chunk.shape[0]
        sl = slice(start, start + n)
        ssum[sl] = np.bincount(i, weights=wv, minlength=n)
        count[sl] = np.bincount(i, minlength=n)
        for q in quantities:
            acc[q][sl] = np.bincount(i, weights=wv * vals[q][j], minlength=n)

    valid = (count > 0) & (ssum >= min_shepard) & (ssum > 0.0)
    for q in quantities:
        res = np.full(M, np.nan)
        if shepard:
            res[valid] = acc[q][valid] / ssum[valid]
        else:
            res[valid] = acc[q][valid]
        out[q] = res
    return out


def to_grid(
    snapshot,
    quantities: Sequence[str],
    h: float,
    nx: int,
    ny: int,
    bounds: tuple[float, float, float, float] | None = None,
    kernel: str = "quartic",
    kinds: Iterable[str] | None = ("fluid",),
    shepard: bool = True,
    min_shepard: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """SPH interpolation (see :func:`interpolate`) on a regular grid.

    ``bounds = (xmin, xmax, ymin, ymax)`` in metres, nodes included at both ends (default: the
    bounding box of the selected particles).  Returns ``X, Y`` of shape ``(ny, nx)`` (meshgrid,
    ``indexing='xy'``) and a dict of ``(ny, nx)`` arrays, NaN outside the fluid region.
    """
    nx, ny = int(nx), int(ny)
    if nx < 1 or ny < 1:
        raise ValueError("nx and ny must be >= 1")
    if bounds is None:
        cols = select_particles(snapshot, kinds)
        if len(cols["x"]) == 0:
            raise ValueError("no particles of the selected kinds to take bounds from")
        bounds = (
            float(np.min(cols["x"])),
            float(np.max(cols["x"])),
            float(np.min(cols["y"])),
            float(np.max(cols["y"])),
        )
    xmin, xmax, ymin, ymax = (float(b) for b in bounds)
    X, Y = np.meshgrid(np.linspace(xmin, xmax, nx), np.linspace(ymin, ymax, ny), indexing="xy")
    vals = interpolate(
        snapshot,
        np.column_stack([X.ravel(), Y.ravel()]),
        quantities,
        h,
        kernel=kernel,
        kinds=kinds,
        shepard=shepard,
        min_shepard=min_shepard,
    )
    return X, Y, {q: v.reshape(ny, nx) for q, v in vals.items()}


def vorticity_grid(X, Y, U, V) -> np.ndarray:
    """Out-of-plane vorticity on a grid: omega = dv/dx - du/dy [1/s].

    Second-order central differences in the interior, one-sided at the edges (``np.gradient``),
    on the grid's own (possibly non-uniform) coordinates ``X[0, :]`` and ``Y[:, 0]``
    (``indexing='xy'`` meshgrid as from :func:`to_grid`; 1-D ``X``/``Y`` are accepted too).
    NaN (masked) nodes propagate to their neighbours' derivatives, so the result is NaN
    wherever a stencil touches the masked region.
    """
    U = np.asarray(U, dtype=np.float64)
    V = np.asarray(V, dtype=np.float64)
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    x = X[0, :] if X.ndim == 2 else X
    y = Y[:, 0] if Y.ndim == 2 else Y
    if U.shape != (y.size, x.size) or V.shape != U.shape:
        raise ValueError("U and V must have shape (ny, nx) matching the grid")
    dvdx = np.gradient(V, x, axis=1) if x.size > 1 else np.full_like(V, np.nan)
    dudy = np.gradient(U, y, axis=0) if y.size > 1 else np.full_like(U, np.nan)
    return dvdx - dudy
