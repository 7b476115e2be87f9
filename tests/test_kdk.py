"""Kick-drift-kick integration (``numerics.integrator = "kdk"``, hemosph.physics.integrate): second order on an
oscillator, one rates evaluation per step, the cavity it integrates beside the predictor-corrector's, a
resume that continues bit for bit, and the scenes it refuses."""

import numpy as np
import pytest

import hemosph
from hemosph.config.scene import SceneError
from hemosph.physics.integrate import final_kick, kick_drift


def _oscillator(dt: float, t_end: float, omega: float = 2.0):
    """x'' = -omega^2 x from x = 1, v = 0 with kick_drift / final_kick; (x, v) at t_end."""
    x, y = np.array([1.0]), np.array([0.0])
    u, v, rho = np.array([0.0]), np.array([0.0]), np.array([1.0])
    uh, vh, rhoh = np.empty(1), np.empty(1), np.empty(1)
    kind = np.zeros(1, np.int8)
    drho = np.zeros(1)
    ax, ay = -omega**2 * x, np.zeros(1)
    for _ in range(int(round(t_end / dt))):
        kick_drift(uh, vh, rhoh, x, y, u, v, rho, drho, ax, ay, kind, dt)
        ax = -omega**2 * x  # the rates at the drifted position
        final_kick(uh, vh, rhoh, u, v, rho, drho, ax, ay, kind, dt)
    return x[0], u[0]


def test_kdk_oscillator_second_order_and_bounded_energy():
    omega, t_end = 2.0, 5.0
    errs = []
    for dt in (0.02, 0.01, 0.005):
        x, u = _oscillator(dt, t_end, omega)
        errs.append(np.hypot(x - np.cos(omega * t_end), u + omega * np.sin(omega * t_end)))
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5, errs
    x, u = _oscillator(0.05, 200.0, omega)  # 4000 steps: a symplectic scheme's energy does not drift (0.2 %)
    assert abs(0.5 * u * u + 0.5 * omega**2 * x * x - 0.5 * omega**2) < 0.01 * 0.5 * omega**2


def _cavity(integrator: str, **extra):
    return hemosph.Simulation(hemosph.load_scene("cavity", {
        "numerics.dx": 0.05, "numerics.integrator": integrator, "numerics.threads": 1, **extra}))


@pytest.mark.parametrize("integrator, per_step", [("pc", 2), ("kdk", 1)])
def test_rates_evaluations_per_step(compiled, integrator, per_step):
    sim = _cavity(integrator)
    calls = []
    inner = sim._eval_rates
    sim._eval_rates = lambda *a, **k: (calls.append(1), inner(*a, **k))
    for _ in range(10):
        sim.step()
    assert len(calls) == 10 * per_step + (1 if integrator == "kdk" else 0)  # kdk: the first step's start


def test_kdk_cavity_beside_predictor_corrector(compiled):
    """Same scene, same steps to t = 2 L/U: the velocity fields agree to 1 % of U at the same particles
    (measured 0.16 %), and the kinetic energies to 1 % (measured 0.08 %)."""
    out = {}
    for integ in ("pc", "kdk"):
        sim = _cavity(integ)
        sim.advance(2.0)
        f = sim.fluid()
        order = np.argsort(f["id"])
        out[integ] = (sim.kinetic_energy(), f["u"][order], f["v"][order], sim.step_count)
    (ke_pc, u_pc, v_pc, n_pc), (ke_k, u_k, v_k, n_k) = out["pc"], out["kdk"]
    assert n_pc == n_k
    assert abs(ke_k / ke_pc - 1) < 0.01
    assert np.sqrt(np.mean((u_k - u_pc) ** 2 + (v_k - v_pc) ** 2)) < 0.01


def test_kdk_resume_continues_bit_for_bit(compiled):
    a = _cavity("kdk")
    for _ in range(25):
        a.step()
    arrays, state = a.checkpoint_state()
    arrays = {k: np.array(v) for k, v in arrays.items()}
    a.rebuild_neighbors()
    b = _cavity("kdk")
    b.restore(arrays, state)
    for _ in range(25):
        a.step()
        b.step()
    for k in ("x", "y", "u", "v", "rho", "p"):
        assert np.array_equal(getattr(a.P, k), getattr(b.P, k)), k


def test_kdk_refuses_open_boundaries():
    with pytest.raises(SceneError, match="integrator"):
        hemosph.load_scene("lv_simplified", {"numerics.integrator": "kdk"})
