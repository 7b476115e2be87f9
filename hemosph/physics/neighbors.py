"""Neighbour search: a cell linked list (counting sort) and an all-pairs search behind one interface.

Contract
--------
``build(method, x, y, radius, period_x)`` returns a :class:`NeighborList` in CSR form: the candidate
neighbours of particle i are ``index[offset[i]:offset[i+1]]`` (i itself excluded), every j with
``|r_i - r_j| < radius`` (minimum image in x when ``period_x > 0``), in a deterministic order.
Both methods return the same sets (tested); the order within a list differs.

The cell list uses square cells of side >= radius (Hockney & Eastwood 1981; the paper's "linked list",
Simpson 1995), filled by a counting sort, so a particle's candidates lie in its own and the eight
surrounding cells.  Both builders are gather-form parallel loops (count, prefix sum, fill), so the
result does not depend on the thread count.  The cell list tests each candidate's distance once: it sizes a
scratch buffer by the candidates (the populations of the 3 x 3 cells, no distance test), fills it in the one
distance pass and compacts it into the CSR arrays; only when that buffer would exceed
:data:`SINGLE_PASS_MAX` slots does it count in a first distance pass and fill in a second.  Both ways give
the same lists, entry for entry (tested).  The solver asks for ``radius = support + skin`` and
reuses a list until some particle has moved more than skin / 2 (Verlet 1967).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hemosph.config.kinds import FLUID
from hemosph.physics._numba import jit, pjit, prange
from hemosph.physics.registry import lookup

METHODS = ("cell_list", "all_pairs")


@dataclass
class NeighborList:
    offset: np.ndarray  # int64 (n + 1)
    index: np.ndarray  # int32 (offset[-1])
    radius: float
    method: str
    cell_order: np.ndarray | None = None  # particle indices sorted by cell (cell list only)
    # the half list of the pair-once rates (hemosph.physics.rates_symmetric), set by :func:`halve`
    half_offset: np.ndarray | None = None
    half_index: np.ndarray | None = None
    half_split: np.ndarray | None = None  # (2, n): end of i's common pairs, kinds at the split (halve with kinds)


@jit
def _halve(offset, index, nb):
    """CSR lists without the entries j < i of j in i's own block (blocks: nb contiguous index ranges
    [b n // nb, (b + 1) n // nb)), in one pass."""
    n = offset.shape[0] - 1
    start = np.zeros(n + 1, np.int64)
    out = np.empty(index.shape[0], np.int32)
    q = 0
    for b in range(nb):
        lo = (b * n) // nb
        for i in range(lo, ((b + 1) * n) // nb):
            for k in range(offset[i], offset[i + 1]):
                j = index[k]
                if j < lo or j > i:
                    out[q] = j
                    q += 1
            start[i + 1] = q
    return start, out[:q].copy()


@jit
def _halve_split(offset, index, nb, kind, fluid):
    """:func:`_halve` with i's common pairs first: for a fluid i, the fluid j > i of i's block (kind ``fluid``),
    then the rest in the list's order; also split (2, n): the end of each i's common pairs, and the kinds the
    split was made with."""
    n = offset.shape[0] - 1
    start = np.zeros(n + 1, np.int64)
    split = np.empty((2, n), np.int64)
    out = np.empty(index.shape[0], np.int32)
    q = 0
    for b in range(nb):
        lo = (b * n) // nb
        hi = ((b + 1) * n) // nb
        for i in range(lo, hi):
            fi = kind[i] == fluid
            for k in range(offset[i], offset[i + 1]):
                j = index[k]
                if fi and j > i and j < hi and kind[j] == fluid:
                    out[q] = j
                    q += 1
            split[0, i] = q
            split[1, i] = kind[i]
            for k in range(offset[i], offset[i + 1]):
                j = index[k]
                if (j < lo or j > i) and not (fi and j > i and j < hi and kind[j] == fluid):
                    out[q] = j
                    q += 1
            start[i + 1] = q
    return start, out[:q].copy(), split


def halve(nl: NeighborList, blocks: int, kind=None) -> NeighborList:
    """Attach to ``nl`` the half list of the pair-once rates: i's neighbours without those j < i in i's own
    block of ``blocks`` contiguous index ranges (each such pair is evaluated in j's loop).  With ``kind`` (the
    particles' kind codes; the ``simd`` pair loop, hemosph.physics.rates_simd) each fluid i's list holds first
    its fluid neighbours j > i of its own block, ``nl.half_split[0, i]`` is where they end and
    ``nl.half_split[1]`` the kinds they were chosen with (the loop compares them with the kinds it is given:
    a block where one changed before the next build goes by its own compaction).  Returns nl."""
    if kind is None:
        nl.half_offset, nl.half_index = _halve(nl.offset, nl.index, int(blocks))
        nl.half_split = None
    else:
        nl.half_offset, nl.half_index, nl.half_split = _halve_split(nl.offset, nl.index, int(blocks), kind,
                                                                    FLUID)
    return nl


@jit
def _cells(x, y, csx, csy, xmin, ymin, ncx):
    n = x.shape[0]
    cell = np.empty(n, np.int64)
    for i in range(n):
        cx = int((x[i] - xmin) / csx)
        cy = int((y[i] - ymin) / csy)
        cell[i] = cy * ncx + cx
    return cell


@jit
def _counting_sort(cell, ncell):
    """Counting sort of particles by cell: (start[ncell + 1], order[n])."""
    n = cell.shape[0]
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return start, order



@jit(inline="always")
def _within(x, y, i, j, period_x, r2max):
    """|r_i - r_j|^2 < r2max, with the minimum image in x where period_x > 0."""
    ddx = x[i] - x[j]
    if period_x > 0.0:
        ddx -= period_x * np.rint(ddx / period_x)
    ddy = y[i] - y[j]
    return ddx * ddx + ddy * ddy < r2max


@jit(inline="always")
def _visit(x, y, i, j, period_x, r2max, fill, index, k, cnt):
    """Count j (not i itself) as a neighbour of i when :func:`_within`, storing it at slot k when filling the
    lists; returns the next slot and the count."""
    if j != i and _within(x, y, i, j, period_x, r2max):
        if fill:
            index[k] = j
            k += 1
        cnt += 1
    return k, cnt


@jit(inline="always")
def _stencil(cx, cy, k, ncx, ncy, wrap_x):
    """Cell k (0..8, rows of dy = -1, 0, 1, each dx = -1, 0, 1) of the 3 x 3 block around the cell at column cx,
    row cy; -1 where it lies outside the grid (in x wrapped instead with ``wrap_x``)."""
    yy = cy + k // 3 - 1
    if yy < 0 or yy >= ncy:
        return -1
    xx = cx + k % 3 - 1
    if xx < 0 or xx >= ncx:
        if not wrap_x:
            return -1
        xx = xx % ncx
    return yy * ncx + xx


@pjit
def _cell_pass(x, y, cell, start, order, ncx, ncy, r2max, period_x, wrap_x, offset, index, counts):
    """Count (when index is empty) or fill the CSR lists: gather over the 3 x 3 cell block."""
    n = x.shape[0]
    fill = index.shape[0] > 0
    for i in prange(n):
        k = offset[i] if fill else 0
        cnt = 0
        cx = cell[i] % ncx  # once a particle: a division by a run-time value is slow
        cy = cell[i] // ncx
        for b in range(9):
            c = _stencil(cx, cy, b, ncx, ncy, wrap_x)
            if c < 0:
                continue
            for s in range(start[c], start[c + 1]):
                j = np.uint32(order[s])  # unsigned: no negative-index wrap-around code per read
                k, cnt = _visit(x, y, i, j, period_x, r2max, fill, index, k, cnt)
        counts[i] = cnt


@pjit
def _candidates(cell, start, ncx, ncy, wrap_x, counts):
    """Candidates of each particle: the populations of the 3 x 3 cell block :func:`_cell_pass` visits
    (itself included), without a distance test."""
    n = cell.shape[0]
    for i in prange(n):
        cnt = 0
        cx = cell[i] % ncx
        cy = cell[i] // ncx
        for b in range(9):
            c = _stencil(cx, cy, b, ncx, ncy, wrap_x)
            if c >= 0:
                cnt += start[c + 1] - start[c]
        counts[i] = cnt


@pjit
def _compact(src_offset, counts, src, offset, index):
    """Copy each particle's first counts[i] entries of ``src`` (from src_offset[i]) to index[offset[i]:]."""
    n = counts.shape[0]
    for i in prange(n):
        s = src_offset[i]
        d = offset[i]
        for k in range(counts[i]):
            index[d + k] = src[s + k]


SINGLE_PASS_MAX = 1 << 26  # candidate slots (int32, 256 MiB) up to which the cell list tests distances once


@jit
def _prefix(counts):
    n = counts.shape[0]
    off = np.zeros(n + 1, np.int64)
    for i in range(n):
        off[i + 1] = off[i] + counts[i]
    return off


class SpreadError(ValueError):
    """The particles span far more cells than there are particles (a run that has blown up): the cell grid
    would not fit in memory."""


MAX_CELLS_PER_PARTICLE = 64  # a grid of more cells than this per particle (plus 10^6) is refused


def build_cell_list(x, y, radius, period_x=0.0) -> NeighborList:
    """Cell-linked-list neighbour lists (see module docstring).  Raises :class:`SpreadError` when the
    particles' bounding box needs more than ``MAX_CELLS_PER_PARTICLE * n + 10^6`` cells (or holds a
    non-finite coordinate) instead of allocating a grid that cannot fit in memory."""
    n = x.shape[0]
    if n and not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise SpreadError("a particle coordinate is not finite")
    if period_x > 0 and radius > 0.5 * period_x:
        raise ValueError(f"neighbour radius {radius:g} exceeds half the x period {period_x:g}: the minimum image "
                         "would miss neighbours; make the periodic domain at least two kernel supports long")
    if period_x > 0:
        xmin = float(x.min())
        ncx = max(int(period_x / radius), 1)
        cs = period_x / ncx
        wrap = ncx >= 3
        if not wrap:  # too few cells to wrap safely: one cell spanning the period
            ncx, cs = 1, period_x * (1 + 1e-12)
        xs = xmin + ((x - xmin) % period_x)
    else:
        xmin = float(x.min()) - 1e-9
        cs = radius
        ncx = int((float(x.max()) - xmin) / cs) + 1
        wrap = False
        xs = x
    ymin = float(y.min()) - 1e-9
    span_y = (float(y.max()) - ymin) / radius
    if float(ncx) * (span_y + 1) > MAX_CELLS_PER_PARTICLE * n + 1e6:
        raise SpreadError(f"the particles span {float(x.max()) - float(x.min()):.3g} x {float(y.max()) - ymin:.3g} m, "
                          f"{float(ncx) * (span_y + 1):.3g} cells of {radius:.3g} m for {n} particles")
    ncy = int(span_y) + 1  # cells are at least the radius tall, whatever the period
    cell = _cells(xs, y, cs, radius, xmin, ymin, ncx)
    np.clip(cell, 0, ncx * ncy - 1, out=cell)
    start, order = _counting_sort(cell, ncx * ncy)
    counts = np.empty(n, np.int64)
    r2 = radius * radius
    _candidates(cell, start, ncx, ncy, wrap, counts)
    cand_off = _prefix(counts)
    if cand_off[-1] <= SINGLE_PASS_MAX:  # one distance pass into the candidates' slots, then compact
        buf = np.empty(cand_off[-1], np.int32)
        _cell_pass(x, y, cell, start, order, ncx, ncy, r2, float(period_x), wrap, cand_off, buf, counts)
        offset = _prefix(counts)
        index = np.empty(offset[-1], np.int32)
        _compact(cand_off, counts, buf, offset, index)
    else:  # count, then fill: two distance passes, no candidate buffer
        _cell_pass(x, y, cell, start, order, ncx, ncy, r2, float(period_x), wrap, np.zeros(n + 1, np.int64),
                   np.empty(0, np.int32), counts)
        offset = _prefix(counts)
        index = np.empty(offset[-1], np.int32)
        _cell_pass(x, y, cell, start, order, ncx, ncy, r2, float(period_x), wrap, offset, index, counts)
    return NeighborList(offset, index, radius, "cell_list", order)


@pjit
def _all_pass(x, y, r2max, period_x, offset, index, counts):
    n = x.shape[0]
    fill = index.shape[0] > 0
    for i in prange(n):
        k = offset[i] if fill else 0
        cnt = 0
        for j in range(n):
            k, cnt = _visit(x, y, i, j, period_x, r2max, fill, index, k, cnt)
        counts[i] = cnt


def build_all_pairs(x, y, radius, period_x=0.0) -> NeighborList:
    """O(N^2) reference search with the same output as :func:`build_cell_list`."""
    n = x.shape[0]
    counts = np.empty(n, np.int64)
    r2 = radius * radius
    _all_pass(x, y, r2, float(period_x), np.zeros(n + 1, np.int64), np.empty(0, np.int32), counts)
    offset = _prefix(counts)
    index = np.empty(offset[-1], np.int32)
    _all_pass(x, y, r2, float(period_x), offset, index, counts)
    return NeighborList(offset, index, radius, "all_pairs", None)


_BUILDERS = {"cell_list": build_cell_list, "all_pairs": build_all_pairs}


def build(method: str, x, y, radius: float, period_x: float = 0.0) -> NeighborList:
    """Neighbour lists by ``method`` (``cell_list`` or ``all_pairs``)."""
    fn = lookup(_BUILDERS, method, "neighbour search", METHODS)
    return fn(np.ascontiguousarray(x), np.ascontiguousarray(y), float(radius), float(period_x))


@jit
def moved_beyond(x, y, x_built, y_built, period_x, limit):
    """True when some particle has moved more than ``limit`` since the list was built (the solver's skin
    test, limit = skin / 2): |r - r_built|^2 >= limit^2 with the minimum image in x where period_x > 0.  Stops
    at the first such particle; the same arithmetic per particle as the numpy expression it replaced."""
    lim2 = limit * limit
    for i in range(x.shape[0]):
        ddx = x[i] - x_built[i]
        if period_x > 0:
            ddx -= period_x * np.rint(ddx / period_x)
        ddy = y[i] - y_built[i]
        if not ddx * ddx + ddy * ddy < lim2:
            return True
    return False


def cell_order(x, y, cs, period_x=0.0) -> np.ndarray:
    """A permutation that sorts particles by cell (row-major), for memory locality."""
    xmin = float(x.min()) - 1e-9
    ymin = float(y.min()) - 1e-9
    xs = x if period_x <= 0 else xmin + ((x - xmin) % period_x)
    ncx = int((float(xs.max()) - xmin) / cs) + 1
    ncy = int((float(y.max()) - ymin) / cs) + 1
    cell = _cells(xs, y, cs, cs, xmin, ymin, ncx)
    np.clip(cell, 0, ncx * ncy - 1, out=cell)
    return _counting_sort(cell, ncx * ncy)[1]
