"""Tests of analysis.vortex: Q, Graftieaux Gamma1/Gamma2, cores, tracking, validated on Lamb-Oseen vortices.

Circulation reference: the analytic Lamb-Oseen vorticity omega = Gamma/(pi rc^2) exp(-r^2/rc^2) integrated
exactly over the same cells (dx x dy squares centred on the nodes) as the detected core region, so the
detected and the reference circulations cover the same area.  Being separable, the cell integral is
Gamma/4 [erf((x+dx/2-x0)/rc) - erf((x-dx/2-x0)/rc)] [erf((y+dy/2-y0)/rc) - erf((y-dy/2-y0)/rc)].
"""

import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad
from scipy.special import erf

from analysis import vortex
from hemosph.io.store import Recorder, open_store
from hemosph.physics import kernels
from hemosph.setup.particles import KIND_NAMES

DX = 0.0125  # grid spacing [m]
GAMMA = 0.5  # circulation [m^2/s]
RC = 0.1  # core radius [m] = 8 cells
X0, Y0 = 0.3 * DX, -0.41 * DX  # off every grid node


def grid(n=40, dx=DX):
    s = np.arange(-n, n + 1) * dx
    return np.meshgrid(s, s, indexing="xy")


def cell_circulation(X, Y, region, vortices, rc=RC, dx=DX):
    """Exact integral of the analytic vorticity of ``vortices`` [(x0, y0, gamma)] over the region's cells."""
    xs, ys = X[region], Y[region]
    tot = 0.0
    for x0, y0, g in vortices:
        fx = erf((xs + dx / 2 - x0) / rc) - erf((xs - dx / 2 - x0) / rc)
        fy = erf((ys + dx / 2 - y0) / rc) - erf((ys - dx / 2 - y0) / rc)
        tot += g / 4.0 * float(np.sum(fx * fy))
    return tot


def superpose(X, Y, vortices, rc=RC):
    U = np.zeros_like(X)
    V = np.zeros_like(X)
    for x0, y0, g in vortices:
        u, v = vortex.lamb_oseen(X, Y, g, rc, x0, y0)
        U, V = U + u, V + v
    return U, V


# ------------------------------------------------------------------------------------ pointwise fields
def test_lamb_oseen_vorticity_and_q_match_the_analytic_fields():
    X, Y = grid()
    U, V = vortex.lamb_oseen(X, Y, GAMMA, RC, X0, Y0)
    r2 = (X - X0) ** 2 + (Y - Y0) ** 2
    om_exact = GAMMA / (math.pi * RC**2) * np.exp(-r2 / RC**2)
    inner = (slice(1, -1), slice(1, -1))
    om = vortex.vorticity(X, Y, U, V)
    # second-order central differences: relative error O((dx/rc)^2) = O(1/64)
    assert np.max(np.abs(om - om_exact)[inner]) <= 0.02 * om_exact.max()
    # Q = (omega/2)^2 - (strain)^2; for Lamb-Oseen Q > 0 inside r ~ 1.12 rc (zero of Q(r))
    q = vortex.q_criterion(X, Y, U, V)
    r_q = math.sqrt(np.count_nonzero(q > 0) * DX * DX / math.pi)
    assert 1.05 * RC < r_q < 1.2 * RC
    # at the centre: pure rotation, Q = omega0^2 / 4
    j, i = np.unravel_index(np.argmin(r2), r2.shape)
    assert q[j, i] == pytest.approx(om_exact[j, i] ** 2 / 4, rel=0.02)


def test_q_of_pure_shear_and_solid_rotation():
    X, Y = grid(10, 0.1)
    qs = vortex.q_criterion(X, Y, 2.0 * Y, np.zeros_like(X))  # simple shear u = 2y: Q = -uy vx = 0
    assert np.allclose(qs, 0.0)
    qr = vortex.q_criterion(X, Y, -3.0 * Y, 3.0 * X)  # solid rotation at 3 rad/s: omega = 6, Q = 9
    assert np.allclose(qr, 9.0)
    qp = vortex.q_criterion(X, Y, 1.5 * X, -1.5 * Y)  # pure strain: Q = -1.5^2
    assert np.allclose(qp, -2.25)


def test_gamma_of_solid_rotation_is_one_and_gamma2_is_galilean_invariant():
    X, Y = grid(12, 0.1)
    U, V = -Y, X  # counter-clockwise solid rotation about the origin
    g1 = vortex.gamma1(X, Y, U, V, 2)
    g2 = vortex.gamma2(X, Y, U, V, 2)
    c = (12, 12)
    assert g1[c] == pytest.approx(1.0, abs=1e-12)
    inner = (slice(2, -2), slice(2, -2))  # full discs: U - U~ is exactly a rotation about P
    assert np.allclose(g2[inner], 1.0, atol=1e-12)
    assert np.all(g1[inner] <= 1.0 + 1e-12) and g1[inner].min() < 0.9  # Gamma1 is not Galilean invariant
    Xl, Yl = grid()
    Ul, Vl = superpose(Xl, Yl, [(X0, Y0, GAMMA)])
    a = vortex.gamma2(Xl, Yl, Ul, Vl, 3)
    b = vortex.gamma2(Xl, Yl, Ul + 0.4, Vl - 0.25, 3)
    assert np.nanmax(np.abs(a - b)) < 1e-10
    # clockwise rotation gives -1
    assert vortex.gamma1(X, Y, Y, -X, 2)[c] == pytest.approx(-1.0, abs=1e-12)


def test_neighbourhood_radius_in_metres_equals_cells():
    X, Y = grid(20)
    U, V = superpose(X, Y, [(X0, Y0, GAMMA)])
    a = vortex.gamma2(X, Y, U, V, 3, radius_units="cells")
    b = vortex.gamma2(X, Y, U, V, 3 * DX, radius_units="m")
    assert np.allclose(a, b, equal_nan=True)
    with pytest.raises(ValueError, match="radius_units"):
        vortex.gamma1(X, Y, U, V, 2, radius_units="mm")
    with pytest.raises(ValueError, match="holds no grid node"):
        vortex.gamma1(X, Y, U, V, 0.5)


def test_masked_nodes_stay_nan_and_do_not_poison_neighbours():
    X, Y = grid(20)
    U, V = superpose(X, Y, [(X0, Y0, GAMMA)])
    U = U.copy()
    U[:, :5] = np.nan
    g2 = vortex.gamma2(X, Y, U, V, 2)
    # by default the whole 2-cell disc must be valid: NaN within 2 cells of the mask and of the grid edge
    assert np.all(np.isnan(g2[:, :7])) and np.all(np.isnan(g2[:2])) and np.all(np.isnan(g2[:, -2:]))
    assert np.all(np.isfinite(g2[2:-2, 7:-2]))
    # with min_fraction 0.5 an edge node (7 of the 12 disc nodes) is kept, a corner (5 of 12) is not
    g2h = vortex.gamma2(X, Y, U, V, 2, min_fraction=0.5)
    assert np.all(np.isnan(g2h[:, :5])) and np.all(np.isfinite(g2h[1:-1, 5:]))
    assert np.isnan(g2h[0, -1]) and np.isfinite(g2h[0, -2])


# ------------------------------------------------------------------------------------ Lamb-Oseen cores
@pytest.mark.parametrize("radius", [2, 3])
def test_lamb_oseen_core_centre_and_circulation(radius):
    X, Y = grid()
    U, V = superpose(X, Y, [(X0, Y0, GAMMA)])
    cores, labels = vortex.find_cores(X, Y, U, V, radius, return_labels=True)
    assert len(cores) == 1
    c = cores.iloc[0]
    assert c.sign == 1
    # measured: centre error 0.012 cells (radius 2), 0.012 (radius 3)
    err_cells = math.hypot(c.xc - X0, c.yc - Y0) / DX
    assert err_cells <= 1.0
    region = labels == c.label
    ref = cell_circulation(X, Y, region, [(X0, Y0, GAMMA)])
    # measured: -0.26 % (radius 2 and 3), the O((dx/rc)^2) error of the central-difference vorticity
    assert abs(c.circulation / ref - 1.0) <= 0.02
    assert c.area == pytest.approx(region.sum() * DX * DX)
    # the region is the rotation-dominated core: equivalent radius near the Q = 0 radius 1.12 rc
    assert 1.0 * RC < c.r_eq < 1.25 * RC


def test_parabolic_refinement_gives_sub_cell_centre():
    X, Y = grid()
    U, V = superpose(X, Y, [(X0, Y0, GAMMA)])
    fine = vortex.find_cores(X, Y, U, V, 2).iloc[0]
    coarse = vortex.find_cores(X, Y, U, V, 2, refine=False).iloc[0]
    # unrefined: the nearest node, 0.3 and 0.41 cells off; refined: measured 0.012 cells
    assert abs(coarse.xc - X0) / DX == pytest.approx(0.3, abs=1e-9)
    assert abs(coarse.yc - Y0) / DX == pytest.approx(0.41, abs=1e-9)
    assert math.hypot(fine.xc - X0, fine.yc - Y0) / DX < 0.1


def test_two_counter_rotating_vortices_give_two_cores_of_opposite_sign():
    dx, rc, d = 0.01, 0.05, 0.25
    X, Y = grid(45, dx)
    vort = [(-d + 0.3 * dx, 0.2 * dx, GAMMA), (d + 0.3 * dx, 0.2 * dx, -GAMMA)]
    U, V = superpose(X, Y, vort, rc)
    cores, labels = vortex.find_cores(X, Y, U, V, 2, return_labels=True)
    assert len(cores) == 2
    assert sorted(cores["sign"]) == [-1, 1]
    for c in cores.itertuples():
        x0, y0, g = vort[0] if c.sign > 0 else vort[1]
        assert np.sign(c.circulation) == np.sign(g)
        # Gamma1 is not Galilean invariant: the velocity induced by the partner (0.16 m/s against a peak
        # swirl of 1.0 m/s) moves its peak outward; measured 0.56 (left) and 0.45 (right) cells
        assert math.hypot(c.xc - x0, c.yc - y0) / dx <= 1.0
        ref = cell_circulation(X, Y, labels == c.label, vort, rc, dx)
        # measured: -0.64 % and -0.65 % (rc = 5 cells)
        assert abs(c.circulation / ref - 1.0) <= 0.02


def test_no_core_in_shear_or_uniform_flow():
    X, Y = grid(20)
    for radius in (2, 3):
        g2 = vortex.gamma2(X, Y, 3.0 * Y, np.zeros_like(X), radius)
        # simple shear is the marginal case (continuum |Gamma2| = 2/pi); the discrete disc stays below it
        assert np.nanmax(np.abs(g2)) < vortex.CORE_THRESHOLD
        assert vortex.find_cores(X, Y, 3.0 * Y, np.zeros_like(X), radius).empty
    assert vortex.find_cores(X, Y, np.ones_like(X), np.zeros_like(X), 2).empty
    # partial discs at the edge (min_fraction 0.5) lift simple shear over the threshold: why 1.0 is the default
    g2h = vortex.gamma2(X, Y, 3.0 * Y, np.zeros_like(X), 2, min_fraction=0.5)
    assert np.nanmax(np.abs(g2h[:, 0])) > vortex.CORE_THRESHOLD


# -------------------------------------------------------------------------------- SPH-interpolated core
def kernel_variance(name, h):
    """Per-axis second moment sigma^2 = (1/2) int r^2 W d^2r of the kernel [m^2]."""
    k = kernels.get(name)
    return 0.5 * quad(lambda r: r**3 * 2 * math.pi * float(k.w(np.array([r]), h)[0]), 0, k.q_max * h)[0]


def jittered_lattice(dx, n, jitter, vortices, rc, seed=3, rho=1000.0):
    rng = np.random.default_rng(seed)
    s = np.arange(-n, n + 1) * dx
    PX, PY = np.meshgrid(s, s)
    x = PX.ravel() + rng.uniform(-jitter, jitter, PX.size) * dx
    y = PY.ravel() + rng.uniform(-jitter, jitter, PX.size) * dx
    u, v = superpose(x, y, vortices, rc)
    return pd.DataFrame({"id": np.arange(x.size), "kind": "fluid", "x": x, "y": y, "u": u, "v": v,
                         "rho": rho, "p": 0.0, "m": rho * dx * dx})


@pytest.mark.parametrize("kernel", ["quartic", "wendland_c2"])
def test_lamb_oseen_core_from_sph_interpolated_particles(kernel):
    """Particles on a lattice jittered by +-0.2 dx carry the Lamb-Oseen velocity; h = 1.25 dx.

    Tolerance from the interpolation: on a (near-)regular lattice the Shepard-normalised SPH estimate is
    the convolution of the field with W, so the gridded vorticity is W * omega; for the Gaussian
    vorticity that widens the core to rc_s^2 = rc^2 + 2 sigma^2 (sigma^2 = per-axis second moment of W,
    to second order in sigma/rc) and moves circulation out of the detected region: the predicted
    deficit is 0.94 % (quartic, sigma = 0.79 dx) and 0.66 % (Wendland C2, sigma = 0.66 dx) against the
    raw analytic reference.  So: (a) against the raw analytic reference the issue's 2 % must still hold,
    (b) against the smoothed reference (rc_s) the error must fall to the 0.26 % of the exact-grid
    test plus a 0.25 % allowance for jitter noise, i.e. 0.5 %, and (c) the centre within one cell.
    """
    particles = jittered_lattice(DX, 48, 0.2, [(X0, Y0, GAMMA)], RC)
    h = 1.25 * DX
    X, Y, U, V = vortex.grid_snapshot(particles, DX, (-0.4, 0.4, -0.4, 0.4), h, kernel)
    cores, labels = vortex.find_cores(X, Y, U, V, 2, return_labels=True)
    assert len(cores) == 1
    c = cores.iloc[0]
    # measured: 0.031 cells (quartic), 0.022 cells (Wendland C2)
    assert math.hypot(c.xc - X0, c.yc - Y0) / DX <= 1.0
    region = labels == c.label
    raw = cell_circulation(X, Y, region, [(X0, Y0, GAMMA)])
    rc_s = math.sqrt(RC**2 + 2 * kernel_variance(kernel, h))
    smoothed = cell_circulation(X, Y, region, [(X0, Y0, GAMMA)], rc=rc_s)
    # measured against raw: -1.19 % (quartic), -0.88 % (Wendland C2); against smoothed: -0.25 %, -0.22 %
    assert abs(c.circulation / raw - 1.0) <= 0.02
    assert abs(c.circulation / smoothed - 1.0) <= 0.005


# ------------------------------------------------------------------------------------------- tracking
def _in_frame(cores, f: int):
    """The cores of frame f (t = 0.1 f), with their frame and time columns first."""
    cores.insert(0, "t", 0.1 * f)
    cores.insert(0, "frame", f)
    return cores


def translating_cores(n_frames=6, step=(0.02, 0.01), with_partner=True):
    """Cores of a vortex moving by ``step`` per frame (and a fixed clockwise partner)."""
    X, Y = grid()
    rows, truth = [], []
    for f in range(n_frames):
        x0, y0 = -0.15 + X0 + f * step[0], -0.05 + Y0 + f * step[1]
        vort = [(x0, y0, GAMMA)] + ([(0.25, 0.25, -GAMMA)] if with_partner else [])
        U, V = superpose(X, Y, vort, rc=0.05)
        rows.append(_in_frame(vortex.find_cores(X, Y, U, V, 2), f))
        truth.append((x0, y0))
    return pd.concat(rows, ignore_index=True), np.array(truth)


def test_translated_vortex_gives_one_track_with_the_right_path():
    cores, truth = translating_cores(with_partner=False)
    tracks = vortex.track_cores(cores, max_jump=4 * DX)
    assert list(tracks.columns[:8]) == vortex.TRACK_COLUMNS
    assert tracks["track"].nunique() == 1
    assert list(tracks["frame"]) == list(range(6))
    err = np.hypot(tracks["xc"] - truth[:, 0], tracks["yc"] - truth[:, 1]) / DX
    assert err.max() <= 1.0  # measured: 0.006 to 0.15 cells (rc = 4 cells)
    assert np.allclose(tracks["t"], 0.1 * np.arange(6))


def test_tracking_separates_signs_and_respects_max_jump():
    cores, truth = translating_cores(with_partner=True)
    tracks = vortex.track_cores(cores, max_jump=4 * DX)
    assert tracks["track"].nunique() == 2
    for _, tr in tracks.groupby("track"):
        assert len(tr) == 6 and tr["sign"].nunique() == 1
    # a jump (0.0224 m per frame) beyond max_jump breaks the moving vortex into one track per frame
    short = vortex.track_cores(cores, max_jump=1.0 * DX)
    moving = short[short["sign"] == 1]
    assert moving["track"].nunique() == 6
    # an opposite-sign core on the same spot does not continue a track
    flip = pd.DataFrame({"frame": [0, 1], "xc": [0.0, 0.0], "yc": [0.0, 0.0], "sign": [1, -1]})
    assert vortex.track_cores(flip, max_jump=1.0)["track"].nunique() == 2


def test_tracking_gap():
    cores = pd.DataFrame({"frame": [0, 2], "xc": [0.0, 0.001], "yc": [0.0, 0.0], "sign": [1, 1]})
    assert vortex.track_cores(cores, 0.01)["track"].nunique() == 2
    assert vortex.track_cores(cores, 0.01, max_gap=2)["track"].nunique() == 1
    X, Y = grid(10)
    none = vortex.find_cores(X, Y, np.ones_like(X), np.zeros_like(X)).assign(frame=np.zeros(0, np.int64))
    empty = vortex.track_cores(none, 0.01)
    assert empty.empty and list(empty.columns[:8]) == vortex.TRACK_COLUMNS


# ---------------------------------------------------------------------------------------------- store
_SCENE = """[scene]
name = "lamb_oseen"
type = "cavity"

[numerics]
dx = {dx}
h_factor = 1.25
kernel = "quartic"
"""


def test_cores_from_store_tracks_a_translating_vortex(tmp_path):
    """A store whose frames hold jittered-lattice particles carrying a vortex translating at 0.1 m/s."""
    dx, n, rc, speed = 0.0125, 40, 0.06, 0.1
    fluid = KIND_NAMES.index("fluid")
    times = [0.0, 0.1, 0.2, 0.3]
    with Recorder(tmp_path / "run", _SCENE.format(dx=dx)) as rec:
        for k, t in enumerate(times):
            p = jittered_lattice(dx, n, 0.2, [(-0.1 + X0 + speed * t, Y0, GAMMA)], rc, seed=k)
            rec.add_frame(100 * k, t, {"id": p["id"].to_numpy(np.int64),
                                       "kind": np.full(len(p), fluid, np.int8),
                                       **{c: p[c].to_numpy(np.float64) for c in ("x", "y", "u", "v", "rho", "p", "m")}})
    store = open_store(tmp_path / "run")
    cores, tracks = vortex.cores_from_store(store, [0.0, 0.1, 0.11, 0.2, 0.3], bounds=(-0.4, 0.4, -0.4, 0.4))
    assert list(cores["frame"]) == [0, 1, 2, 3]  # 0.1 and 0.11 pick the same frame once
    assert tracks["track"].nunique() == 1
    truth = -0.1 + X0 + speed * np.array(times)
    err = np.hypot(tracks["xc"] - truth, tracks["yc"] - Y0) / dx
    assert err.max() <= 1.0  # measured: below 0.1 cells at every frame
    assert (tracks["circulation"] > 0).all()
    # default bounds (the fluid's bounding box) and the scene's spacing give the same track
    _, tracks2 = vortex.cores_from_store(store, times)
    assert np.allclose(tracks2["xc"], tracks["xc"], atol=0.1 * dx)


def test_track_figure(tmp_path):
    cores, _ = translating_cores(n_frames=3)
    tracks = vortex.track_cores(cores, max_jump=4 * DX)
    X, Y = grid()
    U, V = superpose(X, Y, [(0.0, 0.0, GAMMA)])
    out = vortex.track_figure(tracks, tmp_path / "f" / "tracks.png", field=(X, Y, vortex.vorticity(X, Y, U, V)),
                              outline=[[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    assert out.is_file() and out.stat().st_size > 1000


# -------------------------------------------------------------------------------------------- filters
def noisy_lamb_oseen_cores(n_frames=5, noise=0.05, seed=3):
    """Cores of a Lamb-Oseen vortex moving one cell per frame, plus spatially correlated velocity noise (white
    noise smoothed over about one cell, standard deviation ``noise`` m/s: an SPH interpolation's particle noise),
    with the true centre of each frame."""
    from scipy import ndimage

    X, Y = grid()
    rng = np.random.default_rng(seed)
    rows, truth = [], []
    for f in range(n_frames):
        x0 = X0 + f * DX
        U, V = vortex.lamb_oseen(X, Y, GAMMA, RC, x0, Y0)
        for A in (U, V):
            w = ndimage.gaussian_filter(rng.standard_normal(A.shape), 1.0)
            A += noise * w / w.std()
        rows.append(_in_frame(vortex.find_cores(X, Y, U, V), f))
        truth.append((x0, Y0))
    return pd.concat(rows, ignore_index=True), np.array(truth)


def test_vortex_filters_keep_the_real_vortex_and_drop_the_noise_cores():
    """Regression (main-job figure: 1,067 tracks of 4,195 cores, nearly all a few particle areas, the one real vortex
    lost among them): on a Lamb-Oseen vortex with particle-like velocity noise, Gamma2 finds about 50 cores per
    frame; the area and circulation filters keep exactly the vortex in every frame, and it makes one track."""
    cores, truth = noisy_lamb_oseen_cores()
    assert len(cores) > 40 * len(truth)  # measured 266 in 5 frames, 261 of them noise
    assert vortex.track_cores(cores, 4 * DX)["track"].nunique() > 100  # measured 220 tracks unfiltered
    min_area = vortex.min_core_area(1.25 * DX, "wendland_c2")
    assert min_area == pytest.approx(math.pi * (2.5 * DX) ** 2, rel=1e-12)
    kept, info = vortex.filter_cores(cores, min_area=min_area, min_circulation_fraction=0.05)
    assert info["n_cores"] == len(cores) and info["n_kept"] == len(truth) == len(kept)
    assert info["n_small"] + info["n_weak"] + info["n_kept"] == info["n_cores"]
    assert info["min_circulation"] == pytest.approx(0.05 * info["strongest"], rel=1e-12)
    assert kept["frame"].tolist() == list(range(len(truth)))
    err = np.hypot(kept["xc"] - truth[:, 0], kept["yc"] - truth[:, 1]) / DX
    assert err.max() <= 2.0  # measured up to 1.5 cells, the noise moves the peak (rc = 8 cells)
    assert (kept["circulation"] > 0.4 * GAMMA).all() and (kept["sign"] == 1).all()
    # each filter alone already drops this noise: the small cores are weak, and vice versa
    assert vortex.filter_cores(cores, min_area=min_area)[1]["n_kept"] == len(truth)
    assert vortex.filter_cores(cores, min_circulation_fraction=0.05)[1]["n_kept"] == len(truth)
    tracks, tinfo = vortex.filter_tracks(vortex.track_cores(kept, 4 * DX), min_frames=3)
    assert tinfo == {"n_tracks": 1, "n_short": 0, "n_kept": 1, "n_cores_kept": len(truth), "min_frames": 3}
    assert tracks["track"].unique().tolist() == [0]
    # the track filter alone drops the noise tracks too (a noise core does not persist), renumbering the rest
    raw, rinfo = vortex.filter_tracks(vortex.track_cores(cores, 4 * DX), min_frames=len(truth))
    assert rinfo["n_kept"] <= 2 and sorted(raw["track"].unique()) == list(range(rinfo["n_kept"]))
    assert vortex.strongest_tracks(raw, 1) == [int(raw.loc[raw["circulation"].abs().idxmax(), "track"])]


def test_cores_from_store_reports_what_the_filters_dropped(tmp_path):
    dx, n, rc = 0.0125, 40, 0.06
    fluid = KIND_NAMES.index("fluid")
    with Recorder(tmp_path / "run", _SCENE.format(dx=dx)) as rec:
        for k, t in enumerate([0.0, 0.1, 0.2]):
            p = jittered_lattice(dx, n, 0.2, [(X0 + 0.1 * t, Y0, GAMMA)], rc, seed=k)
            rec.add_frame(100 * k, t, {"id": p["id"].to_numpy(np.int64), "kind": np.full(len(p), fluid, np.int8),
                                       **{c: p[c].to_numpy(np.float64) for c in ("x", "y", "u", "v", "rho", "p", "m")}})
    store = open_store(tmp_path / "run")
    cores, tracks, info = vortex.cores_from_store(store, [0.0, 0.1, 0.2], bounds=(-0.4, 0.4, -0.4, 0.4),
                                                  return_info=True)
    assert info["frames"] == 3 and info["n_tracks_kept"] == tracks["track"].nunique() == 1
    assert info["min_area"] == pytest.approx(vortex.min_core_area(1.25 * dx, "quartic"), rel=1e-12)
    assert info["n_small"] + info["n_weak"] + info["n_kept"] == info["n_cores"] and info["n_kept"] == len(cores)
    # four frames are needed for a track of min_frames = 4: none is left, and the counts say why
    _, none, info4 = vortex.cores_from_store(store, [0.0, 0.1, 0.2], bounds=(-0.4, 0.4, -0.4, 0.4), min_frames=4,
                                             return_info=True)
    assert none.empty and info4["n_short"] == info4["n_tracks"] >= 1
    # no filters: every core and track, as before the filters
    raw, raw_tracks = vortex.cores_from_store(store, [0.0, 0.1, 0.2], bounds=(-0.4, 0.4, -0.4, 0.4), min_area=0.0,
                                              min_circulation_fraction=0.0, min_frames=1)
    assert len(raw) == info["n_cores"] and raw_tracks["track"].nunique() == info["n_tracks"]
