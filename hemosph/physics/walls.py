"""No-slip wall treatments, chosen by name (``numerics.wall``), and the extrapolation of the fluid state
onto the wall and ghost (dummy) particles.

Contract
--------
Wall and ghost particles sit still at their lattice positions (a moving wall, like the cavity lid, only
has a prescribed velocity ``uw, vw``).  Each treatment provides a compiled
``relative_velocity(xi, yi, ui, vi, xj, yj, nxj, nyj, dwallj, uwj, vwj, beta_max, dmin)`` giving the relative
velocity beta (v_i - v_j^visc) of a fluid particle i and a wall or ghost particle j in the viscous term, where
``v_j^visc`` = (uwj, vwj) is from the velocity array the solver hands to the rates function for that
treatment (:func:`visc_velocity_source`, from the treatment's record in :mod:`hemosph.config.formulations`):

``morris``: Morris, Fox & Zhu (1997), the paper's treatment.  ``v_j^visc`` = the prescribed wall velocity
v_w.  The ghost velocity is extrapolated across the wall so that the velocity vanishes (relative to the
wall) on the wall surface:
    v_j = -(d_j / d_i) (v_i - v_w) + v_w,   so   v_i - v_j = beta (v_i - v_w),
    beta = min(beta_max, 1 + d_j / d_i),
where d_i is the distance of the fluid particle to the wall (along j's wall normal) and d_j >= 0 the
distance of the ghost outside it; beta_max = 1.5 as in Morris et al.  Wall particles (d_j = 0) give
beta = 1.  Wall densities follow the continuity equation (``numerics.wall_pressure = "continuity"``,
the default with Morris) or the extrapolation below (``"extrapolated"``).

``adami``: Adami, Hu & Adams (2012).  beta = 1 and ``v_j^visc`` = the dummy velocity
    v_j^visc = 2 v_w,j - v~_j,   v~_j = sum_f v_f W_jf / sum_f W_jf          (eqs. 22-23)
computed every time the pressure is (``make_wall_extrapolation(..., velocity=True)``), together with the
extrapolated pressure and density of eqs. 27-28 below.  No wall normals or distances are needed, so it
works for curved and moving walls alike.  The mirror is about the plane half-way between the last fluid
and the first dummy layer, so the builders place Adami's dummies dx/2 outside the wall surface (cavity
and channel: ``hemosph.setup.builders._dummy_offset``; the fluid then fills the domain from dx/2 inside).  With
the dummies on the surface (Morris' layout, still the case for vessel outlines) the no-slip plane sits
dx/2 inside the fluid: Poiseuille's steady peak comes out 9 % low on 20 particles across.

The extrapolation (:func:`make_wall_extrapolation`) writes, for every wall and ghost particle w with
fluid neighbours f (kind 0),

    p_w   = ( sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf ) / sum_f W_wf     (eq. 27)
    rho_w = rho0 + (p_w - p_ref) / c^2                                                     (eq. 28)

with p_ref = P(rho0) of the scene's equation of state (p_b for the relative EOS, c^2 rho0 for the
absolute one: both EOS are linear with slope c^2, so this is their exact inverse).  A dummy without fluid
neighbours gets p_w = p_ref, rho_w = rho0 and v~ = v_w.  Gather form: the loop over dummies writes only
slot w, so the result is the same for any thread count.
"""

from __future__ import annotations

from hemosph.config import formulations
from hemosph.config.kinds import GHOST, WALL
from hemosph.physics._numba import by_period, jit
from hemosph.physics.rates_args import ExtrapolationArgs
from hemosph.physics.registry import lookup


@jit(inline="always")
def wall_or_ghost(k):
    """Whether the kind code k is a wall or ghost (dummy) particle: at rest in the lattice, no momentum equation."""
    return k == WALL or k == GHOST


@jit(inline="always")
def morris_beta(xi, yi, xj, yj, nxj, nyj, dwallj, beta_max, dmin):
    """beta = min(beta_max, 1 + d_j/d_i), d_i = -(r_i - r_j).n_j - d_j (Morris et al. 1997, eq. 30)."""
    if dwallj <= 0.0:
        return 1.0
    di = -((xi - xj) * nxj + (yi - yj) * nyj) - dwallj
    if di < dmin:
        return beta_max
    b = 1.0 + dwallj / di
    return b if b < beta_max else beta_max


@jit(inline="always")
def morris_velocity(xi, yi, ui, vi, xj, yj, nxj, nyj, dwallj, uwj, vwj, beta_max, dmin):
    """v_i - v_j = beta (v_i - v_w) with Morris' extrapolated ghost velocity (Morris et al. 1997, eq. 30;
    beta from :func:`morris_beta`, v_w the prescribed wall velocity)."""
    beta = morris_beta(xi, yi, xj, yj, nxj, nyj, dwallj, beta_max, dmin)
    return beta * (ui - uwj), beta * (vi - vwj)


@jit(inline="always")
def adami_velocity(xi, yi, ui, vi, xj, yj, nxj, nyj, dwallj, uwj, vwj, beta_max, dmin):
    """v_i - v_j^visc with the dummy velocity v_j^visc = 2 v_w - v~_j handed in as (uwj, vwj) (Adami, Hu &
    Adams 2012, eq. 23): beta = 1, no normals or distances."""
    return ui - uwj, vi - vwj


# the compiled code of each numerics.wall record (hemosph.config.formulations): what the rest needs to know of a
# treatment (which velocity the rates see, which wall pressure it needs) is in the record
REGISTRY = {"morris": morris_velocity, "adami": adami_velocity}


def treatment(name: str):
    """The compiled ``relative_velocity`` of the wall treatment ``name`` (ValueError listing the known ones)."""
    return lookup(REGISTRY, name, "wall treatment")


def visc_velocity_source(name: str) -> str:
    """``"wall"``: pass the prescribed (uw, vw) to the rates; ``"dummy"``: pass 2 v_w - v~ (Adami 2012); from the
    treatment's record (``Formulation.visc_velocity``)."""
    treatment(name)
    return formulations.get("numerics.wall", name).visc_velocity


_EXTRAP_CACHE: dict = {}


def make_wall_extrapolation(kernel_name: str, velocity: bool = False, periodic: bool | None = None):
    """Compiled Shepard extrapolation of the fluid onto the dummies (Adami, Hu & Adams 2012, eqs. 22-28).

    Returns ``extrapolate(x, y, u, v, rho, p, kind, uw, vw, awx, awy, offset, index, h, gx, gy, rho0, c,
    p_ref, period_x, ug, vg)`` (``periodic`` True / False: the variant with / without the minimum image
    in x, the latter refusing ``period_x`` > 0; None: a function calling either by ``period_x``) which, for
    every wall and ghost particle w (kinds 1, 2), writes

        p[w]   = ( sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf ) / sum_f W_wf
        rho[w] = rho0 + (p[w] - p_ref) / c^2

    and, when ``velocity`` (a compile-time choice: the Adami treatment), the dummy velocity of the
    viscous term

        ug[w], vg[w] = 2 v_w - sum_f v_f W_wf / sum_f W_wf.

    The sums run over fluid neighbours f: fluid and inlet/outlet buffer particles (kinds 0, 3, 4; the
    buffers carry the opening's pressure, so the walls that flank a buffer take it too); a_w = (awx, awy)
    is the wall's acceleration (zero for walls at rest or moving at a constant velocity).  Without fluid
    neighbours: p = p_ref, rho = rho0, (ug, vg) = v_w.
    """
    key = (kernel_name, bool(velocity), periodic)
    if key in _EXTRAP_CACHE:
        return _EXTRAP_CACHE[key]
    if periodic is None:  # either variant, by period_x, as hemosph.physics.rates.make_rates
        _EXTRAP_CACHE[key] = by_period(make_wall_extrapolation(kernel_name, velocity, periodic=False),
                                       make_wall_extrapolation(kernel_name, velocity, periodic=True),
                                       ExtrapolationArgs._fields)
        return _EXTRAP_CACHE[key]
    from hemosph.physics import kernels, variants

    kernels.get(kernel_name)  # ValueError for an unknown kernel
    label = "-".join(["walls", kernel_name] + [n for n, on in (("velocity", velocity), ("periodic", periodic)) if on])
    extrapolate = variants.load("hemosph.physics.walls_extrapolation", dict(
        kernel_name=kernel_name, with_velocity=bool(velocity), wrap=bool(periodic)), label).extrapolate
    _EXTRAP_CACHE[key] = extrapolate
    return extrapolate


def loop_functions(kernel_name: str, wall_name: str):
    """What a pair loop variant inlines: the kernel's shape derivative dwq and shape wq (W = norm / h^2 wq(r/h)),
    its normalisation and support q_max (units of h), and the wall treatment's viscous velocity function."""
    from hemosph.physics import kernels

    k = kernels.get(kernel_name)
    return k.dwq_s, k.wq_s, k.norm, k.q_max, treatment(wall_name)
