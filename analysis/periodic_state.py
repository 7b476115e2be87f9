"""The periodic-state criterion of a run, read back from its store: per-cycle values, thresholds, verdict.

Contract
--------
* :func:`criterion_table` returns the store's ``periodic`` table (one row per cycle, written by
  :class:`hemosph.run.periodic.PeriodicMonitor` while the run went; empty when the run did not use the
  criterion) with each metric's threshold beside it: ``max(tolerance, noise_factor x floor)``, the
  tolerances and noise factor from the scene's ``[periodic]`` table as stored in scene.toml.
* :func:`verdict` says in one sentence which cycle was found periodic (or that none was, after how many).
* :func:`criterion_figure` plots every metric against the cycle number with its threshold and noise floor.
* Reads only the store (no solver, no numba).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: metric -> (floor column, tolerance key of [periodic], label)
METRICS = {
    "field_diff": ("field_floor", "field_tol", "velocity field, RMS difference / RMS speed"),
    "ke_change": ("ke_floor", "integral_tol", "kinetic energy, relative change"),
    "gamma_pos_change": ("gamma_pos_floor", "integral_tol", "circulation > 0, relative change"),
    "gamma_neg_change": ("gamma_neg_floor", "integral_tol", "circulation < 0, relative change"),
    "centre_shift": ("centre_floor", "centre_tol", "main vortex centre shift, m"),
}
DEFAULTS = {"field_tol": 0.05, "integral_tol": 0.02, "centre_tol": 3.0, "noise_factor": 2.0, "min_cycles": 3,
            "max_cycles": 0}


def settings(store) -> dict:
    """The ``[periodic]`` keys of the store's scene (defaults for those it lacks) and dx."""
    sc = store.scene()
    out = {**DEFAULTS, **sc.get("periodic", {})}
    out["dx"] = float(sc.get("numerics", {}).get("dx", np.nan))
    return out


def criterion_table(store) -> pd.DataFrame:
    """The ``periodic`` table with a ``<metric>_threshold`` column per metric (see the module docstring)."""
    if "periodic" not in store.tables:
        return pd.DataFrame()
    df = store.table("periodic").sort_values("cycle").reset_index(drop=True)
    s = settings(store)
    for m, (floor, tol, _) in METRICS.items():
        t = float(s[tol]) * (s["dx"] if tol == "centre_tol" else 1.0)
        df[f"{m}_threshold"] = np.maximum(t, float(s["noise_factor"]) * df[floor].to_numpy(float))
    return df


def verdict(df: pd.DataFrame, s: dict) -> str:
    """One sentence: the first periodic cycle, or none after the cycles run."""
    if df.empty:
        return "the run did not use the periodic-state criterion (periodic.max_cycles = 0)"
    hit = df[df["converged"].astype(bool)]
    if len(hit):
        k = int(hit["cycle"].iloc[0])
        return (f"periodic from cycle {k} (cycles counted from 0; every metric of cycle {k} against cycle {k - 1} "
                f"within its threshold, and at least periodic.min_cycles = {int(s['min_cycles'])} cycles run)")
    return (f"not periodic after {len(df)} cycles (periodic.max_cycles = {int(s['max_cycles'])}): the "
            f"analysed cycle is the last one, and its figures carry the start-up's drift")


def criterion_figure(df: pd.DataFrame, path: Path, s: dict) -> Path:
    """Each metric against the cycle number: the value, its threshold and its noise floor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 3.0), constrained_layout=True)
    k = df["cycle"].to_numpy(int)
    for ax, (m, (floor, _, label)) in zip(axes, METRICS.items()):
        scale = 1e3 if m == "centre_shift" else 1.0
        ax.semilogy(k, df[m] * scale, "o-", label="cycle k vs k - 1")
        ax.semilogy(k, df[f"{m}_threshold"] * scale, "k--", lw=1, label="threshold")
        ax.semilogy(k, df[floor] * scale, ":", color="grey", label="noise floor")
        ax.set_xlabel("cycle")
        ax.set_title(label.replace(", m", ", mm") if m == "centre_shift" else label, fontsize=8)
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
