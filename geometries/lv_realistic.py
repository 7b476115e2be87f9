"""Realistic 2-D long-axis section of the left ventricle (LV) with a mitral inflow tract and an aortic
outflow tract, built from published normal end-diastolic dimensions.

Frame: metres, y up, apex at the bottom, mitral annulus on the line y = 0.  The cavity is a truncated
ellipse (semi-axes a = D/2 across, b along the long axis, centre ``DIAMETER_DEPTH`` below the mitral
annulus, where the internal diameter is measured).  The mitral tract (width = mitral annulus diameter)
starts on the annulus P-H at the top left of the ellipse and runs along the long axis; the aortic tract
(width = aortic annulus diameter) starts at the hinge point H (the aorto-mitral fibrous continuity) and is
tilted to the right so that the angle between the mitral inflow direction (into the LV) and the aortic
outflow direction is ``INFLOW_OUTFLOW_ANGLE_DEG``.  Its outer (septal) wall leaves the ellipse at Q.  The
three joins (posterior shoulder P, septal bend Q, wedge tip H between the tracts) are rounded with circular
fillets tangent to both sides.  Both tracts get the same length beyond their annulus, chosen so that the
fluid area is ``TARGET_AREA`` (62 cm^2, close to the paper's ~61 cm^2: dx = 1, 0.7, 0.5 mm give 5,886,
12,255, 24,286 fluid particles, the paper's ~6,100, 12,600, 25,000 within 3.5 %).  The tracts are straight,
so the openings (inlet at the end of the mitral tract, outlet at the end of the aortic tract) sit at the end
of straight, parallel-walled sections.

``build_outline(params=None)`` returns a dict:

* ``outline``: (N, 2) closed CCW polygon of the fluid region (segments ~``ds`` = 0.5 mm, no repeated point);
* ``walls``: [wall1, wall2], the outline minus the two openings, each an open polyline in outline (CCW)
  order, fluid on the left: wall1 runs from the inlet's left end down the posterior wall, round the apex,
  up the septum to the outlet's right end; wall2 from the outlet's left end down the aortic inner wall,
  round the wedge tip, up the mitral inner wall to the inlet's right end.  ``outline`` is
  ``vstack([wall1, wall2])``; its edge wall1[-1] -> wall2[0] is the outlet and wall2[-1] -> wall1[0] is the
  inlet;
* ``inlet``: dict(segment=(2, 2) array in outline order, normal=inward unit normal (flow direction));
* ``outlet``: dict(segment=(2, 2) array in outline order, normal=outward unit normal (flow direction));
* ``area``: fluid area in m^2; ``params``: the parameters used plus derived values.

Run ``python -m geometries.lv_realistic`` for the area, particle counts and a picture
(/tmp/lv_realistic_outline.png).
"""

from __future__ import annotations

import numpy as np

from hemosph.setup.polygons import polygon_area, resample_polyline

# ------------------------------------------------------------------------------------------ dimensions
LV_LENGTH = 0.088
"""End-diastolic LV length, apex to the midpoint of the mitral annulus line (the BSE definition of LV
length).  HUNT3 (Stoylen, Molmen & Dalen, Open Heart 2016;3:e000465, 1266 healthy adults): LV length
measured from the apex to the mitral ring at end diastole over external diameter L/D = 1.40-1.41 in women
and men; with the external diameter = internal 5.0 cm + septum + posterior wall (0.6-1.0 cm each, ASE/EACVI
2015 reference ranges) ~ 6.7 cm this gives ~9.4 cm over the myocardium, i.e. ~8.5-9 cm for the cavity
(apical wall ~0.6 cm; our estimate, the HUNT3 abstract gives no absolute length).  We take 8.8 cm."""

LV_DIAMETER = 0.050
"""End-diastolic internal diameter: ASE/EACVI 2015 chamber quantification (Lang et al., as tabulated by
Echopedia / ECGwaves 'Left ventricular dimensions'): normal 4.2-5.9 cm (men), 3.9-5.3 cm (women)."""

DIAMETER_DEPTH = 0.015
"""Depth of the widest section below the mitral annulus: the LV diameter is measured in the parasternal
long-axis view at the tips of the mitral leaflets (Stanford echo wiki 'Left ventricle size'); we estimate
that level at ~1.5 cm below the annulus and put the ellipse centre there."""

MITRAL_DIAMETER = 0.028
"""Mitral annulus diameter, end diastole, parasternal long axis: 3.15 cm (men), 2.83 cm (women) (Dwivedi
et al., 'Reference values for mitral and tricuspid annular dimensions using 2-D echocardiography', Echo Res
Pract 2014, doi 10.1530/ERP-14-0050); 3-D antero-posterior dimension 30.8 +- 4.4 mm (Sonne et al., quoted
in 'Normal mitral valve anatomy and measurements', clinicalgate / radiologykey)."""

AORTIC_DIAMETER = 0.021
"""Aortic annulus diameter: systolic antero-posterior annulus 20.6 +- 2.4 mm overall, 22.2 +- 2.2 (men),
19.3 +- 1.7 (women) (healthy adults, Cardiovasc Metab Sci 2021, medigraphic cms213b, Table 3)."""

INFLOW_OUTFLOW_ANGLE_DEG = 126.0
"""Angle between the mitral inflow direction (into the LV, along the long axis) and the aortic outflow
direction.  Aortoseptal angle, the angle between the basal septum and the aortic root axis, in normal
controls: 126 +- 6 degrees (Critoph et al., 'The influence of aortoseptal angulation on provocable LVOT
obstruction in HCM', Open Heart 2014;1:e000176, 2-D echo).  With the mitral axis parallel to the septum /
long axis (``MITRAL_TILT_DEG`` = 0) the two angles coincide, and the angle between the mitral and aortic
annular planes at the aorto-mitral hinge H (the 'aorto-mitral angle' of the parasternal long-axis view, e.g.
Echo Res Pract 2014, doi 10.1530/ERP-14-0019; no value is taken from it) is 126 degrees as well.  Published
inflow/outflow angles are ~120-150 degrees."""

MITRAL_TILT_DEG = 0.0
"""Tilt of the mitral tract axis to the left of the long axis (degrees)."""

TIP_RADIUS = 0.004
"""Radius of the rounded wedge between the tracts (the aorto-mitral curtain); >= layers x dx at dx = 1 mm
so that the ghost layers fit in the tip.  The rounding puts the tip ~4.8 mm above the hinge H."""

SHOULDER_RADIUS = 0.010
"""Fillet radius where the posterior wall meets the mitral tract (P)."""

SEPTAL_RADIUS = 0.008
"""Fillet radius of the septal bend into the aortic tract (Q)."""

TARGET_AREA = 62.0e-4
"""Fluid area, m^2.  The paper's cases have ~6,100 / 12,600 / 25,000 fluid particles at dx = 1 / 0.7 / 0.5
mm, i.e. ~61-62 cm^2 at one particle per dx^2.  ``fill_polygon`` keeps fluid >= 0.75 dx from the walls, which
costs ~0.75 dx x wall length (~2 cm^2 at 1 mm), so we take 62 cm^2 (1.6 % above 61): 5,886 / 12,255 / 24,286
fluid particles."""

TRACT_RATIO = 1.0
"""Aortic tract length / mitral tract length (each measured from its annulus)."""

DS = 0.5e-3
"""Outline segment length, m."""

DEFAULTS = dict(
    lv_length=LV_LENGTH,
    lv_diameter=LV_DIAMETER,
    diameter_depth=DIAMETER_DEPTH,
    mitral_diameter=MITRAL_DIAMETER,
    aortic_diameter=AORTIC_DIAMETER,
    inflow_outflow_angle_deg=INFLOW_OUTFLOW_ANGLE_DEG,
    mitral_tilt_deg=MITRAL_TILT_DEG,
    tip_radius=TIP_RADIUS,
    shoulder_radius=SHOULDER_RADIUS,
    septal_radius=SEPTAL_RADIUS,
    target_area=TARGET_AREA,
    tract_ratio=TRACT_RATIO,
    tract_length=None,  # mitral tract length; None: solved for target_area
    ds=DS,
)


# ------------------------------------------------------------------------------------------ helpers

def merged_params(defaults: dict, params: dict | None) -> dict:
    """``defaults`` updated by ``params`` (ValueError naming any parameter ``defaults`` does not have)."""
    p = dict(defaults)
    if params:
        unknown = set(params) - set(p)
        if unknown:
            raise ValueError(f"unknown parameters: {sorted(unknown)}")
        p.update(params)
    return p


def _line(p0, p1, h):
    n = max(2, int(np.ceil(np.hypot(*(np.asarray(p1) - p0)) / h)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(p0) * (1 - t) + np.asarray(p1) * t


def _vertex_left_normals(p):
    d = np.diff(p, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    n = np.column_stack([-d[:, 1], d[:, 0]])
    nv = np.vstack([n[:1], n[:-1] + n[1:], n[-1:]])
    return nv / np.hypot(nv[:, 0], nv[:, 1])[:, None]


def _arclen(p):
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _nearest_on(p, c):
    """Index i and point of the nearest point to c on polyline p (on segment i -> i+1)."""
    a, b = p[:-1], p[1:]
    e = b - a
    t = np.clip(np.sum((c - a) * e, axis=1) / np.maximum(np.sum(e * e, axis=1), 1e-300), 0.0, 1.0)
    q = a + t[:, None] * e
    i = int(np.argmin(np.hypot(*(q - c).T)))
    return i, q[i]


def _intersect(A, B):
    """First crossing (nearest to the start of B / end of A) of polylines A and B, or None."""
    p, r = A[:-1], np.diff(A, axis=0)
    q, s = B[:-1], np.diff(B, axis=0)
    rxs = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    qp = q[None, :, :] - p[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[None, :, 1] - qp[..., 1] * s[None, :, 0]) / rxs
        u = (qp[..., 0] * r[:, None, 1] - qp[..., 1] * r[:, None, 0]) / rxs
    ok = (np.abs(rxs) > 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    ia, ib = np.nonzero(ok)
    if ia.size == 0:
        return None
    k = np.argmin((len(A) - ia) + ib)
    return p[ia[k]] + t[ia[k], ib[k]] * r[ia[k]]


def _fillet(A, B, r, h):
    """Round the corner A[-1] == B[0] with a circle of radius r tangent to both (dense polylines)."""
    tA = A[-1] - A[-2]
    tB = B[1] - B[0]
    turn = np.arctan2(tA[0] * tB[1] - tA[1] * tB[0], np.dot(tA, tB))
    side = 1.0 if turn > 0 else -1.0
    reach = r * (2.0 + 1.5 * np.tan(min(abs(turn), np.radians(170)) / 2))
    sa, sb = _arclen(A), _arclen(B)
    ia0 = int(np.searchsorted(sa, sa[-1] - reach))
    ib1 = int(np.searchsorted(sb, reach)) + 1
    At, Bh = A[max(ia0 - 1, 0):], B[:ib1 + 1]
    Ao = At + side * r * _vertex_left_normals(At)
    Bo = Bh + side * r * _vertex_left_normals(Bh)
    c = _intersect(Ao, Bo)
    if c is None:
        raise ValueError(f"fillet of radius {r} does not fit")
    ia, pa = _nearest_on(A, c)
    ib, pb = _nearest_on(B, c)
    a0 = np.arctan2(*(pa - c)[::-1])
    a1 = np.arctan2(*(pb - c)[::-1])
    sweep = (a1 - a0) % (2 * np.pi) if side > 0 else -((a0 - a1) % (2 * np.pi))
    m = max(2, int(np.ceil(abs(sweep) * r / h)) + 1)
    th = a0 + sweep * np.linspace(0.0, 1.0, m)
    arc = c + r * np.column_stack([np.cos(th), np.sin(th)])
    return np.vstack([A[:ia + 1], arc, B[ib + 1:]])


def _geometry(p, tract_length):
    """Dense wall polylines and openings for a given mitral tract length."""
    h = p["ds"] / 10.0
    a = 0.5 * p["lv_diameter"]
    depth = p["diameter_depth"]
    am = np.radians(p["mitral_tilt_deg"])
    beta = np.radians(180.0 - p["inflow_outflow_angle_deg"])  # angle between the two tract axes
    Wm, Wa = p["mitral_diameter"], p["aortic_diameter"]
    u_m = np.array([-np.sin(am), np.cos(am)])
    perp_m = np.array([np.cos(am), np.sin(am)])            # mitral annulus direction, P -> H
    u_a = np.array([np.sin(beta - am), np.cos(beta - am)])
    perp_a = np.array([u_a[1], -u_a[0]])                     # right of the aortic axis

    # ellipse: centre (0, -depth), semi-axes a (x), b (y); b from |M0 - apex| = lv_length
    b = p["lv_length"] - depth
    for _ in range(50):
        xP = -a * np.sqrt(max(1.0 - (depth / b) ** 2, 0.0))
        M0 = np.array([xP, 0.0]) + 0.5 * Wm * perp_m
        b = np.sqrt(p["lv_length"] ** 2 - M0[0] ** 2) - M0[1] - depth
    yc = -depth
    P = np.array([xP, 0.0])
    H = P + Wm * perp_m
    R = H + Wa * perp_a
    # Q: where the aortic outer wall line R + s u_a leaves the ellipse
    qa = (u_a[0] / a) ** 2 + (u_a[1] / b) ** 2
    qb = 2 * (R[0] * u_a[0] / a ** 2 + (R[1] - yc) * u_a[1] / b ** 2)
    qc = (R[0] / a) ** 2 + ((R[1] - yc) / b) ** 2 - 1.0
    s_q = (-qb + np.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    Q = R + s_q * u_a
    tP = np.arctan2((P[1] - yc) / b, P[0] / a)
    tQ = np.arctan2((Q[1] - yc) / b, Q[0] / a)
    tQ = tQ + 2 * np.pi * np.ceil((tP - tQ) / (2 * np.pi))   # CCW from P through the apex to Q
    n_e = int(np.ceil(np.pi * (a + b) * (tQ - tP) / (2 * np.pi) / h)) + 1
    t = np.linspace(tP, tQ, n_e)
    ell = np.column_stack([a * np.cos(t), yc + b * np.sin(t)])
    ell[0], ell[-1] = P, Q

    lm = tract_length
    la = p["tract_ratio"] * lm
    inlet_left, inlet_right = P + lm * u_m, H + lm * u_m
    out_right, out_left = R + la * u_a, H + la * u_a

    w1 = _fillet(_line(inlet_left, P, h), ell, p["shoulder_radius"], h)
    w1 = _fillet(w1, _line(Q, out_right, h), p["septal_radius"], h)
    w2 = _fillet(_line(out_left, H, h), _line(H, inlet_right, h), p["tip_radius"], h)
    derived = dict(ellipse_a=a, ellipse_b=b, ellipse_centre_y=yc, P=P, H=H, Q=Q, R=R,
                   mitral_tract_length=lm, aortic_tract_length=la, u_mitral=u_m, u_aortic=u_a)
    return w1, w2, (inlet_right, inlet_left), (out_right, out_left), -u_m, u_a, derived


def build_outline(params=None) -> dict:
    """Build the LV outline (see the module docstring).  ``params``: dict overriding :data:`DEFAULTS`."""
    p = merged_params(DEFAULTS, params)

    def assemble(lm):
        w1, w2, inl, outl, n_in, n_out, der = _geometry(p, lm)
        w1 = resample_polyline(w1, p["ds"])
        w2 = resample_polyline(w2, p["ds"])
        outline = np.vstack([w1, w2])
        return w1, w2, inl, outl, n_in, n_out, der, outline, polygon_area(outline)

    lm = p["tract_length"]
    if lm is None:  # the area is affine in the tract length (straight tracts): two builds, one solve
        l0, l1 = 0.03, 0.06
        A0, A1 = assemble(l0)[-1], assemble(l1)[-1]
        lm = l0 + (p["target_area"] - A0) * (l1 - l0) / (A1 - A0)
    w1, w2, inl, outl, n_in, n_out, der, outline, area = assemble(lm)
    used = dict(p)
    used["tract_length"] = float(lm)
    used.update({k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else float(v)) for k, v in der.items()})
    return dict(
        outline=outline,
        walls=[w1, w2],
        inlet=dict(segment=np.array([w2[-1], w1[0]]), normal=np.asarray(n_in, float)),
        outlet=dict(segment=np.array([w1[-1], w2[0]]), normal=np.asarray(n_out, float)),
        area=float(area),
        params=used,
    )


def _main() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hemosph.setup.polygons import fill_polygon, wall_layers

    g = build_outline()
    print(f"fluid area {g['area'] * 1e4:.2f} cm^2; tract length {g['params']['tract_length'] * 100:.2f} cm")
    counts = {}
    for dx in (1e-3, 0.7e-3, 0.5e-3):
        fx, fy = fill_polygon(g["outline"], dx, wall_segments=g["walls"])
        counts[dx] = len(fx)
        print(f"dx = {dx * 1e3:.1f} mm: {len(fx)} fluid particles (area/dx^2 = {g['area'] / dx ** 2:.0f})")
    dx = 1e-3
    fx, fy = fill_polygon(g["outline"], dx, wall_segments=g["walls"])
    w = wall_layers(g["walls"], dx, 3, fluid_poly=g["outline"])
    print(f"dx = 1 mm: {int((~w['is_ghost']).sum())} wall + {int(w['is_ghost'].sum())} ghost particles")

    fig = Figure(figsize=(9, 11))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    mm = 1e3
    ax.plot(fx * mm, fy * mm, ".", ms=1.2, color="tab:blue", label="fluid (dx = 1 mm)")
    wall = ~w["is_ghost"]
    ax.plot(w["x"][~wall] * mm, w["y"][~wall] * mm, ".", ms=1.5, color="0.6", label="ghost")
    ax.plot(w["x"][wall] * mm, w["y"][wall] * mm, ".", ms=2.0, color="k", label="wall")
    for key, col in (("inlet", "tab:green"), ("outlet", "tab:red")):
        s = g[key]["segment"] * mm
        ax.plot(s[:, 0], s[:, 1], "-", lw=2.5, color=col, label=key)
        c = s.mean(axis=0)
        ax.annotate("", xy=c + 8 * g[key]["normal"], xytext=c, arrowprops=dict(arrowstyle="->", color=col))
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"LV long-axis model: area {g['area'] * 1e4:.1f} cm$^2$, {counts[1e-3]} fluid particles at 1 mm")
    ax.legend(loc="lower right", markerscale=4)
    fig.savefig("/tmp/lv_realistic_outline.png", dpi=130)
    print("saved /tmp/lv_realistic_outline.png")


if __name__ == "__main__":
    _main()
