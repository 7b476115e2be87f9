"""Compare velocity profiles of the simplified LV against the finite-volume (OpenFOAM) reference.

The FV reference is made by ``validation/lv_simplified_fv.py``; it writes one CSV per mesh and time,
``fv_N{N}_t{t:g}.csv`` (e.g. ``fv_N100_t0.6.csv``), with columns ``line, s, x, y, u, v`` (SI units).
This module has no OpenFOAM dependency: it only reads those CSV files.

Sampling lines (:data:`LINES`), each a straight segment from ``start`` to ``end``; ``s`` is the distance
from ``start`` along the segment (m):

* ``x=0.025``: vertical, from (0.025, -0.10) to (0.025, 0) -- ``s = y + 0.10``
* ``y=-0.02``, ``y=-0.05``, ``y=-0.08``: horizontal, from (0, y) to (0.05, y) -- ``s = x``

Use :func:`line_points` to sample an SPH result at the same points.  Typical use::

    from analysis import fv_compare
    table = fv_compare.compare(sph, "validation/lv_simplified", N=100)   # sph: line, time, s, u, v
    fv_compare.overlay_figure(sph, "validation/lv_simplified", N=100, time=0.6).savefig("sph_fv_t0.6.png")

Besides the lines, the FV velocity field itself is kept on a regular 0.25 mm grid, ``fv_field_N{N}_t{t:g}.npz``
(:func:`write_field`, :func:`read_field`): :func:`field_difference` compares every SPH particle's own
velocity with FV at its position, and :func:`binned_rms` maps where the two differ.

Differences are ``SPH - FV`` with FV linearly interpolated onto the SPH ``s`` values; SPH points outside
the FV line are dropped.  RMS and max(|.|) are reported in m/s and as fractions of ``u_peak``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["U_PEAK", "LINES", "TIMES", "line_points", "fv_csv_path", "read_fv", "compare", "profiles_figure",
           "overlay_figure", "fv_field_path", "write_field", "read_field", "FVGrid", "field_difference",
           "binned_rms"]

U_PEAK = 0.4  # m/s, peak inlet velocity of geometries/lv_simplified.toml
TIMES = (0.3, 0.6)  # s, the sampled instants (peak inflow and end of the cycle)

# name -> (start (x, y), end (x, y)), m
LINES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "x=0.025": ((0.025, -0.10), (0.025, 0.0)),
    "y=-0.02": ((0.0, -0.02), (0.05, -0.02)),
    "y=-0.05": ((0.0, -0.05), (0.05, -0.05)),
    "y=-0.08": ((0.0, -0.08), (0.05, -0.08)),
}

_TOL_T = 1e-6  # s, times closer than this are the same instant


def line_points(line: str, ds: float = 2.5e-4) -> pd.DataFrame:
    """Points along ``line`` every ``ds`` metres (both ends included): DataFrame with line, s, x, y."""
    (x0, y0), (x1, y1) = LINES[line]
    length = float(np.hypot(x1 - x0, y1 - y0))
    n = int(round(length / ds)) + 1
    s = np.linspace(0.0, length, n)
    f = s / length
    return pd.DataFrame({"line": line, "s": s, "x": x0 + f * (x1 - x0), "y": y0 + f * (y1 - y0)})


def fv_csv_path(fv_csv_dir: str | Path, N: int, time: float) -> Path:
    """The FV profile file for mesh ``N`` (cells across the width) at ``time``."""
    return Path(fv_csv_dir) / f"fv_N{int(N)}_t{float(time):g}.csv"


def read_fv(fv_csv_dir: str | Path, N: int, times=None) -> pd.DataFrame:
    """FV profiles of mesh ``N`` at ``times`` (default: every ``fv_N{N}_t*.csv`` found), with a ``time`` column."""
    d = Path(fv_csv_dir)
    if times is None:
        files = sorted(d.glob(f"fv_N{int(N)}_t*.csv"))
        times = [float(f.stem.split("_t", 1)[1]) for f in files]
    frames = []
    for t in times:
        p = fv_csv_path(d, N, t)
        if not p.exists():
            raise FileNotFoundError(f"no FV profile {p} (run validation/lv_simplified_fv.py --cells {N})")
        df = pd.read_csv(p)
        df.insert(1, "time", float(t))
        frames.append(df)
    if not frames:
        raise FileNotFoundError(f"no FV profiles fv_N{N}_t*.csv in {d}")
    return pd.concat(frames, ignore_index=True)


def fv_field_path(fv_csv_dir: str | Path, N: int, time: float) -> Path:
    """The FV velocity-field file (regular grid, :func:`write_field`) for mesh ``N`` at ``time``."""
    return Path(fv_csv_dir) / f"fv_field_N{int(N)}_t{float(time):g}.npz"


def write_field(path: str | Path, x: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray) -> None:
    """Store a velocity field on the regular grid x (nx,) by y (ny,), u and v of shape (nx, ny), m and m/s,
    as a compressed npz of float32 (the FV solution is sampled, not stored cell by cell: 0.25 mm grid, about
    0.5 MB for the simplified LV)."""
    np.savez_compressed(path, x=np.asarray(x, np.float64), y=np.asarray(y, np.float64),
                        u=np.asarray(u, np.float32), v=np.asarray(v, np.float32))


class FVGrid:
    """A velocity field on a regular grid, bilinearly interpolated: ``grid(x, y)`` -> (u, v) arrays.
    Points outside the grid are clipped onto its edge."""

    def __init__(self, x: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray):
        from scipy.interpolate import RegularGridInterpolator

        self.x, self.y = np.asarray(x, float), np.asarray(y, float)
        if u.shape != (self.x.size, self.y.size) or v.shape != u.shape:
            raise ValueError(f"u, v must have shape {(self.x.size, self.y.size)}, got {u.shape}, {v.shape}")
        self._uv = RegularGridInterpolator((self.x, self.y), np.stack([u, v], axis=-1).astype(float))

    def sample(self, x, y) -> np.ndarray:
        """(u, v) at the points, shape (n, 2)."""
        pts = np.column_stack([np.clip(np.asarray(x, float), self.x[0], self.x[-1]),
                               np.clip(np.asarray(y, float), self.y[0], self.y[-1])])
        return self._uv(pts)

    def __call__(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        uv = self.sample(x, y)
        return uv[:, 0], uv[:, 1]


def read_field(fv_csv_dir: str | Path, N: int, time: float) -> FVGrid:
    """The FV velocity field of mesh ``N`` at ``time`` (written by ``validation/lv_simplified_fv.py``)."""
    p = fv_field_path(fv_csv_dir, N, time)
    if not p.exists():
        raise FileNotFoundError(f"no FV field {p} (run validation/lv_simplified_fv.py --cells {N})")
    with np.load(p) as d:
        return FVGrid(d["x"], d["y"], d["u"], d["v"])


def field_difference(x, y, u, v, grid: FVGrid) -> pd.DataFrame:
    """SPH minus FV at the particles themselves: columns x, y, u, v (SPH), u_fv, v_fv, du, dv.  No SPH
    interpolation is involved (each particle's own velocity against the FV field at its position), so the
    difference is not smoothed over a kernel support near the walls."""
    uf, vf = grid(x, y)
    out = pd.DataFrame({"x": np.asarray(x, float), "y": np.asarray(y, float), "u": np.asarray(u, float),
                        "v": np.asarray(v, float), "u_fv": uf, "v_fv": vf})
    out["du"] = out["u"] - out["u_fv"]
    out["dv"] = out["v"] - out["v_fv"]
    return out


def binned_rms(diff: pd.DataFrame, xedges: np.ndarray, yedges: np.ndarray, u_peak: float = U_PEAK) -> np.ndarray:
    """RMS of the velocity difference |(du, dv)| in each (x, y) bin, as a fraction of ``u_peak``: an array
    of shape (len(xedges) - 1, len(yedges) - 1), NaN where a bin holds no particle."""
    ix = np.digitize(diff["x"].to_numpy(), xedges) - 1
    iy = np.digitize(diff["y"].to_numpy(), yedges) - 1
    nx, ny = len(xedges) - 1, len(yedges) - 1
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    e2 = (diff["du"].to_numpy() ** 2 + diff["dv"].to_numpy() ** 2)[ok]
    flat = ix[ok] * ny + iy[ok]
    s = np.bincount(flat, e2, nx * ny)
    n = np.bincount(flat, None, nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (np.sqrt(s / n) / u_peak).reshape(nx, ny)


def _stats(d: np.ndarray) -> tuple[float, float]:
    if d.size == 0:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d)))


def compare_profiles(a: pd.DataFrame, b: pd.DataFrame, u_peak: float = U_PEAK) -> pd.DataFrame:
    """Per (line, time) RMS and max of ``a - b`` for u and v, ``b`` interpolated (linearly in s) onto ``a``'s s.

    Both frames need columns line, time, s, u, v.  Returns one row per (line, time) present in both, with
    n (points compared), rms_u, max_u, rms_v, max_v (m/s) and the same divided by ``u_peak`` (``*_frac``).
    """
    rows = []
    for (line, t), ga in a.groupby(["line", "time"], sort=True):
        gb = b[(b["line"] == line) & (np.abs(b["time"] - t) < _TOL_T)].sort_values("s")
        if gb.empty:
            continue
        sb = gb["s"].to_numpy(float)
        sa = ga["s"].to_numpy(float)
        inside = (sa >= sb[0] - 1e-9) & (sa <= sb[-1] + 1e-9)
        sa = sa[inside]
        row = {"line": line, "time": float(t), "n": int(sa.size)}
        for c in ("u", "v"):
            d = ga[c].to_numpy(float)[inside] - np.interp(sa, sb, gb[c].to_numpy(float))
            rms, mx = _stats(d)
            row[f"rms_{c}"], row[f"max_{c}"] = rms, mx
        rows.append(row)
    out = pd.DataFrame(rows, columns=["line", "time", "n", "rms_u", "max_u", "rms_v", "max_v"])
    for c in ("rms_u", "max_u", "rms_v", "max_v"):
        out[f"{c}_frac"] = out[c] / u_peak
    return out


def compare(sph_profiles: pd.DataFrame, fv_csv_dir: str | Path, N: int, u_peak: float = U_PEAK) -> pd.DataFrame:
    """RMS and max differences (SPH - FV) of u and v per (line, time), in m/s and as fractions of ``u_peak``.

    ``sph_profiles`` has columns line, time, s, u, v (line names and s as in :data:`LINES`); the FV
    profiles of mesh ``N`` are read from ``fv_csv_dir`` for the times present in ``sph_profiles``.
    """
    need = {"line", "time", "s", "u", "v"}
    missing = need - set(sph_profiles.columns)
    if missing:
        raise ValueError(f"sph_profiles lacks columns {sorted(missing)}")
    times = sorted({round(float(t), 9) for t in sph_profiles["time"]})
    fv = read_fv(fv_csv_dir, N, times)
    return compare_profiles(sph_profiles, fv, u_peak)


def _axis_coord(line: str) -> tuple[str, str]:
    """The coordinate a line is plotted against (column, axis label)."""
    return ("y", "y [m]") if line.startswith("x=") else ("x", "x [m]")


def _with_xy(df: pd.DataFrame) -> pd.DataFrame:
    """Add x, y from line and s where they are missing."""
    if {"x", "y"} <= set(df.columns):
        return df
    df = df.copy()
    x = np.empty(len(df))
    y = np.empty(len(df))
    for line, idx in df.groupby("line").groups.items():
        (x0, y0), (x1, y1) = LINES[line]
        length = np.hypot(x1 - x0, y1 - y0)
        f = df.loc[idx, "s"].to_numpy(float) / length
        pos = df.index.get_indexer(idx)
        x[pos], y[pos] = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
    df["x"], df["y"] = x, y
    return df


def profiles_figure(sets: Mapping[str, pd.DataFrame], time: float, title: str | None = None,
                    styles: Mapping[str, dict] | None = None) -> Figure:
    """Overlay u and v along every line in :data:`LINES` for several profile sets at ``time``.

    ``sets`` maps a legend label to a frame with columns line, time, s, u, v (x, y optional).
    One panel per line; u in blue, v in orange, the line style distinguishes the sets.
    """
    fig = Figure(figsize=(11, 8), constrained_layout=True)
    axes = fig.subplots(2, 2).ravel()
    dashes = ["-", "--", ":", "-."]
    for ax, line in zip(axes, LINES):
        xcol, xlabel = _axis_coord(line)
        for k, (label, df) in enumerate(sets.items()):
            g = df[(df["line"] == line) & (np.abs(df["time"] - time) < _TOL_T)]
            if g.empty:
                continue
            g = _with_xy(g).sort_values("s")
            st = dict(ls=dashes[k % len(dashes)], lw=1.4)
            if styles and label in styles:
                st.update(styles[label])
            ax.plot(g[xcol], g["u"], color="C0", label=f"u, {label}", **st)
            ax.plot(g[xcol], g["v"], color="C1", label=f"v, {label}", **st)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("velocity [m/s]")
        ax.set_title(f"line {line} m")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or f"t = {time:g} s")
    return fig


def overlay_figure(sph_profiles: pd.DataFrame, fv_csv_dir: str | Path, N: int, time: float,
                   sph_label: str = "SPH", title: str | None = None) -> Figure:
    """SPH-vs-FV figure at ``time``: u and v along each line, SPH dashed, FV (mesh ``N``) solid."""
    fv = read_fv(fv_csv_dir, N, [time])
    sets = {f"FV N={N}": fv, sph_label: sph_profiles}
    styles = {f"FV N={N}": {"ls": "-"}, sph_label: {"ls": "--", "marker": ".", "ms": 3}}
    return profiles_figure(sets, time, title or f"simplified LV, SPH vs FV, t = {time:g} s", styles)
