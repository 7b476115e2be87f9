"""Second-order predictor-corrector time integration and the variable time step.

Contract: the solver calls, each step,
  1. ``time_step(...)``: dt = min(cfl h / c, force_factor sqrt(h / max|a|), visc_factor h^2 / nu);
  2. ``predict(...)``: half-step state from the rates at t^n;
  3. ``correct(...)``: the new state at t^{n+1} from the rates at t^{n+1/2}.
Fluid particles (kind 0) and outlet buffer particles (kind 4, whose acceleration the outlet sets,
see :mod:`hemosph.run.openbc`) follow the scheme below; inlet buffer particles (kind 3) move with the
velocity the inlet prescribes (x^{n+1} = x^n + dt v^{n+1/2}); wall and ghost particles keep their
positions and velocities.  Every density is integrated by the same scheme.

``numerics.integrator = "kdk"`` replaces 2.-3. by ``kick_drift(...)`` and, after one rates evaluation at
the drifted positions, ``final_kick(...)``; the rates of the step's end are those of the next step's start.

Scheme (Monaghan 1989; Morris et al. 1997, the paper's "predictor-corrector"):
    predictor:  phi^{n+1/2} = phi^n + dt/2 (dphi/dt)^n                    for phi in (rho, v)
                x^{n+1/2}   = x^n + dt/2 v^n
    corrector:  phi^c = phi^n + dt/2 (dphi/dt)^{n+1/2},  x^c = x^n + dt/2 v^c
    final:      phi^{n+1} = 2 phi^c - phi^n,  x^{n+1} = 2 x^c - x^n

Kick-drift-kick (velocity Verlet; Verlet 1967, Swope et al. 1982; in SPH e.g. the single-evaluation
integrators of PySPH and DualSPHysics' Verlet scheme), one rates evaluation per step:
    kick:       phi^{n+1/2} = phi^n + dt/2 (dphi/dt)^n                    for phi in (rho, v)
    drift:      x^{n+1} = x^n + dt v^{n+1/2}
    evaluate:   (dphi/dt)^{n+1} at x^{n+1}, with the predicted phi* = phi^{n+1/2} + dt/2 (dphi/dt)^n
    kick:       phi^{n+1} = phi^{n+1/2} + dt/2 (dphi/dt)^{n+1}
Second order for forces of position only; the viscous and density rates see the predicted phi*, an
O(dt^2) departure.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.kinds import FLUID, INLET, OUTLET
from hemosph.physics._numba import jit, pjit_light, prange


@jit
def time_step(ax, ay, kind, h, c, nu, cfl, force_factor, visc_factor):
    """dt = min(cfl h/c, force_factor sqrt(h/|a|max), visc_factor h^2/nu) (Morris et al. 1997 eqs. 34-36)."""
    amax2 = 0.0
    for i in range(ax.shape[0]):
        if kind[i] == FLUID:
            a2 = ax[i] * ax[i] + ay[i] * ay[i]
            if a2 > amax2:
                amax2 = a2
    dt = cfl * h / c
    if amax2 > 0.0:
        dtf = force_factor * np.sqrt(h / np.sqrt(amax2))
        if dtf < dt:
            dt = dtf
    if nu > 0.0:
        dtv = visc_factor * h * h / nu
        if dtv < dt:
            dt = dtv
    return dt


@pjit_light
def predict(x0, y0, u0, v0, rho0, x, y, u, v, rho, drho, ax, ay, kind, dt):
    """Half step from the state (x, y, u, v, rho) at t^n: first saved into (x0, y0, u0, v0, rho0), the
    corrector's phi^n, then phi = phi^n + dt/2 dphi^n, x = x^n + dt/2 v^n (writes both sets)."""
    hdt = 0.5 * dt
    for i in prange(x.shape[0]):
        x0[i] = x[i]
        y0[i] = y[i]
        u0[i] = u[i]
        v0[i] = v[i]
        rho0[i] = rho[i]
        rho[i] = rho0[i] + hdt * drho[i]
        k = kind[i]
        if k == FLUID or k == OUTLET:
            u[i] = u0[i] + hdt * ax[i]
            v[i] = v0[i] + hdt * ay[i]
            x[i] = x0[i] + hdt * u0[i]
            y[i] = y0[i] + hdt * v0[i]
        elif k == INLET:  # inlet buffers: prescribed velocity, kinematic motion
            x[i] = x0[i] + hdt * u0[i]
            y[i] = y0[i] + hdt * v0[i]


@pjit_light
def correct(x0, y0, u0, v0, rho0, x, y, u, v, rho, drho, ax, ay, kind, dt):
    """Corrector and final update: phi^{n+1} = 2 (phi^n + dt/2 dphi^{n+1/2}) - phi^n, likewise x."""
    hdt = 0.5 * dt
    for i in prange(x0.shape[0]):
        rc = rho0[i] + hdt * drho[i]
        rho[i] = 2.0 * rc - rho0[i]
        k = kind[i]
        if k == INLET:  # inlet buffers: x^{n+1} = x^n + dt v(t^{n+1/2}) (v set by the inlet)
            x[i] = x0[i] + dt * u[i]
            y[i] = y0[i] + dt * v[i]
        elif k == FLUID or k == OUTLET:
            uc = u0[i] + hdt * ax[i]
            vc = v0[i] + hdt * ay[i]
            xc = x0[i] + hdt * uc
            yc = y0[i] + hdt * vc
            u[i] = 2.0 * uc - u0[i]
            v[i] = 2.0 * vc - v0[i]
            x[i] = 2.0 * xc - x0[i]
            y[i] = 2.0 * yc - y0[i]


@pjit_light
def wrap_x(x, kind, x0, period):
    """Periodic wrap of fluid positions into [x0, x0 + period)."""
    for i in prange(x.shape[0]):
        if kind[i] == FLUID:
            xi = x[i]
            if xi < x0:
                x[i] = xi + period
            elif xi >= x0 + period:
                x[i] = xi - period


@pjit_light
def accumulate_age(age, kind, dt):
    """Residence time dT/dt = 1 for fluid and outlet-buffer particles (kinds 0 and 4), integrated with the
    solver's step.  Outlet buffers count: a particle that crosses the outlet and comes back (reverse flow,
    or the outlet plane's flicker at start-up) keeps ageing through its excursion, as the analysis's
    residence time runs from first entry to final exit; a particle created at the outlet for reverse flow
    ages from its creation.  Inlet buffers do not: the age is set to 0 when they enter."""
    for i in prange(age.shape[0]):
        if kind[i] == FLUID or kind[i] == OUTLET:
            age[i] += dt


@pjit_light
def kick_drift(uh, vh, rhoh, x, y, u, v, rho, drho, ax, ay, kind, dt):
    """First kick and drift: phi^{n+1/2} = phi^n + dt/2 dphi^n into (uh, vh, rhoh), x^{n+1} = x^n + dt v^{n+1/2}
    into (x, y), and the predicted phi* = phi^{n+1/2} + dt/2 dphi^n into (u, v, rho) for the evaluation.
    Fluid particles (kind 0) move; every density is integrated; walls keep positions and velocities."""
    hdt = 0.5 * dt
    for i in prange(x.shape[0]):
        rhoh[i] = rho[i] + hdt * drho[i]
        rho[i] = rhoh[i] + hdt * drho[i]
        if kind[i] == FLUID:
            uh[i] = u[i] + hdt * ax[i]
            vh[i] = v[i] + hdt * ay[i]
            x[i] += dt * uh[i]
            y[i] += dt * vh[i]
            u[i] = uh[i] + hdt * ax[i]
            v[i] = vh[i] + hdt * ay[i]


@pjit_light
def final_kick(uh, vh, rhoh, u, v, rho, drho, ax, ay, kind, dt):
    """Second kick: phi^{n+1} = phi^{n+1/2} + dt/2 dphi^{n+1} (fluid velocities, every density)."""
    hdt = 0.5 * dt
    for i in prange(u.shape[0]):
        rho[i] = rhoh[i] + hdt * drho[i]
        if kind[i] == FLUID:
            u[i] = uh[i] + hdt * ax[i]
            v[i] = vh[i] + hdt * ay[i]
