"""The run loop: build particles, step, check guards, record frames and globals, show progress.

Contract
--------
* :class:`Simulation` holds the state of one run as plain arrays and advances it with
  :meth:`Simulation.step` (one predictor-corrector step) or :meth:`Simulation.advance` (to a time).
  It needs no store: tests drive it directly.
* Boundaries are objects (:mod:`hemosph.run.boundaries`: the wall set, one inlet or outlet per opening)
  whose hooks the step calls at fixed points (the order: :mod:`hemosph.run.boundaries.base`); the
  creations and deletions they ask for are applied here (:meth:`Simulation._apply`).  The events and the
  particles table's records are kept by :class:`hemosph.run.lives.Lives` (``Simulation.lives``).
* :func:`simulate` runs a scene to ``t_end``, writing a store (``hemosph.io.store``) when ``out`` is
  given: the resolved scene, a frame every ``output.frame_interval`` (t = 0 included), a globals
  row every ``output.globals_interval``, the tracked particles (``tracking.select``, cohorts chosen by
  :mod:`hemosph.run.tracking`) every ``tracking.interval``, events, and a checkpoint every
  ``output.checkpoint_interval``.  It returns a :class:`RunResult`.
* A checkpoint (:meth:`Simulation.checkpoint_state`) holds everything the continuation needs; with
  ``simulate(..., resume=True)`` (``hemosph run ... --resume``) a killed run continues from its newest
  checkpoint into the same store and ends with the rows of an uninterrupted run, bit for bit.
* A tripped guard raises :class:`hemosph.run.diagnostics.Unstable`; the store is closed with status
  ``failed`` and the guard's message, and the state that tripped it is not written.

Per step the solver assembles only what the scene declares: no periodic wrap without a period,
no recording without an output directory.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hemosph.config import formulations
from hemosph.config.fields import frame_fields, sampled
from hemosph.config.scene import Scene
from hemosph.physics import eos, neighbors
from hemosph.physics._numba import set_threads
from hemosph.physics.integrate import accumulate_age, correct, final_kick, kick_drift, predict, time_step, wrap_x
from hemosph.physics.kernels import get as get_kernel
from hemosph.physics.rates import make_rates
from hemosph.physics.rates_args import RatesConstants, pack, pack_extrapolation
from hemosph.physics.rates_symmetric import WORK_COLUMNS, n_blocks
from hemosph.physics.shifting import correct_velocity, shift
from hemosph.physics.walls import make_wall_extrapolation, visc_velocity_source
from hemosph.run import boundaries
from hemosph.run.diagnostics import (
    GIERSIEPEN_EXPONENT,
    HINTS,
    Unstable,
    accumulate_shear,
    closest_fluid_pair,
    guard_scan,
    outside_region,
)
from hemosph.run.lives import Lives
from hemosph.run.openbc import Ledger
from hemosph.run.tracking import Tracker
from hemosph.setup import builders
from hemosph.setup.particles import Kind, Particles

_STATE = ("x", "y", "u", "v", "rho")


class Simulation:
    """One run's state and stepping (see the module docstring)."""

    def __init__(self, scene: Scene, layout: builders.Layout | None = None, *, walls: str | None = None):
        """``walls``: the kind of the wall set (a key of :data:`hemosph.run.boundaries.REGISTRY`); default
        ``"moving"`` when the layout has prescribed wall motions (``layout.motions``), else ``"static"``."""
        self.scene = scene
        if scene.numerics.threads:
            set_threads(scene.numerics.threads)
        lay = builders.build(scene) if layout is None else layout
        self.layout = lay
        self.P: Particles = lay.particles
        self.period_x = float(lay.period_x)
        self.box = lay.box
        self.kernel = get_kernel(scene.numerics.kernel)
        self.h = scene.h
        self.support = self.kernel.support(self.h)
        self.skin = scene.numerics.skin_factor * self.support
        self.c = scene.c
        self.nu = scene.fluid.nu
        self.rho0 = scene.fluid.rho0
        self.gx, self.gy = (float(g) for g in scene.fluid.body_force)
        num = scene.numerics
        # only the chosen variants are compiled: wall treatment, density diffusion (none: no code)
        per = self.period_x > 0  # the minimum image in x is compiled only into periodic scenes' passes
        self._symmetric = num.pair_loop in ("symmetric", "simd")  # the half list, the work buffer
        self._simd = num.pair_loop == "simd"  # ... and the half list's split
        self._pair_work = np.empty((0, WORK_COLUMNS))  # the pair-once accumulators (physics.rates_symmetric)
        self._rates = make_rates(num.kernel, num.wall, num.density_diffusion, periodic=per,
                                 tensile=num.tensile_control, pairing=num.pair_loop)
        # particle shifting: its concentration gradient comes out of the corrector's rates pass; so does the
        # velocity gradient of the shear history (tracked scenes only; the variant shares V_b grad W)
        self._shifting = num.shifting != "none"
        self._tracked = scene.tracking.select != "none"
        # the Taylor velocity correction of a shift reads the same corrected gradient
        self._taylor = self._shifting and num.shift_velocity == "taylor"
        self._rates_corr = (make_rates(num.kernel, num.wall, num.density_diffusion,
                                       gradient=self._tracked or self._taylor,
                                       shifting=self._shifting, periodic=per, tensile=num.tensile_control,
                                       pairing=num.pair_loop)
                            if self._shifting or self._tracked else self._rates)
        self._w_dx = float(self.kernel.w(np.array([num.dx]), self.h)[0])
        self.max_shift = 0.0  # largest shift of the last step, m
        self._eos = eos.pressure(num.eos)
        # p_ref = P(rho0) of the EOS: the wall extrapolation inverts the (linear) EOS around it
        self._p_ref = float(self._eos_at(self.rho0))
        # Adami dummies: extrapolated pressure and the dummy velocity 2 v_w - v~ of the viscous term
        self._dummy_velocity = visc_velocity_source(num.wall) == "dummy"
        extrapolated = formulations.wall_pressure(num.wall, num.wall_pressure) == "extrapolated"
        self._wall_p = (make_wall_extrapolation(num.kernel, velocity=self._dummy_velocity, periodic=per)
                        if extrapolated else None)
        self._ug = self._vg = self._aw = self._awy = None  # dummy velocities; wall accelerations (the wall set's)
        self._extrap_nl = None  # the neighbour list the last extrapolation used
        self.t = 0.0
        self.step_count = 0
        self.n_builds = 0
        self.last_dt = 0.0
        self.nl = None
        self._x_built = None
        self._y_built = None
        self.timers = {"neighbors": 0.0, "rates": 0.0, "integrate": 0.0, "guards": 0.0, "openbc": 0.0,
                       "shear": 0.0, "shifting": 0.0}
        self.openings = list(getattr(lay, "openings", []) or [])
        self.region = getattr(lay, "region", None)
        self.ledger = Ledger(mass0=self.fluid_mass())
        self.next_id = int(self.P.id.max()) + 1 if self.P.n else 0
        self.lives = Lives(self.P)  # the events and one record per particle ever seen (hemosph.run.lives)
        # the wall set, then one boundary per opening (hemosph.run.boundaries): the step loop's hooks
        if walls is None:
            walls = "moving" if getattr(lay, "motions", None) else "static"
        self.boundaries = boundaries.build(self, walls)
        self.walls = self.boundaries[0]
        self.open_boundaries = self.boundaries[1:]
        # which particles are tracked (cohorts) and their region crossings (hemosph.run.tracking)
        self.tracker = Tracker(scene.tracking, self.openings) if scene.tracking.select != "none" else None
        for b in self.boundaries:
            b.kinematics(self, 0.0)
        for b in self.boundaries:
            b.before_rates(self, 0.0)
        for b in self.boundaries:
            b.before_pressure(self, 0.0)
        self._resize()  # work arrays for n particles, and the pressure
        if self.tracker is not None:
            self.tracker.start(self)

    # --- pieces -------------------------------------------------------------------------------
    def _eos_at(self, rho: float) -> float:
        r, p = np.array([rho], float), np.zeros(1)
        self._eos(r, p, self.c, self.rho0, self.scene.numerics.background_pressure, 1)
        return p[0]

    def _pressure(self, t: float | None = None):
        """EOS for every particle, then (if chosen) the wall pressure extrapolated from the fluid."""
        P = self.P
        p_b = self.scene.numerics.background_pressure
        self._eos(P.rho, P.p, self.c, self.rho0, p_b, P.n)
        if self._wall_p is not None and self.nl is not None:
            self._extrapolate(self.t if t is None else t)

    def _extrapolate(self, t: float):
        """Wall/ghost pressure, density and (Adami) dummy velocity from the fluid (hemosph.physics.walls)."""
        P, nl = self.P, self.nl
        if self._ug is None or self._ug.shape[0] != P.n:
            self._ug = P.uw.copy()
            self._vg = P.vw.copy()
        self._aw, self._awy = self.walls.acceleration(self, t)  # a_w(t) from the wall set (run.boundaries.walls)
        k = RatesConstants(self.h, self.nu, self.c, self.rho0, self.period_x)
        self._wall_p(*pack_extrapolation(P, nl, k, self.body_force(t), self._p_ref, self._aw, self._awy, self._ug,
                                         self._vg))
        self._extrap_nl = nl

    def _neighbors(self, force=False):
        P = self.P
        if not force and self.nl is not None and not neighbors.moved_beyond(
                P.x, P.y, self._x_built, self._y_built, self.period_x, 0.5 * self.skin):
            return
        t0 = time.perf_counter()
        every = self.scene.numerics.reorder_every
        if every and self.n_builds % every == 0:
            self._reorder()
        try:
            self.nl = neighbors.build(self.scene.numerics.neighbors, P.x, P.y, self.support + self.skin,
                                      self.period_x)
        except neighbors.SpreadError as e:  # blew up between two guard checks: say which guard, else why
            self.nl = None
            self.check_guards()
            raise Unstable("spread", self.step_count, self.t, -1, f"no neighbour list can be built: {e}",
                           HINTS["spread"]) from None
        if self._symmetric:  # the pair-once rates read each pair inside a block once: the half list
            # (simd: each fluid particle's fluid neighbours of its block first, hemosph.physics.rates_simd)
            neighbors.halve(self.nl, n_blocks(P.n), P.kind if self._simd else None)
        self._x_built = P.x.copy()
        self._y_built = P.y.copy()
        self.n_builds += 1
        self.timers["neighbors"] += time.perf_counter() - t0

    def _reorder(self):
        """Permute all particle arrays into cell order (memory locality); ids travel along."""
        P = self.P
        order = neighbors.cell_order(P.x, P.y, self.support + self.skin, self.period_x)
        for arr in P.arrays().values():
            arr[:] = arr[order]
        for arr in (self.drho, self.ax, self.ay, *self._old.values()):
            arr[:] = arr[order]
        if self._shifting:
            self._last_shift[:] = self._last_shift[:, order]

    # --- boundaries ---------------------------------------------------------------------------
    def fluid_mass(self) -> float:
        return float(np.sum(self.P.m[self.P.kind == Kind.fluid]))

    def _apply(self, changes: boundaries.Changes) -> None:
        """Creations and deletions the boundaries asked for in a step: deleted slots go, new particles (fresh
        ids, ``created`` events, life records) are appended; then the work arrays are sized anew."""
        if not (changes.new or changes.delete):
            return
        P, L = self.P, self.ledger
        keep = np.ones(P.n, bool)
        for idx in changes.delete:
            keep[idx] = False
        parts = [P.take(np.flatnonzero(keep))]
        for q, _ in changes.new:
            q.id[:] = np.arange(self.next_id, self.next_id + q.n)
            self.next_id += q.n
            L.created += q.n
            parts.append(q)
        self.P = Particles.concat(parts, renumber=False)
        for q, origin in changes.new:
            self.lives.record(q.id, q.x, q.y, "created", q.tag[0] if q.n else -1, self.t, self.step_count)
            self.lives.born(q.id, q.x, q.y, q.m, origin, self.t)
        self._resize()

    def _resize(self):
        n = self.P.n
        self._L = [np.zeros(n) for _ in range(4)]  # du/dx, du/dy, dv/dx, dv/dy
        self._tau_pow = np.zeros(n)  # work array of accumulate_shear: tau^(alpha/beta)
        # shifting: the corrector's sums (grad C, grad rho, div of the last shift) and the last shift (lost,
        # i.e. one step without the volume correction, when open boundaries add or remove particles)
        self._shift_sums = np.zeros((5, n) if self._shifting else (5, 0))
        self._last_shift = np.zeros((2, n) if self._shifting else (2, 0))
        self.drho = np.zeros(n)
        self.ax = np.zeros(n)
        self.ay = np.zeros(n)
        self._old = {k: np.empty(n) for k in _STATE}
        self._kdk_rates = False  # kick-drift-kick: no rates of the current state yet
        self.nl = None
        self._pressure()

    def _shear(self, dt: float):
        """The shear integrals over [t^n, t^n + dt] (midpoint rule) from the velocity gradient at the
        half step t^n + dt/2 (written into ``self._L`` by the corrector's rates pass, which sees the
        predicted state): tau, omega of a sample are those of the step that ended at its time."""
        t0 = time.perf_counter()
        P = self.P
        thr = self.scene.tracking.thresholds
        accumulate_shear(P.kind, *self._L, self.rho0 * self.nu, dt, GIERSIEPEN_EXPONENT, thr[0], thr[1],
                         P.tau, P.omega, P.sacc, P.dose, P.above1, P.above2, self._tau_pow)
        self.timers["shear"] += time.perf_counter() - t0

    def body_force(self, t: float) -> tuple[float, float]:
        """g(t) = body_force + (A cos(2 pi f t), 0), m/s^2."""
        fl = self.scene.fluid
        if fl.force_amplitude:
            return self.gx + fl.force_amplitude * math.cos(2 * math.pi * fl.force_frequency * t), self.gy
        return self.gx, self.gy

    def _eval_rates(self, t: float, corrector: bool = False):
        """drho, ax, ay at time t from the current state; the ``corrector`` pass also the velocity gradient
        (into ``self._L``, tracked scenes only) and the shifting concentration sums (into
        ``self._shift_sums``, shifting scenes only)."""
        t0 = time.perf_counter()
        P, nl = self.P, self.nl
        gx, gy = self.body_force(t)
        num = self.scene.numerics
        if self._dummy_velocity:
            if self._extrap_nl is not nl:  # rebuilt (maybe reordered) or resized since: extrapolate again
                self._extrapolate(t)
            uw, vw = self._ug, self._vg  # Adami: the viscous term sees the dummy velocity 2 v_w - v~
        else:
            uw, vw = P.uw, P.vw
        rates = self._rates_corr if corrector else self._rates
        k = RatesConstants(self.h, self.nu, self.c, self.rho0, self.period_x, num.beta_max, num.alpha, num.delta,
                           self._w_dx)
        # the pair-once loop reads the half list, built with the list for this particle count (_neighbors)
        args = pack(P, nl, k, (gx, gy), self.drho, self.ax, self.ay, uw=uw, vw=vw, gradient=self._L,
                    last_shift=self._last_shift, shift_sums=self._shift_sums, half=self._symmetric)
        if self._symmetric:  # its accumulators in a buffer kept across steps (grown, never shrunk)
            if self._pair_work.shape[0] < P.n:
                self._pair_work = np.empty((max(P.n, int(1.25 * self._pair_work.shape[0])), WORK_COLUMNS))
            if self._simd:
                rates(*args, self._pair_work, nl.half_split)
            else:
                rates(*args, self._pair_work)
        else:
            rates(*args)
        for b in self.boundaries:
            b.after_rates(self, gx, gy)
        self.timers["rates"] += time.perf_counter() - t0

    def _shift(self, dt: float) -> bool:
        """Particle shifting after the step's last kick or correction (shifting scenes only); True if done."""
        if not self._shifting:
            return False
        t0 = time.perf_counter()
        num, P = self.scene.numerics, self.P
        self.max_shift = shift(P.x, P.y, P.u, P.v, P.rho, P.kind, self._shift_sums, self._last_shift, self.h,
                               dt, num.shift_coefficient, num.shift_max * num.dx)
        if self._taylor:  # v += (d . grad) v with the corrector's velocity gradient
            correct_velocity(P.u, P.v, P.kind, self._last_shift, *self._L)
        self.timers["shifting"] += time.perf_counter() - t0
        return True

    def _advance_clock(self, dt: float) -> None:
        """The end of a step: time, step count, last dt and every particle's age."""
        self.t += dt
        self.step_count += 1
        self.last_dt = dt
        accumulate_age(self.P.age, self.P.kind, dt)

    # --- one step -----------------------------------------------------------------------------
    def step(self) -> float:
        """One predictor-corrector step (or, with ``numerics.integrator = "kdk"``, one kick-drift-kick
        step); returns dt."""
        num = self.scene.numerics
        if num.integrator == "kdk":
            return self._step_kdk()
        self._neighbors(force=self.nl is None)
        self._before_rates(self.t)
        P = self.P
        self._eval_rates(self.t)
        dt = time_step(self.ax, self.ay, P.kind, self.h, self.c, self.nu, num.cfl, num.force_factor,
                       num.visc_factor)
        t0 = time.perf_counter()
        old = self._old  # predict saves the state at t^n into it, for the corrector
        predict(old["x"], old["y"], old["u"], old["v"], old["rho"], P.x, P.y, P.u, P.v, P.rho,
                self.drho, self.ax, self.ay, P.kind, dt)
        for b in self.boundaries:
            b.kinematics(self, self.t + 0.5 * dt)
        self._before_rates(self.t + 0.5 * dt)
        for b in self.boundaries:
            b.before_pressure(self, self.t + 0.5 * dt)
        self._pressure(self.t + 0.5 * dt)
        self.timers["integrate"] += time.perf_counter() - t0
        self._eval_rates(self.t + 0.5 * dt, corrector=True)
        if self._tracked:
            self._shear(dt)
        t0 = time.perf_counter()
        correct(old["x"], old["y"], old["u"], old["v"], old["rho"], P.x, P.y, P.u, P.v, P.rho,
                self.drho, self.ax, self.ay, P.kind, dt)
        self._shift(dt)
        if self.period_x > 0:
            wrap_x(P.x, P.kind, self.layout.x0, self.period_x)
        for b in self.boundaries:
            b.kinematics(self, self.t + dt)
        for b in self.boundaries:
            b.before_pressure(self, self.t + dt)
        self._pressure(self.t + dt)
        self.timers["integrate"] += time.perf_counter() - t0
        self._advance_clock(dt)
        n_ev = len(self.events)
        t0 = time.perf_counter()
        changes = boundaries.Changes()
        for b in self.boundaries:
            b.after_step(self, dt, changes)
        self._apply(changes)
        self.timers["openbc"] += time.perf_counter() - t0
        if self.tracker is not None:
            self.tracker.after_step(self, self.events[n_ev:])
        return dt

    def _before_rates(self, t: float) -> None:
        t0 = time.perf_counter()
        for b in self.boundaries:
            b.before_rates(self, t)
        self.timers["openbc"] += time.perf_counter() - t0

    def _step_kdk(self) -> float:
        """Kick-drift-kick (hemosph.physics.integrate): one rates evaluation per step, at the drifted positions; its
        rates start the next step.  They are evaluated afresh when none are valid (the first step, after a
        restore or a resize)."""
        num = self.scene.numerics
        P = self.P
        if not self._kdk_rates:
            self._neighbors(force=self.nl is None)
            self._pressure(self.t)
            self._eval_rates(self.t, corrector=True)
            self._kdk_rates = True
        dt = time_step(self.ax, self.ay, P.kind, self.h, self.c, self.nu, num.cfl, num.force_factor,
                       num.visc_factor)
        t0 = time.perf_counter()
        old = self._old  # the half-step state (u, v, rho)^{n+1/2}
        kick_drift(old["u"], old["v"], old["rho"], P.x, P.y, P.u, P.v, P.rho, self.drho, self.ax, self.ay,
                   P.kind, dt)
        if self.period_x > 0:
            wrap_x(P.x, P.kind, self.layout.x0, self.period_x)
        for b in self.boundaries:
            b.kinematics(self, self.t + dt)
        self.timers["integrate"] += time.perf_counter() - t0
        self._neighbors()  # the evaluation is at x^{n+1}: the skin check comes before it
        self._pressure(self.t + dt)
        self._eval_rates(self.t + dt, corrector=True)
        if self._tracked:
            self._shear(dt)
        t0 = time.perf_counter()
        final_kick(old["u"], old["v"], old["rho"], P.u, P.v, P.rho, self.drho, self.ax, self.ay, P.kind, dt)
        if self._shift(dt) and self.period_x > 0:
            wrap_x(P.x, P.kind, self.layout.x0, self.period_x)
        self._pressure(self.t + dt)
        self.timers["integrate"] += time.perf_counter() - t0
        self._advance_clock(dt)
        if self.tracker is not None:
            self.tracker.after_step(self, [])
        return dt

    def check_guards(self) -> float:
        """Raise Unstable if a guard trips; return the kinetic energy of the fluid."""
        t0 = time.perf_counter()
        P, g = self.P, self.scene.guards
        xlo, xhi, ylo, yhi = self.box
        tol = 0.5 * self.scene.numerics.dx  # on the wall surface is fine, beyond half a spacing is not
        box = g.penetration and self.region is None
        bad, dmax, imax, out, ke = guard_scan(P.x, P.y, P.u, P.v, P.rho, P.m, P.kind, self.rho0,
                                              xlo - tol, xhi + tol, ylo - tol, yhi + tol, box)
        if g.penetration and self.region is not None and bad < 0:
            out = outside_region(P.x, P.y, P.kind, *self.region)
        self.max_density_variation = dmax
        pair = None
        if g.min_pair_distance > 0 and self.nl is not None and bad < 0:
            d, ia, ib = closest_fluid_pair(P.x, P.y, P.kind, self.nl.offset, self.nl.index, self.period_x)
            self.min_pair_distance = d / self.scene.numerics.dx  # in units of dx
            if self.min_pair_distance < g.min_pair_distance:
                pair = (ia, ib)
        self.timers["guards"] += time.perf_counter() - t0
        if bad >= 0:
            raise Unstable("non_finite", self.step_count, self.t, int(P.id[bad]),
                           "a non-finite position, velocity or density appeared", HINTS["non_finite"])
        if dmax > g.max_density_variation:
            raise Unstable("density", self.step_count, self.t, int(P.id[imax]),
                           f"|rho - rho0|/rho0 = {dmax:.3g} exceeds guards.max_density_variation = "
                           f"{g.max_density_variation:g}", HINTS["density"])
        if out >= 0:
            raise Unstable("penetration", self.step_count, self.t, int(P.id[out]),
                           f"fluid particle at ({P.x[out]:.4g}, {P.y[out]:.4g}) m left the fluid region",
                           HINTS["penetration"])
        if pair is not None:
            ia, ib = pair
            raise Unstable("clumping", self.step_count, self.t, int(P.id[ia]),
                           f"fluid particles {int(P.id[ia])} and {int(P.id[ib])} at ({P.x[ia]:.4g}, {P.y[ia]:.4g}) m "
                           f"are {self.min_pair_distance:.3g} dx apart, below guards.min_pair_distance = "
                           f"{g.min_pair_distance:g} dx", HINTS["clumping"])
        return ke

    def advance(self, t_target: float, *, max_steps: int = 0, on_step=None) -> None:
        """Step until t >= t_target (guards checked every guards.check_every steps and at the end)."""
        every = self.scene.guards.check_every
        n0 = self.step_count
        while self.t < t_target - 1e-12:
            self.step()
            if self.step_count % every == 0:
                self.check_guards()
            if on_step is not None:
                on_step(self)
            if max_steps and self.step_count - n0 >= max_steps:
                break
        self.check_guards()

    # --- views --------------------------------------------------------------------------------
    def snapshot_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of a frame: every field of the schema's frames (hemosph.config.fields), read from
        the Particles array it names (views, not copies)."""
        P = self.P
        return {f.name: getattr(P, f.attr) for f in frame_fields()}

    def fluid(self) -> dict[str, np.ndarray]:
        """Copies of the fluid particles' arrays, sorted by id."""
        P = self.P
        sel = np.flatnonzero(P.kind == 0)
        sel = sel[np.argsort(P.id[sel])]
        return {k: v[sel].copy() for k, v in self.snapshot_arrays().items()}

    def ledger_row(self) -> dict:
        """Mass ledger and flow figures for the globals table (kg/m and m^2/s per unit depth): the ledger's,
        and each boundary's (the inlet's volume and speed)."""
        L = self.ledger
        mass = self.fluid_mass()
        row = {"fluid_mass": mass, "mass_in": L.mass_in, "mass_out": L.mass_out, "ledger_error": L.error(mass)}
        for b in self.boundaries:
            row.update(b.ledger(self))
        row.update({"n_created": L.created, "n_deleted": L.deleted})
        return row

    @property
    def events(self) -> list[tuple]:
        """The events collected since the last :meth:`flush_events` (:class:`hemosph.run.lives.Lives`)."""
        return self.lives.events

    @events.setter
    def events(self, value: list[tuple]) -> None:
        self.lives.events = value

    def particles_table(self) -> dict[str, np.ndarray]:
        """One row per particle ever seen (:meth:`hemosph.run.lives.Lives.table`)."""
        return self.lives.table(self.P)

    def flush_events(self, rec) -> None:
        """Hand the events collected since the last call to a Recorder (table ``events``; with a ``region``
        column when tracking.regions are declared)."""
        cols = self.lives.pop_events(self.tracker is not None and bool(self.tracker.regions))
        if cols is not None:
            rec.add_rows("events", cols)

    def sample_arrays(self) -> dict[str, np.ndarray] | None:
        """Rows of the tracked particles for the samples table (None when nothing is tracked); with
        ``tracking.paths = "tracers"`` the rows of their tracers (:meth:`hemosph.run.tracking.Tracker.sample_rows`)."""
        if self.tracker is None:
            return None
        if self.tracker.tracers is not None:  # tracking.paths = tracers: the tracers' rows (hemosph.run.tracers)
            return self.tracker.sample_rows(self)
        P = self.P
        idx = self.tracker.tracked_index(P)
        n = idx.size
        # every sampled field of the schema (hemosph.config.fields): step and t from the clock, the others
        # from the Particles array the field names
        clock = {"step": np.full(n, self.step_count, np.int64), "t": np.full(n, self.t)}
        return {f.name: clock[f.name] if f.name in clock else getattr(P, f.attr)[idx] for f in sampled()}

    def kinetic_energy(self) -> float:
        f = self.P.kind == 0
        return float(0.5 * np.sum(self.P.m[f] * (self.P.u[f] ** 2 + self.P.v[f] ** 2)))

    # --- checkpoints --------------------------------------------------------------------------
    def checkpoint_state(self) -> tuple[dict[str, np.ndarray], dict]:
        """(arrays, state) from which :meth:`restore` continues this run bit for bit.

        Arrays: the particle arrays in their slot order, the particles-table bookkeeping (``sim_lives_*``,
        ``sim_finals_*``), every array of every opening (``sim_op{index}_{name}``, e.g. the outlet's
        reverse-flow accumulators) and the tracker's (``trk_*``).  State (JSON): t, step, next_id, the
        neighbour-build count, last dt, the mass ledger.  Pending events must have been handed to the
        store before (they are not part of a checkpoint), and :meth:`rebuild_neighbors` must follow.
        """
        arrays = dict(self.P.arrays())
        lives, origins = self.lives.state()
        arrays.update(lives)
        for b in self.boundaries:
            arrays.update(b.state())
        if self.tracker is not None:
            arrays.update({f"trk_{k}": v for k, v in self.tracker.state().items()})
        if self._shifting:
            arrays["sim_last_shift"] = self._last_shift.copy()
        if self._kdk_rates:  # kick-drift-kick: the rates the next step starts from
            arrays.update({"sim_kdk_drho": self.drho.copy(), "sim_kdk_ax": self.ax.copy(),
                           "sim_kdk_ay": self.ay.copy()})
        L = self.ledger
        state = {"t": self.t, "step": self.step_count, "next_id": self.next_id, "n_builds": self.n_builds,
                 "last_dt": self.last_dt, "max_density_variation": float(getattr(self, "max_density_variation", 0.0)),
                 "ledger": {k: getattr(L, k) for k in vars(L)}, "origins": origins}
        return arrays, state

    def restore(self, arrays: dict[str, np.ndarray], state: dict) -> None:
        """Continue from ``checkpoint_state()`` output (a freshly built Simulation of the same scene)."""
        names = [f for f in self.P.arrays()]
        self.P = Particles(**{k: np.array(arrays[k]) for k in names})
        self.t, self.step_count = float(state["t"]), int(state["step"])
        self.next_id, self.n_builds = int(state["next_id"]), int(state["n_builds"])
        self.last_dt = float(state["last_dt"])
        self.max_density_variation = float(state["max_density_variation"])
        self.ledger = Ledger(**state["ledger"])
        for b in self.boundaries:
            b.restore(arrays)
        self.lives.restore(arrays, state["origins"])
        if self.tracker is not None:
            self.tracker.restore({k[4:]: v for k, v in arrays.items() if k.startswith("trk_")})
        self._resize()  # work arrays; recomputes p from the EOS without the wall extrapolation...
        self.P.p[:] = arrays["p"]  # ...so take the pressure as it was
        if self._shifting and "sim_last_shift" in arrays:
            self._last_shift[:] = arrays["sim_last_shift"]
        if "sim_kdk_drho" in arrays:
            self.drho[:], self.ax[:], self.ay[:] = arrays["sim_kdk_drho"], arrays["sim_kdk_ax"], arrays["sim_kdk_ay"]
            self._kdk_rates = True
        self.rebuild_neighbors()

    def rebuild_neighbors(self) -> None:
        """Build the neighbour list now, as :meth:`step` would (reorder included when due).  Done right after
        each checkpoint and on resuming from it, so that both runs continue from the same list: a reused
        Verlet list and a fresh one order the neighbour sums differently."""
        self._neighbors(force=True)
