"""The registries of formulation choices: one record per choice a scene can make.

Contract
--------
* :data:`REGISTRY` maps a scene key (``numerics.kernel``, ``numerics.wall``, ...) to its records, in the
  order the choices are listed.  Each :class:`Formulation` says what the choice is (``summary``, ``reference``),
  what it compiles into the engine (``compiles``), what it needs or excludes (``needs``) and, for a kernel,
  its support radius in units of h (``q_max``) and its 2-D normalisation (``norm``: W = norm / h^2 wq(r/h)).
* The scene's allowed values (:mod:`hemosph.config.scene`), ``hemosph keys`` and the physics layer's compiled
  registries (:mod:`hemosph.physics.kernels`, :mod:`hemosph.physics.walls`) all derive from these records;
  a new choice is one record here plus its compiled code in the physics layer.
* A wall treatment's record says what the rest of the engine does with it: which velocity the viscous term sees
  (``visc_velocity``), which wall pressure ``numerics.wall_pressure = "auto"`` picks and whether it is the only
  one it works with (:func:`wall_pressure`), and where the builders put its first wall layer
  (``dummy_offset``).
* Plain data: no numba, so the store readers and the analysis may import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Formulation:
    """One choice of one scene key."""

    key: str  # the dotted scene key it is a value of
    name: str  # the value written in the scene
    summary: str
    reference: str = ""
    compiles: str = ""  # what the choice adds to the compiled step ("" for nothing)
    needs: str = ""  # what it requires or rules out
    q_max: float = 0.0  # kernels: support radius / h
    norm: float = 0.0  # kernels: W = norm / h^2 * wq(r / h)
    # wall treatments (numerics.wall):
    visc_velocity: str = ""  # a wall neighbour's velocity in the viscous term: "wall" (v_w) or "dummy" (2 v_w - v~)
    wall_pressure: str = ""  # what numerics.wall_pressure = "auto" picks: "continuity" or "extrapolated"
    wall_pressure_only: bool = False  # the treatment works only with that wall pressure
    dummy_offset: float = 0.0  # the first wall layer's distance outside the wall surface, in units of dx

    def support(self, h: float) -> float:
        """A kernel's support radius in metres for smoothing length h."""
        return self.q_max * h


_RECORDS = (
    Formulation("numerics.kernel", "quartic", "quartic spline", "Violeau & Issa 2007; Shahriari et al. 2010 eq. 2",
                "kernel shape and gradient inlined into every pair loop", q_max=2.5, norm=96.0 / (1199.0 * math.pi)),
    Formulation("numerics.kernel", "wendland_c2", "Wendland C2", "Wendland 1995; Dehnen & Aly 2012",
                "kernel shape and gradient inlined into every pair loop", q_max=2.0, norm=7.0 / (4.0 * math.pi)),
    Formulation("numerics.kernel", "cubic_spline", "cubic B-spline", "Monaghan & Lattanzio 1985",
                "kernel shape and gradient inlined into every pair loop", q_max=2.0, norm=10.0 / (7.0 * math.pi)),
    Formulation("numerics.wall", "morris", "ghost particles with the velocity extrapolated along the wall normal",
                "Morris, Fox & Zhu 1997", "the beta factor in the viscous term", "wall normals and distances",
                visc_velocity="wall", wall_pressure="continuity"),
    Formulation("numerics.wall", "adami", "dummy particles with Shepard-extrapolated pressure and velocity "
                "2 v_w - v~", "Adami, Hu & Adams 2012", "the wall extrapolation pass before each rates pass",
                "wall_pressure = extrapolated (auto picks it)", visc_velocity="dummy", wall_pressure="extrapolated",
                wall_pressure_only=True, dummy_offset=0.5),
    Formulation("numerics.eos", "absolute", "P = c^2 rho (the paper)", "Shahriari et al. 2010 eq. 5"),
    Formulation("numerics.eos", "relative", "P = c^2 (rho - rho0) + p_b", "Morris et al. 1997"),
    Formulation("numerics.integrator", "pc", "predictor-corrector, two rates passes per step",
                "Shahriari et al. 2010; Monaghan 1989"),
    Formulation("numerics.integrator", "kdk", "kick-drift-kick velocity Verlet, one rates pass per step",
                "Verlet 1967", needs="scenes without open boundaries"),
    Formulation("numerics.tensile_control", "none", "the pressure term as written (p_a + p_b)"),
    Formulation("numerics.tensile_control", "sun2017", "p_b - p_a where p_a < 0", "Sun et al. 2017",
                "one branch in the pressure term"),
    Formulation("numerics.shifting", "none", "no shifting: particles move with the flow"),
    Formulation("numerics.shifting", "fickian", "Fickian particle shifting D = A h |v| dt",
                "Lind et al. 2012; Skillen et al. 2013", "the concentration and density gradients in the rates "
                "pass, a shift pass after each step", "paths are no longer exactly material"),
    Formulation("numerics.shift_velocity", "none", "the velocity stays as it was before the shift"),
    Formulation("numerics.shift_velocity", "taylor", "v_a += (d_a . grad) v_a after each shift",
                "Xu et al. 2009; Sun et al. 2019", "the corrected velocity gradient in the corrector's rates pass, "
                "a velocity update after each shift", "numerics.shifting not none"),
    Formulation("numerics.density_diffusion", "none", "no density diffusion (the paper)"),
    Formulation("numerics.density_diffusion", "molteni", "delta-SPH", "Molteni & Colagrossi 2009",
                "a diffusion term in the continuity equation, fluid-fluid pairs"),
    Formulation("numerics.density_diffusion", "fourtakas", "delta-SPH on the dynamic density only",
                "Fourtakas et al. 2019", "a diffusion term less its hydrostatic part"),
    Formulation("numerics.pair_loop", "gather", "every pair evaluated from both sides", compiles="the gather loop"),
    Formulation("numerics.pair_loop", "symmetric", "every pair evaluated once and added to both particles",
                compiles="the pair-once loop over fixed index blocks"),
    Formulation("numerics.pair_loop", "simd", "the pair-once loop with its fluid-fluid pairs in vector lanes",
                compiles="the pair-once loop with a chunked, vectorised inner loop for two fluid particles of one "
                "block"),
)

REGISTRY: dict[str, dict[str, Formulation]] = {}
for _r in _RECORDS:
    REGISTRY.setdefault(_r.key, {})[_r.name] = _r


def choices(key: str) -> tuple[str, ...]:
    """The registered values of a scene key, in their listed order."""
    return tuple(REGISTRY[key])


def get(key: str, name: str) -> Formulation:
    """The record of ``name`` for ``key`` (ValueError listing the known names otherwise)."""
    try:
        return REGISTRY[key][name]
    except KeyError:
        known = ", ".join(REGISTRY.get(key, {}))
        raise ValueError(f"unknown {key.rsplit('.', 1)[-1]} {name!r} for {key}; known: {known}") from None


def kernel(name: str) -> Formulation:
    """The record of a kernel (its support radius and normalisation)."""
    return get("numerics.kernel", name)


def wall_pressure(wall: str, chosen: str = "auto") -> str:
    """``numerics.wall_pressure`` resolved for the wall treatment ``wall``: ``auto`` gives the treatment's own
    (``continuity`` for Morris, ``extrapolated`` for Adami); ValueError where ``chosen`` contradicts a treatment that
    works with its own only (Adami's dummies take the extrapolated fluid pressure)."""
    rec = get("numerics.wall", wall)
    if chosen == "auto":
        return rec.wall_pressure
    if rec.wall_pressure_only and chosen != rec.wall_pressure:
        raise ValueError(f"numerics.wall_pressure = {chosen} contradicts numerics.wall = {wall}, whose wall "
                         f"particles need the {rec.wall_pressure} pressure; use auto or {rec.wall_pressure}")
    return chosen
