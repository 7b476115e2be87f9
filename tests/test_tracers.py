"""Massless tracers (tracking.paths = "tracers", hemosph.run.tracers) and the interpolation they move through
(hemosph.physics.interpolate): exactness on linear fields, agreement with the slow reference, circles in a rigid
rotation, walls, openings, checkpoints bit for bit, and a store that says which paths its samples are."""

import json
import math
from types import SimpleNamespace

import naive
import numpy as np
import pytest

import hemosph
from hemosph.config.scene import SceneError
from hemosph.physics.interpolate import bin_points, interpolate, nearest_wall
from hemosph.run.tracers import WALL_GAP, Tracers
from hemosph.setup.particles import Kind, Particles, box_walls

H_FACTOR = 1.25


def _cloud(n=14, dx=0.1, jitter=0.3, seed=1):
    """A jittered square lattice of n x n points of spacing dx and volume dx^2."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n) + 0.5) * dx
    X, Y = np.meshgrid(g, g)
    x = X.ravel() + jitter * dx * rng.uniform(-1, 1, X.size)
    y = Y.ravel() + jitter * dx * rng.uniform(-1, 1, X.size)
    return x, y, np.full(x.size, dx * dx)


def _interp(xq, yq, x, y, vol, f, h, kernel="quartic", use=None):
    from hemosph.physics.kernels import get

    grid = bin_points(x, y, get(kernel).support(h))
    use = np.ones(x.size, np.bool_) if use is None else use
    return interpolate(np.asarray(xq, float), np.asarray(yq, float), x, y, vol, np.atleast_2d(f), use, grid, h,
                       kernel)


@pytest.mark.parametrize("kernel", ["quartic", "wendland_c2", "cubic_spline"])
def test_linear_field_is_reproduced_to_round_off(kernel):
    x, y, vol = _cloud()
    h = H_FACTOR * 0.1
    f = np.vstack([2.0 - 3.0 * x + 5.0 * y, -1.0 + 0.5 * x - 2.0 * y])
    rng = np.random.default_rng(2)
    xq, yq = rng.uniform(0.05, 1.35, 200), rng.uniform(0.05, 1.35, 200)  # up to the cloud's edges
    val, grad, fallbacks = _interp(xq, yq, x, y, vol, f, h, kernel)
    assert fallbacks == 0
    np.testing.assert_allclose(val[0], 2.0 - 3.0 * xq + 5.0 * yq, rtol=0, atol=1e-12)
    np.testing.assert_allclose(val[1], -1.0 + 0.5 * xq - 2.0 * yq, rtol=0, atol=1e-12)
    np.testing.assert_allclose(grad[0, 0], -3.0, rtol=0, atol=1e-11)
    np.testing.assert_allclose(grad[0, 1], 5.0, rtol=0, atol=1e-11)
    np.testing.assert_allclose(grad[1, 0], 0.5, rtol=0, atol=1e-11)
    np.testing.assert_allclose(grad[1, 1], -2.0, rtol=0, atol=1e-11)


def test_a_quadratic_field_is_not_reproduced_so_the_linear_test_can_fail():
    x, y, vol = _cloud()
    val, _, _ = _interp([0.7], [0.7], x, y, vol, x * x, H_FACTOR * 0.1)
    assert abs(val[0, 0] - 0.49) > 1e-4


def test_matches_the_slow_reference_on_a_nonlinear_field():
    x, y, vol = _cloud(n=9)
    h = H_FACTOR * 0.1
    f = np.sin(3 * x) * np.cos(2 * y)
    xq, yq = np.array([0.1, 0.45, 0.62, 0.85]), np.array([0.3, 0.45, 0.12, 0.8])
    val, grad, _ = _interp(xq, yq, x, y, vol, f, h)
    for i in range(xq.size):
        v, gx, gy = naive.mls_interpolate(xq[i], yq[i], x, y, vol, f, h)
        assert val[0, i] == pytest.approx(v, rel=1e-12, abs=1e-14)
        assert grad[0, 0, i] == pytest.approx(gx, rel=1e-10, abs=1e-12)
        assert grad[0, 1, i] == pytest.approx(gy, rel=1e-10, abs=1e-12)


def test_too_few_points_fall_back_to_the_shepard_value():
    x = np.array([0.0, 0.1, 0.2])  # collinear: the moment matrix is singular
    y = np.zeros(3)
    vol = np.full(3, 0.01)
    f = np.array([1.0, 2.0, 4.0])
    val, grad, fallbacks = _interp([0.1], [0.05], x, y, vol, f, 0.125)
    assert fallbacks == 1
    from hemosph.physics.kernels import get

    w = get("quartic").w(np.hypot(x - 0.1, y - 0.05), 0.125)
    assert val[0, 0] == pytest.approx(np.sum(w * f) / np.sum(w), rel=1e-14)
    assert grad[0, 0, 0] == 0.0 and grad[0, 1, 0] == 0.0


def test_nearest_wall_is_the_signed_distance_in_a_box_corners_included():
    dx = 0.1
    X, Y, ghost, nx, ny, d = box_walls(0.0, 0.0, 1.0, 1.0, dx, layers=3)
    kind = np.where(ghost, Kind.ghost, Kind.wall).astype(np.int8)
    grid = bin_points(X, Y, 0.3125)
    xq = np.array([0.95, 0.5, 0.97, 1.02, 0.5])
    yq = np.array([0.5, 0.04, 0.96, 0.99, 0.5])
    dist, nxo, nyo = nearest_wall(xq, yq, X, Y, kind, nx, ny, d, grid, 2 * dx)
    np.testing.assert_allclose(dist[:4], [-0.05, -0.04, -0.03, 0.02], atol=1e-12)
    assert (nxo[0], nyo[0]) == (1.0, 0.0) and (nxo[1], nyo[1]) == (0.0, -1.0)
    assert (nxo[2], nyo[2]) == (1.0, 0.0)  # near the corner the closer wall, not the corner's diagonal
    assert dist[4] == -np.inf  # no wall within 2 dx


# --- tracers in a prescribed field ------------------------------------------------------------
def _rotation_sim(omega=1.0, dx=0.05, velocity="fluid"):
    """A stand-in for the solver: fluid particles on a lattice over [-1, 1]^2 in rigid rotation about 0."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": dx, "tracking.select": "all", "tracking.paths": "tracers",
                                          "tracking.tracer_velocity": velocity})
    g = np.arange(-1.0, 1.0 + 1e-9, dx)
    X, Y = (a.ravel() for a in np.meshgrid(g, g))
    P = Particles.make(X, Y, Kind.fluid, 1.0, dx * dx)
    P.u[:] = -omega * P.y
    P.v[:] = omega * P.x
    P.id[:] = np.arange(P.n)
    h = scene.h
    return SimpleNamespace(scene=scene, P=P, period_x=0.0, h=h, support=2.5 * h, rho0=1.0, nu=scene.fluid.nu,
                           openings=[], last_dt=0.0, t=0.0)


def test_tracers_in_a_rigid_rotation_trace_circles():
    omega, dt = 1.0, 0.01
    sim = _rotation_sim(omega)
    tr = Tracers(sim)
    start = np.flatnonzero(np.hypot(sim.P.x, sim.P.y) < 0.5)
    tr.spawn(sim, start)
    z0 = tr.a["x"] + 1j * tr.a["y"]
    r0 = np.abs(z0)
    n = round(2 * math.pi / (omega * dt))
    sim.last_dt = dt
    for _ in range(n):
        tr.advance(sim)
    z = tr.a["x"] + 1j * tr.a["y"]
    # the integrator on the exact field dz/dt = i w z: Euler, then Adams-Bashforth 2 (the interpolation of the
    # linear field is exact, so the tracers must follow this recurrence to round-off)
    lam = 1j * omega * dt
    zm, zk = z0, z0 * (1 + lam)
    for _ in range(n - 1):
        zm, zk = zk, zk + lam * (1.5 * zk - 0.5 * zm)
    np.testing.assert_allclose(np.abs(z - zk), 0.0, atol=1e-12)
    # and the recurrence stays on the circle: the Euler start moves it out by |1 + i w dt| - 1 = (w dt)^2 / 2, then
    # the principal root of AB2 has |zeta| - 1 = (w dt)^4 / 4 per step (forward Euler throughout would be off by
    # pi w dt = 3 % after the turn)
    away = r0 > 0.01  # not the one on the axis (r0 at round-off)
    bound = 1.1 * ((omega * dt) ** 2 / 2 + n * (omega * dt) ** 4 / 4)
    assert away.sum() > 200 and np.max(np.abs(np.abs(z[away]) / r0[away] - 1)) < bound
    # one turn brings it back to the start, up to the phase error O((w dt)^2) per turn
    assert np.max(np.abs(z - z0 * np.exp(1j * omega * n * dt))) < 1e-3 * np.max(r0)
    # the rotation has no strain: tau = 0, omega = 2 w; the history integrates along the path
    assert np.max(tr.a["tau"]) < 1e-12 and np.allclose(tr.a["omega"], 2 * omega, atol=1e-10)
    assert np.allclose(tr.a["age"], n * dt) and tr.clamped.sum() == 0 and tr.fallbacks == 0


def test_transport_tracers_in_a_rigidly_rotating_particle_cloud_trace_circles():
    """tracer_velocity = transport: the particles turn by theta = w dt per step; their chords, placed at the chords'
    midpoints, are the linear field w(m) = (2 / dt) i tan(theta / 2) m, which the interpolation reproduces, so the
    tracers must follow the explicit midpoint rule on it: z~ = z + dt w_prev / 2, w = w(z~), z += dt w."""
    omega, dt = 1.0, 0.01
    sim = _rotation_sim(omega, velocity="transport")
    tr = Tracers(sim)
    tr.spawn(sim, np.flatnonzero(np.hypot(sim.P.x, sim.P.y) < 0.5))
    z0 = tr.a["x"] + 1j * tr.a["y"]
    n = round(2 * math.pi / (omega * dt))
    sim.last_dt = dt
    turn = np.exp(1j * omega * dt)
    for _ in range(n):
        zp = (sim.P.x + 1j * sim.P.y) * turn
        sim.P.x[:], sim.P.y[:] = zp.real, zp.imag
        sim.P.u[:], sim.P.v[:] = -omega * sim.P.y, omega * sim.P.x
        tr.advance(sim)
    z = tr.a["x"] + 1j * tr.a["y"]
    k = 2j * math.tan(0.5 * omega * dt) / dt
    zk, w = z0.copy(), 1j * omega * z0  # a new tracer's first midpoint uses its interpolated u
    for _ in range(n):
        w = k * (zk + 0.5 * dt * w)
        zk = zk + dt * w
    np.testing.assert_allclose(np.abs(z - zk), 0.0, atol=1e-12)
    r0 = np.abs(z0)
    away = r0 > 0.01
    # the rule's error: its midpoint misses the chord's by O((w dt)^2), so O((w dt)^3) per step, 2 pi (w dt)^2 per
    # turn at most; a first-order rule (the end point instead of the midpoint) is off by pi w dt = 3 %
    assert np.max(np.abs(np.abs(z[away]) / r0[away] - 1)) < 2 * math.pi * (omega * dt) ** 2
    exact = z0 * np.exp(1j * omega * n * dt)  # where the particle that started there is now
    assert np.max(np.abs(z - exact)) < 2 * math.pi * (omega * dt) ** 2 * np.max(r0) and tr.fallbacks == 0


def test_periodic_interpolation_equals_the_interpolation_of_the_replicated_cloud():
    x, y, vol = _cloud(n=12)
    period = 1.2
    f = np.vstack([np.sin(2 * np.pi * x / period) * y, np.cos(2 * np.pi * x / period) + y * y])
    h = H_FACTOR * 0.1
    from hemosph.physics.kernels import get

    cs = get("quartic").support(h)
    xq = np.array([0.01, 0.6, 1.19, 1.25, -0.03])  # at both ends of the period, and outside it
    yq = np.array([0.5, 0.3, 0.7, 0.5, 0.9])
    grid = bin_points(x, y, cs, period)
    use = np.ones(x.size, np.bool_)
    val, grad, _ = interpolate(xq, yq, x, y, vol, f, use, grid, h, "quartic")
    X = np.concatenate([x - period, x, x + period])
    Y, V, F = np.tile(y, 3), np.tile(vol, 3), np.tile(f, 3)
    ref, gref, _ = interpolate(xq, yq, X, Y, V, F, np.ones(X.size, np.bool_), bin_points(X, Y, cs), h, "quartic")
    np.testing.assert_allclose(val, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(grad, gref, rtol=0, atol=1e-10)
    assert abs(val[0, 1] - val[0, 0]) > 1e-3  # the field varies: the check can fail


def test_paths_tracers_needs_a_tracked_selection():
    with pytest.raises(SceneError, match="tracking.paths = tracers"):
        hemosph.load_scene("cavity", {"tracking.paths": "tracers"})
    with pytest.raises(SceneError, match="tracking.tracer_velocity applies only"):
        hemosph.load_scene("cavity", {"tracking.select": "all", "tracking.tracer_velocity": "fluid"})


# --- in the solver ----------------------------------------------------------------------------
CAVITY = {"numerics.dx": 0.1, "fluid.nu": 0.01, "tracking.select": "all", "tracking.paths": "tracers",
          "numerics.reorder_every": 2}
FLUID = {**CAVITY, "tracking.tracer_velocity": "fluid"}


def test_a_tracer_pressed_into_a_wall_stays_in_the_fluid_and_is_counted(compiled):
    sim = hemosph.Simulation(hemosph.load_scene("cavity", FLUID))
    tr = sim.tracker.tracers
    i = int(np.argmax(tr.a["x"]))  # one next to the right wall (at x = 1 + dx / 2, the wall particles' line)
    tr.a["u"][i], tr.a["v"][i] = 50.0, 0.0  # k1 that carries it far into the wall
    sim.step()
    x_wall = sim.P.x[sim.P.kind == Kind.wall].max()
    assert tr.a["x"][i] == pytest.approx(x_wall - WALL_GAP * 0.1, abs=1e-12)
    assert tr.clamped[i] == 1 and tr.clamped.sum() == 1


def test_tracers_start_at_their_particles_and_then_follow_their_own_paths(compiled):
    sim = hemosph.Simulation(hemosph.load_scene("cavity", CAVITY))
    tr = sim.tracker.tracers
    f = np.flatnonzero(sim.P.kind == Kind.fluid)
    f = f[np.argsort(sim.P.id[f])]
    np.testing.assert_array_equal(tr.ids, sim.P.id[f])
    np.testing.assert_array_equal(tr.a["x"], sim.P.x[f])
    rows = sim.sample_arrays()
    np.testing.assert_array_equal(rows["x"], sim.P.x[f])
    sim.advance(0.3)
    rows = sim.sample_arrays()
    f = np.flatnonzero(sim.P.kind == Kind.fluid)  # reordered since
    f = f[np.argsort(sim.P.id[f])]
    np.testing.assert_array_equal(rows["id"], tr.ids)
    np.testing.assert_array_equal(rows["x"], tr.a["x"])
    np.testing.assert_array_equal(rows["tau"], tr.a["tau"])
    assert not np.array_equal(rows["x"], sim.P.x[f])  # shifting moves the particles, not the tracers
    assert np.all(rows["age"] == sim.P.age[f])  # born with the particles' age, both aged by every step
    assert np.all(rows["sacc"] > 0)


@pytest.mark.parametrize("velocity", ["transport", "fluid"])
def test_checkpoint_restores_tracers_bit_for_bit(compiled, velocity):
    scene = hemosph.load_scene("cavity", {**CAVITY, "tracking.tracer_velocity": velocity})
    a = hemosph.Simulation(scene)
    a.advance(0.3)
    arrays, state = a.checkpoint_state()
    arrays = {k: np.array(v) for k, v in arrays.items()}
    state = json.loads(json.dumps(state))
    assert "trk_tracer_x" in arrays
    a.rebuild_neighbors()
    b = hemosph.Simulation(scene)
    b.restore(arrays, state)
    for sim in (a, b):
        sim.advance(0.6)
    assert a.step_count == b.step_count
    ta, tb = a.tracker.tracers, b.tracker.tracers
    for k, v in ta.state().items():
        np.testing.assert_array_equal(tb.state()[k], v, err_msg=k)
    for k, v in a.sample_arrays().items():
        np.testing.assert_array_equal(b.sample_arrays()[k], v, err_msg=k)


def test_particles_paths_checkpoint_has_no_tracer_arrays(compiled):
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {**CAVITY, "tracking.paths": "particles"}))
    assert sim.tracker.tracers is None
    assert not [k for k in sim.checkpoint_state()[0] if "tracer" in k]


DUCT = {"numerics.dx": 0.0003, "numerics.threads": 1, "tracking.select": "all", "tracking.interval": 0.0005,
        "tracking.paths": "tracers", "output.frame_interval": 0.005, "output.globals_interval": 0.001,
        "output.checkpoint_interval": 0.002, "tracking.regions": "{mid = [0.004, 0.005, 0.0, 0.002]}"}


def test_a_tracer_beyond_an_outlet_is_ended_and_entering_particles_get_tracers():
    sim = hemosph.Simulation(hemosph.load_scene("duct", {**DUCT, "tracking.tracer_velocity": "fluid"}))
    tr = sim.tracker.tracers
    n0 = tr.ids.size
    out = next(op for op in sim.openings if op.kind == Kind.outlet)
    i = 0
    tr.a["x"][i], tr.a["y"][i] = op_point = out.point(0.5 * out.width, 0.1 * out.dx)  # just inside the outlet
    tr.a["u"][i], tr.a["v"][i] = -out.n[0] * 10.0, -out.n[1] * 10.0  # k1 across it
    assert np.isfinite(op_point).all()
    sim.advance(0.002)
    assert not tr.alive[i]
    assert tr.ids[i] not in sim.sample_arrays()["id"]
    assert tr.ids.size > n0  # particles came in through the inlet: each got a tracer


def test_duct_store_round_trips_the_tracers_samples(tmp_path):
    scene = hemosph.load_scene("duct", DUCT)
    out = tmp_path / "run"
    hemosph.simulate(scene, out=out, t_end=0.006, progress=False)
    st = hemosph.open_store(out)
    assert st.scene()["tracking"]["paths"] == "tracers"  # the store says which paths the samples are
    s = st.samples()
    assert len(s) and not s.duplicated(["id", "step"]).any()
    first = s[s.t == 0].sort_values("id")
    f0 = st.frame(int(st.frames().step.min()))
    f0 = f0[f0.kind == "fluid"].sort_values("id")
    np.testing.assert_array_equal(first.x.to_numpy(), f0.x.to_numpy())  # born at the particles
    last_t = s.t.max()
    fl = st.frame(int(st.frames().step.max()))
    fl = fl[fl.kind == "fluid"].set_index("id")
    sl = s[s.t == last_t].set_index("id")
    common = sl.index.intersection(fl.index)
    assert len(common) > 0 and not np.array_equal(sl.loc[common, "x"], fl.loc[common, "x"])
    ev = st.events()
    entered = ev[ev.event == "region_entered"]
    assert len(entered) and set(entered.id) <= set(s.id)  # the regions' crossings are the tracers'
