"""Grid-convergence uncertainties from a committed resolution study, for the report.

Contract
--------
* :func:`load_study` reads a study table (``validation/resolution/resolution.csv``, written by
  ``validation/resolution_study.py``: one row per metric, its value at each ``dx ... mm`` column, ``p``,
  ``extrapolated``, ``uncertainty`` and ``how``) and checks its columns; ValueError naming the file otherwise.
* :func:`value_table` gives per metric the finest resolution's value +- its uncertainty, the spacings it
  comes from and how the uncertainty was formed, as text ready for a report table.
* Plain files only: no store, no engine.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

REQUIRED = ("metric", "p", "extrapolated", "uncertainty", "how")
_DX = re.compile(r"^dx ([\d.]+) mm$")


def load_study(path) -> pd.DataFrame:
    """The study table at ``path`` (see the module docstring)."""
    path = Path(path)
    df = pd.read_csv(path)
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing or not spacings(df):
        raise ValueError(f"{path}: not a resolution-study table (missing {missing or 'dx ... mm columns'})")
    return df


def spacings(df: pd.DataFrame) -> list[float]:
    """The study's spacings in mm, finest first."""
    return sorted(float(m.group(1)) for c in df.columns if (m := _DX.match(c)))


def value_table(df: pd.DataFrame) -> pd.DataFrame:
    """metric, ``value +- uncertainty`` at the finest spacing, the spacings, how the uncertainty was formed."""
    h = spacings(df)
    fine = f"dx {h[0]:g} mm"
    return pd.DataFrame({"metric": df["metric"],
                         f"value at {h[0]:g} mm +- uncertainty": [f"{v:.4g} +- {u:.2g}" for v, u in
                                                                   zip(df[fine], df["uncertainty"])],
                         "observed order p": df["p"].map(lambda p: f"{p:.3g}"),
                         "how": df["how"]})
