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
* Plain numpy; the frame comes from a store read through :mod:`hemosph.io`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import fields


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


def wall_shear(snapshot, polyline: np.ndarray, mu: float, h: float, *, spacing: float | None = None,
               d: float | None = None, inward: str = "left", wall_velocity: float = 0.0,
               kernel: str = "quartic") -> pd.DataFrame:
    """tau_w at stations along ``polyline`` (see the module docstring); ``inward`` says on which side of the
    polyline's direction the fluid is (``left`` or ``right``).  Columns: s, x, y, u_t1, u_t2, tau_w (Pa); NaN
    where the interpolation is undefined (no fluid there)."""
    if inward not in ("left", "right"):
        raise ValueError("inward must be 'left' or 'right'")
    d = 2.5 * h if d is None else float(d)
    s, pos, tan, nor = stations(polyline, h if spacing is None else spacing)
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
