"""SPH smoothing kernels in two dimensions: W(r, h), dW/dr(r, h), and a registry by name.

Contract
--------
Every registered kernel is a :class:`Kernel` with

* ``name``: the scene key (``numerics.kernel``),
* ``q_max``: the support radius in units of h (W = 0 for r >= q_max h),
* ``w_s(r, h)`` / ``dw_s(r, h)``: scalar compiled functions used inside the hot loops,
* ``w(r, h)`` / ``dwdr(r, h)``: numpy ufuncs of the same formulas for analysis code,
* ``norm``, ``wq_s(q)``, ``dwq_s(q)``: the same kernel as W = norm / h^2 wq(q) and dW/dr = norm / h^3
  dwq(q), q = r / h, for the hot loops, which hoist norm / h^k and 1 / h out of the pair loop (a
  multiplication by 1/h instead of a division per pair: values equal to ``w_s`` / ``dw_s`` to round-off).

All kernels are normalised so that the integral of W over the plane is 1.  The gradient of W with
respect to particle a's position is ``dW/dr * (x_a - x_b) / r``.

Registered: ``quartic`` (the paper, Violeau & Issa 2007), ``wendland_c2`` (Wendland 1995,
Dehnen & Aly 2012 normalisation) and ``cubic_spline`` (Monaghan & Lattanzio 1985).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba

from hemosph.config import formulations
from hemosph.physics._numba import jit
from hemosph.physics.registry import lookup

# the 2-D normalisations, from the kernels' records (module-level floats: numba freezes them as constants)
_QUARTIC_ALPHA = formulations.kernel("quartic").norm
_WENDLAND_ALPHA = formulations.kernel("wendland_c2").norm
_CUBIC_ALPHA = formulations.kernel("cubic_spline").norm


# --- quartic spline (the paper, eq. 2) --------------------------------------------------------
@jit
def quartic_wq(q):
    """The quartic's shape: W = alpha_d/h^2 * wq(q) (see :func:`quartic_w`)."""
    if q >= 2.5:
        return 0.0
    a = 2.5 - q
    s = a * a * a * a
    if q < 1.5:
        b = 1.5 - q
        s -= 5.0 * b * b * b * b
        if q < 0.5:
            c = 0.5 - q
            s += 10.0 * c * c * c * c
    return s


@jit
def quartic_dwq(q):
    """d wq / dq of the quartic: -4 (5/2-q)^3 + 20 (3/2-q)^3 - 40 (1/2-q)^3 (by range)."""
    if q >= 2.5:
        return 0.0
    a = 2.5 - q
    s = -4.0 * a * a * a
    if q < 1.5:
        b = 1.5 - q
        s += 20.0 * b * b * b
        if q < 0.5:
            c = 0.5 - q
            s -= 40.0 * c * c * c
    return s


@jit
def quartic_w(r, h):
    """Quartic (M5) spline, paper eq. (2), Violeau & Issa (2007):

    W = alpha_d/h^2 * [ (5/2-q)^4 - 5 (3/2-q)^4 + 10 (1/2-q)^4 ]   0 <= q < 1/2
                    [ (5/2-q)^4 - 5 (3/2-q)^4 ]                   1/2 <= q < 3/2
                    [ (5/2-q)^4 ]                                 3/2 <= q < 5/2
    with q = r/h and alpha_d = 96/(1199 pi); zero for q >= 5/2.
    """
    return _QUARTIC_ALPHA / (h * h) * quartic_wq(r / h)


@jit
def quartic_dw(r, h):
    """dW/dr of the quartic spline: alpha_d/h^3 * [-4 (5/2-q)^3 + 20 (3/2-q)^3 - 40 (1/2-q)^3] (by range)."""
    return _QUARTIC_ALPHA / (h * h * h) * quartic_dwq(r / h)


# --- Wendland C2 ------------------------------------------------------------------------------
@jit
def wendland_c2_wq(q):
    """Wendland C2's shape: W = 7/(4 pi h^2) * wq(q), wq = (1 - q/2)^4 (2q + 1) for q < 2."""
    if q >= 2.0:
        return 0.0
    a = 1.0 - 0.5 * q
    return a * a * a * a * (2.0 * q + 1.0)


@jit
def wendland_c2_dwq(q):
    """d wq / dq of Wendland C2: -5 q (1 - q/2)^3 for q < 2."""
    if q >= 2.0:
        return 0.0
    a = 1.0 - 0.5 * q
    return (-5.0 * q) * a * a * a


@jit
def wendland_c2_w(r, h):
    """Wendland C2 in 2D (Wendland 1995; Dehnen & Aly 2012): W = 7/(4 pi h^2) (1 - q/2)^4 (2q + 1), q < 2."""
    return _WENDLAND_ALPHA / (h * h) * wendland_c2_wq(r / h)


@jit
def wendland_c2_dw(r, h):
    """dW/dr of Wendland C2: 7/(4 pi h^3) * (-5 q) (1 - q/2)^3, q < 2."""
    return _WENDLAND_ALPHA / (h * h * h) * wendland_c2_dwq(r / h)


# --- cubic spline -----------------------------------------------------------------------------
@jit
def cubic_spline_wq(q):
    """The cubic spline's shape: W = sigma/h^2 * wq(q), wq = 1 - 3/2 q^2 + 3/4 q^3 (q < 1), (2 - q)^3 / 4
    (1 <= q < 2)."""
    if q >= 2.0:
        return 0.0
    if q < 1.0:
        return 1.0 - 1.5 * q * q + 0.75 * q * q * q
    a = 2.0 - q
    return 0.25 * a * a * a


@jit
def cubic_spline_dwq(q):
    """d wq / dq of the cubic spline: -3 q + 9/4 q^2 (q < 1), -3/4 (2 - q)^2 (1 <= q < 2)."""
    if q >= 2.0:
        return 0.0
    if q < 1.0:
        return -3.0 * q + 2.25 * q * q
    a = 2.0 - q
    return -0.75 * a * a


@jit
def cubic_spline_w(r, h):
    """Cubic B-spline in 2D (Monaghan & Lattanzio 1985), sigma = 10/(7 pi h^2):

    W = sigma [1 - 3/2 q^2 + 3/4 q^3] (q < 1),  sigma/4 (2 - q)^3 (1 <= q < 2),  0 beyond.
    """
    return _CUBIC_ALPHA / (h * h) * cubic_spline_wq(r / h)


@jit
def cubic_spline_dw(r, h):
    """dW/dr of the cubic spline: sigma/h [-3 q + 9/4 q^2] (q < 1), -3/4 sigma/h (2 - q)^2 (1 <= q < 2)."""
    return _CUBIC_ALPHA / (h * h * h) * cubic_spline_dwq(r / h)


@dataclass(frozen=True)
class Kernel:
    """One registered kernel (see the module docstring); its support and normalisation come from its record in
    :mod:`hemosph.config.formulations`.  ``w(r, h)`` and ``dwdr(r, h)`` are numpy ufuncs, compiled on first use
    (nothing is compiled when this module is imported)."""

    name: str
    q_max: float
    w_s: Callable
    dw_s: Callable
    reference: str
    norm: float  # W = norm / h^2 * wq(r / h), dW/dr = norm / h^3 * dwq(r / h)
    wq_s: Callable
    dwq_s: Callable

    def support(self, h: float) -> float:
        """Support radius in metres for smoothing length h."""
        return self.q_max * h

    @property
    def w(self) -> Callable:
        """W(r, h) as a numpy ufunc."""
        return _ufunc(self.w_s)

    @property
    def dwdr(self) -> Callable:
        """dW/dr(r, h) as a numpy ufunc."""
        return _ufunc(self.dw_s)


_UFUNCS: dict = {}


def _ufunc(f):
    if f not in _UFUNCS:
        _UFUNCS[f] = numba.vectorize(["float64(float64, float64)"], nopython=True)(f.py_func)
    return _UFUNCS[f]


REGISTRY: dict[str, Kernel] = {}


def register(name, w_s, dw_s, wq_s, dwq_s):
    """Register the compiled functions of the kernel ``name``, whose record (support, normalisation, reference)
    is in :mod:`hemosph.config.formulations`."""
    rec = formulations.kernel(name)
    REGISTRY[name] = Kernel(name, rec.q_max, w_s, dw_s, rec.reference, rec.norm, wq_s, dwq_s)


register("quartic", quartic_w, quartic_dw, quartic_wq, quartic_dwq)
register("wendland_c2", wendland_c2_w, wendland_c2_dw, wendland_c2_wq, wendland_c2_dwq)
register("cubic_spline", cubic_spline_w, cubic_spline_dw, cubic_spline_wq, cubic_spline_dwq)
assert set(REGISTRY) == set(formulations.choices("numerics.kernel")), "a kernel record without compiled code"


def get(name: str) -> Kernel:
    """Return the kernel registered under ``name`` (ValueError listing the known names otherwise)."""
    return lookup(REGISTRY, name, "kernel", sorted(REGISTRY))


def names() -> list[str]:
    return sorted(REGISTRY)
