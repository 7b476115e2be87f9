"""The work a scene asks for, estimated from the scene alone (no particles built): its first time step,
the number of steps to ``t_end``, and the number of particles.

Contract
--------
* :func:`first_step` mirrors the solver's step (``hemosph.physics.integrate.time_step``, Morris et al. 1997
  eqs. 34-36),

      dt = min(cfl h / c,  force_factor sqrt(h / a0),  visc_factor h^2 / nu),

  with the scene's h, c and nu.  The solver takes ``|a|max`` from the particles; here ``a0`` is the
  acceleration the scene imposes from the start, an estimate:

  - the peak body acceleration ``max_t |body_force + (A cos(2 pi f t), 0)|`` (``fluid.body_force``,
    ``fluid.force_amplitude``), which every fluid particle feels at rest;
  - with the relative EOS, ``|p_b| / (rho0 h)`` (``numerics.background_pressure``): the acceleration of the
    background pressure across one smoothing length where the kernel sum is truncated (walls, openings,
    a particle lattice that has begun to move).  It bounds the step only when ``p_b`` exceeds
    ``rho0 c^2 (force_factor / cfl)^2``, i.e. never for a background pressure below the pressure scale of
    the sound speed.  Adami walls hold the pressure at the very first step, but the lattice responds within
    a few steps: the cavity at dx = 0.1 with p_b = 1e8 Pa (rho0 c^2 = 400 Pa) steps 2.3e-3, 1.6e-3,
    1.2e-5, 1.9e-5, 8.4e-6 s against the estimate 4.7e-6 s; with p_b = 1e300 Pa its step is 0 s.

  With these, the estimate equals the solver's first step for every built-in scene (at the golden runs'
  spacings; tests/test_inputs.py).

  It returns the step, the constraint that binds (``sound speed``, ``force`` or ``viscosity``) and the
  scene keys that drive it (besides numerics.dx, through h, which drives all three).
* :func:`estimate_steps` is ``t_end / dt`` (capped by ``run.max_steps`` when that is set);
  :func:`estimate_particles` is the fluid area over ``dx^2`` (None for a vessel whose outline comes from a
  geometry builder, which only the setup layer runs).
* :func:`check_budget` appends to ``errors`` a message for a scene above ``guards.max_steps_estimate`` or
  ``guards.max_particles_estimate`` (0: no limit), naming the estimate and the keys that drive it.

Plain Python; the scene is read by attribute only (this module imports nothing of hemosph).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FirstStep:
    dt: float  # s
    bound: str  # "sound speed", "force" or "viscosity"
    formula: str  # the binding constraint, written with the scene's keys
    keys: tuple[str, ...]  # the scene keys that set it (the largest contribution first)


def _speed_keys(s) -> tuple[str, ...]:
    """The keys that set U_max, hence c = numerics.c_factor U_max (Scene.u_max)."""
    if s.numerics.u_max > 0:
        return ("numerics.u_max", "numerics.c_factor")
    if s.scene.type == "cavity":
        return ("lid.u", "numerics.c_factor")
    if s.scene.type == "vessel":
        return ("inlet.u_peak" if s.inlet.waveform != "table" else "inlet.u_table", "numerics.c_factor")
    g = math.hypot(*s.fluid.body_force)
    u_pois = g * s.channel_height * s.channel_height / (8 * s.fluid.nu) if s.fluid.nu > 0 else 0.0
    if u_pois >= max(abs(s.walls.top_u), abs(s.walls.bottom_u)):
        return ("fluid.body_force", "fluid.nu", "numerics.c_factor")
    return ("walls.top_u" if abs(s.walls.top_u) >= abs(s.walls.bottom_u) else "walls.bottom_u", "numerics.c_factor")


def _accelerations(s) -> list[tuple[float, str]]:
    """(a, key) of each imposed acceleration, m/s^2 (see the module docstring)."""
    gx, gy = s.fluid.body_force
    amp = s.fluid.force_amplitude
    out = []
    if amp and s.fluid.force_frequency > 0:  # A cos(2 pi f t) takes both signs
        out.append((max(math.hypot(gx + amp, gy), math.hypot(gx - amp, gy)),
                    "fluid.force_amplitude" if abs(amp) >= math.hypot(gx, gy) else "fluid.body_force"))
    else:
        out.append((math.hypot(gx + amp, gy),
                    "fluid.force_amplitude" if abs(amp) >= math.hypot(gx, gy) else "fluid.body_force"))
    if s.numerics.eos == "relative":
        out.append((abs(s.numerics.background_pressure) / (s.fluid.rho0 * s.h), "numerics.background_pressure"))
    return out


def first_step(s) -> FirstStep:
    """The first time step the solver would take (module docstring), with what binds it."""
    num, h = s.numerics, s.h
    c = s.c
    cands = []
    if c > 0:
        cands.append(FirstStep(num.cfl * h / c, "sound speed", "numerics.cfl h / c, c = numerics.c_factor U_max",
                               _speed_keys(s)))
    acc = sorted(_accelerations(s), reverse=True)
    a0 = sum(a for a, _ in acc)
    if a0 > 0:
        cands.append(FirstStep(num.force_factor * math.sqrt(h / a0), "force",
                               "numerics.force_factor sqrt(h / |a|), |a| the imposed acceleration",
                               tuple(k for a, k in acc if a >= 0.1 * a0)))
    if s.fluid.nu > 0:
        cands.append(FirstStep(num.visc_factor * h * h / s.fluid.nu, "viscosity", "numerics.visc_factor h^2 / nu",
                               ("fluid.nu",)))
    if not cands:
        return FirstStep(math.inf, "none", "", ())
    return min(cands, key=lambda f: f.dt)


def estimate_steps(s, t_end: float | None = None) -> float:
    """t_end / first_step(s).dt, capped by run.max_steps when that is set (a float: it may be huge)."""
    t_end = s.end_time if t_end is None else t_end
    dt = first_step(s).dt
    n = t_end / dt if dt > 0 else math.inf
    return min(n, float(s.run.max_steps)) if s.run.max_steps else n


def _polygon_area(points) -> float:
    """Shoelace formula |sum (x_i y_{i+1} - x_{i+1} y_i)| / 2."""
    n = len(points)
    return abs(sum(points[i][0] * points[(i + 1) % n][1] - points[(i + 1) % n][0] * points[i][1]
                   for i in range(n))) / 2


def estimate_particles(s) -> float | None:
    """The fluid particles at t = 0, area / dx^2 (None: the outline comes from a geometry builder)."""
    dx = s.numerics.dx
    if s.scene.type == "vessel":
        if s.geometry.builder or len(s.geometry.outline) < 3:
            return None
        return _polygon_area(s.geometry.outline) / dx / dx
    return (s.geometry.length / dx) * (s.channel_height / dx)


def _size_keys(s) -> str:
    if s.scene.type == "vessel":
        return "geometry.outline"
    if s.scene.type == "channel":
        return "geometry.length, geometry.height"
    return "geometry.length"


def _end_words(s) -> str:
    if s.end_time != s.run.t_end:
        return f"periodic.max_cycles = {s.periodic.max_cycles} cycles: t_end = {s.end_time:g} s"
    return f"run.t_end = {s.run.t_end:g} s"


def check_budget(s, errors: list[str]) -> None:
    """Refuse a scene above guards.max_steps_estimate or guards.max_particles_estimate (module docstring)."""
    limit = s.guards.max_steps_estimate
    n = estimate_steps(s)
    if limit and n > limit:
        f = first_step(s)
        errors.append(
            f"the run would take about {n:.3g} steps ({_end_words(s)} over a first time step of "
            f"{f.dt:.3g} s, bound by the {f.bound}: {f.formula}), above guards.max_steps_estimate = {limit:g}; "
            f"check {', '.join(f.keys)} or numerics.dx (h = numerics.h_factor dx), or raise "
            "guards.max_steps_estimate (0: no limit)")
    limit = s.guards.max_particles_estimate
    n = estimate_particles(s)
    if limit and n is not None and n > limit:
        errors.append(
            f"the scene would hold about {n:.3g} fluid particles (its area over numerics.dx^2 = "
            f"{s.numerics.dx:g}^2), above guards.max_particles_estimate = {limit:g}; check numerics.dx and "
            f"{_size_keys(s)}, or raise guards.max_particles_estimate (0: no limit)")
