"""The beating left ventricle's chamber at end diastole: the 2-D long-axis section below the base, with the
mitral and aortic annuli as openings in the base line (valves at the annulus planes, no tracts).

Frame: metres, y up, the base (the mitral annulus line) on y = 0, apex at the bottom, long axis x = 0.  The
cavity is the truncated ellipse of :mod:`geometries.lv_realistic` (internal diameter D = 5.0 cm at
``DIAMETER_DEPTH`` = 1.5 cm below the base, length 8.8 cm from the base to the apex), cut by the base,
whose width there is 4.9 cm.  Along the base, from the posterior side (x < 0): a wall (2.0 mm), the mitral
annulus, a 2 mm wall (the aorto-mitral continuity), the aortic annulus, a wall (2.0 mm; the two end walls
share what the annuli leave of the base).  The annuli are
narrower than lv_realistic's (2.8 and 2.1 cm) so that both fit in the base line: 2.5 and 1.8 cm
(``MITRAL_WIDTH``, ``AORTIC_WIDTH``; the real aortic annulus sits higher and tilted, which this 2-D
section flattens into the base).

``build_outline(params=None)`` returns the dict :func:`hemosph.setup.builders` reads: ``outline`` (closed
CCW polygon, segments ~0.5 mm), ``inlet`` / ``outlet`` (``segment``: the mitral / aortic annulus, an edge
of the outline), ``area`` (m^2), ``base_y`` and ``params``.
"""

from __future__ import annotations

import numpy as np

from geometries.lv_realistic import DIAMETER_DEPTH, LV_DIAMETER, LV_LENGTH, merged_params
from hemosph.setup.polygons import polygon_area, resample_polyline

MITRAL_WIDTH = 0.025
AORTIC_WIDTH = 0.018
WALL_PIECE = 0.002
DS = 0.5e-3

DEFAULTS = dict(lv_length=LV_LENGTH, lv_diameter=LV_DIAMETER, diameter_depth=DIAMETER_DEPTH,
                mitral_width=MITRAL_WIDTH, aortic_width=AORTIC_WIDTH, ds=DS)


def build_outline(params=None) -> dict:
    """The end-diastolic chamber (see the module docstring); ``params`` overrides :data:`DEFAULTS`."""
    p = merged_params(DEFAULTS, params)
    a = 0.5 * p["lv_diameter"]
    yc = -p["diameter_depth"]
    b = p["lv_length"] - p["diameter_depth"]  # semi-axis along the long axis: the apex at y = -lv_length
    hw = a * np.sqrt(1.0 - (yc / b) ** 2)  # the half-width at the base
    end = 0.5 * (2 * hw - p["mitral_width"] - p["aortic_width"] - WALL_PIECE)  # the walls at the base's ends
    if end < 0.001:
        raise ValueError(f"the annuli ({p['mitral_width']:g} + {p['aortic_width']:g} m) and the {WALL_PIECE:g} m "
                         f"between them leave {end:.4g} m at each end of the {2 * hw:.4g} m base (at least 1 mm)")
    xs = [hw, hw - end]  # the base, right to left (CCW: the fluid below, on the left)
    xs.append(xs[-1] - p["aortic_width"])
    xs.append(xs[-1] - WALL_PIECE)
    xs.append(xs[-1] - p["mitral_width"])
    ds = p["ds"]
    pieces = []
    for x0, x1, is_opening in ((xs[0], xs[1], False), (xs[1], xs[2], True), (xs[2], xs[3], False),
                               (xs[3], xs[4], True), (xs[4], -hw, False)):
        seg = np.array([[x0, 0.0], [x1, 0.0]])
        pieces.append(seg if is_opening else resample_polyline(seg, ds))
    # the ellipse from the base's left end round the apex to its right end
    th0 = np.arctan2(-yc / b, -hw / a)  # angle of (-hw, 0) on x = a cos th, y = yc + b sin th
    th = np.linspace(th0, 2 * np.pi + np.arctan2(-yc / b, hw / a), 4000)
    arc = resample_polyline(np.column_stack([a * np.cos(th), yc + b * np.sin(th)]), ds)
    pts = [pieces[0]]
    for q in pieces[1:]:
        pts.append(q[1:])
    pts.append(arc[1:-1])
    outline = np.vstack(pts)
    aortic = np.array([[xs[1], 0.0], [xs[2], 0.0]])
    mitral = np.array([[xs[3], 0.0], [xs[4], 0.0]])
    used = dict(p, half_width_base=float(hw), semi_axis_short=float(a), semi_axis_long=float(b), centre_y=float(yc))
    return dict(outline=outline, inlet=dict(segment=mitral, normal=np.array([0.0, -1.0])),
                outlet=dict(segment=aortic, normal=np.array([0.0, 1.0])), area=float(polygon_area(outline)),
                base_y=0.0, params=used)


if __name__ == "__main__":
    g = build_outline()
    print(f"area {g['area'] * 1e4:.2f} cm^2, {len(g['outline'])} points, base half-width "
          f"{g['params']['half_width_base'] * 100:.2f} cm")
