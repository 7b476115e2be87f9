"""Time derivatives of density and velocity: continuity (+ optional density diffusion) and momentum
in gather form.

Contract: :func:`make_rates(kernel_name, wall_name, diffusion, gradient, shifting)` returns a compiled
function

    rates(x, y, u, v, rho, p, m, kind, uw, vw, nx, ny, dwall, offset, index,
          h, nu, beta_max, gx, gy, period_x, alpha, c, rho0, delta, drho, ax, ay,
          dudx, dudy, dvdx, dvdy, w_dx, last_shift, shift_sums)

(its arguments named, in order, by :class:`hemosph.physics.rates_args.RatesArgs`; build them with
:func:`hemosph.physics.rates_args.pack`) that writes ``drho[i], ax[i], ay[i]`` for every particle i from its CSR
neighbour list only (no scatter), so the result is the same for any thread count.  The loop is
:mod:`hemosph.physics.rates_gather`, specialised per variant and cached on disk across processes by
:mod:`hemosph.physics.variants`; its pair terms are :mod:`hemosph.physics.pair_terms`.
``make_rates(..., pairing="symmetric")`` returns instead the pair-once loop of
:mod:`hemosph.physics.rates_symmetric` (same signature, same outputs to round-off; the solver's default,
``numerics.pair_loop``), which this module's gather form serves as a reference for.  The
``gradient=True`` variant also writes the corrected velocity gradient of every fluid particle into ``dudx ..
dvdy`` in the same neighbour pass (see below); the ``gradient=False`` variant never touches those four arrays
(pass any arrays). Likewise the ``shifting=True`` variant writes the sums of particle shifting into
``shift_sums`` (shape (5, n), below; ``w_dx`` = W(dx) of the initial spacing, ``last_shift`` (2, n) the
previous step's shift) and the others never touch them.
Fluid particles (kind 0) get the full equations; wall, ghost and open-boundary buffer particles
(kinds 1-4) only the continuity rate.
The continuity equation uses kinematic velocities (u, v): wall and ghost particles never move, so
they enter it at rest; the velocity ``uw, vw`` of a wall or ghost neighbour enters only the viscous
term (no-slip): the prescribed wall velocity for ``morris`` (times Morris' beta), the dummy velocity
2 v_w - v~ for ``adami`` (see :mod:`hemosph.physics.walls`; the solver passes the right arrays).  Using the
lid velocity in the continuity term would compress the fluid at the lid corners, where the kernel
sums are one-sided.  ``rho0`` and ``delta`` are used only by the density-diffusion variants.

Equations (Shahriari et al. 2010, eqs. 5 and 6; Monaghan 1992; Morris et al. 1997):

    drho_a/dt = sum_b m_b (v_a - v_b) . grad_a W_ab  [+ D_a]
    dv_a/dt   = - sum_b m_b (P_a/rho_a^2 + P_b/rho_b^2) grad_a W_ab
                + sum_b m_b (mu_a + mu_b) (r_ab . grad_a W_ab) / (rho_a rho_b (r_ab^2 + 0.01 h^2)) v_ab
                + g

Tensile instability control (``numerics.tensile_control = "sun2017"``, a compile-time variant; Sun,
Colagrossi, Marrone & Zhang 2017, the delta-plus-SPH model, eq. 13): a fluid particle a with P_a < 0
takes the pressure bracket P_b/rho_b^2 - P_a/rho_a^2 (= P_b/rho_b^2 + |P_a|/rho_a^2), so that two
particles at equal negative pressure no longer attract each other (the tensile instability, which clumps
them).  This lets a scene run without a background pressure p_b, which is what keeps P > 0 otherwise and
which, added to every particle's pressure, gives the particle lattice a shear rigidity: the rows of a
thin wall layer lock into one block (tests/test_wall_layer.py).  The price: the pair force is no longer
antisymmetric where P_a < 0, so momentum is conserved only to the size of those pressures.

and, when ``numerics.alpha`` > 0 (not in the paper), Monaghan's (1992) artificial viscosity
Pi_ab = -alpha c h (v_ab . r_ab) / (rho_ab (r_ab^2 + 0.01 h^2)) for approaching pairs added to the
pressure bracket; with mu = rho nu, and for a wall/ghost neighbour b, v_ab = beta (v_a - v_b^visc) in
the viscous term (the wall treatment) and v_b = 0 in the continuity term.  Inlet and outlet buffer
particles enter both terms with their prescribed velocities.

Density diffusion (``numerics.density_diffusion``, a compile-time variant; delta-SPH), with
r_ab = r_a - r_b, V_b = m_b / rho_b and F_ab = r_ab . grad_a W_ab / (r_ab^2 + 0.01 h^2) (<= 0):

    D_a = 2 delta h c sum_b (rho_a - rho_b - rho^H_ab) F_ab V_b          over fluid neighbours b only

``molteni`` (Molteni & Colagrossi 2009): rho^H_ab = 0.  ``fourtakas`` (Fourtakas et al. 2019): only the
dynamic part of the density is diffused, rho^H_ab = rho0 g . r_ab / c^2 being the hydrostatic density
difference of the linear EOS (grad p_H = rho0 g); without a body force the two are identical.  This is
Molteni's psi_ba . grad_a W_ab with psi_ba = 2 (rho_b - rho_a) (r_b - r_a) / (r^2 + 0.01 h^2): a particle
denser than its neighbours gets D_a < 0 (diffusion, not anti-diffusion).  The pair sum is antisymmetric
under a <-> b, so sum_a V_a D_a = 0 to round-off (the diffusion moves density between particles and
changes no volume integral of rho).  Walls, ghosts and buffers are left out on purpose: with Morris
walls their density follows its own continuity equation and is no estimate of the fluid's, with Adami
walls it is the fluid's own extrapolated density (adding nothing), and buffers hold prescribed states;
fluid-fluid pairs keep the exact conservation above.  Wall and buffer particles get no diffusion.

Velocity gradient (``gradient=True``; the shear history of tracked particles, issue 4), kernel-gradient
corrected (Bonet & Lok 1999; Randles & Libersky 1996), exact for linear velocity fields:

    L_a = [ sum_b V_b (v_b - v_a) (x) grad_a W_ab ] M_a^{-1},   M_a = sum_b V_b (r_b - r_a) (x) grad_a W_ab

with the viscous term's neighbour velocity: for a wall or ghost neighbour v_b - v_a = -beta (v_a - v_b^visc),
i.e. Morris' extrapolated velocity for ``morris`` and Adami's dummy velocity 2 v_w - v~ for ``adami``, so the
shear at a no-slip wall is that of the scene's wall condition.  Fused into the rates pass it costs a few
multiply-adds per pair instead of a second neighbour pass.  Zero for non-fluid particles and where M is
singular (|det M| < 1e-12).

Particle shifting (``shifting=True``; ``numerics.shifting = "fickian"``, :mod:`hemosph.physics.shifting` applies
it), Lind et al. (2012) with their anti-clumping factor (after Monaghan 2000, R = 0.2, n = 4):

    grad C_a = sum_b V_b [1 + R (W_ab / W(dx))^n] grad_a W_ab          over every neighbour b

walls, ghosts and buffers included (so a particle at a wall sees a full concentration and is not drawn
into the wall), and for the corrections of the shifted state (Sun et al. 2019's consistent delta+-SPH,
here in update form) the density gradient and the divergence of the previous step's shift d_b:

    grad rho_a = sum_b V_b (rho_b - rho_a) grad_a W_ab                   over fluid neighbours b
    div d_a    = sum_b V_b (d_b - d_a) . grad_a W_ab                     (d_b = 0 for non-fluid b)

``shift_sums`` = (grad C_x, grad C_y, grad rho_x, grad rho_y, div d); fluid particles only, zero for
the others.

Cost (the pair loop is bound by its instruction count, not by its divisions or memory; A/B of the
compiled passes at the cavity's dx = 1/80, benchmarks/results/throughput.csv): the minimum image in x is
compiled only into periodic scenes (``periodic``; the run-time test alone cost a quarter of the pass),
neighbour indices are read as unsigned (no negative-index wrap-around code per array read, -9 %), and
the kernel is evaluated as norm / h^k * f(r * (1/h)) with one division per pair for both 1/r and
1/(r^2 + eta^2) (-9 %).  These change results at round-off only (relative 1e-14 on the rates).
"""

from __future__ import annotations

from hemosph.physics import kernels, variants, walls
from hemosph.physics._numba import by_period
from hemosph.physics.rates_args import RatesArgs
from hemosph.physics.registry import lookup

_CACHE: dict = {}

DIFFUSION = {"none": 0, "molteni": 1, "fourtakas": 2}
TENSILE = {"none": False, "sun2017": True}


SHIFT_R = 0.2  # anti-clumping factor R of the shifting concentration gradient (Lind 2012; exponent n = 4)


PAIRINGS = ("gather", "symmetric", "simd")


def make_rates(kernel_name: str, wall_name: str = "morris", diffusion: str = "none", gradient: bool = False,
               shifting: bool = False, periodic: bool | None = None, tensile: str = "none", pairing: str = "gather"):
    """Compile (once per machine and combination: the machine code is cached on disk) the rates function for
    a kernel, wall treatment, density-diffusion variant (``none`` compiles no diffusion code at all), with or
    without the fused velocity gradient (compiled only for scenes that track particles) and with or without the
    shifting concentration gradient (compiled only for scenes that shift).

    ``periodic``: True compiles the minimum image in x (``period_x`` > 0), False a variant without it that
    refuses ``period_x`` > 0 (ValueError); the test "periodic?" inside the pair loop alone cost a quarter
    of the pass (benchmarks/results/throughput.csv, 2026-12-16).  None (the default) returns a Python
    function that calls the one or the other by ``period_x`` (each compiled on its first call); the
    solver asks for its variant directly.

    ``pairing``: ``gather`` (this module's loop: each pair evaluated from both sides, every particle
    writing only its own slot), ``symmetric`` (:mod:`hemosph.physics.rates_symmetric`: each pair evaluated
    once and added to both particles; the same outputs to round-off) or ``simd`` (:mod:`hemosph.physics.rates_simd`:
    the pair-once loop with its common pairs, two fluid particles of one block, in vector lanes; the same
    arguments and half list as ``symmetric``, the same outputs to round-off)."""
    if pairing not in PAIRINGS:
        raise ValueError(f"unknown pairing {pairing!r}; known: {', '.join(PAIRINGS)}")
    key = (kernel_name, wall_name, diffusion, bool(gradient), bool(shifting), periodic, tensile, pairing)
    if key in _CACHE:
        return _CACHE[key]
    if periodic is None:
        _CACHE[key] = by_period(make_rates(kernel_name, wall_name, diffusion, gradient, shifting, periodic=False,
                                           tensile=tensile, pairing=pairing),
                                make_rates(kernel_name, wall_name, diffusion, gradient, shifting, periodic=True,
                                           tensile=tensile, pairing=pairing),
                                RatesArgs._fields)
        return _CACHE[key]
    kernels.get(kernel_name)  # ValueError for an unknown kernel
    walls.treatment(wall_name)  # ... or wall treatment
    diff = lookup(DIFFUSION, diffusion, "density diffusion")
    tic = lookup(TENSILE, tensile, "tensile control")
    # the compile-time constants of the variant: numba folds the branches they guard and drops the dead code
    with_diff = diff > 0
    hydrostatic = diff == 2
    with_grad = bool(gradient)
    with_shift = bool(shifting)
    wrap = bool(periodic)
    label = "-".join([pairing, kernel_name, wall_name, diffusion] + [n for n, on in (
        ("gradient", with_grad), ("shifting", with_shift), ("periodic", wrap), ("sun2017", tic)) if on])
    constants = dict(kernel_name=kernel_name, wall_name=wall_name, with_diff=with_diff, hydrostatic=hydrostatic,
                     with_grad=with_grad, with_shift=with_shift, tic=tic, wrap=wrap, shift_r=SHIFT_R)
    template = {"symmetric": "hemosph.physics.rates_symmetric", "simd": "hemosph.physics.rates_simd",
                "gather": "hemosph.physics.rates_gather"}[pairing]
    _CACHE[key] = variants.load(template, constants, label).rates
    return _CACHE[key]
