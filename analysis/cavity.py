"""Lid-driven cavity validation against Ghia, Ghia & Shin (1982).

Contract
--------
* Geometry: the square cavity ``[x0, x0 + L] x [y0, y0 + L]`` (``origin=(x0, y0)``, default
  ``(0, 0)``), lid at ``y = y0 + L`` moving at ``+U`` in x.  Snapshots are pandas DataFrames with at
  least ``kind, x, y, u, v, m, rho`` in SI units.
* Every profile is a DataFrame sorted by its coordinate and normalised by L and U: the vertical
  centreline profile has columns ``y, u`` (``y/L``, ``u/U`` along ``x = L/2``), the horizontal
  one ``x, v`` (``x/L``, ``v/U`` along ``y = L/2``).
* :func:`ghia` returns the reference tables (Ghia et al. 1982, Tables I and II) for Re = 100, 400
  and 1000, with a boolean ``misprint`` column flagging the known misprint (Re = 400,
  x = 0.9063, v = -0.23827) so strict pointwise checks can skip it.
* :func:`errors_at_ghia` compares profiles at Ghia's 17 points (in units of U);
  :func:`primary_vortex_centre` locates the primary vortex from the stream function;
  :func:`centreline_figure` draws the profiles over Ghia's points (style of :mod:`analysis.plots`).
* :data:`BOTELLA_PEYRET_1000` and :func:`spectral_extrema`: the extrema of the centreline profiles at Re = 1000
  (u_min on x = L/2, v_max and v_min on y = L/2) and their positions against the spectral solution of Botella &
  Peyret (1998), in per cent of the reference value.
* :data:`MORRIS_C10` and :data:`SHIFT_C20`: the scene overrides of the cavity's formulation until and since
  2026-12-16, for scripts whose results must keep meaning the same formulation when the default changes.

This module never imports the solver.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import cumulative_trapezoid

from . import fields, plots

__all__ = [
    "GHIA_RE",
    "GHIA_MISPRINTS",
    "GHIA_VORTEX_CENTRE",
    "ghia",
    "strip_profiles",
    "interp_profiles",
    "errors_at_ghia",
    "BOTELLA_PEYRET_1000",
    "spectral_extrema",
    "primary_vortex_centre",
    "centreline_figure",
]

GHIA_RE = (100, 400, 1000)

# the cavity scene's numerics until 2026-12-16: relative EOS with p_b = 0, Morris walls, no diffusion, no
# shifting, c = 10 U, cfl = 0.25 (the benchmarks' history rows and the validation's older cases)
MORRIS_C10 = {"numerics.wall": "morris", "numerics.density_diffusion": "none", "numerics.shifting": "none",
              "numerics.background_pressure": 0.0, "numerics.c_factor": 10.0, "numerics.cfl": 0.25,
              "numerics.force_factor": 0.25, "numerics.visc_factor": 0.125}
# since 2026-12-16 (geometries/cavity.toml): the stability map's cheapest safe setting
SHIFT_C20 = {"numerics.wall": "adami", "numerics.density_diffusion": "molteni", "numerics.shifting": "fickian",
             "numerics.background_pressure": 1.0, "numerics.c_factor": 20.0, "numerics.cfl": 0.375,
             "numerics.force_factor": 0.375, "numerics.visc_factor": 0.1875}

#: Known misprints in Ghia et al. (1982): {Re: {"u" or "v": [coordinate in units of L]}}.
#: Table II, Re = 400, x = 0.9063 prints v = -0.23827, which breaks the monotone run between its
#: neighbours (-0.44993 at 0.8594 and -0.22847 at 0.9453).
GHIA_MISPRINTS: dict[int, dict[str, list[float]]] = {400: {"v": [0.9063]}}

#: Primary vortex centre (x/L, y/L) from Ghia et al. (1982), Table III.
GHIA_VORTEX_CENTRE: dict[int, tuple[float, float]] = {
    100: (0.6172, 0.7344),
    400: (0.5547, 0.6055),
    1000: (0.5313, 0.5625),
}

#: The centreline extrema at Re = 1000 of the spectral (Chebyshev, N = 160) solution of Botella, O. & Peyret, R.
#: (1998) "Benchmark spectral results on the lid-driven cavity flow", Computers & Fluids 27(4), 421-433, Table 9:
#: {name: (value / U, position / L)}; u_min on the vertical centreline x = L/2 (position = y), v_max and v_min
#: on the horizontal centreline y = L/2 (position = x).  Ghia et al.'s (1982) table is about 1.5 % off these.
BOTELLA_PEYRET_1000: dict[str, tuple[float, float]] = {
    "u_min": (-0.3885698, 0.1717),
    "v_max": (0.3769447, 0.1578),
    "v_min": (-0.5270771, 0.9092),
}

_U_FILE = "ghia1982_u_vertical.csv"
_V_FILE = "ghia1982_v_horizontal.csv"


def _read_table(name: str) -> pd.DataFrame:
    with resources.files("analysis.data").joinpath(name).open("r") as fh:
        df = pd.read_csv(fh)
    df.columns = [str(c).strip() for c in df.columns]
    first = df.columns[0]
    return df.rename(columns={first: first.lower()})


def ghia(re: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Reference centreline profiles of Ghia, Ghia & Shin (1982), J. Comput. Phys. 48, 387-411.

    Table I gives u/U along the vertical centreline x = L/2 and Table II v/U along the horizontal
    centreline y = L/2, 17 points each (including both walls), coordinates in units of L.

    Returns ``(u_table, v_table)``: DataFrames with columns ``y, u, misprint`` and
    ``x, v, misprint``; ``misprint`` is True only for the entries in :data:`GHIA_MISPRINTS`
    (Re = 400, x = 0.9063).  ValueError for Re other than 100, 400, 1000.
    """
    try:
        re = int(re)
    except (TypeError, ValueError):
        raise ValueError(f"Re must be one of {GHIA_RE}, got {re!r}") from None
    if re not in GHIA_RE:
        raise ValueError(f"Ghia et al. (1982) tabulate Re in {GHIA_RE}, got {re}")
    col = f"Re{re}"
    tables = []
    for name, c, q in ((_U_FILE, "y", "u"), (_V_FILE, "x", "v")):
        raw = _read_table(name)
        df = pd.DataFrame({c: raw[c].astype(float), q: raw[col].astype(float)})
        bad = GHIA_MISPRINTS.get(re, {}).get(q, [])
        near = np.isclose(df[c].to_numpy()[:, None], np.asarray(bad, float)[None, :], atol=5e-5)
        df["misprint"] = near.any(axis=1)
        tables.append(df.sort_values(c, ignore_index=True))
    return tables[0], tables[1]


def _fluid(snapshot, kinds):
    return fields.select_particles(snapshot, kinds)


def strip_profiles(
    snapshot,
    L: float,
    U: float,
    dx: float,
    *,
    kinds: Iterable[str] | None = ("fluid",),
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Centreline profiles from the particles themselves (the paper's method).

    Particles with ``|x - L/2| <= dx/2`` give u(y) and those with ``|y - L/2| <= dx/2`` give v(x)
    (positions relative to ``origin``).  Returns ``(prof_u[y, u], prof_v[x, v])`` with
    ``y/L, u/U`` and ``x/L, v/U``, sorted by coordinate; no wall values are added.
    """
    c = _fluid(snapshot, kinds)
    x = np.asarray(c["x"], float) - origin[0]
    y = np.asarray(c["y"], float) - origin[1]
    u = np.asarray(c["u"], float)
    v = np.asarray(c["v"], float)
    half = 0.5 * float(dx)
    # a tiny tolerance so lattice particles exactly on the strip edge are kept despite round-off
    tol = 1e-9 * max(float(L), 1.0)
    sx = np.abs(x - 0.5 * L) <= half + tol
    sy = np.abs(y - 0.5 * L) <= half + tol
    prof_u = pd.DataFrame({"y": y[sx] / L, "u": u[sx] / U}).sort_values("y", ignore_index=True)
    prof_v = pd.DataFrame({"x": x[sy] / L, "v": v[sy] / U}).sort_values("x", ignore_index=True)
    return prof_u, prof_v


def interp_profiles(
    snapshot,
    L: float,
    U: float,
    h: float,
    kernel: str = "quartic",
    n: int = 129,
    *,
    kinds: Iterable[str] | None = ("fluid",),
    origin: tuple[float, float] = (0.0, 0.0),
    min_shepard: float = 0.5,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Centreline profiles by SPH interpolation (:func:`analysis.fields.interpolate`).

    Interpolates u on ``x = L/2`` and v on ``y = L/2`` at the ``n - 2`` interior points of
    ``linspace(0, L, n)`` (Shepard-normalised, fluid particles only by default); points masked by
    the Shepard threshold (within about h of a wall) are dropped, and the wall values of the
    boundary condition are appended: u(0) = 0, u(L) = U (lid), v(0) = v(L) = 0.
    Returns ``(prof_u[y, u], prof_v[x, v])`` normalised by L and U.
    """
    s = np.linspace(0.0, 1.0, int(n))[1:-1]
    x0, y0 = origin
    pu = np.column_stack([np.full_like(s, x0 + 0.5 * L), y0 + s * L])
    pv = np.column_stack([x0 + s * L, np.full_like(s, y0 + 0.5 * L)])
    iu = fields.interpolate(snapshot, pu, ["u"], h, kernel=kernel, kinds=kinds, min_shepard=min_shepard)
    iv = fields.interpolate(snapshot, pv, ["v"], h, kernel=kernel, kinds=kinds, min_shepard=min_shepard)
    prof_u = pd.DataFrame({"y": np.r_[0.0, s, 1.0], "u": np.r_[0.0, iu["u"] / U, 1.0]})
    prof_v = pd.DataFrame({"x": np.r_[0.0, s, 1.0], "v": np.r_[0.0, iv["v"] / U, 0.0]})
    return prof_u.dropna(ignore_index=True), prof_v.dropna(ignore_index=True)


def closed_strip_profiles(snapshot, L: float, U: float, dx: float, **kw) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`strip_profiles` closed with the wall values: u = 0 at the bottom (y = 0) and U at the lid
    (y = 1), v = 0 at both side walls (x = 0, 1), in units of L and U."""
    pu, pv = strip_profiles(snapshot, L, U, dx, **kw)
    pu = pd.concat([pd.DataFrame({"y": [0.0], "u": [0.0]}), pu, pd.DataFrame({"y": [1.0], "u": [1.0]})],
                   ignore_index=True)
    pv = pd.concat([pd.DataFrame({"x": [0.0], "v": [0.0]}), pv, pd.DataFrame({"x": [1.0], "v": [0.0]})],
                   ignore_index=True)
    return pu, pv


def averaged_profiles(snapshots, L: float, U: float, dx: float, *, h: float | None = None,
                      kernel: str = "quartic", n_grid: int = 257) -> dict:
    """Centreline profiles averaged over ``snapshots`` (an iterable of snapshot frames) on a common grid of
    ``n_grid`` points in [0, 1]: ``{"strip": (u(y), v(x))}`` from :func:`closed_strip_profiles` and, when
    ``h`` is given, ``"interp"`` from :func:`interp_profiles` (Shepard-normalised SPH interpolation with
    ``kernel``).  Each profile is linearly interpolated onto the grid before the average; the frames are
    weighted equally (the time average of validation/cavity_ghia.py and the sweeps)."""
    grid = np.linspace(0.0, 1.0, n_grid)
    acc = {"strip": ([], [])} | ({"interp": ([], [])} if h is not None else {})
    for snap in snapshots:
        pu, pv = closed_strip_profiles(snap, L, U, dx)
        acc["strip"][0].append(np.interp(grid, pu.y, pu.u))
        acc["strip"][1].append(np.interp(grid, pv.x, pv.v))
        if h is not None:
            qu, qv = interp_profiles(snap, L, U, h, kernel)
            acc["interp"][0].append(np.interp(grid, qu.y, qu.u))
            acc["interp"][1].append(np.interp(grid, qv.x, qv.v))
    if not acc["strip"][0]:
        raise ValueError("averaged_profiles: no snapshots to average")
    return {k: (pd.DataFrame({"y": grid, "u": np.mean(us, axis=0)}),
                pd.DataFrame({"x": grid, "v": np.mean(vs, axis=0)})) for k, (us, vs) in acc.items()}


def _profile_at(coord, val, at, wall_lo, wall_hi, wall_values):
    coord = np.asarray(coord, float)
    val = np.asarray(val, float)
    ok = np.isfinite(coord) & np.isfinite(val)
    coord, val = coord[ok], val[ok]
    order = np.argsort(coord, kind="stable")
    coord, val = coord[order], val[order]
    if wall_values:
        if coord.size == 0 or coord[0] > 1e-12:
            coord, val = np.r_[0.0, coord], np.r_[wall_lo, val]
        if coord[-1] < 1.0 - 1e-12:
            coord, val = np.r_[coord, 1.0], np.r_[val, wall_hi]
    if coord.size == 0:
        return np.full(np.shape(at), np.nan)
    return np.interp(at, coord, val, left=np.nan, right=np.nan)


def errors_at_ghia(
    profile_u: pd.DataFrame,
    profile_v: pd.DataFrame,
    re: int,
    *,
    wall_values: bool = True,
) -> dict:
    """Errors of centreline profiles at Ghia et al.'s (1982) 17 tabulated points, in units of U.

    Each profile (columns ``y, u`` and ``x, v``, normalised by L and U) is linearly interpolated
    (``np.interp``) at Ghia's coordinates; ``err = sim - ghia`` and

        rms = sqrt(mean(err^2)),   max = max |err|

    over **all 17 points, endpoints included** (they are the wall values 0 / 1, so a profile that
    carries the boundary condition contributes zero error there; this keeps the statistics
    comparable with studies that quote errors over the full table).  With ``wall_values=True``
    (default) a profile lacking the wall points (e.g. :func:`strip_profiles`) is closed with the
    boundary values u(0) = 0, u(1) = 1, v(0) = v(1) = 0 before interpolation; Ghia points outside
    the profile's range otherwise give NaN and are left out of the statistics.

    For Re = 400 the misprinted Table II entry (x = 0.9063, v = -0.23827; see
    :data:`GHIA_MISPRINTS`) is **excluded from the v statistics** (rms_v, max_v, n_v); it is
    still listed in the per-point table with ``used = False``.

    Returns ``{'rms_u', 'max_u', 'rms_v', 'max_v', 'n_u', 'n_v', 'points'}`` where ``points`` is a
    DataFrame with columns ``profile ('u'/'v'), coord, ghia, sim, err, misprint, used``.
    """
    tu, tv = ghia(re)
    rows = []
    out: dict = {}
    lines = (("u", profile_u, tu, "y", 0.0, 1.0), ("v", profile_v, tv, "x", 0.0, 0.0))
    for name, prof, tab, c, lo, hi in lines:
        at = tab[c].to_numpy(float)
        sim = _profile_at(prof[c], prof[name], at, lo, hi, wall_values)
        ref = tab[name].to_numpy(float)
        err = sim - ref
        mis = tab["misprint"].to_numpy(bool)
        used = np.isfinite(err) & ~mis
        e = err[used]
        out[f"rms_{name}"] = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
        out[f"max_{name}"] = float(np.max(np.abs(e))) if e.size else float("nan")
        out[f"n_{name}"] = int(e.size)
        rows.append(
            pd.DataFrame(
                {
                    "profile": name,
                    "coord": at,
                    "ghia": ref,
                    "sim": sim,
                    "err": err,
                    "misprint": mis,
                    "used": used,
                }
            )
        )
    out["points"] = pd.concat(rows, ignore_index=True)
    return out


def _extremum(coord, val, sign, half_width):
    """(value, position) of the largest ``sign * val``: the grid extremum refined by a least-squares parabola through
    the points within ``half_width`` of it (at least its two neighbours)."""
    coord = np.asarray(coord, float)
    val = np.asarray(val, float)
    ok = np.isfinite(coord) & np.isfinite(val)
    coord, val = coord[ok], val[ok]
    inner = (coord > 0.0) & (coord < 1.0)  # the wall values are not extrema of the jets
    ci, vi = coord[inner], val[inner]
    k = int(np.argmax(sign * vi))
    sel = np.abs(ci - ci[k]) <= half_width
    lo, hi = max(k - 1, 0), min(k + 2, ci.size)
    sel[lo:hi] = True
    if sel.sum() < 3:
        return float(vi[k]), float(ci[k])
    a, b, c = np.polyfit(ci[sel] - ci[k], vi[sel], 2)
    if sign * a < 0.0:  # a peak: its vertex, kept if inside the window
        off = -b / (2.0 * a)
        if abs(off) <= max(half_width, abs(ci[min(k + 1, ci.size - 1)] - ci[k])):
            return float(c - b * b / (4.0 * a)), float(ci[k] + off)
    return float(vi[k]), float(ci[k])


def spectral_extrema(profile_u: pd.DataFrame, profile_v: pd.DataFrame, *, half_width: float = 0.02) -> dict:
    """The extrema of centreline profiles at Re = 1000 against Botella & Peyret (1998), :data:`BOTELLA_PEYRET_1000`.

    ``profile_u`` (columns ``y, u``: u/U on x = L/2) gives u_min, ``profile_v`` (``x, v``: v/U on y = L/2) v_max and
    v_min, each the profile's extreme value inside (0, 1) refined by a least-squares parabola over the points within
    ``half_width`` (units of L) of the grid extremum (at least the two neighbours; the raw grid value where the fit
    has no vertex there).  Returns ``{name: {"value", "at", "ref", "ref_at", "err_pct", "shift"}}`` for name in
    u_min, v_max, v_min, with ``err_pct = 100 (|value| - |ref|) / |ref|`` (negative: a weaker jet than the
    spectral one) and ``shift = at - ref_at`` (units of L)."""
    out = {}
    for name, prof, c, q, sign in (("u_min", profile_u, "y", "u", -1.0), ("v_max", profile_v, "x", "v", 1.0),
                                   ("v_min", profile_v, "x", "v", -1.0)):
        val, at = _extremum(prof[c], prof[q], sign, half_width)
        ref, ref_at = BOTELLA_PEYRET_1000[name]
        out[name] = {"value": val, "at": at, "ref": ref, "ref_at": ref_at,
                     "err_pct": 100.0 * (abs(val) - abs(ref)) / abs(ref), "shift": at - ref_at}
    return out


def _fill_column(u_col, y, lo, hi):
    """Fill NaNs of one grid column by linear interpolation between valid nodes and the walls."""
    ok = np.isfinite(u_col)
    yy = np.r_[y[0], y[ok], y[-1]]
    uu = np.r_[lo, u_col[ok], hi]
    return np.where(ok, u_col, np.interp(y, yy, uu))


def primary_vortex_centre(
    snapshot,
    L: float,
    h: float,
    kernel: str = "quartic",
    n: int = 101,
    *,
    U: float = 1.0,
    kinds: Iterable[str] | None = ("fluid",),
    origin: tuple[float, float] = (0.0, 0.0),
    min_shepard: float = 0.5,
) -> tuple[float, float, float]:
    """Centre of the primary vortex from the stream function (cf. Ghia et al. 1982, Table III).

    1. u is SPH-interpolated (:func:`analysis.fields.interpolate`) on the ``n x n`` nodes of
       ``linspace(0, L, n)^2``.  Masked nodes (walls and within about h of them) are filled by the
       boundary condition: u = 0 on the side and bottom walls, u = U on the lid, and linear
       interpolation in y between the wall and the nearest valid nodes.
    2. Stream function ``psi(x, y) = int_0^y u(x, y') dy'`` (``u = dpsi/dy``, ``v = -dpsi/dx``,
       psi = 0 on the walls), by cumulative trapezoid from the bottom wall.
    3. The centre is the interior node of largest ``|psi|`` (the sign is not assumed: the lid
       moving at +U gives a clockwise vortex, psi < 0), refined by a least-squares quadratic
       ``psi ~ a + b x + c y + d x^2 + e x y + f y^2`` on its 3 x 3 neighbourhood whose stationary
       point is kept if it lies within that neighbourhood.

    Returns ``(xc/L, yc/L, psi_c/(U L))``.
    """
    n = int(n)
    if n < 5:
        raise ValueError("n must be >= 5")
    x0, y0 = origin
    s = np.linspace(0.0, 1.0, n)
    X, Y = np.meshgrid(s, s, indexing="xy")  # units of L; X[j, i] = s_i, Y[j, i] = s_j
    pts = np.column_stack([x0 + X.ravel() * L, y0 + Y.ravel() * L])
    ui = fields.interpolate(snapshot, pts, ["u"], h, kernel=kernel, kinds=kinds, min_shepard=min_shepard)
    ug = ui["u"].reshape(n, n) / U
    ug[:, 0] = 0.0
    ug[:, -1] = 0.0
    for i in range(1, n - 1):
        ug[:, i] = _fill_column(ug[:, i], s, 0.0, 1.0)
    psi = cumulative_trapezoid(ug, s, axis=0, initial=0.0)  # units of U L

    inner = np.abs(psi[1:-1, 1:-1])
    j, i = np.unravel_index(int(np.argmax(inner)), inner.shape)
    j += 1
    i += 1
    xc, yc, pc = float(s[i]), float(s[j]), float(psi[j, i])

    dxs = (X[j - 1 : j + 2, i - 1 : i + 2] - s[i]).ravel()
    dys = (Y[j - 1 : j + 2, i - 1 : i + 2] - s[j]).ravel()
    ps = psi[j - 1 : j + 2, i - 1 : i + 2].ravel()
    A = np.column_stack([np.ones_like(dxs), dxs, dys, dxs**2, dxs * dys, dys**2])
    coef, *_ = np.linalg.lstsq(A, ps, rcond=None)
    a, b, c, d, e, f = coef
    H = np.array([[2 * d, e], [e, 2 * f]])
    if abs(np.linalg.det(H)) > 0.0:
        ox, oy = np.linalg.solve(H, [-b, -c])
        cell = s[1] - s[0]
        if abs(ox) <= cell and abs(oy) <= cell:
            xc, yc = float(s[i] + ox), float(s[j] + oy)
            pc = float(a + b * ox + c * oy + d * ox**2 + e * ox * oy + f * oy**2)
    return xc, yc, pc


def centreline_figure(profiles: Mapping[str, tuple], re: int, path) -> Path:
    """Cavity centreline profiles against Ghia et al. (1982).

    ``profiles`` maps a legend label to ``(prof_u, prof_v)`` DataFrames as returned by
    :func:`strip_profiles` / :func:`interp_profiles` (columns
    ``y, u`` and ``x, v``, normalised by L and U).  Left panel: u/U against y/L on x = L/2;
    right panel: v/U against x/L on y = L/2; Ghia's points as open circles (the flagged misprint
    as a cross).  Saves a PNG and returns its path.
    """
    tu, tv = ghia(re)
    fig, axes = plots.new_figure(2, 1)
    axu, axv = axes[0]
    for label, (pu, pv) in profiles.items():
        axu.plot(pu["u"].to_numpy(float), pu["y"].to_numpy(float), label=str(label))
        axv.plot(pv["x"].to_numpy(float), pv["v"].to_numpy(float), label=str(label))
    for ax, tab, c, q in ((axu, tu, "y", "u"), (axv, tv, "x", "v")):
        good = ~tab["misprint"].to_numpy(bool)
        a, b = (tab[q], tab[c]) if q == "u" else (tab[c], tab[q])
        ax.plot(a[good], b[good], label=f"Ghia et al. 1982, Re={int(re)}", **plots.REF_STYLE)
        if (~good).any():
            ax.plot(a[~good], b[~good], "x", color="0.5", label="Ghia (misprint)")
    plots.apply_style(axu, xlabel="u/U [-]", ylabel="y/L [-]", title="u on x = L/2")
    plots.apply_style(axv, xlabel="x/L [-]", ylabel="v/U [-]", title="v on y = L/2")
    for ax in (axu, axv):
        ax.legend(loc="best", fontsize=plots.STYLE["legend.fontsize"])
    fig.suptitle(f"Lid-driven cavity, Re = {int(re)}", fontsize=plots.STYLE["axes.titlesize"])
    return plots.save(fig, path)
