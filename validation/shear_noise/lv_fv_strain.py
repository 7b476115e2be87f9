"""SPH's tau against the finite-volume solution's in the simplified left ventricle (issue 25, part 3).

Usage::

    python validation/shear_noise/lv_fv_strain.py                 # dx = 1 mm, to t = 0.3 s (~2 min)
    python validation/shear_noise/lv_fv_strain.py --dx 0.0005     # the scene's default resolution
    python validation/shear_noise/lv_fv_strain.py --skip-run      # compare a finished run again

Runs geometries/lv_simplified.toml with every fluid particle tracked (``runs/shear_noise/lv_dx<dx>mm``,
samples every 0.05 s) and compares each particle's sampled tau at t = 0.3 s (the engine's mu sqrt(2 D:D) of the
step that ended there) with the FV tau at its position: tau_FV = mu sqrt((du/dx - dv/dy)^2 + (du/dy + dv/dx)^2)
(the traceless strain rate; the FV field is divergence-free to its discretisation) by central differences of
the committed FV field ``validation/lv_simplified/fv_field_N400_t0.3.npz`` (0.25 mm grid), bilinearly
interpolated.  Particles within ``--band`` (default 3 h) of the outline are left out: there the SPH gradient
mixes the wall dummies' extrapolated velocity and the FV one resolves a separated layer (sph_vs_fv.md).
Prints and writes ``validation/shear_noise/lv_fv_strain.csv`` (one row per dx): median and RMS of
tau_SPH - tau_FV, median tau_FV and tau_SPH, their correlation, and the run's noise floor
(:func:`analysis.shear.noise_floor`), all in Pa.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import hemosph  # noqa: E402
from analysis import fv_compare, shear  # noqa: E402

FV = ROOT / "validation" / "lv_simplified"
OUT = ROOT / "validation" / "shear_noise"
T = 0.3


def fv_tau(mu: float, N: int = 400, t: float = T):
    """An interpolator of tau_FV at points (NaN outside the grid), from the FV field's traceless strain rate."""
    from scipy.interpolate import RegularGridInterpolator

    with np.load(fv_compare.fv_field_path(FV, N, t)) as f:
        x, y, u, v = f["x"], f["y"], f["u"].astype(float), f["v"].astype(float)
    dudx, dudy = np.gradient(u, x, y)
    dvdx, dvdy = np.gradient(v, x, y)
    tau = mu * np.sqrt((dudx - dvdy) ** 2 + (dudy + dvdx) ** 2)
    return RegularGridInterpolator((x, y), tau, bounds_error=False, fill_value=np.nan)


def _outline_distance(store, x, y):
    from matplotlib.path import Path as MPath

    outline = np.asarray(store.geometry()["outline"], float)
    seg_a, seg_b = outline, np.roll(outline, -1, axis=0)
    d = np.full(x.size, np.inf)
    for a, b in zip(seg_a, seg_b):
        ab = b - a
        s = np.clip(((x - a[0]) * ab[0] + (y - a[1]) * ab[1]) / max(ab @ ab, 1e-30), 0.0, 1.0)
        d = np.minimum(d, np.hypot(x - a[0] - s * ab[0], y - a[1] - s * ab[1]))
    return d, MPath(outline)


def compare(run: Path, band_h: float) -> dict:
    st = hemosph.open_store(run)
    sc = hemosph.load_scene(run / "scene.toml")
    mu = sc.fluid.rho0 * sc.fluid.nu
    sm = st.samples(columns=["id", "t", "x", "y", "tau", "kind"] if "kind" in st.schema("samples").names
                    else ["id", "t", "x", "y", "tau"])
    t_near = sm.t.iloc[np.argmin(np.abs(sm.t.to_numpy() - T))]
    s = sm[np.abs(sm.t - t_near) < 1e-9]
    if "kind" in s.columns:
        s = s[s.kind.astype(str) == "fluid"]
    x, y, tau = s.x.to_numpy(float), s.y.to_numpy(float), s.tau.to_numpy(float)
    d, _ = _outline_distance(st, x, y)
    keep = d > band_h * sc.h
    ref = fv_tau(mu)(np.column_stack([x, y]))
    keep &= np.isfinite(ref) & np.isfinite(tau)
    a, b = tau[keep], ref[keep]
    fl = shear.noise_floor(st)
    return {"dx": sc.numerics.dx, "t": float(t_near), "band_h": band_h, "particles": int(keep.sum()),
            "median_tau_fv": float(np.median(b)), "median_tau_sph": float(np.median(a)),
            "p95_tau_fv": float(np.percentile(b, 95)), "p95_tau_sph": float(np.percentile(a, 95)),
            "median_diff": float(np.median(a - b)), "rms_diff": float(np.sqrt(np.mean((a - b) ** 2))),
            "median_abs_diff": float(np.median(np.abs(a - b))), "corr": float(np.corrcoef(a, b)[0, 1]),
            "floor_median": fl["tau_median"], "floor_p99": fl["tau_p99"], "mu_U_over_h": fl["scale"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.001])
    ap.add_argument("--band", type=float, default=3.0, help="leave out particles within BAND h of the outline")
    ap.add_argument("--skip-run", action="store_true")
    a = ap.parse_args(argv)
    path = OUT / "lv_fv_strain.csv"
    old = pd.read_csv(path) if path.exists() else pd.DataFrame()
    rows = []
    for dx in a.dx:
        run = ROOT / "runs" / "shear_noise" / f"lv_dx{dx * 1e3:g}mm"
        prev = old[np.isclose(old.dx, dx)] if not old.empty else old
        wall = float(prev.wall_s.iloc[0]) if a.skip_run and not prev.empty else float("nan")  # the run's own
        if not a.skip_run:
            import shutil

            if run.exists():
                shutil.rmtree(run)
            run.parent.mkdir(parents=True, exist_ok=True)
            scene = hemosph.load_scene("lv_simplified", {"numerics.dx": dx, "tracking.select": "all",
                                                         "tracking.interval": 0.05, "output.frame_interval": 0.05})
            t0 = time.perf_counter()
            hemosph.simulate(scene, out=run, t_end=T + 1e-9, progress=False)
            wall = time.perf_counter() - t0
        r = {**compare(run, a.band), "wall_s": wall}
        rows.append(r)
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
    new = pd.DataFrame(rows)
    if not old.empty:
        old = old[~old.dx.isin(new.dx)]
    pd.concat([old, new], ignore_index=True).sort_values("dx").to_csv(path, index=False, float_format="%.6g")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
