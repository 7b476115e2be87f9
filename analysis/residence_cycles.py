"""Residence time cycle by cycle: Kaplan-Meier per cycle of entry, phase-averaged maps, the stagnant area,
residence by entry phase (E wave / A wave) and the mean exposure time per region.

Contract
--------
* Cycles as in :mod:`analysis.residence`: cycle ``k = 0, 1, ...`` is ``(t0 + k T, t0 + (k + 1) T]``; an entry at
  time t belongs to cycle ``k = ceil((t - t0) / T) - 1`` (:func:`entry_cycle`).  The *periodic-state criterion*
  is a parameter, ``first_cycle`` (0-based, default 1): cycles before it are the start-up and are left out
  of every pooled figure here.  The default drops the first cycle (cycle 0, "cycle 1" counted from one), whose
  inflow meets a ventricle still at rest.  Only *complete* cycles of entry (``t0 + (k + 1) T <= t_end``) are
  kept, so that every cycle contributes the same phases of entry.
* Residence times come from :func:`analysis.residence.residence_times` (first entry to final exit, right-censored
  at ``t_end``); the functions taking ``times`` accept any table with its columns ``t_in, duration, observed``
  (and ``m`` for mass weights), so they can be checked on constructed tables.
* Maps are the particle ages interpolated onto one grid (:func:`analysis.residence.residence_map`); the phase
  average is the mean and the sample standard deviation (ddof = 1) over the cycles at the same phase, node by
  node, NaN where a node is outside the fluid in some cycle or fewer than two cycles are there.
* Regions: a run with ``tracking.regions`` records every crossing of a tracked particle as ``region_entered`` /
  ``region_left`` events (the events table's ``region`` column; the memberships at t = 0 are entries at t = 0).
  :func:`region_exposure` turns them into visits and the mean exposure time per region.
* Plain numpy and pandas; the store is read through :mod:`hemosph.io` (via :mod:`analysis.residence`) only.  SI
  units; in 2-D areas are m^2 (volumes per unit depth).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import residence

__all__ = [
    "entry_cycle",
    "complete_cycles",
    "CycleKM",
    "km_by_entry_cycle",
    "restricted_mean",
    "entry_phase_split",
    "PhaseMaps",
    "phase_maps",
    "phase_average",
    "stagnant_area",
    "stagnant_volume",
    "region_visits",
    "region_exposure",
]

_ROUND = 1e-9


# ------------------------------------------------------------------------------------------------ cycles
def entry_cycle(t, period: float, t0: float = 0.0) -> np.ndarray:
    """Cycle index of times ``t`` by the rule of :mod:`analysis.residence`: ``k = ceil((t - t0) / T) - 1`` (an
    event at ``t0 + k T`` closes cycle ``k - 1``), with a relative tolerance of 1e-9 on the boundaries; -1 for
    ``t <= t0``."""
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period must be > 0, got {period!r}")
    x = (np.asarray(t, dtype=np.float64) - t0) / period
    return np.maximum(np.ceil(x - _ROUND).astype(np.int64) - 1, -1)


def complete_cycles(period: float, t_end: float, t0: float = 0.0) -> int:
    """Number of complete cycles ``(t0 + k T, t0 + (k + 1) T]`` with ``t0 + (k + 1) T <= t_end`` (round-off
    tolerant)."""
    return max(0, int(math.floor((t_end - t0) / period * (1 + _ROUND) + _ROUND)))


# ------------------------------------------------------------------------------------- Kaplan-Meier per cycle
@dataclass(frozen=True)
class CycleKM:
    """Kaplan-Meier curves of the blood that entered in each cycle (``curves``: cycle -> estimate), the curve
    of the cycles ``first_cycle`` and later pooled (``pooled``; None when there is none), and the table
    ``summary`` (one row per cycle of entry: particles, left, censored, median [s], S(T), restricted mean to
    T [s], included)."""

    period: float
    t0: float
    first_cycle: int
    curves: dict
    pooled: residence.KaplanMeier | None
    summary: pd.DataFrame
    excluded: tuple = ()


def restricted_mean(km: residence.KaplanMeier, horizon: float) -> float:
    """Restricted mean residence time ``RMST(tau) = int_0^tau S(t) dt`` of a Kaplan-Meier estimate (the
    area under the step function up to ``tau``; Royston & Parmar 2013, *Restricted mean survival time: an
    alternative to the hazard ratio for the design and analysis of randomized trials with a time-to-event
    outcome*, BMC Med. Res. Methodol. 13, 152).  Unlike the mean of the observed durations it is not biased by
    censoring as long as the follow-up reaches ``tau``."""
    tau = float(horizon)
    t = np.concatenate([[0.0], km.t[km.t < tau], [tau]])
    s = np.concatenate([[1.0], km.survival[km.t < tau]])
    return float(np.sum(s * np.diff(t)))


def _by_entry_cycle(times: pd.DataFrame, period: float, t0: float, t_end: float | None, weights: str | None):
    """(t_in, duration, observed, weight, t_end, complete cycles, entry cycle) of a residence-times table;
    ``t_end`` defaults to the last entry plus its duration."""
    t_in = times["t_in"].to_numpy(np.float64)
    dur = times["duration"].to_numpy(np.float64)
    obs = times["observed"].to_numpy(bool)
    w = times[weights].to_numpy(np.float64) if weights else np.ones(len(times))
    if t_end is None:
        t_end = float(np.max(t_in + dur)) if len(times) else t0
    return t_in, dur, obs, w, t_end, complete_cycles(period, t_end, t0), entry_cycle(t_in, period, t0)


def km_by_entry_cycle(times: pd.DataFrame, period: float, *, t0: float = 0.0, first_cycle: int = 1,
                      t_end: float | None = None, weights: str | None = "m") -> CycleKM:
    """Kaplan-Meier survival of the residence time per cycle of entry, and pooled over the periodic state.

    ``times``: a :func:`analysis.residence.residence_times` table (``t_in``, ``duration``, ``observed``, ``m``)
    of the cohort to analyse (e.g. the inflow).  Each particle is put in its cycle of entry
    (:func:`entry_cycle`); for each complete cycle of entry (``t0 + (k + 1) T <= t_end``, ``t_end`` default the
    largest ``t_in + duration``) the product-limit estimate (Kaplan & Meier 1958,
    :func:`analysis.residence.kaplan_meier`)::

        S_k(t) = prod_{t_i <= t} (1 - d_i / n_i)   over the particles that entered in cycle k

    weighted by ``weights`` (a column, default the mass ``m``; None: counts).  ``pooled`` is the estimate over
    the cycles ``k >= first_cycle`` together: the periodic-state criterion, a parameter (default 1: the
    start-up cycle 0 is left out, not pooled).  ``summary`` has per cycle: particles, left, censored, the
    median, S(T) (the fraction still inside one cycle after entry) and the restricted mean to T
    (:func:`restricted_mean`), both from the censored estimate and NaN where no particle of the cycle could be
    followed for T (``t_end - t_in < T`` for all), and whether the cycle is in the pool.
    """
    if int(first_cycle) < 0:
        raise ValueError(f"first_cycle must be >= 0, got {first_cycle!r}")
    first_cycle = int(first_cycle)
    t_in, dur, obs, w, t_end, n_cyc, k = _by_entry_cycle(times, period, t0, t_end, weights)
    curves, rows = {}, []
    for c in range(n_cyc):
        sel = k == c
        if not sel.any():
            continue
        km = residence.kaplan_meier(dur[sel], obs[sel], w[sel])
        curves[c] = km
        reach = bool(np.any(t_end - t_in[sel] >= period * (1 - _ROUND)))  # someone could be followed to T
        rows.append({"cycle": c, "t_start": t0 + c * period, "t_end": t0 + (c + 1) * period,
                     "particles": int(sel.sum()), "left": int(obs[sel].sum()), "censored": int((~obs[sel]).sum()),
                     "median_s": km.median(), "S_T": float(km(period * (1 - 1e-12))) if reach else math.nan,
                     "rmst_T_s": restricted_mean(km, period) if reach else math.nan,
                     "included": c >= first_cycle})
    pool = (k >= first_cycle) & (k < n_cyc)
    pooled = residence.kaplan_meier(dur[pool], obs[pool], w[pool]) if pool.any() else None
    excluded = tuple(c for c in curves if c < first_cycle)
    return CycleKM(period=float(period), t0=float(t0), first_cycle=first_cycle, curves=curves, pooled=pooled,
                   summary=pd.DataFrame(rows), excluded=excluded)


# ------------------------------------------------------------------------------------------- entry phase
def entry_phase_split(times: pd.DataFrame, period: float, waves: Sequence[tuple[str, float, float]], *,
                      t0: float = 0.0, first_cycle: int = 1, t_end: float | None = None,
                      weights: str | None = "m") -> tuple[pd.DataFrame, dict]:
    """Residence time by the phase of entry: the blood that came in during each inflow wave (E wave, A wave).

    ``waves``: ``(label, start, end)`` phases [s into the cycle], e.g. :func:`analysis.residence.inflow_waves`
    of the inlet's law (the runs of u > 0 of its ``t_table`` / ``u_table``).  A particle of ``times`` whose
    entry phase ``phi = (t_in - t0) - T k`` (k its :func:`entry_cycle`) lies in ``[start, end]`` belongs to that
    wave (the first that holds it), else to ``"other"``; only complete cycles of entry ``k >= first_cycle`` are
    used (the periodic-state criterion of :func:`km_by_entry_cycle`).  Per group: particles, volume weight,
    the Kaplan-Meier median [s], ``S(T)`` (fraction still inside one cycle after entry) and the restricted mean
    residence time to T, ``int_0^T S dt`` (:func:`restricted_mean`), each from the product-limit estimate with
    right censoring (Kaplan & Meier 1958); S(T) and the restricted mean are NaN when no particle of the group
    could be followed for T.  Returns ``(table, {label: KaplanMeier})``.
    """
    t_in, dur, obs, w, t_end, n_cyc, k = _by_entry_cycle(times, period, t0, t_end, weights)
    use = (k >= int(first_cycle)) & (k < n_cyc)
    phase = (t_in - t0) - k * period
    label = np.full(len(times), "other", dtype=object)
    free = np.ones(len(times), bool)
    for lab, a, b in waves:
        m = free & (phase >= a - _ROUND * period) & (phase <= b + _ROUND * period)
        label[m] = lab
        free &= ~m
    rows, curves = [], {}
    for lab in [wv[0] for wv in waves] + ["other"]:
        sel = use & (label == lab)
        if not sel.any():
            continue
        km = residence.kaplan_meier(dur[sel], obs[sel], w[sel])
        curves[lab] = km
        reach = bool(np.any(t_end - t_in[sel] >= period * (1 - _ROUND)))
        rows.append({"entry phase": lab, "particles": int(sel.sum()), "weight": float(w[sel].sum()),
                     "left": int(obs[sel].sum()), "censored": int((~obs[sel]).sum()), "median_s": km.median(),
                     "S_T": float(km(period * (1 - 1e-12))) if reach else math.nan,
                     "rmst_T_s": restricted_mean(km, period) if reach else math.nan})
    return pd.DataFrame(rows), curves


# ------------------------------------------------------------------------------------ phase-averaged maps
def phase_average(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node-by-node mean, sample standard deviation (ddof = 1) and count of the finite values of ``stack``
    ``(n_cycles, ny, nx)``: ``mean = sum T_k / n``, ``std = sqrt(sum (T_k - mean)^2 / (n - 1))`` -- the phase
    average of a periodic flow and its cycle-to-cycle spread (Reynolds & Hussain 1972, *The mechanics of an
    organized wave in turbulent shear flow. Part 3*, J. Fluid Mech. 54, 263-288).  A node is kept only where
    every cycle is finite (the same fluid region in each); NaN elsewhere, std NaN for n < 2."""
    a = np.asarray(stack, dtype=np.float64)
    if a.ndim != 3 or a.shape[0] < 1:
        raise ValueError("stack must be (n_cycles >= 1, ny, nx)")
    ok = np.all(np.isfinite(a), axis=0)
    n = a.shape[0]
    with np.errstate(invalid="ignore"):
        mean = np.where(ok, a.mean(axis=0), np.nan)
        std = np.where(ok, a.std(axis=0, ddof=1), np.nan) if n >= 2 else np.full(a.shape[1:], np.nan)
    return mean, std, np.where(ok, n, 0)


@dataclass
class PhaseMaps:
    """Residence-time maps at ``phases`` [s into the cycle], over the cycles ``cycles``: ``mean`` and ``std``
    ``(n_phases, ny, nx)`` [s] on the grid ``X, Y`` [m]; ``times[p]`` the sample times used (one per cycle),
    ``skipped`` what was left out and why."""

    X: np.ndarray
    Y: np.ndarray
    phases: np.ndarray
    cycles: tuple
    mean: np.ndarray
    std: np.ndarray
    times: list
    skipped: list = field(default_factory=list)


def phase_maps(store, period: float, phases: Sequence[float], *, t0: float = 0.0, first_cycle: int = 1,
               nx: int = 80, bounds=None, tolerance: float | None = None, t_end: float | None = None) -> PhaseMaps:
    """Residence-time maps averaged over the cycles at equal phases, with their spread.

    For each phase phi and each complete cycle ``k >= first_cycle`` (the periodic-state criterion of
    :func:`km_by_entry_cycle`), the particle ages at the sample step nearest ``t0 + k T + phi`` interpolated
    onto one grid (:func:`analysis.residence.residence_map`, SPH with Shepard normalisation, Monaghan 1992),
    then node by node the mean and the standard deviation over the cycles (:func:`phase_average`).  A sample
    more than ``tolerance`` (default: the scene's ``tracking.interval``, else T / 100) from the wanted time is
    not used (listed in ``skipped``).  ``bounds`` (first and last nodes, m) default to the outline's box.
    ValueError when no cycle is left.
    """
    st = residence.as_store(store)
    t_end = residence.store_t_end(st) if t_end is None else float(t_end)
    n_cyc = complete_cycles(period, t_end, t0)
    cycles = tuple(range(int(first_cycle), n_cyc))
    if not cycles:
        raise ValueError(f"no complete cycle from cycle {first_cycle} on (the store ends at t = {t_end:.4g} s, "
                         f"{n_cyc} complete cycle(s) of T = {period:.4g} s)")
    if tolerance is None:
        iv = residence.scene_dict(st).get("tracking", {}).get("interval")
        tolerance = 0.51 * float(iv) if iv else period / 100.0
    if bounds is None:
        ol = residence.store_outline(st)
        if ol is not None:
            x0, x1, y0, y1 = ol[:, 0].min(), ol[:, 0].max(), ol[:, 1].min(), ol[:, 1].max()
            cx = (x1 - x0) / nx
            ny = max(2, int(round(nx * (y1 - y0) / (x1 - x0))))
            cy = (y1 - y0) / ny
            bounds = (x0 + cx / 2, x1 - cx / 2, y0 + cy / 2, y1 - cy / 2)
    means, stds, used, skipped = [], [], [], []
    X = Y = None
    for phi in phases:
        stack, ts = [], []
        for k in cycles:
            t = t0 + k * period + float(phi)
            Xk, Yk, T, tk = residence.residence_map(st, t, nx=nx, bounds=bounds)
            if bounds is None:  # fix the grid on the first map
                bounds = (float(Xk[0, 0]), float(Xk[0, -1]), float(Yk[0, 0]), float(Yk[-1, 0]))
            if abs(tk - t) > tolerance:
                skipped.append(f"phase {phi:g} s of cycle {k}: nearest sample at t = {tk:.4g} s, {abs(tk - t):.3g} s "
                               f"from {t:.4g} s")
                continue
            X, Y = Xk, Yk
            stack.append(T)
            ts.append(tk)
        if not stack:
            raise ValueError(f"no sample near phase {phi:g} s in cycles {list(cycles)}")
        mean, std, _ = phase_average(np.array(stack))
        means.append(mean)
        stds.append(std)
        used.append(ts)
    return PhaseMaps(X=X, Y=Y, phases=np.asarray(phases, float), cycles=cycles, mean=np.array(means),
                     std=np.array(stds), times=used, skipped=skipped)


# --------------------------------------------------------------------------------------------- stagnation
def stagnant_area(X, Y, T, threshold: float) -> dict:
    """Area of a gridded residence-time field above ``threshold`` (e.g. 2 cycles): the stagnant region.

    With nodes at the centres of cells of ``dx x dy`` (a regular ``indexing='xy'`` grid)::

        A_stagnant = dx dy #{nodes: T > threshold},   A_fluid = dx dy #{nodes: T finite}

    and ``fraction = A_stagnant / A_fluid`` (NaN nodes are outside the fluid).  Returns ``{"area": m^2,
    "fluid_area": m^2, "fraction": -, "threshold": s}``.
    """
    X, Y, T = (np.asarray(a, dtype=np.float64) for a in (X, Y, T))
    if X.ndim != 2 or X.shape != T.shape or Y.shape != T.shape:
        raise ValueError("X, Y, T must be 2-D arrays of one shape")
    dx = abs(X[0, 1] - X[0, 0]) if X.shape[1] > 1 else math.nan
    dy = abs(Y[1, 0] - Y[0, 0]) if X.shape[0] > 1 else math.nan
    fluid = np.isfinite(T)
    with np.errstate(invalid="ignore"):
        stag = fluid & (T > threshold)
    cell = dx * dy
    a_f = float(cell * fluid.sum())
    a_s = float(cell * stag.sum())
    return {"area": a_s, "fluid_area": a_f, "fraction": a_s / a_f if a_f > 0 else math.nan,
            "threshold": float(threshold)}


def stagnant_volume(snapshot: pd.DataFrame, threshold: float, rho0: float) -> dict:
    """The stagnant volume from the particles themselves: ``V_s = sum_{age_b > threshold} m_b / rho0`` over the
    fluid particles of an :func:`analysis.residence.age_snapshot`, beside ``V = sum_b m_b / rho0`` and the
    fraction ``V_s / V`` (no grid; in 2-D areas, m^2).  Returns ``{"area", "fluid_area", "fraction",
    "threshold"}`` as :func:`stagnant_area`."""
    m = snapshot["m"].to_numpy(np.float64) / float(rho0)
    age = snapshot["age"].to_numpy(np.float64)
    v = float(m.sum())
    vs = float(m[age > threshold].sum())
    return {"area": vs, "fluid_area": v, "fraction": vs / v if v > 0 else math.nan, "threshold": float(threshold)}


# ------------------------------------------------------------------------------------------------ regions
def region_visits(events: pd.DataFrame, *, t_end: float) -> pd.DataFrame:
    """Visits of tracked particles to the named regions from the crossing events.

    ``events``: the store's events (``id, t, event, region``); each ``region_entered`` opens a visit of (id,
    region), the next ``region_left`` of the same pair closes it.  A visit still open at ``t_end`` is
    right-censored there (``observed = False``); a ``region_left`` without an entry before it (not written by
    the solver, which records the memberships at t = 0 as entries) opens at the first event time.  Columns:
    ``region, id, t_in, t_out, duration, observed``.
    """
    cols = ["region", "id", "t_in", "t_out", "duration", "observed"]
    if events.empty or not {"id", "t", "event", "region"} <= set(events.columns):
        return pd.DataFrame({c: [] for c in cols})
    ev = events[events["event"].astype(str).isin(["region_entered", "region_left"])]
    ev = ev[ev["region"].astype(str) != ""]
    if ev.empty:
        return pd.DataFrame({c: [] for c in cols})
    ev = pd.DataFrame({"region": ev["region"].astype(str).to_numpy(), "id": ev["id"].to_numpy(np.int64),
                       "t": ev["t"].to_numpy(np.float64), "inside": (ev["event"].astype(str) == "region_entered")})
    ev = ev.sort_values(["region", "id", "t", "inside"], ascending=[True, True, True, True], kind="stable",
                        ignore_index=True)
    t_first = float(ev["t"].min())
    rows = []
    for (reg, pid), g in ev.groupby(["region", "id"], sort=True):
        t_open = None
        for t, ins in zip(g["t"].to_numpy(), g["inside"].to_numpy()):
            if ins and t_open is None:
                t_open = t
            elif not ins:
                a = t_first if t_open is None else t_open
                rows.append((reg, pid, a, t, t - a, True))
                t_open = None
        if t_open is not None:
            rows.append((reg, pid, t_open, math.nan, float(t_end) - t_open, False))
    return pd.DataFrame(rows, columns=cols)


def region_exposure(events: pd.DataFrame, *, t_end: float, window: tuple[float, float] | None = None) -> pd.DataFrame:
    """Mean exposure time per region: how long the tracked blood that visits a region spends in it.

    From :func:`region_visits`, each visit clipped to the window ``[a, b]`` (default: the first event to
    ``t_end``); per region r and particle i the exposure ``E_ir = sum_visits |[t_in, t_out) cap [a, b]|``
    (open visits end at ``t_end``: a lower bound, counted in ``censored``), and::

        mean exposure   = sum_i E_ir / N_r          (N_r: particles with E_ir > 0)
        mean visit      = sum_i E_ir / visits_r
        mean inside     = sum_i E_ir / (b - a)      (the time-mean number of tracked particles in r,
                                                     Little's law L = lambda W; Little 1961)

    Columns: ``region, particles, visits, censored, total_s, mean_exposure_s, median_exposure_s,
    mean_visit_s, mean_inside, window_start, window_end``.
    """
    v = region_visits(events, t_end=t_end)
    cols = ["region", "particles", "visits", "censored", "total_s", "mean_exposure_s", "median_exposure_s",
            "mean_visit_s", "mean_inside", "window_start", "window_end"]
    if v.empty:
        return pd.DataFrame({c: [] for c in cols})
    a, b = (float(v["t_in"].min()), float(t_end)) if window is None else (float(window[0]), float(window[1]))
    t_out = np.where(v["observed"].to_numpy(bool), v["t_out"].to_numpy(np.float64), float(t_end))
    clip = np.clip(np.minimum(t_out, b) - np.maximum(v["t_in"].to_numpy(np.float64), a), 0.0, None)
    v = v.assign(clip=clip)
    v = v[v["clip"] > 0]
    rows = []
    for reg, g in v.groupby("region", sort=True):
        per = g.groupby("id")["clip"].sum()
        tot = float(per.sum())
        rows.append({"region": reg, "particles": int(per.size), "visits": int(len(g)),
                     "censored": int((~g["observed"]).sum()), "total_s": tot, "mean_exposure_s": tot / per.size,
                     "median_exposure_s": float(per.median()), "mean_visit_s": tot / len(g),
                     "mean_inside": tot / (b - a) if b > a else math.nan, "window_start": a, "window_end": b})
    return pd.DataFrame(rows, columns=cols)


def waves_of(law: Mapping | None, period: float) -> list[tuple[str, float, float]]:
    """The inflow waves of an inlet law (a recorded law or a scene's ``[inlet]`` table), from
    :func:`analysis.residence.inflow_waves`: the runs of u > 0 of a table law; halves of the cycle otherwise."""
    return residence.inflow_waves(dict(law or {}), period)
