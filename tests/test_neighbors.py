"""Tier 2: the cell list against all-pairs and a brute-force reference on random clouds."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import neighbour_sets

from hemosph.physics import neighbors


def _sets(nl):
    return {i: set(nl.index[nl.offset[i]:nl.offset[i + 1]].tolist()) for i in range(len(nl.offset) - 1)}


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 120), seed=st.integers(0, 2**31 - 1), radius=st.floats(0.03, 0.6),
       aspect=st.floats(0.2, 3.0), periodic=st.booleans())
def test_cell_list_equals_all_pairs(n, seed, radius, aspect, periodic):
    rng = np.random.default_rng(seed)
    x = rng.random(n) * aspect
    y = rng.random(n)
    period = aspect if periodic else 0.0
    if periodic and radius > 0.5 * aspect:
        radius = 0.5 * aspect  # larger radii are refused (test below)
    a = neighbors.build("cell_list", x, y, radius, period)
    b = neighbors.build("all_pairs", x, y, radius, period)
    sa, sb = _sets(a), _sets(b)
    assert sa == sb
    assert all(len(v) == a.offset[i + 1] - a.offset[i] for i, v in sa.items())  # no duplicates


def test_against_brute_force_reference_with_clusters():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(0.5, 0.01, 40), rng.random(60)])
    y = np.concatenate([rng.normal(0.5, 0.01, 40), rng.random(60)])
    for period in (0.0, 1.0):
        nl = neighbors.build("cell_list", x, y, 0.1, period)
        assert _sets(nl) == neighbour_sets(x, y, 0.1, period)


def test_periodic_cell_height_at_least_the_radius():
    """Regression (found by hypothesis: n=2, seed=52, radius=0.5625, period=0.25): the cells were
    period / ncx tall in y, shorter than the radius when the period was, so the 3 x 3 stencil missed
    neighbours above and below.  Cells are now at least the radius tall, and radii above half the
    period are refused (next test)."""
    rng = np.random.default_rng(52)
    x, y = rng.random(60) * 0.25, rng.random(60) * 2.0
    nl = neighbors.build("cell_list", x, y, 0.12, 0.25)
    assert _sets(nl) == neighbour_sets(x, y, 0.12, 0.25)


def test_radius_beyond_half_the_period_is_refused():
    import pytest

    with pytest.raises(ValueError, match="exceeds half the x period"):
        neighbors.build("cell_list", np.zeros(3), np.zeros(3), 0.6, 1.0)


def test_unknown_method_named():
    import pytest

    with pytest.raises(ValueError, match="unknown neighbour search 'kd'"):
        neighbors.build("kd", np.zeros(2), np.zeros(2), 1.0)


def test_cell_list_refuses_a_blown_up_spread_instead_of_running_out_of_memory():
    """Regression: a run that blew up between two guard checks had particles ~1e8 m apart and the cell grid
    of build_cell_list took all memory (the CLI died with SIGKILL instead of exiting with code 3)."""
    x = np.array([0.0, 0.1, 1e8])
    y = np.array([0.0, 0.1, -1e8])
    with pytest.raises(neighbors.SpreadError, match="cells"):
        neighbors.build_cell_list(x, y, 0.01)
    with pytest.raises(neighbors.SpreadError, match="not finite"):
        neighbors.build_cell_list(np.array([0.0, np.nan]), np.zeros(2), 0.01)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 150), seed=st.integers(0, 2**31 - 1), radius=st.floats(0.03, 0.5), periodic=st.booleans())
def test_one_distance_pass_gives_the_two_pass_lists_entry_for_entry(n, seed, radius, periodic):
    """The cell list fills a candidates-sized buffer in one distance pass and compacts it; above
    SINGLE_PASS_MAX slots it counts and fills in two passes.  Both must give the same CSR arrays, in the same
    order (the pair loops' sums follow it: a different order would move results at round-off)."""
    rng = np.random.default_rng(seed)
    x, y = rng.random(n), rng.random(n)
    period = 1.0 if periodic else 0.0
    one = neighbors.build("cell_list", x, y, radius, period)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(neighbors, "SINGLE_PASS_MAX", -1)
        two = neighbors.build("cell_list", x, y, radius, period)
    assert np.array_equal(one.offset, two.offset)
    assert np.array_equal(one.index, two.index)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 60), seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-4, 0.3), periodic=st.booleans())
def test_skin_test_equals_the_numpy_expression(n, seed, scale, periodic):
    """The solver's rebuild test, compiled (neighbors.moved_beyond), decides as the numpy expression it
    replaced: max |r - r_built|^2 (minimum image) < (skin / 2)^2 keeps the list."""
    rng = np.random.default_rng(seed)
    xb, yb = rng.random(n), rng.random(n)
    x, y = xb + scale * rng.standard_normal(n), yb + scale * rng.standard_normal(n)
    period = 1.0 if periodic else 0.0
    if periodic:
        x = np.mod(x, 1.0)
    limit = 0.1
    dx = x - xb
    if period > 0:
        dx -= period * np.rint(dx / period)
    keep = float(np.max(dx * dx + (y - yb) ** 2)) < limit ** 2
    assert neighbors.moved_beyond(x, y, xb, yb, period, limit) == (not keep)
