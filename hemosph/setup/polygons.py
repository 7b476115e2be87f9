"""Polygon geometry for scenes with curved walls: point tests, distances, resampling, lattice fill, and
Morris-type wall + ghost layers along arbitrary polylines.

Contract
--------
All coordinates are float64 metres; a polygon or polyline is an ``(M, 2)`` array of vertices.  A polygon is
closed implicitly (a repeated last vertex is dropped); a wall polyline whose last vertex equals its first is
treated as a closed loop.

* :func:`polygon_area` -- shoelace area, > 0 for counter-clockwise (CCW) vertex order.
* :func:`points_in_polygon` -- compiled even-odd crossing test.  Points within ``tol`` of an edge or vertex
  are "on the boundary" and get the value ``boundary`` (default False: strictly inside only); the
  half-open crossing rule makes rays through vertices count correctly.
* :func:`distance_to_polyline` -- unsigned distance to the nearest segment and the unit vector from that
  nearest point to the query point.  For a point on the polyline (distance < 1e-12 of the polyline's size)
  the vector is the right-hand normal of the nearest segment (outward for a CCW outline).
* :func:`resample_polyline` -- points at equal arc-length spacing, the spacing being ``length / n`` with
  ``n = max(1, round(length / ds))``; open polylines keep both end points.  With ``corner_angle`` the
  vertices turning by more than that many degrees are kept too, and each piece between them is resampled
  on its own (this is what keeps a rectangle's corners on the lattice).
* :func:`fill_polygon` -- nodes ``origin + (i dx, j dx)`` strictly inside the polygon and at least
  ``min_wall_distance`` (default ``0.75 dx``) from the wall polylines.  Where the outline is an opening
  (not in ``wall_segments``), fluid comes up to the opening line; nodes on the line itself are excluded.
  The default 0.75 dx: for a lattice-aligned wall the lattice nodes sit at distance 0 or >= dx from the
  wall, so any threshold in (0, dx) reproduces :func:`hemosph.setup.particles.fill_box` exactly (first fluid row
  one dx from the wall particles); for a curved or oblique wall the first fluid layer sits between the
  threshold and about threshold + dx, so 0.75 dx keeps every fluid particle >= 0.75 dx from the wall line
  (hence from every wall particle, which lie on it) while the mean gap stays close to dx (~1.1-1.25 dx).
  0.999 dx would leave gaps of up to 2 dx (mean ~1.5 dx), an under-dense layer along curved walls; 0.5 dx
  would allow half-spacing neighbours.
* :func:`wall_layers` -- wall particles on each wall polyline (spacing ~dx, sharp corners kept) and
  ``layers`` ghost layers on the side away from the fluid (decided per polyline with
  :func:`points_in_polygon` on ``fluid_poly``), layer k on the offset curve at distance k dx, resampled at
  ~dx.  Corners turning by more than 20 degrees are treated as corners: a convex corner (as seen from the
  fluid) is filled with the local lattice ``v + (i n1 + j n2) dx``, i, j = 1..layers, when it is a right
  angle (within 1 degree) -- exactly :func:`hemosph.setup.particles.box_walls`'s corner blocks -- and otherwise
  with a fan of arcs of radius k dx at spacing ~dx; at a concave corner the overlapping offset points
  closer than (k - 0.5) dx to the walls are dropped.  Any ghost inside (or on) the fluid polygon, closer
  than (k - 0.5) dx to the walls, or closer than 0.5 dx to an already placed wall/ghost particle is
  dropped (walls first, then layer 1, 2, ...).  ``dwall`` is the distance to the wall polylines (0 for wall
  particles); the normal is the unit vector from the nearest wall point to the particle; wall particles
  take the outward normal of their segment, averaged (and renormalised) at vertices.  For a lattice-aligned
  rectangle the result equals ``box_walls`` as a set of positions, normals and distances, corners included.
  Ends of open wall polylines (at an opening): wall and ghost particles stop at the polyline's end points
  (ghost layer k ends at ``end + k dx n``); the inlet/outlet buffers are placed by the scene builder.
  The output dict also holds ``layer`` (0 for wall particles, k for ghost layer k).

Limitations: one simple polygon per fluid region (no holes); every wall polyline must have fluid on one
side only (it lies on the fluid outline).  Where two walls face each other across less than
2 x layers x dx of solid (a thin partition, the tip of a wedge), the ghost layers of both sides share that
solid, so a fluid particle there may see ghosts whose nearest wall is the other side.  Distances and
point tests are brute force over all segments (fine for ~1e5 particles x ~1e3 segments).
"""

from __future__ import annotations

import numpy as np

from hemosph.physics._numba import jit

__all__ = [
    "polygon_area",
    "points_in_polygon",
    "distance_to_polyline",
    "resample_polyline",
    "fill_polygon",
    "wall_layers",
]

CORNER_DEG = 20.0       # turning angle above which a polyline vertex is a corner in wall_layers
RIGHT_ANGLE_TOL = 1.0   # degrees: convex corners this close to 90 degrees get the lattice block


# ---------------------------------------------------------------------------------------------- helpers

def _as_pts(pts) -> np.ndarray:
    a = np.ascontiguousarray(np.asarray(pts, dtype=np.float64))
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"expected an (M, 2) array of points, got shape {a.shape}")
    return a


def _scale(pts: np.ndarray) -> float:
    ext = np.ptp(pts, axis=0)
    return float(max(ext.max(), 1e-300))


def _is_closed(pts: np.ndarray) -> bool:
    return pts.shape[0] > 2 and bool(np.all(np.abs(pts[0] - pts[-1]) <= 1e-12 * _scale(pts)))


def _open_poly(poly) -> np.ndarray:
    """Polygon vertices without a repeated last vertex."""
    p = _as_pts(poly)
    if _is_closed(p):
        p = p[:-1]
    if p.shape[0] < 3:
        raise ValueError("a polygon needs at least 3 vertices")
    return p


def _segments(pts: np.ndarray, closed: bool):
    a = pts
    b = np.roll(pts, -1, axis=0) if closed else pts[1:]
    a = a if closed else pts[:-1]
    return (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
            np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]))


# ---------------------------------------------------------------------------------------------- kernels

@jit
def _pip_kernel(px, py, vx, vy, tol, boundary, out):
    n = vx.shape[0]
    tol2 = tol * tol
    for k in range(px.shape[0]):
        x = px[k]
        y = py[k]
        inside = False
        on_edge = False
        j = n - 1
        for i in range(n):
            xi = vx[i]
            yi = vy[i]
            xj = vx[j]
            yj = vy[j]
            # distance to the edge (j -> i)
            ex = xi - xj
            ey = yi - yj
            l2 = ex * ex + ey * ey
            t = 0.0
            if l2 > 0.0:
                t = ((x - xj) * ex + (y - yj) * ey) / l2
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
            qx = xj + t * ex - x
            qy = yj + t * ey - y
            if qx * qx + qy * qy <= tol2:
                on_edge = True
                break
            if (yi > y) != (yj > y):
                xc = xj + (y - yj) * ex / ey
                if x < xc:
                    inside = not inside
            j = i
        out[k] = boundary if on_edge else inside


@jit
def _nearest_kernel(px, py, ax, ay, bx, by, d, ux, uy, iseg, tseg):
    ns = ax.shape[0]
    for k in range(px.shape[0]):
        x = px[k]
        y = py[k]
        best = np.inf
        bi = -1
        bt = 0.0
        for s in range(ns):
            ex = bx[s] - ax[s]
            ey = by[s] - ay[s]
            l2 = ex * ex + ey * ey
            t = 0.0
            if l2 > 0.0:
                t = ((x - ax[s]) * ex + (y - ay[s]) * ey) / l2
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
            qx = x - (ax[s] + t * ex)
            qy = y - (ay[s] + t * ey)
            r2 = qx * qx + qy * qy
            if r2 < best:
                best = r2
                bi = s
                bt = t
        ex = bx[bi] - ax[bi]
        ey = by[bi] - ay[bi]
        qx = x - (ax[bi] + bt * ex)
        qy = y - (ay[bi] + bt * ey)
        r = np.sqrt(best)
        d[k] = r
        iseg[k] = bi
        tseg[k] = bt
        ux[k] = qx
        uy[k] = qy


@jit
def _greedy_kernel(cx, cy, fx, fy, r, x0, y0, nxc, nyc, keep):
    """keep[i] = candidate i is >= r from every fixed point and every earlier kept candidate."""
    ncell = nxc * nyc
    head = np.full(ncell, -1, np.int64)
    nf = fx.shape[0]
    nxt = np.full(nf + cx.shape[0], -1, np.int64)
    px = np.empty(nf + cx.shape[0])
    py = np.empty(nf + cx.shape[0])
    m = 0
    r2 = r * r
    for i in range(nf + cx.shape[0]):
        if i < nf:
            x = fx[i]
            y = fy[i]
        else:
            x = cx[i - nf]
            y = cy[i - nf]
        ix = int((x - x0) / r)
        iy = int((y - y0) / r)
        if ix < 0:
            ix = 0
        if iy < 0:
            iy = 0
        if ix >= nxc:
            ix = nxc - 1
        if iy >= nyc:
            iy = nyc - 1
        ok = True
        if i >= nf:
            for jx in range(max(ix - 1, 0), min(ix + 2, nxc)):
                for jy in range(max(iy - 1, 0), min(iy + 2, nyc)):
                    q = head[jx * nyc + jy]
                    while q >= 0:
                        ddx = px[q] - x
                        ddy = py[q] - y
                        if ddx * ddx + ddy * ddy < r2:
                            ok = False
                            break
                        q = nxt[q]
                    if not ok:
                        break
                if not ok:
                    break
            keep[i - nf] = ok
        if ok:
            px[m] = x
            py[m] = y
            c = ix * nyc + iy
            nxt[m] = head[c]
            head[c] = m
            m += 1


def _nearest(x, y, ax, ay, bx, by):
    x = np.ascontiguousarray(x, dtype=np.float64).ravel()
    y = np.ascontiguousarray(y, dtype=np.float64).ravel()
    n = x.shape[0]
    d = np.empty(n)
    ux = np.empty(n)
    uy = np.empty(n)
    iseg = np.empty(n, np.int64)
    tseg = np.empty(n)
    if n:
        _nearest_kernel(x, y, ax, ay, bx, by, d, ux, uy, iseg, tseg)
    return d, ux, uy, iseg, tseg


def _unit_from_nearest(d, ux, uy, iseg, ax, ay, bx, by, eps):
    """Unit vector from the nearest point; the segment's right-hand normal where d <= eps."""
    ex = bx[iseg] - ax[iseg]
    ey = by[iseg] - ay[iseg]
    le = np.hypot(ex, ey)
    le = np.where(le > 0, le, 1.0)
    rx, ry = ey / le, -ex / le
    far = d > eps
    dd = np.where(far, d, 1.0)
    return np.where(far, ux / dd, rx), np.where(far, uy / dd, ry)


def _greedy_filter(cx, cy, fx, fy, r) -> np.ndarray:
    """Boolean mask over candidates: accepted in order if >= r from fixed points and accepted ones."""
    cx = np.ascontiguousarray(cx, dtype=np.float64)
    cy = np.ascontiguousarray(cy, dtype=np.float64)
    fx = np.ascontiguousarray(fx, dtype=np.float64)
    fy = np.ascontiguousarray(fy, dtype=np.float64)
    keep = np.zeros(cx.shape[0], dtype=np.bool_)
    if cx.shape[0] == 0:
        return keep
    allx = np.concatenate([fx, cx])
    ally = np.concatenate([fy, cy])
    x0, y0 = allx.min() - r, ally.min() - r
    nxc = int((allx.max() - x0) / r) + 2
    nyc = int((ally.max() - y0) / r) + 2
    _greedy_kernel(cx, cy, fx, fy, float(r), x0, y0, nxc, nyc, keep)
    return keep


# ---------------------------------------------------------------------------------------------- public

def polygon_area(poly) -> float:
    """Shoelace area of a polygon (positive for counter-clockwise vertex order)."""
    p = _open_poly(poly)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def points_in_polygon(x, y, poly, *, tol=None, boundary=False) -> np.ndarray:
    """Even-odd point-in-polygon test (numba).  Points within ``tol`` (default 1e-9 x the polygon's size)
    of an edge or vertex return ``boundary``.  Returns a bool array shaped like ``x``."""
    p = _open_poly(poly)
    xa = np.asarray(x, dtype=np.float64)
    shape = xa.shape
    px = np.ascontiguousarray(xa.ravel())
    py = np.ascontiguousarray(np.asarray(y, dtype=np.float64).ravel())
    if px.shape != py.shape:
        raise ValueError("x and y must have the same shape")
    tol = 1e-9 * _scale(p) if tol is None else float(tol)
    out = np.empty(px.shape[0], dtype=np.bool_)
    if px.shape[0]:
        _pip_kernel(px, py, np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), tol, bool(boundary),
                    out)
    return out.reshape(shape)


def distance_to_polyline(x, y, pts, closed=False):
    """Unsigned distance from each (x, y) to the polyline and the unit vector (nx, ny) from the nearest
    point on it to the query point (right-hand normal of the nearest segment for points on the line)."""
    p = _as_pts(pts)
    if closed and _is_closed(p):
        p = p[:-1]
    if p.shape[0] < 2:
        raise ValueError("a polyline needs at least 2 points")
    ax, ay, bx, by = _segments(p, closed)
    xa = np.asarray(x, dtype=np.float64)
    d, ux, uy, iseg, _ = _nearest(xa, y, ax, ay, bx, by)
    nx, ny = _unit_from_nearest(d, ux, uy, iseg, ax, ay, bx, by, 1e-12 * _scale(p))
    return d.reshape(xa.shape), nx.reshape(xa.shape), ny.reshape(xa.shape)


def _resample_open(p: np.ndarray, ds: float):
    """Equal arc-length points along an open polyline (end points kept), with segment index and param."""
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1]
    n = max(1, int(round(L / ds)))
    st = L * np.arange(n + 1) / n
    idx = np.clip(np.searchsorted(s, st, side="right") - 1, 0, len(seg) - 1)
    # skip zero-length segments
    segl = np.where(seg[idx] > 0, seg[idx], 1.0)
    t = np.clip((st - s[idx]) / segl, 0.0, 1.0)
    t[-1] = 1.0
    idx[-1] = len(seg) - 1
    t[0] = 0.0
    idx[0] = 0
    pts = p[idx] + t[:, None] * (p[idx + 1] - p[idx])
    pts[0] = p[0]
    pts[-1] = p[-1]
    return pts, idx, t


def _turning(p: np.ndarray, closed: bool) -> np.ndarray:
    """Signed turning angle (radians, > 0 = left turn) at each vertex (0 at open ends)."""
    if closed:
        d_in = p - np.roll(p, 1, axis=0)
        d_out = np.roll(p, -1, axis=0) - p
    else:
        d_in = np.vstack([p[1] - p[0], np.diff(p, axis=0)])
        d_out = np.vstack([np.diff(p, axis=0), p[-1] - p[-2]])
    cr = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    dt = d_in[:, 0] * d_out[:, 0] + d_in[:, 1] * d_out[:, 1]
    ang = np.arctan2(cr, dt)
    if not closed:
        ang[0] = ang[-1] = 0.0
    return ang


def _pieces(p: np.ndarray, closed: bool, corner_angle):
    """Split a polyline at corner vertices: list of (piece_points, first_vertex_index_in_p)."""
    ang = _turning(p, closed)
    corners = np.flatnonzero(np.abs(ang) > np.radians(corner_angle)) if corner_angle is not None else np.array([], int)
    if closed:
        if corners.size == 0:
            return [(np.vstack([p, p[:1]]), 0)], ang
        q = np.vstack([p, p])  # unrolled twice
        out = []
        for a, b in zip(corners, np.append(corners[1:], corners[0] + len(p))):
            out.append((q[a:b + 1], a))
        return out, ang
    cuts = np.concatenate([[0], corners[(corners > 0) & (corners < len(p) - 1)], [len(p) - 1]])
    return [(p[a:b + 1], a) for a, b in zip(cuts[:-1], cuts[1:])], ang


def _resample_info(pts, ds, closed=False, corner_angle=None):
    """Resampled points plus, for each, the original segment index and parameter t in [0, 1]."""
    p = _as_pts(pts)
    if closed and _is_closed(p):
        p = p[:-1]
    if p.shape[0] < 2:
        raise ValueError("a polyline needs at least 2 points")
    if ds <= 0:
        raise ValueError("ds must be > 0")
    nv = p.shape[0]
    pieces, _ = _pieces(p, closed, corner_angle)
    P, I, T = [], [], []
    for k, (q, a) in enumerate(pieces):
        pts_k, idx, t = _resample_open(q, ds)
        idx = (idx + a) % nv if closed else idx + a
        last = k == len(pieces) - 1
        sl = slice(0, None if (not closed and last) else -1)
        if closed and len(pieces) == 1:
            sl = slice(0, -1)
        P.append(pts_k[sl])
        I.append(idx[sl])
        T.append(t[sl])
    return np.vstack(P), np.concatenate(I), np.concatenate(T), p


def resample_polyline(pts, ds, closed=False, *, corner_angle=None) -> np.ndarray:
    """Points at equal arc-length spacing ``L / round(L / ds)`` along the polyline (``(M, 2)``).

    Open polylines keep both end points; closed ones return each point once (no repeated first point).
    ``corner_angle`` (degrees, optional): vertices turning by more than this are kept as points and each
    piece between them is resampled separately.
    """
    P, _, _, _ = _resample_info(pts, ds, closed, corner_angle)
    return P


def fill_polygon(poly, dx, *, origin=(0.0, 0.0), wall_segments=None, min_wall_distance=None):
    """Lattice nodes ``origin + (i dx, j dx)`` strictly inside ``poly`` and at distance >=
    ``min_wall_distance`` (default 0.75 dx, see the module docstring) from the wall polylines
    (``wall_segments``: list of ``(M, 2)`` polylines; default: the whole closed outline).
    Returns (x, y), ordered row by row (x fastest), like :func:`hemosph.setup.particles.fill_box`."""
    p = _open_poly(poly)
    dx = float(dx)
    tmin = 0.75 * dx if min_wall_distance is None else float(min_wall_distance)
    ox, oy = float(origin[0]), float(origin[1])
    lo = p.min(axis=0)
    hi = p.max(axis=0)
    i0, i1 = int(np.floor((lo[0] - ox) / dx)), int(np.ceil((hi[0] - ox) / dx))
    j0, j1 = int(np.floor((lo[1] - oy) / dx)), int(np.ceil((hi[1] - oy) / dx))
    xs = ox + np.arange(i0, i1 + 1) * dx
    ys = oy + np.arange(j0, j1 + 1) * dx
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    X = X.ravel()
    Y = Y.ravel()
    inside = points_in_polygon(X, Y, p, tol=1e-6 * dx, boundary=False)
    X, Y = X[inside], Y[inside]
    if tmin > 0 and X.size:
        if wall_segments is None:
            segs = [_segments(p, True)]
        else:
            segs = []
            for w in wall_segments:
                w = _as_pts(w)
                segs.append(_segments(w, False))
        ax, ay, bx, by = (np.concatenate([s[i] for s in segs]) for i in range(4))
        d, _, _, _, _ = _nearest(X, Y, ax, ay, bx, by)
        ok = d >= tmin * (1.0 - 1e-9)
        X, Y = X[ok], Y[ok]
    return X, Y


def _outward_sign(p: np.ndarray, closed: bool, fluid: np.ndarray, probe: float) -> float:
    """+1 if the fluid lies on the left of the polyline (outward = right-hand normal), else -1."""
    ax, ay, bx, by = _segments(p, closed)
    ex, ey = bx - ax, by - ay
    le = np.hypot(ex, ey)
    ok = le > 0
    mx, my = 0.5 * (ax + bx)[ok], 0.5 * (ay + by)[ok]
    rx, ry = (ey / np.where(ok, le, 1))[ok], (-ex / np.where(ok, le, 1))[ok]
    right_in = points_in_polygon(mx + probe * rx, my + probe * ry, fluid)
    left_in = points_in_polygon(mx - probe * rx, my - probe * ry, fluid)
    votes = int(np.sum(left_in & ~right_in)) - int(np.sum(right_in & ~left_in))
    if votes == 0:
        raise ValueError("cannot tell on which side of a wall polyline the fluid lies")
    return 1.0 if votes > 0 else -1.0


def _offset_piece(q: np.ndarray, n: np.ndarray, dist: float, closed_loop: bool) -> np.ndarray:
    """Miter offset of a smooth piece q (vertices) with outward segment normals n, by dist."""
    m = q.shape[0]
    out = np.empty_like(q)
    if closed_loop:  # q[-1] == q[0]; normals n has m-1 entries, cyclic
        nprev = np.roll(n, 1, axis=0)
        b = nprev + n
        bl = np.hypot(b[:, 0], b[:, 1])[:, None]
        b = b / np.where(bl > 0, bl, 1)
        c = np.sum(b * n, axis=1)[:, None]
        out[:-1] = q[:-1] + dist * b / np.maximum(c, 0.2)
        out[-1] = out[0]
        return out
    out[0] = q[0] + dist * n[0]
    out[-1] = q[-1] + dist * n[-1]
    if m > 2:
        b = n[:-1] + n[1:]
        bl = np.hypot(b[:, 0], b[:, 1])[:, None]
        b = b / np.where(bl > 0, bl, 1)
        c = np.sum(b * n[1:], axis=1)[:, None]
        out[1:-1] = q[1:-1] + dist * b / np.maximum(c, 0.2)
    return out


def wall_layers(walls, dx, layers=3, *, fluid_poly) -> dict:
    """Wall particles along each wall polyline and ``layers`` ghost layers outside (see module docstring).

    Returns dict(x, y, is_ghost, nx, ny, dwall, layer): ``layer`` is 0 for wall particles and k for
    ghosts of layer k (the corner lattice block point v + (i n1 + j n2) dx counts as layer max(i, j)).
    """
    dx = float(dx)
    fluid = _open_poly(fluid_poly)
    polys = []
    for w in walls:
        w = _as_pts(w)
        closed = _is_closed(w)
        if closed:
            w = w[:-1]
        if w.shape[0] < 2:
            raise ValueError("a wall polyline needs at least 2 points")
        sgn = _outward_sign(w, closed, fluid, 1e-3 * dx)
        polys.append((w, closed, sgn))

    # all wall segments (for distances)
    segs = [_segments(w, c) for w, c, _ in polys]
    AX, AY, BX, BY = (np.ascontiguousarray(np.concatenate([s[i] for s in segs])) for i in range(4))

    # ---- wall particles
    wx, wy, wnx, wny = [], [], [], []
    for (w, closed, sgn), (ax, ay, bx, by) in zip(polys, segs):
        P, I, T, _ = _resample_info(w, dx, closed, CORNER_DEG)
        ex, ey = bx - ax, by - ay
        le = np.hypot(ex, ey)
        le = np.where(le > 0, le, 1.0)
        snx, sny = sgn * ey / le, -sgn * ex / le
        ns = len(ax)
        nx_, ny_ = snx[I].copy(), sny[I].copy()
        at_start = T <= 1e-9
        at_end = T >= 1 - 1e-9
        prev = I - 1
        nxt = I + 1
        if closed:
            prev %= ns
            nxt %= ns
        ms = at_start & (prev >= 0)
        nx_[ms] += snx[prev[ms]]
        ny_[ms] += sny[prev[ms]]
        me = at_end & (nxt < ns)
        nx_[me] += snx[nxt[me]]
        ny_[me] += sny[nxt[me]]
        ln = np.hypot(nx_, ny_)
        ln = np.where(ln > 0, ln, 1.0)
        wx.append(P[:, 0])
        wy.append(P[:, 1])
        wnx.append(nx_ / ln)
        wny.append(ny_ / ln)
    wx, wy, wnx, wny = (np.concatenate(a) for a in (wx, wy, wnx, wny))
    keep = _greedy_filter(wx, wy, np.empty(0), np.empty(0), 0.5 * dx)
    wx, wy, wnx, wny = wx[keep], wy[keep], wnx[keep], wny[keep]

    # ---- ghost candidates, per layer
    cand = {k: [] for k in range(1, layers + 1)}
    lattice_blocks = {k: [] for k in range(1, layers + 1)}  # no (k - 0.5) dx filter for these
    for w, closed, sgn in polys:
        pieces, ang = _pieces(w, closed, CORNER_DEG)
        for q, _ in pieces:
            d = np.diff(q, axis=0)
            le = np.hypot(d[:, 0], d[:, 1])
            ok = le > 0
            q = np.vstack([q[:1], q[1:][ok]])
            d = d[ok]
            le = le[ok]
            n = np.column_stack([sgn * d[:, 1] / le, -sgn * d[:, 0] / le])
            loop = closed and len(pieces) == 1
            for k in range(1, layers + 1):
                off = _offset_piece(q, n, k * dx, loop)
                pk, _, _ = _resample_open(off, dx)
                if loop:
                    pk = pk[:-1]
                cand[k].append(pk)
        # corners
        nv = w.shape[0]
        for v in np.flatnonzero(np.abs(ang) > np.radians(CORNER_DEG)):
            if not closed and (v == 0 or v == nv - 1):
                continue
            pv = w[v]
            t_in = w[v] - w[(v - 1) % nv]
            t_out = w[(v + 1) % nv] - w[v]
            t_in = t_in / np.hypot(*t_in)
            t_out = t_out / np.hypot(*t_out)
            n1 = sgn * np.array([t_in[1], -t_in[0]])
            n2 = sgn * np.array([t_out[1], -t_out[0]])
            if sgn * ang[v] <= 0:  # concave seen from the fluid: overlap handled by the distance filter
                continue
            phi = abs(ang[v])
            if abs(np.degrees(phi) - 90.0) <= RIGHT_ANGLE_TOL:
                for i in range(1, layers + 1):
                    for j in range(1, layers + 1):
                        lattice_blocks[max(i, j)].append((pv + (i * n1 + j * n2) * dx)[None, :])
            else:
                a1 = np.arctan2(n1[1], n1[0])
                dphi = np.sign(ang[v]) * phi
                for k in range(1, layers + 1):
                    m = max(1, int(round(k * phi)))
                    th = a1 + dphi * np.arange(1, m) / m
                    if th.size:
                        cand[k].append(pv + k * dx * np.column_stack([np.cos(th), np.sin(th)]))

    gx, gy, glayer = [], [], []
    fx, fy = wx.copy(), wy.copy()
    for k in range(1, layers + 1):
        parts = cand[k] + lattice_blocks[k]
        nblock = sum(len(b) for b in lattice_blocks[k])
        if not parts:
            continue
        C = np.vstack(parts)
        is_block = np.zeros(len(C), dtype=bool)
        if nblock:
            is_block[-nblock:] = True
        d, _, _, _, _ = _nearest(C[:, 0], C[:, 1], AX, AY, BX, BY)
        okd = np.where(is_block, d >= 0.5 * dx, d >= (k - 0.5) * dx * (1 - 1e-9))
        C = C[okd]
        inside = points_in_polygon(C[:, 0], C[:, 1], fluid, tol=1e-6 * dx, boundary=True)
        C = C[~inside]
        keep = _greedy_filter(C[:, 0], C[:, 1], fx, fy, 0.5 * dx * (1 - 1e-9))
        C = C[keep]
        gx.append(C[:, 0])
        gy.append(C[:, 1])
        glayer.append(np.full(len(C), k, np.int64))
        fx = np.concatenate([fx, C[:, 0]])
        fy = np.concatenate([fy, C[:, 1]])
    gx = np.concatenate(gx) if gx else np.empty(0)
    gy = np.concatenate(gy) if gy else np.empty(0)
    glayer = np.concatenate(glayer) if glayer else np.empty(0, np.int64)
    d, ux, uy, iseg, _ = _nearest(gx, gy, AX, AY, BX, BY)
    gnx, gny = _unit_from_nearest(d, ux, uy, iseg, AX, AY, BX, BY, 1e-12 * dx)

    nw = wx.shape[0]
    return dict(
        x=np.concatenate([wx, gx]),
        y=np.concatenate([wy, gy]),
        is_ghost=np.concatenate([np.zeros(nw, bool), np.ones(gx.shape[0], bool)]),
        nx=np.concatenate([wnx, gnx]),
        ny=np.concatenate([wny, gny]),
        dwall=np.concatenate([np.zeros(nw), d]),
        layer=np.concatenate([np.zeros(nw, np.int64), glayer]),
    )
