"""Scene builders: turn a validated Scene into particles, by scene type.

Contract: ``build(scene)`` returns a :class:`Layout` with the particles (fluid first, then walls and
ghosts, ids 0..n-1), the fluid region used by the penetration guard (an axis-aligned box here), and
the x period (0 when not periodic).  Registry by ``scene.type``; a new scene type adds a builder.

* ``cavity``: the lid-driven square cavity of side L (Ghia et al. 1982; the paper's first test):
  fluid on the interior nodes of a lattice of spacing dx in [0, L]^2,
  wall particles on the four edges, ``wall_layers`` ghost layers
  outside (the paper's Fig. 1); wall and ghost particles above the lid (y >= L, 0 < x < L) move with
  the lid velocity ``lid.u`` along +x, the others are at rest.
* ``channel``: a plane channel of height H, periodic in x with period ``geometry.length``; walls at
  y = 0 (velocity ``walls.bottom_u``) and y = H (``walls.top_u``) with their ghost layers.  A body
  force gives Poiseuille flow, a moving top wall Couette flow (Morris et al. 1997 tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hemosph.config import formulations
from hemosph.config.scene import Scene
from hemosph.setup.particles import Kind, Particles, box_walls, fill_box


@dataclass
class Layout:
    particles: Particles
    box: tuple  # (xlo, xhi, ylo, yhi) of the fluid region
    period_x: float
    x0: float  # start of the periodic interval
    # prescribed wall motions: (ids of wall/ghost particles, motion of hemosph.physics.motion) pairs, moved by
    # the moving wall set (hemosph.run.boundaries.moving)
    motions: list = field(default_factory=list)


def _dummy_offset(s: Scene) -> float:
    """How far outside the wall surface the first wall-particle layer lies: 0 for Morris' walls (the
    paper's Fig. 1: a particle on the wall, fluid from one dx inside), dx/2 for Adami's dummies (Adami,
    Hu & Adams 2012: the surface lies half-way between the last fluid and the first dummy layer, the
    fluid fills the domain from dx/2 inside; with the wall particles on the surface the no-slip plane
    would sit dx/2 inside the fluid).  Dummy normals and distances are then relative to the dummy
    layer, not the surface (Adami needs neither)."""
    return formulations.get("numerics.wall", s.numerics.wall).dummy_offset * s.numerics.dx


def _cavity(s: Scene) -> Layout:
    L = s.geometry.length
    dx = s.numerics.dx
    rho0 = s.fluid.rho0
    m = rho0 * dx * dx
    off = _dummy_offset(s)
    fx, fy = fill_box(-off, -off, L + off, L + off, dx)
    fluid = Particles.make(fx, fy, Kind.fluid, rho0, m)
    wx, wy, ghost, nx, ny, d = box_walls(-off, -off, L + off, L + off, dx, s.numerics.wall_layers)
    eps = 1e-9 * dx
    lid = (wy >= L + off - eps) & (wx > -off + eps) & (wx < L + off - eps)
    kind = np.where(ghost, int(Kind.ghost), int(Kind.wall))
    wall = Particles.make(wx, wy, Kind.wall, rho0, m, nx=nx, ny=ny, dwall=d)
    wall.kind[:] = kind
    wall.uw[lid] = s.lid.u
    return Layout(Particles.concat([fluid, wall]), (0.0, L, 0.0, L), 0.0, 0.0)


def _channel(s: Scene) -> Layout:
    Lx = s.geometry.length
    H = s.channel_height
    dx = s.numerics.dx
    rho0 = s.fluid.rho0
    m = rho0 * dx * dx
    off = _dummy_offset(s)
    fx, fy = fill_box(0.0, -off, Lx, H + off, dx, nodes_x=False)
    fluid = Particles.make(fx, fy, Kind.fluid, rho0, m)
    nx_ = int(round(Lx / dx))
    xs = (np.arange(nx_) + 0.5) * dx
    pieces = [fluid]
    for k in range(s.numerics.wall_layers + 1):
        kind = Kind.wall if k == 0 else Kind.ghost
        bot = Particles.make(xs, np.full(nx_, -k * dx - off), kind, rho0, m, ny=-1.0, dwall=k * dx,
                             uw=s.walls.bottom_u)
        top = Particles.make(xs, np.full(nx_, H + k * dx + off), kind, rho0, m, ny=1.0, dwall=k * dx,
                             uw=s.walls.top_u)
        pieces += [bot, top]
    return Layout(Particles.concat(pieces), (-np.inf, np.inf, 0.0, H), Lx, 0.0)


BUILDERS = {"cavity": _cavity, "channel": _channel}


def build(scene: Scene) -> Layout:
    try:
        fn = BUILDERS[scene.scene.type]
    except KeyError:
        known = ", ".join(BUILDERS)
        raise ValueError(f"no builder for scene type {scene.scene.type!r}; known: {known}") from None
    return fn(scene)


# --- vessels: an outline with a velocity inlet and a pressure outlet ---------------------------
def _outline_and_openings(s: Scene):
    """(outline (N,2), inlet segment, outlet segment) from the scene, or from its geometry builder, whose
    ``build_outline()`` returns ``{"outline": ..., "inlet": {"segment": ...}, "outlet": {"segment": ...}}``."""
    if s.geometry.builder:
        from hemosph.config.scene import load_builder

        geo = load_builder(s.geometry.builder).build_outline()
        return (np.asarray(geo["outline"], float), np.asarray(geo["inlet"]["segment"], float),
                np.asarray(geo["outlet"]["segment"], float))
    return (np.asarray(s.geometry.outline, float), np.asarray(s.inlet.segment, float),
            np.asarray(s.outlet.segment, float))


def _split_walls(outline, segments, tol):
    """The outline's edges minus the opening segments, as chains: list of ((M,2) points, start_op, end_op),
    where start_op / end_op is the index of the opening the chain touches at that end (or -1)."""
    n = len(outline)
    edges = [(outline[i], outline[(i + 1) % n]) for i in range(n)]

    def which(a, b):
        for k, (p, q) in enumerate(segments):
            if (np.allclose(a, p, atol=tol) and np.allclose(b, q, atol=tol)) or (
                    np.allclose(a, q, atol=tol) and np.allclose(b, p, atol=tol)):
                return k
        return -1

    tags = [which(a, b) for a, b in edges]
    missing = [k for k in range(len(segments)) if k not in tags]
    if missing:
        raise ValueError(f"opening segment(s) {missing} are not edges of geometry.outline; split the outline "
                         "at the opening's end points")
    start = next(i for i in range(n) if tags[i] >= 0)
    chains, cur, cur_start = [], None, -1
    for k in range(1, n + 1):
        i = (start + k) % n
        prev = tags[(i - 1) % n]
        if tags[i] >= 0:
            if cur is not None:
                chains.append((np.array(cur), cur_start, tags[i]))
                cur = None
            continue
        if cur is None:
            cur, cur_start = [edges[i][0]], prev
        cur.append(edges[i][1])
    return chains


def _vessel(s: Scene) -> Layout:
    from hemosph.physics.kernels import get as get_kernel
    from hemosph.setup import openings, polygons

    dx = s.numerics.dx
    rho0 = s.fluid.rho0
    m = rho0 * dx * dx
    layers = s.numerics.wall_layers
    support = get_kernel(s.numerics.kernel).support(s.h)
    nbuf = int(np.ceil(support / dx - 1e-9))
    outline, inl, outl = _outline_and_openings(s)
    if polygons.polygon_area(outline) < 0:
        outline = outline[::-1].copy()

    def inside(x, y):
        return polygons.points_in_polygon(np.asarray(x, float), np.asarray(y, float), outline)

    ops = [openings.make_opening(Kind.inlet, 0, inl, inside, dx, nbuf, s.inlet.profile),
           openings.make_opening(Kind.outlet, 1, outl, inside, dx, nbuf, pressure=s.outlet.pressure,
                                inflow=s.outlet.inflow)]
    chains = _split_walls(outline, [inl, outl], 1e-9 + 1e-6 * dx)
    ext = (nbuf + layers) * dx
    walls = []
    for pts, a, b in chains:
        pts = [p for p in pts]
        if a >= 0:
            pts.insert(0, pts[0] - ext * ops[a].n)
        if b >= 0:
            pts.append(pts[-1] - ext * ops[b].n)
        walls.append(np.array(pts))
    # the fluid region extended by the buffer strips (decides the ghost side, and the guard's region)
    region = []
    n = len(outline)
    for i in range(n):
        a, b = outline[i], outline[(i + 1) % n]
        region.append(a)
        for op in ops:
            p, q = op.p0, op.p0 + op.width * op.t
            if (np.allclose(a, p) and np.allclose(b, q)) or (np.allclose(a, q) and np.allclose(b, p)):
                region += [a - ext * op.n, b - ext * op.n]
    region = np.array(region)
    # a beating chamber's fluid starts dx/2 from its walls (hemosph.setup.beating.FLUID_WALL_DISTANCE)
    tmin = None
    if s.motion.law != "none":
        from hemosph.setup.beating import FLUID_WALL_DISTANCE

        tmin = FLUID_WALL_DISTANCE * dx
    fx, fy = polygons.fill_polygon(outline, dx, wall_segments=[c[0] for c in chains], min_wall_distance=tmin)
    fluid = Particles.make(fx, fy, Kind.fluid, rho0, m)
    bufs = [openings.buffer_particles(op, rho0, m) for op in ops]
    wl = polygons.wall_layers(walls, dx, layers, fluid_poly=region)
    kind = np.where(wl["is_ghost"], int(Kind.ghost), int(Kind.wall))
    wall = Particles.make(wl["x"], wl["y"], Kind.wall, rho0, m, nx=wl["nx"], ny=wl["ny"], dwall=wl["dwall"])
    wall.kind[:] = kind
    P = Particles.concat([fluid, *bufs, wall])
    lay = Layout(P, (-np.inf, np.inf, -np.inf, np.inf), 0.0, 0.0)
    lay.openings = ops
    lay.outline = outline
    lay.region = region_mask(region, dx)
    if s.motion.law != "none":  # a beating chamber: moving walls below the base, the openings valves
        from hemosph.setup import beating

        beating.attach(lay, s, base_y=float(max(inl[:, 1].max(), outl[:, 1].max())))
    return lay


def region_mask(poly, dx, tol_factor=0.5):
    """A raster (cell dx/4) of the region a fluid particle may occupy: inside ``poly`` or within
    tol_factor * dx of it.  Returns (mask uint8 (ny, nx), x0, y0, cell) for the penetration guard."""
    from hemosph.setup import polygons

    cell = 0.25 * dx
    lo = poly.min(axis=0) - 2 * dx
    hi = poly.max(axis=0) + 2 * dx
    nx_ = int(np.ceil((hi[0] - lo[0]) / cell)) + 1
    ny_ = int(np.ceil((hi[1] - lo[1]) / cell)) + 1
    X, Y = np.meshgrid(lo[0] + (np.arange(nx_) + 0.5) * cell, lo[1] + (np.arange(ny_) + 0.5) * cell)
    xs, ys = X.ravel(), Y.ravel()
    ins = polygons.points_in_polygon(xs, ys, poly)
    d, _, _ = polygons.distance_to_polyline(xs, ys, poly, closed=True)
    mask = (ins | (d < tol_factor * dx)).reshape(ny_, nx_).astype(np.uint8)
    return mask, float(lo[0]), float(lo[1]), cell


BUILDERS["vessel"] = _vessel
