"""Headless matplotlib figures for hemosph analyses.

Contract
--------
* Figures are built as :class:`matplotlib.figure.Figure` objects without pyplot, so nothing
  depends on (or changes) the interactive backend; PNGs are written at ``DPI`` (120).
* Every axis label carries its unit in SI brackets (``x [m]``, ``speed [m/s]``); normalised
  quantities are labelled dimensionless (``u/U [-]``).
* :func:`apply_style` is the single style helper; every figure function calls it.
* Functions take the output path (parent folders are created), save, and return it as a
  :class:`pathlib.Path`.

Case figures live with their case (the cavity's centreline figure in :mod:`analysis.cavity`): this
module knows no case.  It never imports the solver.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import fields

__all__ = ["DPI", "STYLE", "REF_STYLE", "apply_style", "new_figure", "save", "vector_map"]

DPI = 120

STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8,
    "lines.linewidth": 1.4,
    "lines.markersize": 5,
    "grid.alpha": 0.3,
    "cmap": "viridis",
}

#: reference data points (e.g. Ghia et al.'s table in :func:`analysis.cavity.centreline_figure`): open black circles
REF_STYLE = {"marker": "o", "linestyle": "none", "markerfacecolor": "none", "color": "k"}


def apply_style(
    ax, *, xlabel: str | None = None, ylabel: str | None = None, title: str | None = None, grid: bool = True
):
    """Apply the common style to one Axes (font sizes, grid, labels with units)."""
    ax.tick_params(labelsize=STYLE["font.size"] - 1)
    if xlabel is not None:
        ax.set_xlabel(xlabel, fontsize=STYLE["axes.labelsize"])
    if ylabel is not None:
        ax.set_ylabel(ylabel, fontsize=STYLE["axes.labelsize"])
    if title:
        ax.set_title(title, fontsize=STYLE["axes.titlesize"])
    if grid:
        ax.grid(True, alpha=STYLE["grid.alpha"])
    return ax


def new_figure(ncols: int = 1, nrows: int = 1, *, size: tuple[float, float] = (4.5, 4.0)):
    """A pyplot-free Figure with ``nrows x ncols`` axes, each panel ``size`` inches."""
    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def save(fig: Figure, path) -> Path:
    """Save ``fig`` as a PNG at :data:`DPI` (parent folders created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def vector_map(
    snapshot,
    path,
    *,
    stride: int = 1,
    kinds: Iterable[str] | None = ("fluid",),
    outline=None,
    title: str = "",
) -> Path:
    """Quiver plot of particle velocities coloured by speed |u| [m/s].

    Every ``stride``-th particle of the selected ``kinds`` is drawn at its position (axes in m,
    equal aspect); ``outline`` is an optional ``(N, 2)`` polyline [m] drawn in black (e.g. the
    wall contour).  Saves a PNG and returns its path.
    """
    c = fields.select_particles(snapshot, kinds)
    step = max(int(stride), 1)
    x = np.asarray(c["x"], float)[::step]
    y = np.asarray(c["y"], float)[::step]
    u = np.asarray(c["u"], float)[::step]
    v = np.asarray(c["v"], float)[::step]
    speed = np.hypot(u, v)
    fig, axes = new_figure(1, 1, size=(6.0, 5.0))
    ax = axes[0, 0]
    if x.size:
        q = ax.quiver(x, y, u, v, speed, cmap=STYLE["cmap"], angles="xy", pivot="mid")
        cb = fig.colorbar(q, ax=ax)
        cb.set_label("speed |u| [m/s]", fontsize=STYLE["axes.labelsize"])
    if outline is not None:
        ol = np.asarray(outline, float).reshape(-1, 2)
        ax.plot(ol[:, 0], ol[:, 1], "-", color="k", linewidth=1.0)
    ax.set_aspect("equal", adjustable="datalim")
    apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title, grid=False)
    return save(fig, path)
