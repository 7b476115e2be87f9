"""A beating chamber's set-up (``motion.law = "lv"``): the wall motion and the valves of a vessel layout.

Contract
--------
:func:`attach(layout, scene, base_y)` turns a vessel layout built from the end-diastolic outline into a
beating one, in place:

* one moving group (``layout.motions``): every wall and ghost particle below the base line y = ``base_y``,
  moved by :class:`hemosph.physics.motion.LVContraction` with A_ED the outline's area and W the mean of
  the taper weight over the chamber (integrated over horizontal strips of the outline), each particle's
  surface point the nearest point of the outline (the no-slip velocity's, :mod:`hemosph.run.boundaries.moving`);
  the walls on and above the base (the annulus pieces and the openings' side walls) stay put;
* ``layout.chamber``: the area the fluid fills (:class:`hemosph.physics.motion.Chamber`), which the mitral
  inflow follows and the globals' ``volume_chamber`` reports;
* the inlet becomes the mitral valve, the outlet the aortic valve: ``boundary = "valved_inlet"`` /
  ``"valved_outlet"`` (:mod:`hemosph.run.boundaries.valves`), closed at t = 0 (end diastole).

It returns the motion.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import GHOST, INLET, WALL
from hemosph.physics.motion import Chamber, LVContraction, taper_weight
from hemosph.setup import polygons

#: the smallest distance of a beating chamber's fluid particles from its wall particles, in dx: half a spacing,
#: so that fluid and wall particles meet at about the lattice spacing and the no-slip surface lies dx/2 inside
#: the outline, as Adami's treatment has it.  The rigid vessels keep 0.75 dx (their golden stores); with 0.75 dx
#: here the fluid filled 96.9 % of the chamber inside its no-slip surface at 2 mm and moved into the band by
#: 1 % of the chamber's volume in the first ejection (98.8 % and 0.9 % with 0.5 dx).
FLUID_WALL_DISTANCE = 0.5


def mean_taper_weight(outline: np.ndarray, base_y: float, depth: float, n: int = 20000) -> float:
    """W = (1/A) int w(Y) dA over the polygon, by n horizontal strips (the strip's width from the polygon's
    crossings of its mid line, even-odd)."""
    y0, y1 = float(outline[:, 1].min()), float(outline[:, 1].max())
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    a, b = outline, np.roll(outline, -1, axis=0)
    widths = np.zeros(n)
    for (xa, ya), (xb, yb) in zip(a, b):
        if ya == yb:
            continue
        lo, hi = min(ya, yb), max(ya, yb)
        k = (ys >= lo) & (ys < hi)
        xc = xa + (ys[k] - ya) * (xb - xa) / (yb - ya)
        widths[k] += np.where(ya < yb, -xc, xc)  # signed: crossings upward minus downward (CCW: + width)
    widths = np.abs(widths)
    dA = widths * (y1 - y0) / n
    return float(np.sum(taper_weight(ys, base_y, depth) * dA) / np.sum(dA))


def attach(lay, scene, base_y: float) -> LVContraction:
    """Make ``lay`` beat (see the module docstring)."""
    m = scene.motion
    outline = np.asarray(lay.outline, float)
    area = abs(polygons.polygon_area(outline))
    motion = LVContraction(m, m.axis_x, float(base_y), float(area), mean_taper_weight(outline, base_y, m.taper))
    if not 0.0 < motion.k_s < 0.7:
        raise ValueError(f"motion.ejection_fraction = {m.ejection_fraction:g} with motion.long_axis = "
                         f"{m.long_axis:g} needs a short-axis shortening of {motion.k_s:.3f} (mean taper weight "
                         f"{motion.w_mean:.3f}); it must lie in (0, 0.7)")
    P = lay.particles
    sel = np.flatnonzero(((P.kind == WALL) | (P.kind == GHOST)) & (P.y < base_y - 1e-9))
    d, nx, ny = polygons.distance_to_polyline(P.x[sel], P.y[sel], outline, closed=True)
    lay.motions = [(P.id[sel].copy(), motion, (P.x[sel] - d * nx, P.y[sel] - d * ny))]
    lay.chamber = Chamber(motion, outline.copy(), float(scene.numerics.dx))
    for op in lay.openings:
        op.boundary = "valved_inlet" if op.kind == INLET else "valved_outlet"
        op.valve = "mitral" if op.kind == INLET else "aortic"
        op.valve_open = np.array([1.0])  # as built; the valve boundary shuts it at t = 0
    return motion
