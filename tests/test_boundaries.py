"""The boundary interface of the step loop (hemosph.run.boundaries): a wall set registered here, a closed box
translating rigidly with a prescribed x_w(t), u_w(t), a_w(t), carries its fluid along; static walls stay put;
the neighbour list follows moving walls; the registry refuses unknown and duplicate kinds."""

import math

import numpy as np
import pytest

import hemosph
from hemosph.config.kinds import Kind
from hemosph.run.boundaries import REGISTRY, WallSet, register

X, T = 0.2, 1.0  # displacement (m) and duration (s) of the box's motion
E = np.array([1.0, 1.0]) / math.sqrt(2.0)  # its direction: a_x = a_y (see TranslatingBox)
L = 1.0  # the cavity's side


def motion(t: float) -> tuple[float, float, float]:
    """Displacement, speed and acceleration along E: s = X (t/T - sin(2 pi t/T) / (2 pi)) for t < T, then X
    (speed X/T (1 - cos(2 pi t/T)), peak 2 X/T; zero speed and acceleration at both ends)."""
    if t >= T:
        return X, 0.0, 0.0
    w = 2.0 * math.pi / T
    return X * (t / T - math.sin(w * t) / (2.0 * math.pi)), X / T * (1.0 - math.cos(w * t)), X / T * w * math.sin(w * t)


U_PEAK = 2.0 * X / T


@register("test_translating_box")
class TranslatingBox(WallSet):
    """Every wall and ghost particle of the scene translates rigidly along E by ``motion(t)``.

    Along a diagonal E the two acceleration components are equal: the Adami extrapolation's call in the
    Simulation passes one array as a_x and a_y (until the physics layer's call takes both)."""

    def __init__(self, sim, opening=None):
        super().__init__(sim, opening)
        P = sim.P
        w = self._walls(P)
        order = np.argsort(P.id[w])
        self.ids = P.id[w][order]
        self.x0, self.y0 = P.x[w][order].copy(), P.y[w][order].copy()

    @staticmethod
    def _walls(P):
        return np.flatnonzero((P.kind == Kind.wall) | (P.kind == Kind.ghost))

    def position(self, P, t):
        """x_w(t) of the wall slots of P: (slots, x, y)."""
        w = self._walls(P)
        k = np.searchsorted(self.ids, P.id[w])
        s = motion(t)[0]
        return w, self.x0[k] + s * E[0], self.y0[k] + s * E[1]

    def kinematics(self, sim, t):
        P = sim.P
        w, x, y = self.position(P, t)
        P.x[w], P.y[w] = x, y
        u = motion(t)[1]
        P.u[w] = P.uw[w] = u * E[0]  # continuity sees u, v; the viscous term uw, vw
        P.v[w] = P.vw[w] = u * E[1]

    def acceleration(self, sim, t):
        P = sim.P
        a = motion(t)[2]
        ax, ay = np.zeros(P.n), np.zeros(P.n)
        w = self._walls(P)
        ax[w], ay[w] = a * E[0], a * E[1]
        return ax, ay


def _box_scene(wall: str):
    """The cavity with its lid at rest: a closed square box, 9 x 9 fluid particles.  The penetration
    guard is off: it checks the layout's box, which does not move."""
    return hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "lid.u": 0.0, "numerics.u_max": 0.5,
                                         "numerics.wall": wall, "guards.penetration": False})


def _missing_pairs(sim) -> int:
    """Pairs closer than the kernel support at the current positions that the (full) neighbour list lacks."""
    P, nl = sim.P, sim.nl
    d2 = (P.x[:, None] - P.x[None, :]) ** 2 + (P.y[:, None] - P.y[None, :]) ** 2
    i, j = np.nonzero((d2 < sim.support**2) & ~np.eye(P.n, dtype=bool))
    owner = np.repeat(np.arange(P.n), np.diff(nl.offset))
    return int(np.count_nonzero(~np.isin(i * P.n + j, owner * P.n + nl.index.astype(np.int64))))


@pytest.fixture(scope="module", params=["adami", "morris"])
def moved(request, compiled):
    """The box moved to t = 1.25 T: per step (t, u_w, fluid mean velocity, fluid particles outside the moved
    box, neighbour pairs missing from the list); the Simulation."""
    sim = hemosph.Simulation(_box_scene(request.param), walls="test_translating_box")
    rows = []

    def on_step(s):
        P = s.P
        f = P.kind == Kind.fluid
        mean = np.array([np.sum(P.m[f] * P.u[f]), np.sum(P.m[f] * P.v[f])]) / np.sum(P.m[f])
        lo = motion(s.t)[0] * E
        out = np.count_nonzero((P.x[f] < lo[0]) | (P.x[f] > lo[0] + L) | (P.y[f] < lo[1]) | (P.y[f] > lo[1] + L))
        rows.append((s.t, motion(s.t)[1], *mean, out, _missing_pairs(s)))

    x_fluid0 = sim.P.x[sim.P.kind == Kind.fluid].mean(), sim.P.y[sim.P.kind == Kind.fluid].mean()
    sim.advance(1.25 * T, on_step=on_step)
    return np.array(rows), sim, x_fluid0


# bounds on the fluid's mean-velocity error (max, RMS over the steps) / peak speed, just above the measured
# (Adami 0.048, 0.022; Morris 0.060, 0.031).  Adami's a_w term counts: with zero wall accelerations the Adami
# run measures 0.066, 0.034.
BOUNDS = {"adami": (0.055, 0.025), "morris": (0.07, 0.035)}


def test_translating_box_carries_its_fluid(moved):
    """The fluid's mean velocity follows u_w(t) E; what remains is the weakly compressible fluid's lag and
    sloshing (acoustic time L/c = T/10)."""
    rows, sim, _ = moved
    err = np.hypot(rows[:, 2] - rows[:, 1] * E[0], rows[:, 3] - rows[:, 1] * E[1])
    assert rows[:, 1].max() == pytest.approx(U_PEAK, rel=1e-3)  # the run did go through the peak
    worst, rms = BOUNDS[sim.scene.numerics.wall]
    assert err.max() < worst * U_PEAK
    assert np.sqrt(np.mean(err**2)) < rms * U_PEAK


def test_no_fluid_leaves_the_moving_box(moved):
    rows, sim, x_fluid0 = moved
    assert rows[:, 4].max() == 0
    P = sim.P
    f = P.kind == Kind.fluid
    shift = np.array([P.x[f].mean() - x_fluid0[0], P.y[f].mean() - x_fluid0[1]])
    np.testing.assert_allclose(shift, X * E, rtol=2e-3)  # the fluid went where the box went


def test_walls_move_only_through_their_boundary(moved):
    """Wall and ghost positions are x_w(t) exactly, velocities u_w(t): the integrator does not move them."""
    _, sim, _ = moved
    P = sim.P
    w, x, y = sim.walls.position(P, sim.t)
    np.testing.assert_array_equal(P.x[w], x)
    np.testing.assert_array_equal(P.y[w], y)
    assert np.all(P.u[w] == motion(sim.t)[1] * E[0]) and np.all(P.uw[w] == P.u[w])


def test_neighbour_list_follows_the_moving_walls(moved):
    """Every pair within the kernel support is listed after every step, while the walls moved 0.2 m, more
    than 6 skins (the skin check looks at every particle's displacement)."""
    rows, sim, _ = moved
    assert rows[:, 5].max() == 0
    assert X > 6 * sim.skin and sim.n_builds > 5


def test_the_extrapolation_takes_the_wall_sets_acceleration(compiled):
    sim = hemosph.Simulation(_box_scene("adami"), walls="test_translating_box")
    for _ in range(5):
        sim.step()
    w = sim.walls._walls(sim.P)
    a = motion(sim.t)[2]  # the step's last extrapolation is at its end
    assert a > 0 and np.all(sim._aw[w] == a * E[0]) and np.all(sim._awy[w] == a * E[1])


def test_skin_check_sees_wall_displacement(compiled):
    """A rebuild follows when only wall particles moved by more than half the skin, none before."""
    sim = hemosph.Simulation(_box_scene("adami"))
    sim.rebuild_neighbors()
    w = np.flatnonzero(sim.P.kind == Kind.ghost)[:1]
    n = sim.n_builds
    sim.P.x[w] += 0.45 * sim.skin
    sim._neighbors()
    assert sim.n_builds == n
    sim.P.x[w] += 0.1 * sim.skin
    sim._neighbors()
    assert sim.n_builds == n + 1


def test_static_walls_stay_put(compiled):
    """The built-in wall set: the cavity's walls (the lid moving tangentially through uw) keep their
    positions and velocities bit for bit."""
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01}))
    assert type(sim.walls) is REGISTRY["static"]
    w = np.flatnonzero(sim.P.kind != Kind.fluid)
    before = {k: getattr(sim.P, k)[w].copy() for k in ("id", "x", "y", "u", "v", "uw", "vw")}
    for _ in range(5):
        sim.step()
    order = np.argsort(sim.P.id)  # reordering may have permuted the slots
    idx = order[np.searchsorted(sim.P.id[order], before["id"])]
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(sim.P, k)[idx], v, err_msg=k)


def test_registry_refuses_unknown_and_duplicate_kinds():
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01})
    with pytest.raises(ValueError, match="unknown wall set kind 'sliding'"):
        hemosph.Simulation(scene, walls="sliding")
    with pytest.raises(ValueError, match="registered already"):
        register("inlet")(TranslatingBox)
