"""Shear history: the corrected velocity gradient is exact for linear fields, tau = mu sqrt(2 D':D')
in Couette flow, and the along-path integrals are accumulated with the solver's time step."""

import numpy as np
import pytest

import hemosph
from hemosph.physics import neighbors
from hemosph.physics.rates import make_rates
from hemosph.run.diagnostics import GIERSIEPEN_EXPONENT
from hemosph.setup.particles import Kind


def test_gradient_exact_for_a_linear_field_on_a_disturbed_cloud(compiled):
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01})
    sim = hemosph.Simulation(scene)
    P = sim.P
    rng = np.random.default_rng(2)
    f = P.kind == Kind.fluid
    P.x[f] += rng.uniform(-0.01, 0.01, f.sum())
    P.y[f] += rng.uniform(-0.01, 0.01, f.sum())
    A = np.array([[0.3, -1.2], [0.7, -0.3]])
    P.u[f] = A[0, 0] * P.x[f] + A[0, 1] * P.y[f]
    P.v[f] = A[1, 0] * P.x[f] + A[1, 1] * P.y[f]
    nl = neighbors.build("cell_list", P.x, P.y, sim.support * 1.05)
    out = [np.zeros(P.n) for _ in range(4)]
    scratch = [np.zeros(P.n) for _ in range(3)]
    make_rates("quartic", "morris", "none", gradient=True)(
        P.x, P.y, P.u, P.v, P.rho, P.p, P.m, P.kind, P.uw, P.vw, P.nx, P.ny, P.dwall, nl.offset, nl.index,
        sim.h, 0.01, 1.5, 0.0, 0.0, 0.0, 0.0, sim.c, 1.0, 0.1, *scratch, *out, 1.0, *scratch[:2])
    interior = f & (P.x > 0.25) & (P.x < 0.75) & (P.y > 0.25) & (P.y < 0.75)
    for k, (a, b) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        assert np.max(np.abs(out[k][interior] - A[a, b])) < 1e-10


@pytest.fixture(scope="module")
def couette(compiled):
    U = 1.25e-5
    scene = hemosph.load_scene("channel", {"fluid.body_force": [0.0, 0.0], "walls.top_u": U,
                                           "tracking.select": "all"})
    sim = hemosph.Simulation(scene)
    P = sim.P
    H = scene.channel_height
    f = P.kind == Kind.fluid
    P.u[f] = U * P.y[f] / H  # start on the steady solution
    sim.advance(0.5)
    return scene, sim, scene.fluid.rho0 * scene.fluid.nu * U / H


def test_couette_shear_stress(couette):
    """tau = mu U / H.  Measured: 0.996 tau in the interior; 0.978 tau in the rows next to the walls,
    where Morris' extrapolated ghost velocities (beta capped at 1.5) under-represent the shear."""
    scene, sim, tau = couette
    P = sim.P
    H = scene.channel_height
    f = P.kind == Kind.fluid
    inner = f & (P.y > 0.08 * H) & (P.y < 0.92 * H)
    assert np.max(np.abs(P.tau[inner] - tau)) < 0.01 * tau
    assert np.max(np.abs(P.tau[f] - tau)) < 0.03 * tau
    mu = scene.fluid.rho0 * scene.fluid.nu
    assert np.max(np.abs(P.omega[inner] + tau / mu)) < 0.01 * tau / mu  # omega = -U/H


def test_couette_integrals_are_the_step_sums(couette):
    scene, sim, tau = couette
    P = sim.P
    f = P.kind == Kind.fluid
    t = sim.t
    # each particle's tau is steady, so int tau dt = tau t, and the dose is tau^(alpha/beta) t
    assert np.allclose(P.sacc[f], P.tau[f] * t, rtol=2e-3)
    assert np.allclose(P.dose[f], P.tau[f] ** GIERSIEPEN_EXPONENT * t, rtol=6e-3)
    assert np.allclose(P.sacc[f], tau * t, rtol=0.03)
    assert np.all(P.above1[f] == 0.0)  # 1e-5 Pa is far below 10 Pa
    assert np.allclose(P.age[f], t, rtol=1e-12)


def test_integrals_do_not_depend_on_the_output_interval(tmp_path, compiled):
    U = 1.25e-5
    ends = []
    for k, interval in enumerate((0.01, 0.07)):
        scene = hemosph.load_scene("channel", {"fluid.body_force": [0.0, 0.0], "walls.top_u": U,
                                               "tracking.select": "all", "tracking.interval": interval})
        hemosph.simulate(scene, out=tmp_path / f"r{k}", t_end=0.2, progress=False)
        sm = hemosph.open_store(tmp_path / f"r{k}").samples()
        last = sm[sm.step == sm.step.max()].sort_values("id")
        ends.append(last)
    assert ends[0].step.iloc[0] == ends[1].step.iloc[0]
    for col in ("sacc", "dose", "age", "tau"):
        assert np.array_equal(ends[0][col].to_numpy(), ends[1][col].to_numpy()), col
    assert (ends[0].sacc > 0).all()


def test_pure_dilatation_is_not_shear_stress():
    """Regression (issue 25): tau took the full strain rate, so a particle set breathing uniformly (the weakly
    compressible solver's density noise) read as shear.  tau = mu sqrt(2 D':D') of the traceless part: zero for
    u = a (x, y), 2 mu a for the extension u = a (x, -y) and mu g for the simple shear u = (g y, 0)."""
    from hemosph.run.diagnostics import accumulate_shear

    mu, a, g = 3.5e-3, 40.0, 100.0
    cases = {"dilatation": (a, 0.0, 0.0, a, 0.0), "extension": (a, 0.0, 0.0, -a, 2 * mu * a),
             "shear": (0.0, g, 0.0, 0.0, mu * g), "shear+dilatation": (a, g, 0.0, a, mu * g)}
    for name, (ux, uy, vx, vy, want) in cases.items():
        arr = [np.full(3, v) for v in (ux, uy, vx, vy)]
        out = [np.zeros(3) for _ in range(6)]
        accumulate_shear(np.zeros(3, np.int8), *arr, mu, 1e-3, 2.416 / 0.785, 10.0, 150.0, *out)
        assert np.allclose(out[0], want, rtol=1e-14, atol=1e-18), name
