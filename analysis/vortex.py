"""Vortex identification on regular grids: vorticity, Q, Graftieaux's Gamma1/Gamma2, cores and tracks.

Contract
--------
* Grids are ``ny x nx`` arrays from ``np.meshgrid(x, y, indexing='xy')`` (``X[j, i] = x_i``,
  ``Y[j, i] = y_j``), as :func:`analysis.fields.to_grid` returns them; ``U, V`` are the gridded
  velocity components [m/s], NaN where masked (outside the fluid).  The Graftieaux functions and
  :func:`find_cores` need a uniform spacing in each direction (``dx`` and ``dy`` may differ).
  SI units, float64 throughout.
* :func:`vorticity` [1/s] and :func:`q_criterion` [1/s^2] are pointwise finite-difference fields.
  In 2-D incompressible flow the velocity gradient ``A`` has zero trace, so its eigenvalues are
  ``+-sqrt(-det A)`` and ``S^2 + Omega^2 = -Q I``: the swirling strength ``lambda_ci = sqrt(max(Q, 0))``
  (Zhou et al. 1999) and the lambda2 criterion ``lambda2 = -Q`` (Jeong & Hussain 1995) are functions
  of Q alone and share its zero contour.  They add no information in 2-D and are not implemented
  separately.
* :func:`gamma1` / :func:`gamma2`: the integral criteria of Graftieaux, Michard & Grosjean (2001) on a
  disc neighbourhood of radius given in grid cells or metres.  Values lie in [-1, 1]; positive for
  counter-clockwise rotation.
* :func:`find_cores`: vortex cores are the connected regions (4-connectivity, ``scipy.ndimage.label``)
  where ``Gamma2 > 2/pi`` or ``Gamma2 < -2/pi`` (labelled separately by sign).  One row per core:
  ``label`` (its value in the label array), ``sign`` (+1 counter-clockwise, -1 clockwise), ``xc, yc``
  [m] (the |Gamma1| peak of the region, optionally refined to sub-cell by a parabola through the peak
  and its two neighbours in x and in y), ``gamma1_peak``, ``circulation`` [m^2/s] (the vorticity
  integrated over the region's cells, each node standing for a ``dx x dy`` cell), ``area`` [m^2],
  ``n_cells``, ``r_eq`` [m] (``sqrt(area/pi)``).
* :func:`track_cores` links cores of successive frames into tracks by nearest-centre matching (same
  sign, at most ``max_jump`` metres apart); :func:`cores_from_store` grids the fluid particles of a
  store's snapshots and returns ``(cores, tracks)``.
* Filters (:func:`filter_cores`, :func:`filter_tracks`; applied by :func:`cores_from_store` with its
  defaults): on an SPH-interpolated field |Gamma2| > 2/pi also holds in many patches a few grid cells
  across, with circulations a hundredth of a real vortex's (in the main LV job 4,195 cores in 41 frames,
  almost all of 4-13 cells, beside one vortex of 0.011-0.023 m^2/s).  A core is kept when its area is at
  least ``min_area`` (default :func:`min_core_area`: the disc of the kernel's support radius, the smallest
  structure the interpolation resolves) and its |circulation| at least ``min_circulation_fraction``
  (default 0.05) of the strongest core's; a track is kept when it lasts ``min_frames`` (default 3) frames.
* :func:`lamb_oseen` gives the analytic test vortex used by the validation tests.

This module reads stores only through :mod:`hemosph.io.store` (via its caller) and never imports the solver.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
from scipy import ndimage

from . import fields, plots

__all__ = [
    "CORE_THRESHOLD",
    "lamb_oseen",
    "velocity_gradient",
    "vorticity",
    "q_criterion",
    "gamma1",
    "gamma2",
    "label_cores",
    "find_cores",
    "track_cores",
    "min_core_area",
    "filter_cores",
    "filter_tracks",
    "strongest_tracks",
    "grid_snapshot",
    "cores_from_store",
    "track_figure",
]

#: Graftieaux et al. (2001): |Gamma2| > 2/pi where rotation dominates strain (the core boundary).
CORE_THRESHOLD = 2.0 / math.pi

CORE_COLUMNS = ["label", "sign", "xc", "yc", "gamma1_peak", "circulation", "area", "n_cells", "r_eq", "i", "j"]
TRACK_COLUMNS = ["track", "frame", "t", "xc", "yc", "circulation", "area", "sign"]


# ------------------------------------------------------------------------------------------ analytic
def lamb_oseen(X, Y, gamma: float, rc: float, x0: float = 0.0, y0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Velocity [m/s] of a Lamb-Oseen vortex of circulation ``gamma`` [m^2/s] and core radius ``rc`` [m].

    ``v_theta = Gamma / (2 pi r) (1 - exp(-r^2 / rc^2))`` about ``(x0, y0)`` (Lamb 1932, Oseen 1911);
    its vorticity is ``omega = Gamma / (pi rc^2) exp(-r^2 / rc^2)`` and the circulation inside radius R
    is ``Gamma (1 - exp(-R^2 / rc^2))``.  Returns ``(u, v)`` with the shape of ``X``.
    """
    dx = np.asarray(X, dtype=np.float64) - float(x0)
    dy = np.asarray(Y, dtype=np.float64) - float(y0)
    r2 = dx * dx + dy * dy
    small = r2 < 1e-12 * rc * rc
    # v_theta / r = Gamma (1 - exp(-r^2/rc^2)) / (2 pi r^2), -> Gamma / (2 pi rc^2) as r -> 0
    w = np.where(small, 1.0 / (rc * rc), -np.expm1(-r2 / (rc * rc)) / np.where(small, 1.0, r2))
    w = w * gamma / (2.0 * math.pi)
    return -w * dy, w * dx


# --------------------------------------------------------------------------------- pointwise fields
def _axes(X, Y) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    x = X[0, :] if X.ndim == 2 else X
    y = Y[:, 0] if Y.ndim == 2 else Y
    return x, y


def _spacing(X, Y) -> tuple[float, float]:
    """Uniform grid spacing (dx, dy) [m]; ValueError for a non-uniform or degenerate grid."""
    x, y = _axes(X, Y)
    if x.size < 2 or y.size < 2:
        raise ValueError("the grid needs at least 2 nodes in each direction")
    out = []
    for name, a in (("x", x), ("y", y)):
        d = np.diff(a)
        if not np.all(d > 0) or np.ptp(d) > 1e-6 * abs(d.mean()):
            raise ValueError(f"grid spacing in {name} must be uniform and increasing")
        out.append(float(d.mean()))
    return out[0], out[1]


def velocity_gradient(X, Y, U, V) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(du/dx, du/dy, dv/dx, dv/dy)`` [1/s] by second-order central differences (``np.gradient``).

    One-sided at the grid edges; NaN nodes make their neighbours' derivatives NaN.
    """
    x, y = _axes(X, Y)
    U = np.asarray(U, dtype=np.float64)
    V = np.asarray(V, dtype=np.float64)
    if U.shape != (y.size, x.size) or V.shape != U.shape:
        raise ValueError("U and V must have shape (ny, nx) matching the grid")
    dudy, dudx = np.gradient(U, y, x)
    dvdy, dvdx = np.gradient(V, y, x)
    return dudx, dudy, dvdx, dvdy


def vorticity(X, Y, U, V) -> np.ndarray:
    """Out-of-plane vorticity ``omega = dv/dx - du/dy`` [1/s] (see :func:`analysis.fields.vorticity_grid`)."""
    return fields.vorticity_grid(X, Y, U, V)


def q_criterion(X, Y, U, V) -> np.ndarray:
    """Q criterion ``Q = (|Omega|^2 - |S|^2) / 2 = -(ux^2 + vy^2)/2 - uy vx`` [1/s^2] (Hunt et al. 1988).

    ``S`` and ``Omega`` are the symmetric and antisymmetric parts of the velocity gradient
    (``ux = du/dx`` etc., :func:`velocity_gradient`).  ``Q > 0`` where rotation dominates strain.  In 2-D
    incompressible flow ``Q = det(grad u)``, ``lambda2 = -Q`` and ``lambda_ci = sqrt(max(Q, 0))``: the
    same zero contour (see the module docstring).
    """
    ux, uy, vx, vy = velocity_gradient(X, Y, U, V)
    return -0.5 * (ux * ux + vy * vy) - uy * vx


# ------------------------------------------------------------------------------ Graftieaux criteria
def _offsets(radius: float, units: str, dx: float, dy: float) -> np.ndarray:
    """Integer offsets (di, dj) != (0, 0) of the nodes within ``radius`` of a node, as an (K, 2) array."""
    if units not in ("cells", "m"):
        raise ValueError(f"radius_units must be 'cells' or 'm', got {units!r}")
    radius = float(radius)
    sx, sy = (1.0, 1.0) if units == "cells" else (dx, dy)
    ni, nj = int(math.floor(radius / sx + 1e-9)), int(math.floor(radius / sy + 1e-9))
    di, dj = np.meshgrid(np.arange(-ni, ni + 1), np.arange(-nj, nj + 1), indexing="xy")
    di, dj = di.ravel(), dj.ravel()
    keep = ((di * sx) ** 2 + (dj * sy) ** 2 <= radius * radius * (1 + 1e-9)) & ((di != 0) | (dj != 0))
    if not keep.any():
        raise ValueError(f"neighbourhood radius {radius} {units} holds no grid node besides the centre")
    return np.column_stack([di[keep], dj[keep]])


def _shift(A: np.ndarray, di: int, dj: int) -> np.ndarray:
    """``B[j, i] = A[j + dj, i + di]``, NaN where that lies outside the grid."""
    ny, nx = A.shape
    B = np.full_like(A, np.nan)
    js, jd = (slice(dj, ny), slice(0, ny - dj)) if dj >= 0 else (slice(0, ny + dj), slice(-dj, ny))
    is_, id_ = (slice(di, nx), slice(0, nx - di)) if di >= 0 else (slice(0, nx + di), slice(-di, nx))
    B[jd, id_] = A[js, is_]
    return B


def _gamma(X, Y, U, V, radius, radius_units, convective: bool, min_fraction: float) -> np.ndarray:
    dx, dy = _spacing(X, Y)
    U = np.asarray(U, dtype=np.float64)
    V = np.asarray(V, dtype=np.float64)
    offs = _offsets(radius, radius_units, dx, dy)
    if convective:  # local convection velocity: mean over the disc including P
        su, sv, n = np.nan_to_num(U), np.nan_to_num(V), np.isfinite(U + V).astype(np.float64)
        for di, dj in offs:
            us, vs = _shift(U, di, dj), _shift(V, di, dj)
            ok = np.isfinite(us + vs)
            su, sv, n = su + np.where(ok, us, 0.0), sv + np.where(ok, vs, 0.0), n + ok
        with np.errstate(invalid="ignore", divide="ignore"):
            uc, vc = su / n, sv / n
    else:
        uc = vc = np.zeros_like(U)
    acc = np.zeros_like(U)
    cnt = np.zeros_like(U)  # N: nodes of the disc with a finite velocity
    for di, dj in offs:
        px, py = di * dx, dj * dy  # vector PM [m]
        wu, wv = _shift(U, di, dj) - uc, _shift(V, di, dj) - vc
        mag = np.hypot(wu, wv)
        fin = np.isfinite(mag)
        ok = fin & (mag > 0.0)  # a zero (relative) velocity has no direction: it adds 0 but counts in N
        with np.errstate(invalid="ignore"):
            term = (px * wv - py * wu) / (math.hypot(px, py) * np.where(ok, mag, 1.0))
        acc += np.where(ok, term, 0.0)
        cnt += fin
    out = np.full_like(U, np.nan)
    good = np.isfinite(U + V) & (cnt > 0) & (cnt >= min_fraction * len(offs) - 1e-9)
    out[good] = acc[good] / cnt[good]
    return out


def gamma1(X, Y, U, V, radius: float = 2.0, *, radius_units: str = "cells", min_fraction: float = 1.0):
    """Graftieaux et al. (2001) Gamma1 [-]: a vortex-centre indicator, |Gamma1| = 1 at an axisymmetric centre.

    ``Gamma1(P) = (1/N) sum_{M in S} ((PM x U_M) . e_z) / (|PM| |U_M|)``, the mean sine of the angle
    between ``PM`` and the velocity at M over the N nodes M of the disc S of radius ``radius``
    (``radius_units`` ``'cells'`` or ``'m'``) around P (P itself excluded).  Nodes with a NaN velocity
    are left out of the sum and of N, a node of zero velocity adds 0 (no direction) and counts in N;
    P is NaN where its own velocity is NaN or fewer than ``min_fraction`` of the disc's nodes count.
    The default 1.0 asks for the whole disc: partial discs (at the grid edge, beside masked walls) bias
    the statistic -- in simple shear u = a y a half disc of radius 2 cells gives |Gamma2| = 0.68 > 2/pi,
    the full disc 0.57 -- so cores are sought only ``radius`` or more from the edge of the valid field.
    Graftieaux, Michard & Grosjean (2001), Meas. Sci. Technol. 12, 1422-1429, eq. 8.
    """
    return _gamma(X, Y, U, V, radius, radius_units, False, min_fraction)


def gamma2(X, Y, U, V, radius: float = 2.0, *, radius_units: str = "cells", min_fraction: float = 1.0):
    """Graftieaux et al. (2001) Gamma2 [-]: Galilean-invariant core indicator, core where |Gamma2| > 2/pi.

    ``Gamma2(P) = (1/N) sum_{M in S} ((PM x (U_M - U~_P)) . e_z) / (|PM| |U_M - U~_P|)`` with the local
    convection velocity ``U~_P = (1/|S|) int_S U dS`` (the mean over the disc including P).  Neighbourhood,
    NaN handling and ``min_fraction`` as in :func:`gamma1`.  In the limit of a small disc, |Gamma2| > 2/pi
    exactly where rotation dominates strain (simple shear, rotation = strain, gives the continuum mean of
    |sin| over a circle, 2/pi: the threshold).  Graftieaux, Michard & Grosjean (2001), eqs. 10-11.
    """
    return _gamma(X, Y, U, V, radius, radius_units, True, min_fraction)


# ---------------------------------------------------------------------------------------------- cores
def label_cores(g2: np.ndarray, threshold: float = CORE_THRESHOLD, min_cells: int = 1):
    """Label the connected regions of ``Gamma2 > threshold`` and of ``Gamma2 < -threshold`` (4-connected).

    Returns ``(labels, signs)``: an int array (0 outside every core, 1..K inside) and the sign (+1/-1) of
    each label 1..K.  Regions of fewer than ``min_cells`` nodes are dropped (set to 0).
    """
    g2 = np.asarray(g2, dtype=np.float64)
    labels = np.zeros(g2.shape, dtype=np.int64)
    signs: list[int] = []
    for sign in (1, -1):
        with np.errstate(invalid="ignore"):
            mask = np.nan_to_num(sign * g2, nan=-np.inf) > threshold
        lab, n = ndimage.label(mask)
        if n == 0:
            continue
        sizes = np.bincount(lab.ravel(), minlength=n + 1)
        for k in range(1, n + 1):
            if sizes[k] >= min_cells:
                signs.append(sign)
                labels[lab == k] = len(signs)
    return labels, np.asarray(signs, dtype=np.int64)


def _parabolic_offset(fm: float, f0: float, fp: float) -> float:
    """Vertex of the parabola through (-1, fm), (0, f0), (1, fp), in cells, clipped to [-0.5, 0.5]."""
    den = fm - 2.0 * f0 + fp
    if not (np.isfinite(fm) and np.isfinite(fp)) or den >= 0.0:
        return 0.0
    return float(np.clip(0.5 * (fm - fp) / den, -0.5, 0.5))


def _peak(a1: np.ndarray, region: np.ndarray, refine: bool) -> tuple[int, int, float, float, float]:
    """Node (j, i) of the |Gamma1| peak inside ``region`` and its sub-cell offsets (di, dj) in cells."""
    masked = np.where(region & np.isfinite(a1), a1, -np.inf)
    j, i = np.unravel_index(int(np.argmax(masked)), a1.shape)
    di = dj = 0.0
    if refine:
        ny, nx = a1.shape
        if 0 < i < nx - 1:
            di = _parabolic_offset(a1[j, i - 1], a1[j, i], a1[j, i + 1])
        if 0 < j < ny - 1:
            dj = _parabolic_offset(a1[j - 1, i], a1[j, i], a1[j + 1, i])
    return int(j), int(i), float(a1[j, i]), di, dj


def find_cores(X, Y, U, V, radius: float = 2.0, *, radius_units: str = "cells",
               threshold: float = CORE_THRESHOLD, min_cells: int = 4, refine: bool = True,
               min_fraction: float = 1.0, return_labels: bool = False):
    """Vortex cores of a gridded velocity field (Graftieaux et al. 2001).

    Cores are the regions of :func:`label_cores` on :func:`gamma2`; each core's centre is the node of
    largest |:func:`gamma1`| inside it (``refine``: moved by a parabolic fit through the peak and its x and
    y neighbours, at most half a cell), its circulation ``Gamma = sum_region omega dx dy`` [m^2/s] (the
    vorticity of :func:`vorticity` integrated over the region's cells, NaN nodes skipped) and its area
    ``n_cells dx dy`` [m^2].  ``min_fraction`` as in :func:`gamma1`.  Returns a DataFrame with
    :data:`CORE_COLUMNS` (one row per core, ordered by label), and with ``return_labels`` also the
    label array (``labels == row.label`` is the region).
    """
    dx, dy = _spacing(X, Y)
    x, y = _axes(X, Y)
    a1 = np.abs(gamma1(X, Y, U, V, radius, radius_units=radius_units, min_fraction=min_fraction))
    g2 = gamma2(X, Y, U, V, radius, radius_units=radius_units, min_fraction=min_fraction)
    omega = vorticity(X, Y, U, V)
    labels, signs = label_cores(g2, threshold, min_cells)
    rows = []
    for k, sign in enumerate(signs, start=1):
        region = labels == k
        j, i, peak, di, dj = _peak(a1, region, refine)
        n = int(region.sum())
        area = n * dx * dy
        rows.append({"label": k, "sign": int(sign), "xc": x[i] + di * dx, "yc": y[j] + dj * dy,
                     "gamma1_peak": peak, "circulation": float(np.nansum(omega[region]) * dx * dy),
                     "area": area, "n_cells": n, "r_eq": math.sqrt(area / math.pi), "i": i, "j": j})
    df = pd.DataFrame(rows, columns=CORE_COLUMNS)
    df = df.astype({"label": np.int64, "sign": np.int64, "n_cells": np.int64, "i": np.int64, "j": np.int64})
    return (df, labels) if return_labels else df


# ------------------------------------------------------------------------------------------- tracking
def track_cores(cores: pd.DataFrame, max_jump: float, *, max_gap: int = 1) -> pd.DataFrame:
    """Link cores of successive frames into tracks by nearest-centre matching.

    ``cores`` holds one row per core with at least ``frame`` (int, increasing in time), ``xc, yc`` [m] and
    ``sign`` (``t``, ``circulation``, ``area`` are carried when present).  Frame by frame, every (open
    track, core) pair of the same sign whose distance between the track's last centre and the core's centre
    is at most ``max_jump`` [m] is a candidate; pairs are accepted in order of increasing distance, each
    track and each core at most once.  A track stays open for ``max_gap`` frames after its last core
    (1: only the next frame).  Unmatched cores start new tracks.  Returns the cores with a ``track``
    column (0, 1, ... in order of first appearance), sorted by (track, frame), columns
    :data:`TRACK_COLUMNS` first.
    """
    df = cores.reset_index(drop=True).copy()
    for c in ("t", "circulation", "area"):
        if c not in df.columns:
            df[c] = np.nan
    track = np.full(len(df), -1, dtype=np.int64)
    open_tracks: dict[int, tuple[int, float, float, int]] = {}  # track -> (last frame, x, y, sign)
    n_tracks = 0
    for frame in np.unique(df["frame"].to_numpy()):
        rows = np.flatnonzero(df["frame"].to_numpy() == frame)
        open_tracks = {k: v for k, v in open_tracks.items() if frame - v[0] <= max_gap}
        pairs = []
        for r in rows:
            xr, yr, sr = df.at[r, "xc"], df.at[r, "yc"], int(df.at[r, "sign"])
            for k, (_, xk, yk, sk) in open_tracks.items():
                d = math.hypot(xr - xk, yr - yk)
                if sk == sr and d <= max_jump:
                    pairs.append((d, k, r))
        used_t, used_r = set(), set()
        for _, k, r in sorted(pairs):
            if k not in used_t and r not in used_r:
                used_t.add(k)
                used_r.add(r)
                track[r] = k
        for r in rows:
            if track[r] < 0:
                track[r] = n_tracks
                n_tracks += 1
            open_tracks[int(track[r])] = (frame, df.at[r, "xc"], df.at[r, "yc"], int(df.at[r, "sign"]))
    df["track"] = track
    rest = [c for c in df.columns if c not in TRACK_COLUMNS]
    return df[TRACK_COLUMNS + rest].sort_values(["track", "frame"], ignore_index=True, kind="stable")


# ------------------------------------------------------------------------------------------- filters
def min_core_area(h: float, kernel: str = "quartic") -> float:
    """Default smallest core area [m^2]: ``pi R^2`` with ``R`` the support radius of ``kernel`` at smoothing
    length ``h`` (:mod:`hemosph.config.formulations`; 2 h for Wendland C2, 2.5 h for the quartic spline).  An
    SPH-interpolated velocity varies little within one support radius, so a Gamma2 core smaller than that
    disc is not a resolved vortex (at h = 1.25 dx, Wendland C2: 19.6 dx^2)."""
    from hemosph.config import formulations

    return math.pi * formulations.kernel(kernel).support(float(h)) ** 2


def filter_cores(cores: pd.DataFrame, *, min_area: float = 0.0, min_circulation: float = 0.0,
                 min_circulation_fraction: float = 0.0) -> tuple[pd.DataFrame, dict]:
    """Drop the cores that are too small or too weak to be vortices.

    A core (a row of :func:`find_cores`, any number of frames) is kept when ``area >= min_area`` [m^2] and
    ``|circulation| >= max(min_circulation, min_circulation_fraction * G)`` [m^2/s], with ``G`` the largest
    |circulation| of all the cores given (the strongest vortex of the window).  Returns ``(kept, info)``:
    the kept rows (index reset) and a dict with ``n_cores``, ``n_small`` (dropped by the area), ``n_weak``
    (large enough, dropped by the circulation), ``n_kept``, ``min_area``, ``min_circulation`` (the
    threshold applied, m^2/s), ``min_circulation_fraction`` and ``strongest`` (G).
    """
    area = cores["area"].to_numpy(np.float64)
    circ = np.abs(cores["circulation"].to_numpy(np.float64))
    strongest = float(np.nanmax(circ)) if circ.size else 0.0
    thr = max(float(min_circulation), float(min_circulation_fraction) * strongest)
    big = area >= float(min_area) * (1 - 1e-12)
    strong = circ >= thr * (1 - 1e-12)
    keep = big & strong
    info = {"n_cores": int(len(cores)), "n_small": int((~big).sum()), "n_weak": int((big & ~strong).sum()),
            "n_kept": int(keep.sum()), "min_area": float(min_area), "min_circulation": thr,
            "min_circulation_fraction": float(min_circulation_fraction), "strongest": strongest}
    return cores[keep].reset_index(drop=True), info


def filter_tracks(tracks: pd.DataFrame, min_frames: int = 1) -> tuple[pd.DataFrame, dict]:
    """Keep the tracks (:func:`track_cores`) that hold at least ``min_frames`` cores (frames); they are
    renumbered 0, 1, ... in their order.  Returns ``(kept, info)`` with ``n_tracks``, ``n_short``
    (dropped), ``n_kept``, ``n_cores_kept`` and ``min_frames``."""
    size = tracks.groupby("track")["track"].transform("size") if len(tracks) else pd.Series(dtype=np.int64)
    kept = tracks[(size >= int(min_frames)).to_numpy(bool)].copy() if len(tracks) else tracks.copy()
    old = kept["track"].to_numpy()
    _, first = np.unique(old, return_index=True)
    order = {int(t): k for k, t in enumerate(old[np.sort(first)])}
    kept["track"] = np.array([order[int(t)] for t in old], dtype=np.int64)
    n = int(tracks["track"].nunique()) if len(tracks) else 0
    info = {"n_tracks": n, "n_short": n - len(order), "n_kept": len(order), "n_cores_kept": int(len(kept)),
            "min_frames": int(min_frames)}
    return kept.reset_index(drop=True), info


def strongest_tracks(tracks: pd.DataFrame, n: int | None = None) -> list[int]:
    """Track numbers ordered by their peak |circulation| (strongest first), the first ``n`` (all if None)."""
    if tracks.empty:
        return []
    peak = np.abs(tracks["circulation"].astype(float)).groupby(tracks["track"]).max()
    order = peak.sort_values(ascending=False, kind="stable").index.astype(int).tolist()
    return order if n is None else order[: max(int(n), 0)]


# -------------------------------------------------------------------------------------------- stores
def _scene(store) -> dict:
    try:
        return store.scene()
    except ValueError:  # not valid TOML
        return {}


def grid_snapshot(snapshot, spacing: float, bounds: tuple[float, float, float, float], h: float,
                  kernel: str = "quartic"):
    """SPH-interpolate a snapshot's fluid ``u, v`` (:func:`analysis.fields.to_grid`) onto a grid of ``spacing``
    [m] covering ``bounds = (xmin, xmax, ymin, ymax)`` [m]; returns ``X, Y, U, V``."""
    xmin, xmax, ymin, ymax = (float(b) for b in bounds)
    nx = int(round((xmax - xmin) / spacing)) + 1
    ny = int(round((ymax - ymin) / spacing)) + 1
    bounds = (xmin, xmin + (nx - 1) * spacing, ymin, ymin + (ny - 1) * spacing)
    X, Y, g = fields.to_grid(snapshot, ["u", "v"], h, nx, ny, bounds=bounds, kernel=kernel)
    return X, Y, g["u"], g["v"]


def cores_from_store(store, times: Iterable[float], *, spacing: float | None = None,
                     bounds: Sequence[float] | None = None, h: float | None = None, kernel: str | None = None,
                     radius: float = 2.0, radius_units: str = "cells", min_cells: int = 4,
                     max_jump: float | None = None, max_gap: int = 1, min_area: float | None = None,
                     min_circulation: float = 0.0, min_circulation_fraction: float = 0.05, min_frames: int = 3,
                     return_info: bool = False):
    """Vortex cores of a store's snapshots at ``times`` [s], filtered, and their tracks.

    For each time the nearest committed frame (``store.snapshot``) is read once (repeated frames are
    skipped), its fluid particles' ``u, v`` are interpolated to a grid (:func:`grid_snapshot`) and
    :func:`find_cores` runs on it.  Defaults from the store's scene.toml: ``spacing = numerics.dx``,
    ``h = numerics.h_factor * numerics.dx`` (h_factor 1.25), ``kernel = numerics.kernel`` (quartic);
    ``bounds`` the bounding box of the first frame's fluid particles; ``max_jump`` 10 grid cells.  The cores
    of all frames then go through :func:`filter_cores` (``min_area``, default :func:`min_core_area` of
    ``h`` and ``kernel``; ``min_circulation``; ``min_circulation_fraction`` of the strongest core, default
    0.05; pass 0 for none), the kept cores are linked by :func:`track_cores` and the tracks shorter than
    ``min_frames`` frames (default 3; 1 for none) dropped by :func:`filter_tracks`.  Returns ``(cores,
    tracks)``: the kept cores with ``frame`` (index of the frame in the store), ``step`` and ``t`` columns,
    and the kept tracks; with ``return_info`` also a dict: ``frames`` (analysed), the :func:`filter_cores`
    and :func:`filter_tracks` counts and thresholds (``n_cores`` found, ``n_small``, ``n_weak``,
    ``n_tracks`` linked, ``n_short``, ``n_kept`` tracks, ...).
    """
    num = _scene(store).get("numerics", {})
    if spacing is None:
        if "dx" not in num:
            raise ValueError("spacing not given and the store's scene has no numerics.dx")
        spacing = float(num["dx"])
    if h is None:
        if "dx" not in num:
            raise ValueError("h not given and the store's scene has no numerics.dx")
        h = float(num.get("h_factor", 1.25)) * float(num["dx"])
    kernel = kernel or str(num.get("kernel", "quartic"))
    max_jump = 10.0 * spacing if max_jump is None else float(max_jump)
    min_area = min_core_area(h, kernel) if min_area is None else float(min_area)
    frames = store.frames()
    ft = frames["t"].to_numpy(np.float64)
    picked = sorted({int(np.argmin(np.abs(ft - float(t)))) for t in times})
    out = []
    for f in picked:
        snap = store.frame(int(frames["step"].iloc[f]))
        if bounds is None:
            fl = snap[snap["kind"].astype(str) == "fluid"]
            bounds = (fl["x"].min(), fl["x"].max(), fl["y"].min(), fl["y"].max())
        X, Y, U, V = grid_snapshot(snap, spacing, bounds, h, kernel)
        c = find_cores(X, Y, U, V, radius, radius_units=radius_units, min_cells=min_cells)
        c.insert(0, "t", float(ft[f]))
        c.insert(0, "step", int(frames["step"].iloc[f]))
        c.insert(0, "frame", f)
        out.append(c)
    cores = pd.concat(out, ignore_index=True) if out else pd.DataFrame(columns=["frame", "step", "t", *CORE_COLUMNS])
    kept, info_c = filter_cores(cores, min_area=min_area, min_circulation=min_circulation,
                                min_circulation_fraction=min_circulation_fraction)
    tracks, info_t = filter_tracks(track_cores(kept, max_jump, max_gap=max_gap), min_frames)
    if not return_info:
        return kept, tracks
    info = {"frames": len(picked), "spacing": float(spacing), **info_c, "n_tracks": info_t["n_tracks"],
            "n_short": info_t["n_short"], "n_tracks_kept": info_t["n_kept"],
            "n_cores_in_tracks": info_t["n_cores_kept"], "min_frames": info_t["min_frames"]}
    return kept, tracks, info


# --------------------------------------------------------------------------------------------- plots
def track_figure(tracks: pd.DataFrame, path, *, outline=None, field=None, title: str = "", label_top: int = 5):
    """Vortex-centre tracks: each track's centre path [m], marker size by |circulation|, colour by sign.

    ``field``: optional ``(X, Y, omega)`` drawn underneath as a vorticity map [1/s]; ``outline``: optional
    ``(N, 2)`` polyline [m].  Only the ``label_top`` tracks of largest peak |circulation|
    (:func:`strongest_tracks`) get their number written at their last centre (all are drawn).  Uses
    :func:`analysis.plots.new_figure`; saves a PNG and returns its path.
    """
    fig, axes = plots.new_figure(1, 1, size=(6.0, 5.0))
    ax = axes[0, 0]
    if field is not None:
        Xf, Yf, om = field
        lim = np.nanmax(np.abs(om)) if np.isfinite(om).any() else 1.0
        pc = ax.pcolormesh(Xf, Yf, om, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="nearest")
        fig.colorbar(pc, ax=ax).set_label("vorticity omega [1/s]", fontsize=plots.STYLE["axes.labelsize"])
    gmax = float(np.nanmax(np.abs(tracks["circulation"]))) if len(tracks) else 1.0
    labelled = set(strongest_tracks(tracks, label_top))
    for k, tr in tracks.groupby("track"):
        colour = "tab:red" if int(tr["sign"].iloc[0]) > 0 else "tab:blue"
        ax.plot(tr["xc"], tr["yc"], "-", color=colour, linewidth=1.0)
        size = 10.0 + 40.0 * np.abs(tr["circulation"].to_numpy(float)) / (gmax or 1.0)
        ax.scatter(tr["xc"], tr["yc"], s=size, color=colour, zorder=3)
        if k in labelled:
            ax.annotate(str(k), (tr["xc"].iloc[-1], tr["yc"].iloc[-1]), fontsize=8, fontweight="bold",
                        xytext=(3, 3), textcoords="offset points")
    if outline is not None:
        ol = np.asarray(outline, float).reshape(-1, 2)
        ax.plot(np.r_[ol[:, 0], ol[0, 0]], np.r_[ol[:, 1], ol[0, 1]], "-", color="k", linewidth=1.0)
    ax.set_aspect("equal", adjustable="datalim")
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title or "vortex-centre tracks (red: CCW)")
    return plots.save(fig, path)
