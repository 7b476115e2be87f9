"""Particle states shared by the tests that compare the compiled rates with tests/naive.py."""

from __future__ import annotations

import numpy as np

import hemosph
from hemosph.physics import eos
from hemosph.setup import builders
from hemosph.setup.particles import Kind


def disturbed_cavity(kernel="quartic", seed=0, c=None, nu=0.01, rho0=1.0):
    """The cavity at dx = 0.1 (a few hundred particles) with jittered fluid positions, random velocities and
    densities within 1 % of rho0, pressures from the relative EOS with sound speed ``c`` (default: the
    scene's)."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": nu, "numerics.kernel": kernel})
    P = builders.build(scene).particles
    rng = np.random.default_rng(seed)
    f = P.kind == Kind.fluid
    P.x[f] += rng.uniform(-0.02, 0.02, f.sum())
    P.y[f] += rng.uniform(-0.02, 0.02, f.sum())
    P.u[f] = rng.normal(0, 0.3, f.sum())
    P.v[f] = rng.normal(0, 0.3, f.sum())
    P.rho[:] = rho0 + rng.uniform(-0.01, 0.01, P.n)
    eos.pressure("relative")(P.rho, P.p, scene.c if c is None else c, rho0, 0.0, P.n)
    return scene, P
