"""Scenes: frozen dataclasses, TOML load/dump, dotted-key overrides and validation.

Contract
--------
* :func:`load_scene` takes a built-in scene name (a TOML file in the ``geometries`` package installed with
  hemosph, whatever the working directory holds) or a path (a file; see :func:`scene_source`), applies
  overrides given as ``{"numerics.dx": 0.025}`` (or keyword ``numerics__dx=0.025``), and returns a
  validated, frozen :class:`Scene`.  A bare name that is no built-in scene is looked up next in the user scene
  directories (``HEMOSPH_SCENE_PATH``, :func:`user_scene_dirs`), whose ``NAME.py`` files are geometry builders
  too (:func:`load_builder`).
* Every table and key is declared below; an unknown table or key is an error, and so is a value of the
  wrong type or outside its range.  The error names the dotted key and the allowed range, e.g.
  ``numerics.dx must be > 0, got -0.01``.  All problems of one scene are reported together.  Every number,
  alone or in a list (checked element by element: ``fluid.body_force[0] must be finite``), must be finite;
  an integer key takes integers only (within int64); ``scene.name`` is a plain name (no path: it names the
  run directory); ``geometry.builder`` a module of the geometries package.
* Beyond the per-key checks: cross-field checks (kernel support against the domain, openings on the
  outline, cohort keys) and the work budget of :mod:`hemosph.config.budget` (estimated steps and
  particles against ``guards.max_steps_estimate`` and ``guards.max_particles_estimate``), so that a scene
  that would run for days is refused before it starts.
* :func:`dump_scene` writes the resolved scene (every key, defaults included) as TOML; loading that
  text gives back an equal scene.  A copy is saved with every run.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import math
import numbers
import os
import sys
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from hemosph.config import budget
from hemosph.config import formulations as F

SCENE_TYPES = ("cavity", "channel", "vessel")


class SceneError(ValueError):
    """A scene that cannot be run; the message lists every offending dotted key."""


def _f(default, *, gt=None, ge=None, le=None, lt=None, choices=None, doc="", length=None, points=False,
       shape=False, shapes=False, plain_name=False, module=False):
    """A scene key: its default (which fixes its type), range, choices, meaning and shape.

    ``gt``/``ge``/``lt``/``le``: bounds of a number; ``choices``: the allowed strings; ``length``: of a list of
    numbers; ``points``: a list of [x, y]; ``shape``: a box or polygon; ``shapes``: named shapes;
    ``plain_name``: a name that becomes a directory name (no path); ``module``: a module of the geometries
    package (or empty).  Every number, alone or in a list, must be finite; an integer key takes integers only.
    """
    meta = dict(gt=gt, ge=ge, le=le, lt=lt, choices=choices, doc=doc, length=length, points=points, shape=shape,
                shapes=shapes, plain_name=plain_name, module=module)
    if isinstance(default, list | tuple):
        return field(default_factory=lambda d=tuple(default): d, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SceneInfo:
    name: str = _f("unnamed", plain_name=True, doc="scene name (a plain name: the default run directory is "
                                                     "runs/NAME)")
    type: str = _f("cavity", choices=SCENE_TYPES, doc="which builder makes the particles")
    description: str = _f("", doc="free text")


@dataclass(frozen=True)
class Geometry:
    length: float = _f(1.0, gt=0, doc="cavity side L, or channel length (periodic in x), m")
    height: float = _f(0.0, ge=0, doc="channel height, m (channel scenes; 0 = same as length)")
    outline: tuple = _f((), points=True, doc="closed outline of the fluid region [[x, y], ...], m (vessel)")
    builder: str = _f("", module=True,
                      doc="module in the geometries package whose build_outline() makes the outline (vessel)")


@dataclass(frozen=True)
class Lid:
    u: float = _f(1.0, doc="lid velocity along +x, m/s (cavity)")


@dataclass(frozen=True)
class Walls:
    top_u: float = _f(0.0, doc="velocity of the top wall along +x, m/s (channel: Couette when != 0)")
    bottom_u: float = _f(0.0, doc="velocity of the bottom wall along +x, m/s (channel)")


@dataclass(frozen=True)
class Fluid:
    rho0: float = _f(1.0, gt=0, doc="reference density, kg/m^3")
    nu: float = _f(1e-3, ge=0, doc="kinematic viscosity, m^2/s")
    body_force: tuple = _f((0.0, 0.0), length=2, doc="body acceleration (gx, gy), m/s^2")
    force_amplitude: float = _f(0.0, doc="oscillating body acceleration along x: A cos(2 pi f t), m/s^2")
    force_frequency: float = _f(0.0, ge=0, doc="frequency f of the oscillating body acceleration, Hz")


@dataclass(frozen=True)
class Inlet:
    segment: tuple = _f((), points=True, doc="the opening [[x0, y0], [x1, y1]], m; fluid enters on its inner side")
    profile: str = _f("uniform", choices=("uniform", "parabolic"), doc="velocity profile across the opening")
    waveform: str = _f("constant", choices=("constant", "parabolic", "table"),
                       doc="U(t): constant u_peak; parabolic pulse u_peak (1 - ((t' - T/2)/(T/2))^2); table")
    u_peak: float = _f(0.0, ge=0, doc="peak (or constant) mean inflow speed, m/s")
    period: float = _f(0.0, ge=0, doc="cycle length T, s (0: not periodic)")
    t_table: tuple = _f((), doc="times of the waveform table within one cycle, s")
    u_table: tuple = _f((), doc="mean inflow speeds of the waveform table, m/s")
    ramp: float = _f(0.0, ge=0, doc="smooth start: U multiplied by (1 - cos(pi t / ramp))/2 for t < ramp, s")


@dataclass(frozen=True)
class Outlet:
    segment: tuple = _f((), points=True, doc="the opening [[x0, y0], [x1, y1]], m")
    pressure: float = _f(0.0, doc="gauge pressure held in the outlet buffer, Pa")
    inflow: str = _f("static", choices=("static", "total"),
                     doc="where fluid comes back in through the outlet: static (the buffer holds the static "
                         "pressure p_out) or total (it holds the total pressure, static p_out - rho0 u_n^2 / 2 "
                         "with u_n the column's inward speed, as OpenFOAM's totalPressure; hemosph.run.openbc)")


@dataclass(frozen=True)
class Motion:
    """A beating chamber (vessel scenes): the walls below the base follow a prescribed contraction over a
    cardiac cycle and the openings are valves (:mod:`hemosph.config.cardiac`,
    :class:`hemosph.physics.motion.LVContraction`)."""

    law: str = _f("none", choices=("none", "lv"),
                  doc="none: rigid walls, openings always open; lv: the left-ventricle contraction about the "
                      "apex with the base fixed, the inlet a mitral valve open in diastole (its speed the "
                      "chamber's area rate over its width), the outlet an aortic valve open in ejection")
    period: float = _f(0.8, gt=0, doc="cardiac cycle T, s (the six phase durations must add up to it)")
    settle: float = _f(0.1, ge=0, doc="rest before the first cycle (walls still, valves shut), in which the "
                                      "fluid relaxes from its initial lattice, s")
    ivc: float = _f(0.04, gt=0, doc="isovolumic contraction, s (the cycle starts here, at end diastole)")
    ejection: float = _f(0.26, gt=0, doc="ejection (aortic valve open), s")
    ivr: float = _f(0.08, gt=0, doc="isovolumic relaxation, s")
    e_wave: float = _f(0.18, gt=0, doc="early (E) filling, s")
    diastasis: float = _f(0.14, gt=0, doc="diastasis (mitral open, no flow), s")
    a_wave: float = _f(0.10, gt=0, doc="atrial (A) filling, s")
    e_fraction: float = _f(0.7, gt=0, lt=1, doc="fraction of the filling area that enters in the E wave")
    ejection_fraction: float = _f(0.39, gt=0, lt=0.8,
                                  doc="area fraction ejected per beat, (A_ED - A_ES) / A_ED (2-D)")
    long_axis: float = _f(0.15, ge=0, lt=0.5, doc="long-axis shortening at end systole (apex towards the base)")
    taper: float = _f(0.02, gt=0, doc="depth below the base over which the short-axis shortening grows from "
                                      "0 (the annulus keeps its width) to its full value, m")
    axis_x: float = _f(0.0, doc="x of the long axis, about which the short axis shortens, m")


@dataclass(frozen=True)
class Numerics:
    dx: float = _f(0.0125, gt=0, doc="initial particle spacing, m")
    kernel: str = _f("quartic", choices=F.choices("numerics.kernel"), doc="smoothing kernel")
    h_factor: float = _f(1.25, gt=0, le=4, doc="h / dx")
    c_factor: float = _f(10.0, gt=0, doc="sound speed c / U_max")
    u_max: float = _f(0.0, ge=0, doc="expected maximum speed, m/s (0: from the scene)")
    cfl: float = _f(0.25, gt=0, doc="dt <= cfl * h / c")
    force_factor: float = _f(0.25, gt=0, doc="dt <= force_factor * sqrt(h / |a|max)")
    visc_factor: float = _f(0.125, gt=0, doc="dt <= visc_factor * h^2 / nu")
    eos: str = _f("relative", choices=F.choices("numerics.eos"),
                  doc="absolute: P = c^2 rho (the paper); relative: P = c^2 (rho - rho0) + p_b")
    background_pressure: float = _f(0.0, doc="p_b of the relative EOS, Pa")
    tensile_control: str = _f("none", choices=F.choices("numerics.tensile_control"),
                              doc="tensile instability control: none, or sun2017 (Sun et al. 2017: a fluid "
                                  "particle at negative pressure takes P_b - P_a in its pressure force, so "
                                  "that no background pressure is needed against clumping; hemosph.physics.rates)")
    integrator: str = _f("pc", choices=F.choices("numerics.integrator"),
                         doc="time integration: pc, the paper's predictor-corrector (two rates evaluations per "
                             "step), or kdk, kick-drift-kick velocity Verlet (one evaluation per step, the rates "
                             "of the step's end reused at the next step's start; scenes without open "
                             "boundaries; hemosph.physics.integrate)")
    pair_loop: str = _f("symmetric", choices=F.choices("numerics.pair_loop"),
                        doc="the rates pass: symmetric (every pair evaluated once and added to both particles, "
                            "hemosph.physics.rates_symmetric; 1.4-1.5x faster) or gather (every pair evaluated from "
                            "both sides, hemosph.physics.rates); the same equations, results equal to round-off")
    alpha: float = _f(0.0, ge=0, le=1, doc="Monaghan artificial viscosity alpha (0: none, the paper)")
    wall: str = _f("morris", choices=F.choices("numerics.wall"),
                   doc="wall treatment: morris (the paper: extrapolated ghost velocity along the wall normal, "
                       "Morris et al. 1997) or adami (dummy particles with Shepard-extrapolated pressure and "
                       "velocity 2 v_w - v~, Adami, Hu & Adams 2012; no normals needed)")
    wall_pressure: str = _f("auto", choices=("auto", "continuity", "extrapolated"),
                            doc="wall/ghost pressure: continuity equation (Morris 1997) or extrapolated "
                                "from the fluid (Adami et al. 2012); auto: continuity for morris, "
                                "extrapolated for adami (which requires it)")
    density_diffusion: str = _f("none", choices=F.choices("numerics.density_diffusion"),
                                doc="delta-SPH density diffusion in the continuity equation: none (the paper), "
                                    "molteni (Molteni & Colagrossi 2009) or fourtakas (Fourtakas et al. 2019: "
                                    "dynamic density only; equal to molteni without a body force)")
    delta: float = _f(0.1, ge=0, le=1, doc="delta of the density diffusion (used only when density_diffusion "
                                           "is not none)")
    shifting: str = _f("none", choices=F.choices("numerics.shifting"),
                       doc="particle shifting after each step: none (the paper) or fickian (Lind et al. 2012, "
                           "D = A h |v| dt, Skillen et al. 2013; hemosph.physics.shifting): regularises the particles, "
                           "at the price of paths that are no longer exactly material")
    shift_coefficient: float = _f(2.0, gt=0, le=10, doc="A of the Fickian shifting D = A h |v| dt (used only "
                                                         "when shifting is not none)")
    shift_max: float = _f(0.1, gt=0, le=1, doc="cap of one step's shift, in units of dx")
    shift_velocity: str = _f("none", choices=F.choices("numerics.shift_velocity"),
                             doc="velocity of a shifted particle: none (kept as it was) or taylor (v += (d . grad) v "
                                 "with the corrected velocity gradient, exact for a linear field; "
                                 "hemosph.physics.shifting); taylor needs numerics.shifting")
    wall_layers: int = _f(3, ge=1, le=8, doc="ghost layers outside each wall")
    beta_max: float = _f(1.5, ge=1, doc="cap of Morris' extrapolation factor beta")
    neighbors: str = _f("cell_list", choices=("cell_list", "all_pairs"), doc="neighbour search")
    skin_factor: float = _f(0.1, ge=0, le=1, doc="Verlet skin as a fraction of the kernel support")
    reorder_every: int = _f(20, ge=0, doc="reorder particles by cell every N neighbour builds (0: never)")
    threads: int = _f(0, ge=0, doc="worker threads (0: numba's default; at most NUMBA_NUM_THREADS, checked "
                                   "when the run starts)")


@dataclass(frozen=True)
class Run:
    t_end: float = _f(1.0, gt=0, doc="simulated end time, s")
    max_steps: int = _f(0, ge=0, doc="stop after this many steps (0: no limit)")


@dataclass(frozen=True)
class Periodic:
    """The periodic-state criterion of a cyclic scene (:mod:`hemosph.run.periodic`): with ``max_cycles`` > 0
    the run compares each cycle with the one before over ``region`` and stops at the end of the first cycle
    (from ``min_cycles`` on) whose every metric passes, or after ``max_cycles`` cycles; each cycle's metrics
    and their noise floors go to the store's ``periodic`` table."""

    max_cycles: int = _f(0, ge=0, doc="run at most this many cycles after the cycle origin, stopping at the end of "
                                      "the first periodic one (0: off, the run ends at run.t_end)")
    min_cycles: int = _f(3, ge=2, doc="cycles run at the least before the periodic state can be declared")
    field_tol: float = _f(0.05, gt=0, lt=1,
                          doc="largest space-time RMS difference of the binned velocity of two consecutive "
                              "cycles at equal phases, over the RMS speed")
    integral_tol: float = _f(0.02, gt=0, lt=1,
                             doc="largest relative change of the cycle means of the kinetic energy and of the "
                                 "positive and negative circulations")
    centre_tol: float = _f(3.0, gt=0, doc="largest median shift of the main vortex's centre at equal phases, in dx")
    noise_factor: float = _f(2.0, ge=0,
                             doc="a metric also passes when it is at most this many times its noise floor "
                                 "(measured from the even- and odd-id particles as two independent estimates)")
    grid: float = _f(3.0, ge=1, doc="cell size of the binned velocity field, in dx")
    region: tuple = _f((), shape=True, doc="the chamber the criterion looks at (not the tracts): a box [xmin, xmax, "
                                           "ymin, ymax] or a polygon [[x, y], ...], m; empty: every fluid particle")


@dataclass(frozen=True)
class Output:
    frame_interval: float = _f(1.0, gt=0, doc="simulated time between full snapshots, s")
    globals_interval: float = _f(0.1, gt=0, doc="simulated time between rows of globals, s")
    checkpoint_interval: float = _f(0.0, ge=0, doc="simulated time between checkpoints, s (0: frames only)")
    progress: bool = _f(True, doc="show a progress bar")


@dataclass(frozen=True)
class Guards:
    check_every: int = _f(10, ge=1, doc="steps between guard checks")
    max_density_variation: float = _f(0.2, gt=0, doc="stop when max |rho - rho0|/rho0 exceeds this")
    penetration: bool = _f(True, doc="stop when a fluid particle leaves the fluid region")
    min_pair_distance: float = _f(0.0, ge=0, lt=1,
                                  doc="stop when two fluid particles come closer than this many numerics.dx "
                                      "(clumping; 0: off, the default, since accurate cavity runs at Re = 1000 "
                                      "already bring pairs to 0.01-0.04 dx, validation/cavity); checked from "
                                      "the neighbour list every check_every steps")
    max_steps_estimate: float = _f(2e7, ge=0,
                                   doc="refuse a scene whose estimated number of steps (run.t_end over the first "
                                       "time step, or run.max_steps when smaller) exceeds this (0: no limit; "
                                       "hemosph.config.budget)")
    max_particles_estimate: float = _f(1e8, ge=0,
                                       doc="refuse a scene whose estimated number of fluid particles (its area over "
                                           "numerics.dx^2) exceeds this (0: no limit; hemosph.config.budget)")


@dataclass(frozen=True)
class Tracking:
    """Which particles the samples table follows (a cohort), how often, and the regions whose crossings
    become events.

    ``select``:

    * ``none``: nothing tracked -- no samples, and the solver skips the shear history altogether;
    * ``all``: every fluid particle;
    * ``entered``: the particles that enter the fluid through an inlet at a time t0 <= t <= t1 of
      ``window = [t0, t1]`` (no window: at any time), each followed from its entry on (re-entry through
      an outlet in reverse flow does not enrol a particle);
    * ``region``: the particles seeded in ``region``: with ``region_at = "start"`` the fluid particles
      inside it at t = 0, with ``region_at = "entry"`` those that enter through an inlet at a point inside
      it (at a time within ``window``, if one is given);
    * ``random``: ``n`` of the fluid particles present at t = 0 (only those inside ``region``, if one is
      given), drawn without replacement by ``numpy.random.default_rng(seed)`` from their sorted ids.

    A tracked particle stays tracked for the rest of the run (ids are never reused); it is sampled, every
    ``interval`` of simulated time (independent of the step), while it is fluid.  A shape -- ``region``
    and each of ``regions`` -- is a box ``[xmin, xmax, ymin, ymax]`` (inside: xmin <= x <= xmax and
    ymin <= y <= ymax) or a polygon ``[[x, y], ...]`` of at least 3 points (the even-odd test of
    :func:`hemosph.setup.polygons.points_in_polygon`).  ``regions = {name = shape, ...}``: for every tracked
    particle, the step at which it comes to lie inside a named region (or is inside it when first tracked,
    e.g. at t = 0) gives an event ``region_entered``, and the step at which it no longer does (or leaves
    the fluid while inside) ``region_left``, with id, t, x, y, step and ``region`` (the name) in the events
    table.

    ``paths``: what the samples of a tracked id describe.  ``particles`` (the default): the SPH particle of
    that id.  ``tracers``: a massless tracer born at the particle's position when it becomes tracked and
    advected through the SPH-interpolated velocity (linear MLS, second-order Adams-Bashforth), its tau, age and dose
    integrated along its own path (:mod:`hemosph.run.tracers`); a material path to a bound measured in
    validation/material_paths/summary.md.
    """

    select: str = _f("none", choices=("none", "all", "entered", "region", "random"),
                     doc="which particles the samples table follows: none, all fluid particles, or a cohort "
                         "(entered: entering through an inlet within window; region: seeded in region; "
                         "random: n particles present at t = 0)")
    interval: float = _f(0.01, gt=0, doc="simulated time between samples of tracked particles, s")
    thresholds: tuple = _f((10.0, 150.0), length=2, doc="shear-stress thresholds for time-above, Pa")
    window: tuple = _f((), doc="[t0, t1]: entry times that enrol a particle (select = entered, or region with "
                              "region_at = entry), s; empty: any time")
    region: tuple = _f((), shape=True, doc="the seeding region of select = region (or the pool of select = "
                                           "random): a box [xmin, xmax, ymin, ymax] or a polygon [[x, y], ...], m")
    region_at: str = _f("start", choices=("start", "entry"),
                        doc="select = region: particles inside the region at t = 0 (start), or entering "
                            "through an inlet at a point inside it (entry)")
    n: int = _f(0, ge=0, doc="select = random: how many fluid particles present at t = 0 to follow")
    seed: int = _f(0, ge=0, doc="select = random: seed of numpy's default_rng for the draw")
    regions: tuple = _f((), shapes=True, doc="named regions {name = box or polygon, ...}: crossings by tracked "
                                             "particles become region_entered / region_left events")
    tracer_velocity: str = _f("transport", choices=("transport", "fluid"),
                              doc="paths = tracers: the field the tracers move through, the particles' transport "
                                  "velocity over each step (transport: their displacement / dt, shifting included) "
                                  "or the particles' velocity u (fluid)")
    paths: str = _f("particles", choices=("particles", "tracers"),
                    doc="what the samples of a tracked id follow: the SPH particle (particles) or a massless "
                        "tracer advected through the interpolated velocity from where the particle was when "
                        "first tracked (tracers: material paths)")


@dataclass(frozen=True)
class Scene:
    scene: SceneInfo = field(default_factory=SceneInfo)
    geometry: Geometry = field(default_factory=Geometry)
    lid: Lid = field(default_factory=Lid)
    walls: Walls = field(default_factory=Walls)
    inlet: Inlet = field(default_factory=Inlet)
    outlet: Outlet = field(default_factory=Outlet)
    motion: Motion = field(default_factory=Motion)
    fluid: Fluid = field(default_factory=Fluid)
    numerics: Numerics = field(default_factory=Numerics)
    run: Run = field(default_factory=Run)
    periodic: Periodic = field(default_factory=Periodic)
    output: Output = field(default_factory=Output)
    guards: Guards = field(default_factory=Guards)
    tracking: Tracking = field(default_factory=Tracking)

    # --- derived quantities -------------------------------------------------------------------
    @property
    def h(self) -> float:
        """Smoothing length h = h_factor * dx, m."""
        return self.numerics.h_factor * self.numerics.dx

    @property
    def u_max(self) -> float:
        """The expected maximum speed used for c: numerics.u_max, else the fastest boundary."""
        if self.numerics.u_max > 0:
            return self.numerics.u_max
        if self.scene.type == "cavity":
            return abs(self.lid.u)
        if self.scene.type == "vessel":
            peak = max([self.inlet.u_peak, *map(abs, self.inlet.u_table)])
            return peak * (1.5 if self.inlet.profile == "parabolic" else 1.0)
        g = math.hypot(*self.fluid.body_force)
        height = self.channel_height
        # Poiseuille peak g H^2 / (8 nu) for a body-force-driven channel
        try:
            u_pois = g * height**2 / (8 * self.fluid.nu) if self.fluid.nu > 0 else 0.0
        except OverflowError:  # an absurd height: the step budget (hemosph.config.budget) refuses the scene
            u_pois = math.inf
        return max(abs(self.walls.top_u), abs(self.walls.bottom_u), u_pois)

    @property
    def c(self) -> float:
        """Artificial sound speed c = c_factor * U_max, m/s."""
        return self.numerics.c_factor * self.u_max

    @property
    def cycle(self) -> tuple[float, float]:
        """(t0, T): the cycle origin and period of a cyclic scene -- a beating chamber's ``motion.settle`` and
        ``motion.period``, a vessel's 0 and ``inlet.period`` -- with T = 0 when the scene has no cycle."""
        if self.motion.law != "none":
            return float(self.motion.settle), float(self.motion.period)
        return 0.0, float(self.inlet.period) if self.scene.type == "vessel" else 0.0

    @property
    def end_time(self) -> float:
        """The run's default end: t0 + periodic.max_cycles T with the periodic-state criterion on (the run may
        stop sooner), else run.t_end, s."""
        t0, T = self.cycle
        return t0 + self.periodic.max_cycles * T if self.periodic.max_cycles and T > 0 else self.run.t_end

    @property
    def channel_height(self) -> float:
        return self.geometry.height if self.geometry.height > 0 else self.geometry.length

    def replace(self, **dotted) -> Scene:
        """A copy with dotted overrides applied and validated: ``scene.replace(**{"numerics.dx": 0.02})`` or
        ``scene.replace(numerics__dx=0.02)`` (a keyword's ``__`` stands for the dot)."""
        dotted = {k if "." in k else k.replace("__", "."): v for k, v in dotted.items()}
        return from_dict(apply_overrides(to_dict(self), dotted))


_TABLES = {f.name: f.type for f in fields(Scene)}


def _table_classes() -> dict[str, type]:
    return {
        "scene": SceneInfo, "geometry": Geometry, "lid": Lid, "walls": Walls, "inlet": Inlet, "outlet": Outlet,
        "motion": Motion, "fluid": Fluid,
        "numerics": Numerics, "run": Run, "periodic": Periodic, "output": Output, "guards": Guards,
        "tracking": Tracking,
    }


INT_MAX = 2**63 - 1  # integer keys are stored in int64 (numpy, numba)


def _is_number(val: Any) -> bool:
    """A real number (int, float, numpy scalar), not a bool."""
    return isinstance(val, numbers.Real) and not isinstance(val, bool)


def _to_float(val: Any) -> float:
    """float(val), inf for an int beyond the float range."""
    try:
        return float(val)
    except OverflowError:
        return math.inf


def _number(key: str, val: Any, errors: list[str]) -> float | None:
    """A finite float, or None after reporting why not."""
    if not _is_number(val):
        errors.append(f"{key} must be a number, got {val!r}")
        return None
    x = _to_float(val)
    if not math.isfinite(x):
        errors.append(f"{key} must be finite, got {val!r}")
        return None
    return x


def _integer(key: str, val: Any, errors: list[str]) -> int | None:
    """An integer (a whole float such as 3.0 too) within int64, or None after reporting why not."""
    if isinstance(val, numbers.Integral) and not isinstance(val, bool):
        n = int(val)
    elif _is_number(val) and math.isfinite(_to_float(val)) and _to_float(val).is_integer():
        n = int(val)
    else:
        errors.append(f"{key} must be an integer, got {val!r}")
        return None
    if abs(n) > INT_MAX:
        errors.append(f"{key} must be a 64-bit integer (|n| <= 2**63 - 1), got {n}")
        return None
    return n


def _numbers(key: str, val: Any, errors: list[str], length: int | None = None) -> Any:
    """A list of finite numbers -> tuple of floats, element by element."""
    if not isinstance(val, list | tuple) or (length and len(val) != length):
        errors.append(f"{key} must be a list of {length or 'any number of'} numbers, got {val!r}")
        return val
    n_err = len(errors)
    out = tuple(_number(f"{key}[{i}]", v, errors) for i, v in enumerate(val))
    return val if len(errors) > n_err else out


def _points(key: str, val: Any, errors: list[str]) -> Any:
    """A list of [x, y] points of finite numbers -> tuple of (x, y) float pairs."""
    if not isinstance(val, list | tuple) or any(not isinstance(pt, list | tuple) or len(pt) != 2 for pt in val):
        errors.append(f"{key} must be a list of [x, y] points, got {val!r}")
        return val
    n_err = len(errors)
    out = tuple((_number(f"{key}[{i}][0]", pt[0], errors), _number(f"{key}[{i}][1]", pt[1], errors))
                for i, pt in enumerate(val))
    return val if len(errors) > n_err else out


#: characters a plain name may not hold: path separators, a drive colon, control characters
_NOT_IN_NAMES = set("/\\:") | {chr(c) for c in range(32)} | {chr(127)}


def plain_name_problem(val: str) -> str | None:
    """Why ``val`` cannot be a plain name (one directory name, no path), or None when it can."""
    if not val.strip():
        return "must not be empty"
    if val in (".", "..") or val != val.strip():
        return "must be a plain name (not . or .., no leading or trailing blanks)"
    bad = sorted(set(val) & _NOT_IN_NAMES)
    if bad:
        return f"must be a plain name without path separators or control characters (has {''.join(bad)!r})"
    return None


def geometry_modules() -> list[str]:
    """The geometry builders (candidates for geometry.builder): the modules of the geometries package, then
    those of the user scene directories (:func:`user_scene_dirs`)."""
    builtin = sorted(p.name[:-3] for p in _geometries_files().iterdir()
                     if p.name.endswith(".py") and not p.name.startswith("_"))
    return builtin + sorted(set(_user_files(".py")) - set(builtin))


#: the environment variable naming user scene directories (os.pathsep-separated; ``hemosph --scene-dir DIR``)
SCENE_PATH_ENV = "HEMOSPH_SCENE_PATH"


def user_scene_dirs() -> list[Path]:
    """The user scene directories of ``HEMOSPH_SCENE_PATH`` (``hemosph --scene-dir DIR`` prepends to it), in order;
    SceneError naming one that is not a directory.  Each holds ``NAME.toml`` scenes and ``NAME.py`` geometry
    builders (a ``build_outline()`` function, as the geometries package's): registered by the user who sets the
    variable, never by a scene file, so a scene names a builder but cannot bring its code."""
    out = []
    for part in filter(None, os.environ.get(SCENE_PATH_ENV, "").split(os.pathsep)):
        d = Path(part).expanduser()
        if not d.is_dir():
            raise SceneError(f"{SCENE_PATH_ENV} names {part!r}, which is not a directory")
        out.append(d)
    return out


def _user_files(suffix: str) -> dict[str, Path]:
    """name -> file of the user scene directories' ``*{suffix}`` files (the first directory that has a name
    wins); names are plain names (no leading underscore)."""
    found: dict[str, Path] = {}
    for d in user_scene_dirs():
        for f in sorted(d.iterdir()):
            name = f.name[: -len(suffix)]
            if f.is_file() and f.name.endswith(suffix) and name and not name.startswith("_") \
                    and plain_name_problem(name) is None:
                found.setdefault(name, f)
    return found


def user_scene_names() -> dict[str, Path]:
    """The user scenes (name -> TOML file), without those a built-in scene of the same name shadows."""
    builtin = set(builtin_names())
    return {n: f for n, f in _user_files(".toml").items() if n not in builtin}


def load_builder(name: str):
    """The geometry builder module ``name``: ``geometries.NAME`` when the package has it, else ``NAME.py`` of a
    user scene directory (imported from that file); SceneError when neither exists."""
    builtin = _geometries_files() / f"{name}.py"
    if builtin.is_file():
        _geometries_package()
        return importlib.import_module(f"geometries.{name}")
    f = _user_files(".py").get(name)
    if f is None:
        raise SceneError(f"geometry.builder = {name!r}: no such builder in the geometries package or the user "
                         f"scene directories ({SCENE_PATH_ENV}); known: {', '.join(geometry_modules())}")
    mod_name = f"hemosph_user_geometry.{name}"
    spec = importlib.util.spec_from_file_location(mod_name, f)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = mod
    spec.loader.exec_module(mod)
    return mod


def _check_value(key: str, f: dataclasses.Field, val: Any, errors: list[str]) -> Any:
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    meta = f.metadata
    if isinstance(default, bool):
        if not isinstance(val, bool):
            errors.append(f"{key} must be true or false, got {val!r}")
        return val
    if isinstance(default, int):
        n = _integer(key, val, errors)
        if n is None:
            return val
        val = n
    elif isinstance(default, float):
        x = _number(key, val, errors)
        if x is None:
            return val
        val = x
    elif isinstance(default, str):
        if not isinstance(val, str):
            errors.append(f"{key} must be a string, got {val!r}")
            return val
        if meta.get("plain_name") and (why := plain_name_problem(val)):
            errors.append(f"{key} {why}, got {val!r}")
            return val
        if meta.get("module") and val and val not in geometry_modules():
            errors.append(f"{key} must be a module of the geometries package or of a user scene directory "
                          f"({SCENE_PATH_ENV}; known: {', '.join(geometry_modules())}) or empty, got {val!r}")
            return val
    elif meta.get("shape"):
        return _check_shape(key, val, errors)
    elif meta.get("shapes"):
        return _check_shapes(key, val, errors)
    elif meta.get("points"):
        return _points(key, val, errors)
    elif isinstance(default, tuple):
        return _numbers(key, val, errors, meta.get("length"))
    for op, bound, txt in (("gt", meta["gt"], ">"), ("ge", meta["ge"], ">="),
                           ("lt", meta["lt"], "<"), ("le", meta["le"], "<=")):
        if bound is None:
            continue
        ok = {"gt": val > bound, "ge": val >= bound, "lt": val < bound, "le": val <= bound}[op]
        if not ok:
            errors.append(f"{key} must be {txt} {bound:g}, got {val!r}")
    if meta["choices"] and val not in meta["choices"]:
        errors.append(f"{key} must be one of {', '.join(meta['choices'])}; got {val!r}")
    return val


def _check_shape(key: str, val: Any, errors: list[str]) -> Any:
    """A box [xmin, xmax, ymin, ymax] -> 4 floats, a polygon [[x, y], ...] -> points; [] -> () (none)."""
    bad = f"{key} must be a box [xmin, xmax, ymin, ymax] or a polygon [[x, y], ...] of at least 3 points, got {val!r}"
    if not isinstance(val, list | tuple):
        errors.append(bad)
        return val
    if not val:
        return ()
    if all(_is_number(c) for c in val):
        box = tuple(map(_to_float, val))
        if len(box) != 4 or not all(map(math.isfinite, box)):
            errors.append(bad)
        elif box[1] <= box[0] or box[3] <= box[2]:
            errors.append(f"{key} = {list(box)}: a box [xmin, xmax, ymin, ymax] needs xmin < xmax and ymin < ymax")
        return box
    if len(val) < 3 or not all(isinstance(pt, list | tuple) and len(pt) == 2 and all(map(_is_number, pt))
                               for pt in val):
        errors.append(bad)
        return val
    pts = tuple((_to_float(pt[0]), _to_float(pt[1])) for pt in val)
    if not all(math.isfinite(c) for pt in pts for c in pt):
        errors.append(bad)
        return val
    return pts


def _check_shapes(key: str, val: Any, errors: list[str]) -> Any:
    """{name: shape} (or ((name, shape), ...)) -> ((name, shape), ...) in the given order."""
    items = val.items() if isinstance(val, dict) else val
    try:
        items = [(k, s) for k, s in items]
    except (TypeError, ValueError):
        errors.append(f"{key} must be a table {{name = [xmin, xmax, ymin, ymax] or [[x, y], ...], ...}}, got {val!r}")
        return val
    out = []
    for name, shape in items:
        if not isinstance(name, str) or not name:
            errors.append(f"{key}: region names must be non-empty strings, got {name!r}")
            continue
        shape = _check_shape(f"{key}.{name}", shape, errors)
        if shape == ():
            errors.append(f"{key}.{name} is empty; give a box [xmin, xmax, ymin, ymax] or a polygon")
        out.append((name, shape))
    if len({k for k, _ in out}) != len(out):
        errors.append(f"{key}: region names must be unique, got {[k for k, _ in out]}")
    return tuple(out)


def _check_tracking(s: Scene, errors: list[str]) -> None:
    """Cohort keys that contradict tracking.select, or that it lacks."""
    tr = s.tracking
    entry = tr.select == "entered" or (tr.select == "region" and tr.region_at == "entry")
    if tr.window:
        if len(tr.window) != 2:
            errors.append(f"tracking.window must be [t0, t1] (s), got {list(tr.window)}")
        elif not 0 <= tr.window[0] < tr.window[1]:
            errors.append(f"tracking.window = {list(tr.window)} needs 0 <= t0 < t1")
        if not entry:
            errors.append("tracking.window applies only to tracking.select = entered, or region with "
                          f"tracking.region_at = entry; got tracking.select = {tr.select}")
    if tr.select == "region" and not tr.region:
        errors.append("tracking.select = region needs tracking.region: a box [xmin, xmax, ymin, ymax] or a "
                      "polygon [[x, y], ...]")
    if tr.region and tr.select not in ("region", "random"):
        errors.append(f"tracking.region applies only to tracking.select = region or random; got {tr.select}")
    if tr.region_at != "start" and tr.select != "region":
        errors.append(f"tracking.region_at applies only to tracking.select = region; got {tr.select}")
    if tr.select == "random" and tr.n < 1:
        errors.append("tracking.select = random needs tracking.n >= 1 (how many particles to follow)")
    if tr.n and tr.select != "random":
        errors.append(f"tracking.n applies only to tracking.select = random; got {tr.select}")
    if tr.regions and tr.select == "none":
        errors.append("tracking.regions reports crossings by tracked particles; set tracking.select (e.g. all)")
    if tr.paths == "tracers" and tr.select == "none":
        errors.append("tracking.paths = tracers follows the tracked particles' paths; set tracking.select (e.g. all)")
    if tr.tracer_velocity != "transport" and tr.paths != "tracers":
        errors.append(f"tracking.tracer_velocity applies only to tracking.paths = tracers; got {tr.paths}")


def from_dict(data: dict) -> Scene:
    """Build and validate a Scene from nested tables; raise SceneError listing every problem."""
    errors: list[str] = []
    classes = _table_classes()
    tables = {}
    for tname, tval in data.items():
        if tname not in classes:
            errors.append(f"unknown table [{tname}]; known: {', '.join(classes)}")
            continue
        if not isinstance(tval, dict):
            errors.append(f"[{tname}] must be a table, got {tval!r}")
            continue
        cls = classes[tname]
        known = {f.name: f for f in fields(cls)}
        kw = {}
        for k, v in tval.items():
            if k not in known:
                errors.append(f"unknown key {tname}.{k}; known in [{tname}]: {', '.join(known)}")
                continue
            kw[k] = _check_value(f"{tname}.{k}", known[k], v, errors)
        if not errors:
            tables[tname] = cls(**kw)
    if errors:
        raise SceneError("invalid scene:\n  " + "\n  ".join(errors))
    scene = Scene(**tables)
    _check_scene(scene)
    return scene


def _check_scene(s: Scene) -> None:
    """Cross-field checks: the domain must hold the kernel support, the step must be positive, ..."""
    errors = []
    _check_tracking(s, errors)
    _check_periodic(s, errors)
    if s.numerics.shift_velocity != "none" and s.numerics.shifting == "none":
        errors.append(f"numerics.shift_velocity = {s.numerics.shift_velocity} corrects the velocity of shifted "
                      "particles: it needs numerics.shifting (fickian)")
    try:  # a wall treatment that works with one wall pressure only (its record says which)
        F.wall_pressure(s.numerics.wall, s.numerics.wall_pressure)
    except ValueError as e:
        errors.append(str(e))
    support = F.kernel(s.numerics.kernel).support(s.h)
    if s.scene.type == "vessel":
        if s.numerics.integrator == "kdk":
            errors.append("numerics.integrator = kdk supports scenes without open boundaries (cavity, channel, "
                          "duct): its rates are reused across steps, and the inlet and outlet change the "
                          "particle set between them; use pc")
        _check_vessel(s, support, errors)
        if not errors:
            budget.check_budget(s, errors)
        if errors:
            raise SceneError("invalid scene:\n  " + "\n  ".join(errors))
        return
    size = min(s.geometry.length, s.channel_height)
    if size < 2 * support:
        errors.append(
            f"geometry.length (or height) = {size:g} m is smaller than two kernel supports "
            f"(2 x {support:g} m for numerics.dx = {s.numerics.dx:g}); refine numerics.dx"
        )
    n_cells = size / s.numerics.dx
    if abs(n_cells - round(n_cells)) > 1e-6 * max(1.0, n_cells):
        errors.append(
            f"numerics.dx = {s.numerics.dx:g} must divide the domain size {size:g} m into a whole number "
            f"of spacings (got {n_cells:.4f})"
        )
    if s.u_max <= 0:
        errors.append("numerics.u_max must be > 0 when the scene has no moving wall or body force")
    if not errors:
        budget.check_budget(s, errors)
    if errors:
        raise SceneError("invalid scene:\n  " + "\n  ".join(errors))


def _check_vessel(s: Scene, support: float, errors: list[str]) -> None:
    g, inl, out = s.geometry, s.inlet, s.outlet
    if not g.outline and not g.builder:
        errors.append("geometry.outline (or geometry.builder) is required for a vessel scene")
    if g.outline:
        if len(g.outline) < 3:
            errors.append(f"geometry.outline needs at least 3 points, got {len(g.outline)}")
        else:
            xs = [p[0] for p in g.outline]
            ys = [p[1] for p in g.outline]
            size = min(max(xs) - min(xs), max(ys) - min(ys))
            if size < 2 * support:
                errors.append(f"geometry.outline spans {size:g} m, less than two kernel supports (2 x {support:g} m "
                              f"for numerics.dx = {s.numerics.dx:g}); refine numerics.dx")
    for name, seg in (("inlet.segment", inl.segment), ("outlet.segment", out.segment)):
        if not seg and not g.builder:
            errors.append(f"{name} is required for a vessel scene with geometry.outline: two points "
                          "[[x0, y0], [x1, y1]], an edge of the outline (or give geometry.builder)")
        elif seg and len(seg) != 2:
            errors.append(f"{name} must be two points [[x0, y0], [x1, y1]], got {len(seg)}")
        elif seg:
            w = math.hypot(seg[1][0] - seg[0][0], seg[1][1] - seg[0][1])
            if w < 3 * s.numerics.dx:
                errors.append(f"{name} is {w:g} m wide, less than 3 particle spacings; refine numerics.dx")
            elif g.outline and not g.builder and not _is_edge(seg, g.outline, 1e-9 + 1e-6 * s.numerics.dx):
                errors.append(f"{name} = {[list(p) for p in seg]} is not an edge of geometry.outline (two "
                              "consecutive points); split the outline at the opening's ends")
    if inl.segment or inl.u_peak or inl.u_table:
        if inl.waveform == "table":
            if len(inl.t_table) < 2 or len(inl.t_table) != len(inl.u_table):
                errors.append("inlet.t_table and inlet.u_table must have the same length >= 2")
            elif any(b <= a for a, b in zip(inl.t_table, inl.t_table[1:])):
                errors.append("inlet.t_table must increase")
        if inl.waveform in ("parabolic", "table") and inl.period <= 0:
            errors.append(f"inlet.period must be > 0 for the {inl.waveform} waveform, got {inl.period:g}")
    if s.u_max <= 0:
        errors.append("numerics.u_max must be > 0 (or give the inlet a speed)")
    _check_motion(s, errors)


def _check_motion(s: Scene, errors: list[str]) -> None:
    """A beating chamber's cycle: the phases add up to the period, the walls beat with Adami's treatment."""
    m = s.motion
    if m.law == "none":
        return
    from hemosph.config.cardiac import PHASES

    total = sum(getattr(m, n) for n in PHASES)
    if abs(total - m.period) > 1e-9 * m.period:
        errors.append(f"motion: the phases ({' + '.join(f'{getattr(m, n):g}' for n in PHASES)} = {total:g} s: "
                      f"{', '.join('motion.' + n for n in PHASES)}) must add up to motion.period = {m.period:g} s")
    if s.numerics.wall != "adami":
        errors.append(f"motion.law = {m.law} moves the walls, which needs numerics.wall = \"adami\" (got "
                      f"{s.numerics.wall!r}): Morris' ghost velocity uses wall normals a moving wall would carry")
    if s.inlet.waveform != "constant" or s.inlet.u_peak or s.inlet.u_table:
        errors.append("motion.law = lv sets the mitral inflow from the chamber's area rate: leave inlet.waveform, "
                      "inlet.u_peak and inlet.u_table at their defaults")


def _check_periodic(s: Scene, errors: list[str]) -> None:
    """A periodic-state criterion needs a cycle, frames at whole fractions of it and room for min_cycles."""
    p = s.periodic
    if p.max_cycles == 0:
        return
    t0, T = s.cycle
    what = "motion.period" if s.motion.law != "none" else "inlet.period"
    if T <= 0:
        errors.append("periodic.max_cycles > 0 needs a cyclic scene (a beating chamber's motion.period or a vessel's "
                      "inlet.period > 0)")
        return
    fi = s.output.frame_interval
    for name, val in ((what, T), ("the cycle origin", t0)):
        n = val / fi
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or (name == what and round(n) < 4):
            errors.append(f"periodic.max_cycles > 0 compares frames at equal phases: output.frame_interval = "
                          f"{fi:g} s must divide {name} = {val:g} s (at least 4 frames a cycle)")
    if p.max_cycles < p.min_cycles:
        errors.append(f"periodic.max_cycles = {p.max_cycles} must be >= periodic.min_cycles = {p.min_cycles}")


def _is_edge(seg, outline, tol: float) -> bool:
    """Whether the segment joins two consecutive outline points (either way round), within ``tol``, as
    hemosph.setup.builders matches the openings to the outline's edges (numpy.allclose: |a - p| <= tol +
    1e-5 |p| per coordinate, p the segment's point)."""
    def close(a, p):
        return all(abs(a[k] - p[k]) <= tol + 1e-5 * abs(p[k]) for k in (0, 1))

    n = len(outline)
    for i in range(n):
        a, b = outline[i], outline[(i + 1) % n]
        if (close(a, seg[0]) and close(b, seg[1])) or (close(a, seg[1]) and close(b, seg[0])):
            return True
    return False


def to_dict(scene: Scene) -> dict:
    out = {}
    for f in fields(scene):
        table = getattr(scene, f.name)
        out[f.name] = {g.name: _plain(getattr(table, g.name), g.metadata.get("shapes")) for g in fields(table)}
    return out


def _plain(v, named=False):
    if named:  # tracking.regions: ((name, shape), ...) -> {name: shape}
        return {k: _plain(shape) for k, shape in v}
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _parse_value(text: str) -> Any:
    """Parse a --set value as TOML (numbers, booleans, strings, lists); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: dict) -> dict:
    """Apply ``{"table.key": value}`` (value may be a string from the CLI) to nested tables."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    errors = []
    for dotted, val in overrides.items():
        if "." not in dotted:
            errors.append(f"override {dotted!r} must be a dotted key like numerics.dx")
            continue
        tname, key = dotted.split(".", 1)
        if isinstance(val, str):
            val = _parse_value(val)
        if not isinstance(data.setdefault(tname, {}), dict):
            errors.append(f"override {dotted!r}: [{tname}] is not a table in the scene, got {data[tname]!r}")
            continue
        data[tname][key] = val
    if errors:
        raise SceneError("invalid overrides:\n  " + "\n  ".join(errors))
    return data


def _geometries_package():
    """The ``geometries`` package installed with hemosph, imported.

    A folder named ``geometries`` without ``__init__.py`` in the working directory is a namespace package
    that the path finder returns before a finder that sits behind it (an editable install's): when
    ``geometries`` resolves to such a folder, the regular package is looked up among the other finders and
    put in its place in ``sys.modules``, so that the built-in scenes and the geometry builders
    (``geometries.NAME``) are hemosph's whatever the working directory holds.
    """
    mod = sys.modules.get("geometries")
    if mod is None:
        try:
            mod = importlib.import_module("geometries")
        except ImportError:
            mod = None
    if mod is not None and getattr(mod, "__file__", None):
        return mod
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        try:
            spec = find("geometries", None) if find else None
        except (ImportError, ValueError):
            continue
        if spec is not None and spec.loader is not None and spec.origin and spec.origin.endswith("__init__.py"):
            real = importlib.util.module_from_spec(spec)
            sys.modules["geometries"] = real
            spec.loader.exec_module(real)
            return real
    raise SceneError("the built-in scenes are missing: the geometries package installed with hemosph was not found")


def _geometries_files():
    return resources.files(_geometries_package())


def builtin_names() -> list[str]:
    return sorted(p.name[:-5] for p in _geometries_files().iterdir() if p.name.endswith(".toml"))


def _read_scene_file(p: Path) -> str:
    """The text of the scene file ``p``; SceneError for a missing, unreadable or binary one."""
    if p.is_dir():
        raise SceneError(f"scene file {p} is a directory, not a TOML file")
    if not p.exists():
        raise SceneError(f"scene file {p} does not exist")
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"scene file {p} is not a text (UTF-8 TOML) file") from None
    except OSError as e:
        raise SceneError(f"scene file {p} cannot be read: {e.strerror or e}") from None


def scene_source(name_or_path: str | Path) -> tuple[str, str]:
    """(text, origin) of a built-in scene name or a TOML path.

    A :class:`~pathlib.Path`, or a string written as a path (ending in ``.toml``, or holding a path separator,
    e.g. ``./cavity``), is a path.  A bare name is a built-in scene (read from the ``geometries`` package,
    never from the working directory) when there is one by that name, else a path when a file of that name
    exists; anything else is a :class:`SceneError` that says which.
    """
    text = str(name_or_path)
    seps = {"/", "\\", *filter(None, (os.sep, os.altsep))}
    if isinstance(name_or_path, Path) or text.endswith(".toml") or any(c in text for c in seps):
        return _read_scene_file(Path(name_or_path)), text
    if not text:
        raise SceneError("empty scene name; give a built-in scene name or a TOML path")
    res = _geometries_files() / f"{text}.toml"
    if res.is_file():
        return res.read_text(encoding="utf-8"), f"built-in:{text}"
    user = user_scene_names().get(text)
    if user is not None:
        return _read_scene_file(user), str(user)
    p = Path(text)
    if p.is_file():
        return _read_scene_file(p), text
    known = ", ".join(builtin_names() + list(user_scene_names()))
    if p.is_dir():
        raise SceneError(f"unknown scene {text!r}: not a built-in scene, and {text} is a directory, not a TOML "
                         f"file; the built-in scenes are {known}")
    raise SceneError(f"unknown scene {text!r}: not a file, and the built-in scenes are {known}")


def load_scene(name_or_path: str | Path, overrides: dict | None = None, **kw) -> Scene:
    """Load a scene by built-in name or TOML path, apply dotted overrides, validate.

    ``load_scene("cavity", {"numerics.dx": 0.025})`` or ``load_scene("cavity", numerics__dx=0.025)``.
    """
    text, origin = scene_source(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{origin}: not valid TOML: {e}") from None
    ov = dict(overrides or {})
    ov.update({k.replace("__", "."): v for k, v in kw.items()})
    return from_dict(apply_overrides(data, ov))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_value(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} to TOML")


def dump_scene(scene: Scene) -> str:
    """The resolved scene as TOML text (every key, defaults included)."""
    lines = ["# resolved hemosph scene: every key, defaults included"]
    for tname, table in to_dict(scene).items():
        lines.append(f"\n[{tname}]")
        for k, v in table.items():
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def describe() -> str:
    """Every key with its default, range and meaning (for `hemosph keys`)."""
    out = []
    for tname, cls in _table_classes().items():
        out.append(f"[{tname}]")
        for f in fields(cls):
            d = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            m = f.metadata
            rng = " ".join(f"{o}{m[k]:g}" for k, o in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
                           if m.get(k) is not None)
            if m.get("choices"):
                rng = "one of " + ", ".join(m["choices"])
            out.append(f"  {tname}.{f.name} = {_toml_value(_plain(d, m.get('shapes')))}   {rng}  {m.get('doc', '')}")
    return "\n".join(out)
