"""The argument tuples of the compiled pair loops, built in one place.

Contract
--------
* :class:`RatesArgs` names, in order, the positional arguments of every rates function that
  :func:`hemosph.physics.rates.make_rates` returns (gather and pair-once alike); being a tuple, ``rates(*args)``
  calls it (the pair-once loop takes its optional ``work`` buffer after them).  :func:`pack` builds it from a
  particle set, a neighbour list, a :class:`RatesConstants` record, the body force and the output arrays.
* :class:`ExtrapolationArgs` and :func:`pack_extrapolation` do the same for the wall extrapolation of
  :func:`hemosph.physics.walls.make_wall_extrapolation`.
* The periodic dispatch (:func:`hemosph.physics._numba.by_period`) finds ``period_x`` in these by name.
* Duck-typed: the particle set is anything with the arrays of :class:`hemosph.setup.particles.Particles`
  (``x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall``), the neighbour list anything with ``offset, index``
  (and ``half_offset, half_index`` for ``half=True``) or an ``(offset, index)`` pair.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class RatesConstants(NamedTuple):
    """The scalars of a rates call that stay fixed over a run (the body force, which may vary in time, is
    passed to :func:`pack` apart)."""

    h: float  # smoothing length, m
    nu: float  # kinematic viscosity, m^2/s
    c: float  # sound speed, m/s
    rho0: float  # reference density (density diffusion's hydrostatic part)
    period_x: float = 0.0  # period in x (0: not periodic)
    beta_max: float = 1.5  # Morris' cap of the ghost velocity factor
    alpha: float = 0.0  # Monaghan's artificial viscosity (0: none)
    delta: float = 0.1  # delta-SPH coefficient (diffusion variants only)
    w_dx: float = 1.0  # W(dx) of the initial spacing (shifting variants only)


class RatesArgs(NamedTuple):
    """The positional arguments of a rates function, in order (:mod:`hemosph.physics.rates`)."""

    x: Any
    y: Any
    u: Any
    v: Any
    rho: Any
    p: Any
    m: Any
    kind: Any
    uw: Any  # the viscous term's wall velocity (Morris: v_w; Adami: the dummy velocity 2 v_w - v~)
    vw: Any
    nx: Any
    ny: Any
    dwall: Any
    offset: Any
    index: Any
    h: float
    nu: float
    beta_max: float
    gx: float
    gy: float
    period_x: float
    alpha: float
    c: float
    rho0: float
    delta: float
    drho: Any  # outputs: drho/dt, dv/dt
    ax: Any
    ay: Any
    dudx: Any  # outputs of the gradient variants (any float arrays otherwise)
    dudy: Any
    dvdx: Any
    dvdy: Any
    w_dx: float
    last_shift: Any  # (2, n) previous shift, read by the shifting variants only (any float array in the others)
    shift_sums: Any  # (5, n) output of the shifting variants


_NO_SHIFT = np.zeros((2, 0))
_NO_SUMS = np.zeros((5, 0))


def _lists(nl, half: bool):
    if isinstance(nl, tuple):
        return nl
    return (nl.half_offset, nl.half_index) if half else (nl.offset, nl.index)


def pack(P, nl, k: RatesConstants, g, drho, ax, ay, *, uw=None, vw=None, gradient=None, last_shift=None,
         shift_sums=None, half: bool = False) -> RatesArgs:
    """The arguments of a rates call on particles ``P`` with neighbour list ``nl`` (its half list with ``half``,
    for the pair-once loop), constants ``k``, body force ``g`` = (gx, gy) and outputs ``drho, ax, ay``.
    ``uw, vw``: the viscous term's wall velocity (default: the prescribed ``P.uw, P.vw``; Adami: the dummy
    velocity); ``gradient``: the four arrays (du/dx, du/dy, dv/dx, dv/dy) of the gradient variants (default:
    ``drho`` four times, never written by the other variants); ``last_shift`` (2, n) and ``shift_sums`` (5, n)
    of the shifting variants (default: empty arrays of those shapes)."""
    offset, index = _lists(nl, half)
    grad = (drho, drho, drho, drho) if gradient is None else tuple(gradient)
    return RatesArgs(P.x, P.y, P.u, P.v, P.rho, P.p, P.m, P.kind, P.uw if uw is None else uw,
                     P.vw if vw is None else vw, P.nx, P.ny, P.dwall, offset, index, float(k.h), float(k.nu),
                     float(k.beta_max), float(g[0]), float(g[1]), float(k.period_x), float(k.alpha), float(k.c),
                     float(k.rho0), float(k.delta), drho, ax, ay, *grad, float(k.w_dx),
                     _NO_SHIFT if last_shift is None else last_shift, _NO_SUMS if shift_sums is None else shift_sums)


class ExtrapolationArgs(NamedTuple):
    """The positional arguments of a wall extrapolation (:func:`hemosph.physics.walls.make_wall_extrapolation`)."""

    x: Any
    y: Any
    u: Any
    v: Any
    rho: Any  # written for walls and ghosts
    p: Any  # written for walls and ghosts
    kind: Any
    uw: Any
    vw: Any
    awx: Any  # wall accelerations
    awy: Any
    offset: Any
    index: Any
    h: float
    gx: float
    gy: float
    rho0: float
    c: float
    p_ref: float
    period_x: float
    ug: Any  # output: the dummy velocity (velocity variant only)
    vg: Any


def pack_extrapolation(P, nl, k: RatesConstants, g, p_ref: float, awx, awy, ug, vg) -> ExtrapolationArgs:
    """The arguments of a wall extrapolation on particles ``P`` (their ``rho, p`` written for walls and ghosts)
    with the full neighbour list ``nl``, constants ``k``, body force ``g``, the EOS's P(rho0) ``p_ref``, wall
    accelerations ``awx, awy`` and the dummy velocity's outputs ``ug, vg``."""
    offset, index = _lists(nl, False)
    return ExtrapolationArgs(P.x, P.y, P.u, P.v, P.rho, P.p, P.kind, P.uw, P.vw, awx, awy, offset, index,
                             float(k.h), float(g[0]), float(g[1]), float(k.rho0), float(k.c), float(p_ref),
                             float(k.period_x), ug, vg)
