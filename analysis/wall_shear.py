"""Wall shear stress along a wall polyline from a stored frame.

Contract
--------
* :func:`wall_shear` returns, at stations along a polyline (the endocardium, a channel wall), the wall shear
  stress tau_w = mu du_t/dn at the wall, with u_t the velocity component along the wall and n the normal into
  the fluid.  The velocity is the SPH interpolation of the frame's fluid particles (:func:`analysis.fields.
  interpolate`) at two points on the normal, at distances d and 2 d from the wall; with u_t(0) = u_t,w (the
  wall's tangential velocity, 0 by default) the one-sided second-order difference
  du_t/dn = (4 (u_1 - u_w) - (u_2 - u_w)) / (2 d) is exact for a profile quadratic in n (plane Poiseuille flow).
  ``d`` defaults to the kernel support 2.5 h (quartic), where the interpolation is no longer truncated by the wall.
* The sign: tau_w > 0 where the near-wall flow runs along the polyline's direction.
* A moving wall (the beating ventricle): the store's outline is the wall at t = 0.  :func:`moving_stations`
  carries each station with the wall particles nearest to it at t = 0 (their mean displacement, matched by
  id, inverse-distance weighted), takes the tangent from the carried stations' central differences, and the
  wall's tangential velocity u_t,w from the same particles' velocities; :func:`wall_shear` then takes those
  stations (``at``) and that velocity per station.  The wall particles stand half a spacing outside the wall
  surface (Adami), so a station carried by a contraction by the factor f moves (1 - f) dx / 2 too little:
  0.15 dx at the ventricle's 30 % shortening, against the probes at 2.5 h = 3.1 dx.
* Plain numpy and scipy; the frame comes from a store read through :mod:`hemosph.io`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import fields
from hemosph.config.kinds import Kind


def stations(polyline: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``spacing`` along a polyline (M, 2): arc length s, positions (K, 2), unit tangents and the
    left-hand unit normals (K, 2)."""
    P = np.asarray(polyline, dtype=np.float64)
    seg = np.diff(P, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.arange(0.5 * spacing, cum[-1], spacing)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    w = (s - cum[k]) / lengths[k]
    pos = P[k] + w[:, None] * seg[k]
    tan = seg[k] / lengths[k][:, None]
    nor = np.column_stack([-tan[:, 1], tan[:, 0]])
    return s, pos, tan, nor


def wall_particles(snapshot) -> pd.DataFrame | None:
    """The first wall layer of a frame (kind ``wall``): id, x, y, u, v; None when the frame holds none."""
    kind = snapshot["kind"]
    sel = (kind == "wall") if kind.dtype == object or str(kind.dtype) == "category" else (kind == int(Kind.wall))
    w = snapshot.loc[np.asarray(sel), ["id", "x", "y", "u", "v"]]
    return w if len(w) else None


def moving_stations(s: np.ndarray, pos: np.ndarray, ref: pd.DataFrame, cur: pd.DataFrame, *, k: int = 3,
                    closed: bool = True):
    """Stations ``pos`` (K, 2) of the wall at the reference frame, carried to the current frame (module
    docstring): the mean displacement of the ``k`` wall particles of ``ref`` nearest each station (weights
    1 / distance), matched by id in ``cur``, among the wall particles both frames have (a valve's, which come
    and go as it opens and closes, are left out).  Returns (s, pos, tan, nor, u_w) with the tangents from
    central differences of the carried stations (wrapped around when ``closed``), left-hand normals and u_w
    the wall's tangential velocity per station.  Raises ValueError when fewer than ``k`` wall particles are
    common to both frames."""
    from scipy.spatial import cKDTree

    ref = ref[ref["id"].isin(cur["id"])]  # an opened valve's wall particles are gone: the chamber's carry it
    if len(ref) < k:
        raise ValueError(f"only {len(ref)} wall particles of the reference frame are in this frame (need {k})")
    dist, idx = cKDTree(ref[["x", "y"]].to_numpy(float)).query(pos, k=k)
    dist, idx = np.atleast_2d(dist.T).T, np.atleast_2d(idx.T).T
    w = 1.0 / np.maximum(dist, 1e-12 * max(float(np.ptp(pos)), 1.0))
    w /= w.sum(axis=1, keepdims=True)
    ids = ref["id"].to_numpy()[idx]
    c = cur.set_index("id")
    cx, cy = c["x"].to_numpy(float), c["y"].to_numpy(float)
    at = c.index.get_indexer(ids.ravel()).reshape(ids.shape)
    rx, ry = ref["x"].to_numpy(float)[idx], ref["y"].to_numpy(float)[idx]
    moved = pos + np.stack([np.sum(w * (cx[at] - rx), axis=1), np.sum(w * (cy[at] - ry), axis=1)], axis=1)
    uw = np.stack([np.sum(w * c["u"].to_numpy(float)[at], axis=1), np.sum(w * c["v"].to_numpy(float)[at], axis=1)],
                  axis=1)
    if closed:
        d = np.roll(moved, -1, axis=0) - np.roll(moved, 1, axis=0)
    else:
        d = np.gradient(moved, axis=0)
    tan = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    nor = np.column_stack([-tan[:, 1], tan[:, 0]])
    return s, moved, tan, nor, np.sum(uw * tan, axis=1)


def wall_shear(snapshot, polyline: np.ndarray, mu: float, h: float, *, spacing: float | None = None,
               d: float | None = None, inward: str = "left", wall_velocity=0.0,
               kernel: str = "quartic", at=None) -> pd.DataFrame:
    """tau_w at stations along ``polyline`` (see the module docstring); ``inward`` says on which side of the
    polyline's direction the fluid is (``left`` or ``right``).  ``at``: the stations (s, positions, tangents,
    left-hand normals) to use instead of ``polyline``'s (a moving wall's, :func:`moving_stations`);
    ``wall_velocity``: the wall's tangential velocity, one number or one per station.  Columns: s, x, y,
    u_t1, u_t2, tau_w (Pa); NaN where the interpolation is undefined (no fluid there)."""
    if inward not in ("left", "right"):
        raise ValueError("inward must be 'left' or 'right'")
    d = 2.5 * h if d is None else float(d)
    s, pos, tan, nor = stations(polyline, h if spacing is None else spacing) if at is None else at
    if inward == "right":
        nor = -nor
    pts = np.concatenate([pos + d * nor, pos + 2 * d * nor])
    vals = fields.interpolate(snapshot, pts, ["u", "v"], h, kernel=kernel)
    K = len(s)
    ut = vals["u"] * np.concatenate([tan[:, 0]] * 2) + vals["v"] * np.concatenate([tan[:, 1]] * 2)
    u1, u2 = ut[:K] - wall_velocity, ut[K:] - wall_velocity
    tau = mu * (4.0 * u1 - u2) / (2.0 * d)
    return pd.DataFrame({"s": s, "x": pos[:, 0], "y": pos[:, 1], "u_t1": u1 + wall_velocity,
                         "u_t2": u2 + wall_velocity, "tau_w": tau})
