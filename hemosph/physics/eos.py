"""Equations of state for weakly compressible SPH, chosen by name (``numerics.eos``).

Contract: ``pressure(name)`` returns a compiled ``f(rho, p, c, rho0, p_b, n)`` that writes
``p[:n]`` from ``rho[:n]`` (gather form; parallel from ``LIGHT_PARALLEL_MIN`` particles on,
:func:`hemosph.physics._numba.pjit_light`).  c is the artificial sound speed
c = c_factor * U_max (Monaghan 1994), which keeps |rho - rho0|/rho0 ~ (U/c)^2 ~ 1 %.
"""

from __future__ import annotations

from hemosph.physics._numba import pjit_light, prange
from hemosph.physics.registry import lookup


@pjit_light
def absolute(rho, p, c, rho0, p_b, n):
    """P = c^2 rho: the paper's eq. (7) (Shahriari et al. 2010; Morris et al. 1997).

    The whole density acts as pressure, so the fluid carries a background pressure c^2 rho0.
    """
    c2 = c * c
    for i in prange(n):
        p[i] = c2 * rho[i]


@pjit_light
def relative(rho, p, c, rho0, p_b, n):
    """P = c^2 (rho - rho0) + p_b: the linearised Tait equation with background pressure p_b
    (Monaghan 1994; Adami, Hu & Adams 2013 for the choice of p_b)."""
    c2 = c * c
    for i in prange(n):
        p[i] = c2 * (rho[i] - rho0) + p_b


REGISTRY = {"absolute": absolute, "relative": relative}


def pressure(name: str):
    """The compiled EOS registered as ``name``."""
    return lookup(REGISTRY, name, "equation of state")
