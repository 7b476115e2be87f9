"""Tier 1, math properties of every registered kernel: unit integral, zero first moment,
dW/dr equal to a numerical derivative of W, compact support, positivity."""

import numpy as np
import pytest

from hemosph.physics import kernels

NAMES = kernels.names()


def _lattice_sums(k, h, dx):
    R = k.q_max * h
    n = int(np.ceil(R / dx)) + 1
    g = np.arange(-n, n + 1) * dx
    X, Y = np.meshgrid(g + 0.3 * dx, g - 0.17 * dx)  # an off-centre evaluation point
    r = np.hypot(X, Y)
    w = k.w(r, np.full_like(r, h))
    return X, Y, w


@pytest.mark.parametrize("name", NAMES)
def test_unit_integral_on_fine_lattice(name):
    k = kernels.get(name)
    X, Y, w = _lattice_sums(k, 1.0, 0.01)
    assert abs(w.sum() * 0.01**2 - 1.0) < 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_zero_first_moment(name):
    k = kernels.get(name)
    X, Y, w = _lattice_sums(k, 1.0, 0.01)
    assert abs((X * w).sum() * 1e-4) < 1e-6
    assert abs((Y * w).sum() * 1e-4) < 1e-6


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("h", [0.5, 1.0, 0.0125])
def test_derivative_matches_numerical_derivative(name, h):
    k = kernels.get(name)
    r = np.linspace(0.01, k.q_max * 0.999, 400) * h
    eps = 1e-6 * h
    hh = np.full_like(r, h)
    num = (k.w(r + eps, hh) - k.w(r - eps, hh)) / (2 * eps)
    ana = k.dwdr(r, hh)
    scale = np.abs(ana).max()
    assert np.max(np.abs(num - ana)) < 1e-6 * scale


@pytest.mark.parametrize("name", NAMES)
def test_compact_support_and_positivity(name):
    k = kernels.get(name)
    h = 0.7
    r = np.linspace(0, 4 * h, 2001)
    hh = np.full_like(r, h)
    w = k.w(r, hh)
    out = r >= k.q_max * h
    assert np.all(w[out] == 0) and np.all(k.dwdr(r, hh)[out] == 0)
    assert np.all(w[~out] >= 0) and w[0] > 0
    # continuous at the support edge, monotone decreasing inside it
    assert k.w_s(k.q_max * h * (1 - 1e-9), h) < 1e-12 * w[0]
    assert np.all(np.diff(w[~out]) <= 1e-15)


def test_quartic_is_the_papers_formula():
    """Eq. (2): alpha_d/h^2 [(5/2-q)^4 - 5(3/2-q)^4 + 10(1/2-q)^4] at q = 0 is 115/8 alpha_d/h^2."""
    k = kernels.get("quartic")
    alpha = 96 / (1199 * np.pi)
    assert k.w_s(0.0, 1.0) == pytest.approx(alpha * (2.5**4 - 5 * 1.5**4 + 10 * 0.5**4), rel=1e-14)
    assert k.w_s(2.0, 1.0) == pytest.approx(alpha * 0.5**4, rel=1e-14)
    assert k.q_max == 2.5


def test_unknown_kernel_is_named():
    with pytest.raises(ValueError, match="unknown kernel 'gauss'"):
        kernels.get("gauss")
