"""Tier 2: the light element-wise passes (hemosph.physics._numba.pjit_light) give the same bits serial and
parallel, so the particle count at which they switch cannot move a result."""

import numpy as np
import pytest

from hemosph.config.kinds import FLUID, INLET, OUTLET, WALL
from hemosph.physics import eos, integrate
from hemosph.physics._numba import LIGHT_PARALLEL_MIN, pjit_light
from hemosph.run import diagnostics

N = 257


def _state(seed):
    rng = np.random.default_rng(seed)
    kind = rng.choice(np.array([FLUID, INLET, OUTLET, WALL], np.int8), N)
    return kind, [rng.standard_normal(N) for _ in range(13)]


@pytest.mark.parametrize("name", ["predict", "correct", "kick_drift", "final_kick"])
def test_integrator_passes_serial_equals_parallel(name):
    fn = getattr(integrate, name)
    kind, arrs = _state(1)
    nargs = fn.__wrapped__.__code__.co_argcount - 2  # arrays before kind, dt
    outs = []
    for variant in (fn.serial, fn.parallel):
        a = [x.copy() for x in arrs[:nargs]]
        variant(*a, kind, 1e-3)
        outs.append(a)
    for s, p in zip(*outs):
        assert np.array_equal(s, p)


def test_predict_saves_the_state_it_advances():
    """predict copies (x, y, u, v, rho) at t^n into the corrector's arrays before it writes the half step:
    the copy the solver made in Python before it was fused into the pass."""
    kind, arrs = _state(2)
    old = [np.full(N, np.nan) for _ in range(5)]
    cur = [a.copy() for a in arrs[:5]]
    integrate.predict(*old, *cur, *arrs[5:8], kind, 1e-3)
    for o, a in zip(old, arrs[:5]):
        assert np.array_equal(o, a)


def test_eos_age_wrap_and_stress_serial_equals_parallel():
    kind, arrs = _state(3)
    for fn, args in ((eos.relative, lambda: (1.0 + 0.01 * arrs[0], np.zeros(N), 20.0, 1.0, 1.0, N)),
                     (integrate.accumulate_age, lambda: (np.abs(arrs[1]), kind, 1e-3)),
                     (integrate.wrap_x, lambda: (3 * arrs[2], kind, -1.0, 2.0)),
                     (diagnostics._stress, lambda: (kind, *[a.copy() for a in arrs[:4]], 3.5e-3, 1e-3, 0.1, 0.5,
                                                    *[np.zeros(N) for _ in range(5)]))):
        ref = args()
        fn.serial(*ref)
        got = args()
        fn.parallel(*got)
        for r, g in zip(ref, got):
            if isinstance(r, np.ndarray):
                assert np.array_equal(r, g), fn.__name__


def test_runs_serial_below_the_threshold_and_parallel_from_it():
    def f(a):
        a[0] = 1.0

    g = pjit_light(f)
    calls = []
    g.serial = lambda a: calls.append(("serial", a.shape[0]))
    g.parallel = lambda a: calls.append(("parallel", a.shape[0]))
    g(np.zeros(LIGHT_PARALLEL_MIN - 1))
    g(np.zeros(LIGHT_PARALLEL_MIN))
    assert calls == [("serial", LIGHT_PARALLEL_MIN - 1), ("parallel", LIGHT_PARALLEL_MIN)]
    assert g.__name__ == "f" and g.__wrapped__ is f
