"""Tier 2 and 1: the compiled rates against the slow reference, momentum conservation, and results
independent of the thread count (bit for bit)."""

import inspect
import os
import subprocess
import sys

import numpy as np
import pytest
from naive import rates as naive_rates
from states import disturbed_cavity

import hemosph
from hemosph.physics import _numba, kernels, neighbors, variants
from hemosph.physics._numba import by_period, get_threads, set_threads
from hemosph.physics.rates import PAIRINGS, make_rates
from hemosph.physics.rates_args import ExtrapolationArgs, RatesArgs, RatesConstants, pack
from hemosph.physics.walls import make_wall_extrapolation
from hemosph.setup import builders
from hemosph.setup.particles import Kind, Particles


def _disturbed_cavity(kernel, seed=0):
    return disturbed_cavity(kernel, seed)


def _compiled_rates(P, nl, h, kernel, g, tensile="none"):
    """drho, ax, ay of the compiled rates (Morris walls, nu = 0.01; no gradient, no shift) on state P."""
    drho, ax, ay = np.zeros(P.n), np.zeros(P.n), np.zeros(P.n)
    k = RatesConstants(h, nu=0.01, c=1.0, rho0=1.0)
    make_rates(kernel, "morris", tensile=tensile)(*pack(P, nl, k, g, drho, ax, ay))
    return drho, ax, ay


@pytest.mark.parametrize("kernel", kernels.names())
def test_compiled_rates_match_naive_reference(kernel):
    scene, P = _disturbed_cavity(kernel)
    assert 100 <= P.n <= 400
    h = scene.h
    support = kernels.get(kernel).support(h)
    nl = neighbors.build("cell_list", P.x, P.y, support * 1.1)
    drho, ax, ay = _compiled_rates(P, nl, h, kernel, (0.1, -0.2))
    ref = naive_rates(P.arrays(), h, 0.01, kernel, 1.5, (0.1, -0.2))
    for got, want in zip((drho, ax, ay), ref):
        want = np.asarray(want)
        assert np.max(np.abs(got - want)) <= 1e-11 * max(1.0, np.abs(want).max())
    # the lid drives the fluid below it: a fluid particle under the lid is pulled along +x
    assert np.any(ax[(P.kind == 0) & (P.y > 0.85)] > 0)


def test_tensile_control_matches_naive_reference():
    """Sun et al. (2017) tensile control against the slow reference, on a state with pressures of both
    signs (the relative EOS without background pressure around rho0); the particles at p >= 0 get the
    same rates as without the control, those at p < 0 different ones."""
    scene, P = _disturbed_cavity("wendland_c2", seed=3)
    h = scene.h
    nl = neighbors.build("cell_list", P.x, P.y, kernels.get("wendland_c2").support(h) * 1.1)
    fluid = P.kind == 0
    assert np.any(P.p[fluid] < 0) and np.any(P.p[fluid] > 0)
    out = {}
    for tc in ("none", "sun2017"):
        drho, ax, ay = _compiled_rates(P, nl, h, "wendland_c2", (0.0, 0.0), tensile=tc)
        ref = naive_rates(P.arrays(), h, 0.01, "wendland_c2", 1.5, (0.0, 0.0), tensile=tc)
        for got, want in zip((drho, ax, ay), ref):
            want = np.asarray(want)
            assert np.max(np.abs(got - want)) <= 1e-11 * max(1.0, np.abs(want).max())
        out[tc] = (ax, ay)
    neg = fluid & (P.p < 0)
    assert np.array_equal(out["none"][0][~neg], out["sun2017"][0][~neg])
    assert not np.allclose(out["none"][0][neg], out["sun2017"][0][neg])
    with pytest.raises(ValueError, match="tensile control"):
        make_rates("wendland_c2", "morris", tensile="xyz")


def _free_cloud(n_side=12, seed=1):
    """A block of fluid with no walls at all (nothing else in the domain)."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "guards.penetration": False})
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) + 0.5) * 0.1
    X, Y = np.meshgrid(g, g)
    P = Particles.make(X.ravel() + rng.uniform(-0.01, 0.01, X.size), Y.ravel(), Kind.fluid, 1.0, 0.01)
    P = Particles.concat([P])
    P.u[:] = rng.normal(0, 0.2, P.n)
    P.v[:] = rng.normal(0, 0.2, P.n)
    P.rho[:] = 1.0 + rng.uniform(-0.005, 0.005, P.n)
    return scene, builders.Layout(P, (-np.inf, np.inf, -np.inf, np.inf), 0.0, 0.0)


def test_linear_momentum_conserved_without_walls(compiled):
    scene, lay = _free_cloud()
    sim = hemosph.Simulation(scene, lay)
    P = sim.P
    mom0 = np.array([np.sum(P.m * P.u), np.sum(P.m * P.v)])
    scale = np.sum(P.m * np.hypot(P.u, P.v))
    u_start = P.u[np.argsort(P.id)].copy()
    for _ in range(50):
        sim.step()
    mom = np.array([np.sum(P.m * P.u), np.sum(P.m * P.v)])
    assert np.all(np.abs(mom - mom0) < 1e-13 * scale)
    # and the particles did interact: the velocities changed by far more than round-off
    # (the solver reorders particles by cell: compare by id)
    assert np.max(np.abs(P.u[np.argsort(P.id)] - u_start)) > 1e-3


def _run_steps(threads, nsteps=40, overrides=None):
    set_threads(threads)
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01,
                                                           "guards.min_pair_distance": 0.1, **(overrides or {})}))
    for _ in range(nsteps):
        sim.step()
        if sim.step_count % 10 == 0:
            sim.check_guards()  # the guards (closest pair included) run in parallel too
    return sim.P.arrays()


@pytest.mark.skipif(get_threads() < 2, reason="needs numba with at least 2 threads")
@pytest.mark.parametrize("overrides", [
    {},
    {"numerics.density_diffusion": "molteni"},
    {"numerics.wall": "adami", "numerics.density_diffusion": "fourtakas", "fluid.body_force": [0.0, -0.5]},
    {"numerics.wall_pressure": "extrapolated"},
], ids=["morris", "molteni", "adami-fourtakas", "morris-extrapolated"])
def test_result_bit_identical_for_any_thread_count(compiled, overrides):
    n0 = get_threads()
    try:
        a = _run_steps(1, overrides=overrides)
        b = _run_steps(2, overrides=overrides)
    finally:
        set_threads(n0)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.any(a["u"] != 0)


@pytest.mark.parametrize("pairing", PAIRINGS)
def test_rates_args_name_the_compiled_arguments_in_order(pairing):
    """pack() builds the tuple every caller passes: its fields are the compiled loops' parameters, in order."""
    fn = make_rates("quartic", "morris", periodic=False, pairing=pairing)
    names = list(inspect.signature(fn.py_func).parameters)
    assert names[:len(RatesArgs._fields)] == list(RatesArgs._fields)
    assert names[len(RatesArgs._fields):] == {"gather": [], "symmetric": ["work"], "simd": ["work", "split"]}[pairing]
    ex = make_wall_extrapolation("quartic", periodic=False)
    assert list(inspect.signature(ex.py_func).parameters) == list(ExtrapolationArgs._fields)


def test_period_dispatch_finds_the_period_by_name():
    either = by_period(lambda *a: "flat", lambda *a: "periodic", RatesArgs._fields)
    args = RatesArgs(*(float(q) + 2.0 for q in range(len(RatesArgs._fields))))
    assert either(*args._replace(period_x=0.0)) == "flat"
    assert either(*args._replace(period_x=0.5)) == "periodic"
    either = by_period(lambda *a: "flat", lambda *a: "periodic", ExtrapolationArgs._fields)
    args = ExtrapolationArgs(*(float(q) + 2.0 for q in range(len(ExtrapolationArgs._fields))))
    assert either(*args._replace(period_x=0.0)) == "flat"
    assert either(*args._replace(period_x=0.5)) == "periodic"


def test_variant_source_replaces_only_the_variant_block():
    text = variants.source("hemosph.run.outlet_acceleration", {"kernel_name": "wendland_c2"})
    assert "\nkernel_name = 'wendland_c2'\n" in text and "\nkernel_name = \"quartic\"\n" not in text
    with pytest.raises(ValueError, match="variant block names"):
        variants.source("hemosph.run.outlet_acceleration", {"kernel_name": "quartic", "extra": 1})
    with pytest.raises(ValueError, match="no '# <variant>'"):
        variants.source("hemosph.physics.pair_terms", {})


def test_variant_module_name_carries_the_compile_flags(monkeypatch, tmp_path):
    """numba's cache key holds no compile flags: another PAIR_FASTMATH must give another generated module."""
    monkeypatch.setattr(variants, "_DIR", [tmp_path])
    monkeypatch.setattr(variants, "_LOADED", {})
    monkeypatch.setattr(variants, "_DEPS", [])
    a = variants.load("hemosph.run.outlet_acceleration", {"kernel_name": "quartic"}, "outlet-quartic")
    monkeypatch.setattr(variants, "_LOADED", {})
    monkeypatch.setattr(variants, "_DEPS", [])
    monkeypatch.setattr(_numba, "PAIR_FASTMATH", {"contract", "reassoc"})
    b = variants.load("hemosph.run.outlet_acceleration", {"kernel_name": "quartic"}, "outlet-quartic")
    assert a.__file__ != b.__file__ and len(list(tmp_path.glob("outlet_acceleration_*.py"))) == 2


_OUTLET_CALL = """
import numpy as np
from hemosph.run.openbc import make_outlet_acceleration
x = np.array([0.0, 0.01, 0.02]); z = np.zeros(3); one = np.ones(3)
ax, ay = np.zeros(3), np.zeros(3)
make_outlet_acceleration("quartic")(np.array([1]), x, z, one, x, one, np.array([0, 2, 4, 6]),
                                    np.array([1, 2, 0, 2, 0, 1]), 0.01, 0.0, 0.0, 0.0, ax, ay)
print(repr(float(ax[1])))
"""


def test_compiled_variant_is_cached_across_processes(tmp_path):
    """The second process loads the variant's machine code: no compile message, the same result."""
    env = dict(os.environ, HEMOSPH_CACHE_DIR=str(tmp_path / "variants"), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    runs = [subprocess.run([sys.executable, "-c", _OUTLET_CALL], env=env, capture_output=True, text=True, check=True)
            for _ in range(2)]
    assert "compiling the pair loops for outlet-quartic" in runs[0].stderr
    assert "compiling" not in runs[1].stderr
    assert runs[0].stdout == runs[1].stdout and float(runs[0].stdout) != 0.0
