"""hemosph.setup.polygons (point tests, distances, resampling, lattice fill, wall/ghost layers) and the realistic
LV outline of geometries/lv_realistic.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from geometries.lv_realistic import build_outline
from hemosph.setup import polygons as pg
from hemosph.setup.particles import box_walls, fill_box

DX = 1.0


def _rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _closed(p):
    return np.vstack([p, p[:1]])


def _circle(R, n=600, c=(0.0, 0.0)):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([c[0] + R * np.cos(th), c[1] + R * np.sin(th)])


L_SHAPE = np.array([[0, 0], [30, 0], [30, 12.3], [12.3, 12.3], [12.3, 30], [0, 30]], float)
TRIANGLE = np.array([[0, 0], [30, 0], [5, 20]], float)


def _rotated_rect(angle_deg):
    th = np.radians(angle_deg)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return _rect(0, 0, 40.0, 25.0) @ rot.T + np.array([0.37, 0.81])


def _key(x, y, dx):
    ix = np.round(np.asarray(x) / dx * 1e6).astype(np.int64)
    iy = np.round(np.asarray(y) / dx * 1e6).astype(np.int64)
    return list(zip(ix.tolist(), iy.tolist()))


# ---------------------------------------------------------------------------------------------- basics

def test_area_sign_and_value():
    sq = _rect(0, 0, 2, 3)
    assert pg.polygon_area(sq) == pytest.approx(6.0)
    assert pg.polygon_area(sq[::-1]) == pytest.approx(-6.0)
    assert pg.polygon_area(_closed(sq)) == pytest.approx(6.0)
    assert pg.polygon_area(_circle(1.0, 2000)) == pytest.approx(np.pi, rel=1e-5)


def test_points_in_concave_polygon():
    # L-shape: the notch (x, y > 12.3) is outside
    x = np.array([5.0, 20.0, 5.0, 20.0, 12.3, 0.0, 30.0, 6.0, -1.0, 31.0, 5.0])
    y = np.array([5.0, 5.0, 20.0, 20.0, 20.0, 0.0, 6.0, 12.3, 12.3, 12.3, 30.0])
    inside = pg.points_in_polygon(x, y, L_SHAPE)
    # (12.3, 20) on an edge, (0, 0) a vertex, (30, 6) an edge, (5, 30) an edge: boundary -> False by default
    assert inside.tolist() == [True, True, True, False, False, False, False, True, False, False, False]
    onb = pg.points_in_polygon(x, y, L_SHAPE, boundary=True)
    assert onb.tolist() == [True, True, True, False, True, True, True, True, False, False, True]
    # horizontal rays through vertices (y = 12.3 and y = 30 pass through vertices) are counted right
    xs = np.array([-5.0, 1.0, 12.0, 31.0, 40.0])
    assert pg.points_in_polygon(xs, np.full(5, 12.3), L_SHAPE).tolist() == [False, True, True, False, False]
    diamond = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    assert pg.points_in_polygon(np.array([-0.5, -2.0, 0.5]), np.zeros(3), diamond).tolist() == [True, False, True]
    # star (strongly concave), reversed (CW) order too
    th = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    r = np.where(np.arange(10) % 2 == 0, 10.0, 4.0)
    star = np.column_stack([r * np.cos(th), r * np.sin(th)])
    px = np.array([0.0, 8.0, 5.0 * np.cos(np.pi / 5), 3.0])
    py = np.array([0.0, 0.0, 5.0 * np.sin(np.pi / 5), 0.5])
    want = [True, True, False, True]
    assert pg.points_in_polygon(px, py, star).tolist() == want
    assert pg.points_in_polygon(px, py, star[::-1]).tolist() == want


def test_distance_to_polyline():
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    d, nx, ny = pg.distance_to_polyline(np.array([5.0, 12.0, 13.0, 5.0]), np.array([2.0, 5.0, -4.0, 0.0]), pts)
    np.testing.assert_allclose(d, [2.0, 2.0, 5.0, 0.0])
    np.testing.assert_allclose(nx, [0.0, 1.0, 0.6, 0.0], atol=1e-15)
    np.testing.assert_allclose(ny, [1.0, 0.0, -0.8, -1.0], atol=1e-15)   # on the line: right-hand normal
    d, _, _ = pg.distance_to_polyline(np.array([1.0]), np.array([5.0]), pts, closed=True)
    assert d[0] == pytest.approx(4.0 / np.sqrt(2))  # nearest: the closing diagonal (10, 10) -> (0, 0)


def test_resample_polyline():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.1]])
    r = pg.resample_polyline(pts, 1.0)
    assert np.allclose(r[0], pts[0]) and np.allclose(r[-1], pts[-1])
    assert len(r) == 8  # length 7.1 -> 7 intervals
    d, _, _ = pg.distance_to_polyline(r[:, 0], r[:, 1], pts)
    assert d.max() < 1e-12
    rk = pg.resample_polyline(pts, 1.0, corner_angle=30.0)
    assert any(np.allclose(p, [3.0, 0.0]) for p in rk)
    c = pg.resample_polyline(_circle(5.0, 400), 0.5, closed=True)
    gaps = np.hypot(*np.diff(np.vstack([c, c[:1]]), axis=0).T)
    assert len(c) == int(round(2 * np.pi * 5.0 / 0.5))
    assert gaps.max() - gaps.min() < 1e-3


# ---------------------------------------------------------------------------------------------- rectangles

@pytest.mark.parametrize("box", [(0.0, -0.1, 0.05, 0.0, 0.001), (0.013, 0.2, 0.041, 0.23, 0.0005), (0, 0, 17, 9, 1.0)])
def test_rectangle_reproduces_fill_box(box):
    x0, y0, x1, y1, dx = box
    fx, fy = pg.fill_polygon(_rect(x0, y0, x1, y1), dx, origin=(x0, y0))
    bx, by = fill_box(x0, y0, x1, y1, dx)
    np.testing.assert_array_equal(fx, bx)
    np.testing.assert_array_equal(fy, by)


@pytest.mark.parametrize("box", [(0.0, -0.1, 0.05, 0.0, 0.001), (0, 0, 17, 9, 1.0)])
@pytest.mark.parametrize("layers", [3, 2])
def test_rectangle_reproduces_box_walls(box, layers):
    x0, y0, x1, y1, dx = box
    rect = _rect(x0, y0, x1, y1)
    w = pg.wall_layers([_closed(rect)], dx, layers, fluid_poly=rect)
    X, Y, G, NX, NY, D = box_walls(x0, y0, x1, y1, dx, layers)
    ka, kb = _key(w["x"], w["y"], dx), _key(X, Y, dx)
    assert len(ka) == len(set(ka)) == len(kb)
    assert set(ka) == set(kb)
    ia = {k: i for i, k in enumerate(ka)}
    idx = np.array([ia[k] for k in kb])
    np.testing.assert_array_equal(w["is_ghost"][idx], G)
    np.testing.assert_allclose(w["nx"][idx], NX, atol=1e-12)
    np.testing.assert_allclose(w["ny"][idx], NY, atol=1e-12)
    np.testing.assert_allclose(w["dwall"][idx], D, atol=1e-9 * dx)


def test_open_walls_stop_at_end_points():
    """The lv_simplified layout: top edge has two openings; walls and ghosts stop at the wall ends."""
    dx = 0.001
    outline = np.array([[0.0, -0.10], [0.05, -0.10], [0.05, 0.0], [0.03, 0.0], [0.02, 0.0], [0.0, 0.0]])
    walls = [np.array([[0.0, 0.0], [0.0, -0.10], [0.05, -0.10], [0.05, 0.0]]), np.array([[0.03, 0.0], [0.02, 0.0]])]
    w = pg.wall_layers(walls, dx, 3, fluid_poly=outline)
    up = w["y"] > 1e-12
    # above y = 0 only the middle wall's ghosts (its outside is +y), 11 per layer, within its end points
    assert up.sum() == 3 * 11 and w["is_ghost"][up].all()
    assert w["x"][up].min() > 0.02 - 1e-12 and w["x"][up].max() < 0.03 + 1e-12
    np.testing.assert_allclose(w["dwall"][up], w["y"][up], atol=1e-12)
    # the U-wall's ghosts end on the line of its end points (y = 0)
    end = (np.abs(w["y"]) < 1e-12) & ((w["x"] < 0.0) | (w["x"] > 0.05))
    assert end.sum() == 2 * 3
    fx, fy = pg.fill_polygon(outline, dx, wall_segments=walls)
    # fluid reaches the opening rows (one dx below the opening line), never the line itself
    assert np.isclose(fy.max(), -dx)
    assert np.any(np.isclose(fy, -dx) & (fx > 0.002) & (fx < 0.018))


# ---------------------------------------------------------------------------------------------- curved / general

SHAPES = {
    "circle": (_circle(20.0), (0.3, 0.1)),
    "L": (L_SHAPE, (0.3, 0.1)),
    "triangle": (TRIANGLE, (0.0, 0.0)),
    "rotated": (_rotated_rect(30.0), (0.0, 0.0)),
}


@pytest.fixture(scope="module", params=sorted(SHAPES))
def shape(request):
    poly, origin = SHAPES[request.param]
    fx, fy = pg.fill_polygon(poly, DX, origin=origin)
    w = pg.wall_layers([_closed(poly)], DX, 3, fluid_poly=poly)
    return request.param, poly, fx, fy, w


def test_no_fluid_close_to_walls(shape):
    name, poly, fx, fy, w = shape
    d, _ = cKDTree(np.column_stack([w["x"], w["y"]])).query(np.column_stack([fx, fy]))
    assert d.min() >= 0.75 * DX * (1 - 1e-9), name
    dpoly, _, _ = pg.distance_to_polyline(fx, fy, poly, closed=True)
    assert dpoly.min() >= 0.75 * DX * (1 - 1e-9)


def test_ghosts_outside_and_spaced(shape):
    name, poly, fx, fy, w = shape
    g = w["is_ghost"]
    assert not pg.points_in_polygon(w["x"][g], w["y"][g], poly, boundary=True).any(), name
    d, _ = cKDTree(np.column_stack([w["x"], w["y"]])).query(np.column_stack([w["x"], w["y"]]), k=2)
    assert d[:, 1].min() >= 0.5 * DX * (1 - 1e-9)
    # every layer is present and roughly as long as the wall
    counts = [int(np.sum(w["layer"] == k)) for k in range(4)]
    assert min(counts) > 0.8 * counts[0]


def test_normals_point_away_from_fluid(shape):
    name, poly, fx, fy, w = shape
    x, y, nx, ny = w["x"], w["y"], w["nx"], w["ny"]
    np.testing.assert_allclose(np.hypot(nx, ny), 1.0, atol=1e-12)
    assert not pg.points_in_polygon(x + 0.25 * DX * nx, y + 0.25 * DX * ny, poly).any(), name
    wall = ~w["is_ghost"]
    assert pg.points_in_polygon(x[wall] - 0.25 * DX * nx[wall], y[wall] - 0.25 * DX * ny[wall], poly).all()
    # ghost - dwall * n is on the wall
    g = w["is_ghost"]
    foot_d, _, _ = pg.distance_to_polyline(x[g] - w["dwall"][g] * nx[g], y[g] - w["dwall"][g] * ny[g], poly,
                                           closed=True)
    assert foot_d.max() < 1e-9 * DX
    dd, _, _ = pg.distance_to_polyline(x, y, poly, closed=True)
    np.testing.assert_allclose(w["dwall"], dd, atol=1e-12)


def test_layer_distance_on_straight_parts():
    for poly in (_rotated_rect(30.0), L_SHAPE, TRIANGLE):
        w = pg.wall_layers([_closed(poly)], DX, 3, fluid_poly=poly)
        e = np.diff(_closed(poly), axis=0)
        en = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]  # outward (CCW)
        # ghosts whose normal is an edge normal, away from the corners (at a concave corner the offset lines
        # overlap and points down to (k - 0.5) dx from the other edge are kept)
        far = np.min(np.hypot(w["x"][:, None] - poly[None, :, 0], w["y"][:, None] - poly[None, :, 1]), axis=1) > 5 * DX
        g = w["is_ghost"] & far
        along_edge = np.max(np.abs(np.column_stack([w["nx"][g], w["ny"][g]]) @ en.T), axis=1) > 1 - 1e-12
        assert along_edge.all()
        np.testing.assert_allclose(w["dwall"][g][along_edge], DX * w["layer"][g][along_edge], atol=1e-9)


def test_circle_count():
    R = 50.0
    fx, _ = pg.fill_polygon(_circle(R, 2000), DX, origin=(0.5, 0.25))
    assert abs(len(fx) / (np.pi * R ** 2) - 1) < 0.04
    fx2, _ = pg.fill_polygon(_circle(R, 2000), DX, origin=(0.5, 0.25), min_wall_distance=0.0)
    assert abs(len(fx2) / (np.pi * R ** 2) - 1) < 0.01


# ---------------------------------------------------------------------------------------------- LV outline

@pytest.fixture(scope="module")
def lv():
    return build_outline()


def test_lv_area_and_count(lv):
    assert lv["area"] == pytest.approx(pg.polygon_area(lv["outline"]))
    assert abs(lv["area"] / 61e-4 - 1) < 0.03
    fx, fy = pg.fill_polygon(lv["outline"], 1e-3, wall_segments=lv["walls"])
    assert abs(len(fx) / 6100 - 1) < 0.05
    p = lv["params"]
    apex = np.array([0.0, p["ellipse_centre_y"] - p["ellipse_b"]])
    m0 = 0.5 * (np.array(p["P"]) + np.array(p["H"]))
    assert np.hypot(*(m0 - apex)) == pytest.approx(p["lv_length"], rel=1e-9)
    ang = np.degrees(np.arccos(np.dot(-np.array(p["u_mitral"]), p["u_aortic"])))
    assert ang == pytest.approx(p["inflow_outflow_angle_deg"])


def test_lv_walls_plus_openings_make_outline(lv):
    out, (w1, w2) = lv["outline"], lv["walls"]
    np.testing.assert_array_equal(np.vstack([w1, w2]), out)
    np.testing.assert_array_equal(lv["outlet"]["segment"], [w1[-1], w2[0]])
    np.testing.assert_array_equal(lv["inlet"]["segment"], [w2[-1], w1[0]])
    # CCW, fine sampling, no self-intersection
    assert pg.polygon_area(out) > 0
    seg = np.hypot(*np.diff(np.vstack([out, out[:1]]), axis=0).T)
    walls_seg = np.concatenate([np.hypot(*np.diff(w, axis=0).T) for w in (w1, w2)])
    assert walls_seg.max() <= 0.55e-3 and walls_seg.min() >= 0.4e-3
    a, b = out, np.roll(out, -1, axis=0)
    r = b - a
    qp = a[None, :, :] - a[:, None, :]
    rxs = r[:, None, 0] * r[None, :, 1] - r[:, None, 1] * r[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * r[None, :, 1] - qp[..., 1] * r[None, :, 0]) / rxs
        u = (qp[..., 0] * r[:, None, 1] - qp[..., 1] * r[:, None, 0]) / rxs
    n = len(out)
    i, j = np.nonzero((t > 1e-9) & (t < 1 - 1e-9) & (u > 1e-9) & (u < 1 - 1e-9))
    assert len(i) == 0, "outline crosses itself"
    assert seg.max() < 0.03 and n > 500


def test_lv_openings_on_outline(lv):
    out = lv["outline"]
    for key, inward in (("inlet", True), ("outlet", False)):
        s, nrm = lv[key]["segment"], lv[key]["normal"]
        assert s.shape == (2, 2)
        # both end points are consecutive outline vertices
        i0 = int(np.flatnonzero(np.all(out == s[0], axis=1))[0])
        assert np.array_equal(out[(i0 + 1) % len(out)], s[1])
        mid = s.mean(axis=0)
        d, _, _ = pg.distance_to_polyline(np.array([mid[0]]), np.array([mid[1]]), out, closed=True)
        assert d[0] < 1e-12
        t = (s[1] - s[0]) / np.hypot(*(s[1] - s[0]))
        assert abs(np.dot(t, nrm)) < 1e-12 and np.hypot(*nrm) == pytest.approx(1.0)
        probe = mid + 1e-3 * nrm
        assert bool(pg.points_in_polygon(probe[:1], probe[1:], out)[0]) == inward
    assert np.hypot(*np.diff(lv["inlet"]["segment"], axis=0)[0]) == pytest.approx(lv["params"]["mitral_diameter"])
    assert np.hypot(*np.diff(lv["outlet"]["segment"], axis=0)[0]) == pytest.approx(lv["params"]["aortic_diameter"])


def test_lv_wall_layers(lv):
    dx = 1e-3
    out = lv["outline"]
    w = pg.wall_layers(lv["walls"], dx, 3, fluid_poly=out)
    g = w["is_ghost"]
    assert not pg.points_in_polygon(w["x"][g], w["y"][g], out, boundary=True).any()
    fx, fy = pg.fill_polygon(out, dx, wall_segments=lv["walls"])
    d, _ = cKDTree(np.column_stack([w["x"], w["y"]])).query(np.column_stack([fx, fy]))
    assert d.min() >= 0.75 * dx * (1 - 1e-9)
    assert not pg.points_in_polygon(w["x"] + 0.25 * dx * w["nx"], w["y"] + 0.25 * dx * w["ny"], out).any()
    # straight posterior wall of the mitral tract: layer k at k dx
    p = lv["params"]
    sel = g & (w["x"] < p["P"][0]) & (w["y"] > 0.02) & (w["y"] < 0.04)
    assert sel.sum() >= 3 * 15
    np.testing.assert_allclose(w["dwall"][sel], dx * w["layer"][sel], atol=1e-9)
