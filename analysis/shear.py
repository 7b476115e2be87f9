"""Shear exposure of blood particles, from a tracked-particle store.

Contract
--------
* Input is a :class:`hemosph.io.store.Store` (or its path).  The solver accumulates along every path, at
  every time step (see :mod:`hemosph.run.diagnostics`): ``tau = mu sqrt(2 D':D')`` (D' the traceless strain
  rate) [Pa], the stress accumulation
  ``sacc = int tau dt`` [Pa s], the Giersiepen dose ``dose = int tau^(alpha/beta) dt`` and the times above
  the two ``tracking.thresholds`` ``t_above_1`` / ``t_above_2`` [s].  This module reads those integrals; it
  never integrates samples in time, and never imports the solver.
* :func:`exposure` gives one row per particle: the integrals at the end of the particle's stay (the
  particles table's ``final_*``) or at the last sample at or before a time ``t``, the hemolysis index
  ``hi`` [%] from the dose (:func:`hemolysis_index`), the peak sampled ``tau_max`` [Pa], and the
  residence-time columns of :func:`analysis.residence.residence_times` (``t_in``, ``t_out``,
  ``duration``, ``observed``, ``initial``).
* Cohorts (:func:`cohort_mask`): a set of ids, the particles that entered in a time window, or
  ``initial`` (fluid at t = 0) vs ``inflow`` (entered during the run); combined with AND.
* Distributions (:func:`distribution`): histogram (counts or weights, and density) and the empirical CDF of
  one column, per cohort; :func:`joint_distribution`: 2-D histogram of two columns (default residence time
  ``age`` against ``sacc``).
* Figure functions save a PNG (style of :mod:`analysis.plots`, SI units on every axis) and return its path.
* The particle-noise floor (:func:`noise_floor`, :func:`floor_values`): what a run's tau reads where the exact
  tau is 0, ``NOISE_FLOOR`` times the run's scale ``mu U / h`` (U: the velocity scale that sets the sound speed,
  ``scene.u_max``, c = c_factor U; h: the smoothing length).  NOISE_FLOOR was measured by
  tests/test_shear_noise.py (validation/shear_noise/summary.md), per kernel with the numerics of the scenes
  that use it: the engine's tau on disordered, shifted particles in rigid rotation (a disc in a rotating ring)
  and, for the quartic, at rest (the cavity's particle set after 0.5 s at Re = 100), the larger, rounded up;
  its test fails if a measured floor exceeds it.  Why this
  scaling: the floor is the gradient of the velocity noise (the test bounds each particle's tau by it), and
  WCSPH's velocity noise comes from the pressure noise of the disorder, which scales with rho c^2 delta_rho/rho,
  i.e. with the velocity scale that sets c; the gradient takes 1/h.
* float64 throughout; HI in percent, tau in Pa, t in s (Giersiepen's units).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import plots, residence

__all__ = [
    "GIERSIEPEN_C",
    "GIERSIEPEN_ALPHA",
    "GIERSIEPEN_BETA",
    "DOSE_EXPONENT",
    "LABELS",
    "hemolysis_index",
    "hemolysis_index_constant",
    "store_thresholds",
    "exposure",
    "cohort_mask",
    "Distribution",
    "distribution",
    "distributions",
    "JointDistribution",
    "joint_distribution",
    "distribution_figure",
    "joint_figure",
    "NOISE_FLOOR",
    "noise_floor",
    "floor_values",
]

GIERSIEPEN_C = 3.62e-5  # Giersiepen et al. (1990): HI [%] = C tau[Pa]^alpha t[s]^beta
GIERSIEPEN_ALPHA = 2.416
GIERSIEPEN_BETA = 0.785
DOSE_EXPONENT = GIERSIEPEN_ALPHA / GIERSIEPEN_BETA  # the solver's dose = int tau^(alpha/beta) dt

_INTEGRALS = ("age", "sacc", "dose", "t_above_1", "t_above_2")

#: tau / (mu U / h) where the exact tau is 0, per kernel (tests/test_shear_noise.py; validation/shear_noise/
#: summary.md): median, mean and 99th percentile of the samples, and the mean of (tau / (mu U / h))^(alpha/beta)
NOISE_FLOOR = {"quartic": {"median": 0.0039, "mean": 0.0045, "p99": 0.013, "dose_moment": 1.5e-7},
               "wendland_c2": {"median": 0.0057, "mean": 0.0060, "p99": 0.015, "dose_moment": 2.7e-7}}

LABELS = {
    "age": "residence time (age) [s]",
    "duration": "residence time [s]",
    "sacc": "stress accumulation int tau dt [Pa s]",
    "dose": f"dose int tau^{DOSE_EXPONENT:.3f} dt [Pa^{DOSE_EXPONENT:.3f} s]",
    "hi": "hemolysis index HI [%]",
    "tau_max": "peak shear stress [Pa]",
    "t_above_1": "time above threshold 1 [s]",
    "t_above_2": "time above threshold 2 [s]",
}


# ------------------------------------------------------------------------------------------- physics
def hemolysis_index(dose) -> np.ndarray:
    """Hemolysis index [%] from the accumulated dose, HI = C D^beta.

    Giersiepen, Wurzinger, Opitz & Reul (1990), *Estimation of shear stress-related blood damage in heart
    valve prostheses -- in vitro comparison of 25 aortic valves*, Int. J. Artif. Organs 13, 300:
    HI = C tau^alpha t^beta with C = 3.62e-5, alpha = 2.416, beta = 0.785 (tau in Pa, t in s, HI in %).
    Along a path with varying tau the mechanical dose is accumulated linearly (Grigioni, Morbiducci,
    D'Avenio, Di Benedetto & Del Gaudio (2005), *A novel formulation for blood trauma prediction by a
    modified power-law mathematical model*, Biomech. Model. Mechanobiol. 4, 249)::

        D = int_0^t tau(t')^(alpha/beta) dt',       HI = C D^beta

    which is exact for constant tau: D = tau^(alpha/beta) t gives HI = C tau^alpha t^beta.
    """
    d = np.asarray(dose, dtype=np.float64)
    return GIERSIEPEN_C * np.power(np.maximum(d, 0.0), GIERSIEPEN_BETA)


def hemolysis_index_constant(tau, t) -> np.ndarray:
    """Giersiepen et al. (1990) power law for a constant stress: HI = C tau^alpha t^beta [%] (tau in Pa,
    t in s), C = 3.62e-5, alpha = 2.416, beta = 0.785."""
    tau = np.asarray(tau, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    return GIERSIEPEN_C * np.power(tau, GIERSIEPEN_ALPHA) * np.power(t, GIERSIEPEN_BETA)


def store_thresholds(store) -> tuple[float, float]:
    """The scene's ``tracking.thresholds`` [Pa] behind ``t_above_1`` / ``t_above_2`` (default 10, 150)."""
    thr = residence.scene_dict(store).get("tracking", {}).get("thresholds", (10.0, 150.0))
    return float(thr[0]), float(thr[1])


def noise_floor(store) -> dict:
    """The run's particle-noise floor of tau (see the module docstring), in Pa: ``scale = mu U / h``,
    ``tau_median``, ``tau_mean``, ``tau_p99`` = NOISE_FLOOR times the scale, and ``dose_rate`` [Pa^(alpha/beta)]
    = NOISE_FLOOR["dose_moment"] scale^(alpha/beta), the noise's rate of dose accumulation; with ``U``, ``h``,
    ``mu``, ``kernel`` and its NOISE_FLOOR entry ``k``.  From the store alone: c and h as the manifest's meta
    records them (the solver's), U = c / numerics.c_factor, mu = rho0 nu and the kernel from scene.toml (the
    scene dataclasses' defaults for keys it omits); an older store without c and h in its manifest resolves its
    scene (``scene.u_max``, ``scene.h``).  ValueError when neither tells, or for a kernel without a measured
    floor."""
    st = residence.as_store(store)
    meta = st.manifest.get("meta", {}) or {}
    sd = residence.scene_dict(st)
    num, fl = sd.get("numerics", {}), sd.get("fluid", {})
    if "c" in meta and "h" in meta:  # what the run used (the solver's c = c_factor U and h), from the store alone
        from hemosph.config.scene import Fluid, Numerics  # plain dataclasses: the defaults of keys a scene omits

        U = float(meta["c"]) / float(num.get("c_factor", Numerics().c_factor))
        h = float(meta["h"])
        mu = float(fl.get("rho0", Fluid().rho0)) * float(fl.get("nu", Fluid().nu))
        kernel = str(num.get("kernel", Numerics().kernel))
    else:
        try:  # an older store without c and h in its manifest: its scene, resolved
            from hemosph.config.scene import load_scene

            sc = load_scene(st.path / "scene.toml")
        except Exception:  # noqa: BLE001 - a foreign scene file
            raise ValueError("the manifest records no c and h and the scene does not load: the run's velocity "
                             "scale is unknown") from None
        U, h, mu = float(sc.u_max), float(sc.h), float(sc.fluid.rho0 * sc.fluid.nu)
        kernel = sc.numerics.kernel
    if kernel not in NOISE_FLOOR:
        raise ValueError(f"no noise floor measured for the kernel {kernel!r} (tests/test_shear_noise.py measures "
                         f"{sorted(NOISE_FLOOR)})")
    nf = NOISE_FLOOR[kernel]
    scale = mu * U / h
    return {"scale": scale, "U": U, "h": h, "mu": mu, "kernel": kernel, "k": dict(nf),
            "tau_median": nf["median"] * scale, "tau_mean": nf["mean"] * scale, "tau_p99": nf["p99"] * scale,
            "dose_rate": nf["dose_moment"] * scale**DOSE_EXPONENT}


def floor_values(quantity: str, floor: Mapping[str, float], duration) -> np.ndarray:
    """Each particle's noise floor of an exposure figure, from :func:`noise_floor` and its exposure time
    ``duration`` [s]: ``sacc`` tau_mean duration (the noise's mean accumulates), ``dose`` dose_rate duration,
    ``hi`` C (dose_rate duration)^beta, ``tau_max`` tau_p99 (a peak over many samples reaches the noise's tail);
    NaN for other quantities (``age``: no floor)."""
    d = np.asarray(duration, dtype=np.float64)
    if quantity == "sacc":
        return floor["tau_mean"] * d
    if quantity == "dose":
        return floor["dose_rate"] * d
    if quantity == "hi":
        return hemolysis_index(floor["dose_rate"] * d)
    if quantity == "tau_max":
        return np.full(d.shape, floor["tau_p99"])
    return np.full(d.shape, np.nan)


# ---------------------------------------------------------------------------------------- summaries
def _last_samples(st, t: float | None) -> pd.DataFrame:
    """Per id: the last sample at or before t (all samples when t is None) and the peak sampled tau."""
    have = set(st.schema("samples").names)
    cols = [c for c in ("id", "step", "t", "tau", *_INTEGRALS) if c in have]
    filters = None if t is None else [("t", "<=", float(t) * (1 + 1e-12) + 1e-300)]
    sm = st.samples(columns=cols, filters=filters)
    if sm.empty:
        return pd.DataFrame(columns=["id", *cols[1:], "tau_max"])
    sm = sm.sort_values(["id", "step"] if "step" in sm.columns else ["id", "t"], kind="stable")
    last = sm.drop_duplicates("id", keep="last").set_index("id")
    if "tau" in sm.columns:
        last["tau_max"] = sm.groupby("id")["tau"].max()
    return last.reset_index()


def exposure(store, *, t: float | None = None, source: str = "auto",
             stays_table: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per particle with its shear exposure and residence time.

    ``source='particles'``: the particles table's ``final_age, final_sacc, final_dose`` (the integrals at
    the particle's exit, or at the end of the run for those still inside), with ``t_above_*`` and
    ``tau_max`` from the samples; ``source='samples'``: the last sample at or before ``t`` (default: the
    last one); ``'auto'``: particles when ``t`` is None and the table has ``final_sacc``, else samples.

    Columns: ``id, m, origin, initial, t_in, t_out, duration, observed`` (see
    :func:`analysis.residence.residence_times`; ``t_out`` and ``observed`` refer to the end of the store),
    ``t_sample`` (time of the values; NaN for the particles source), ``age, sacc, dose, t_above_1,
    t_above_2, tau_max`` (those the store has) and ``hi = C dose^beta`` [%] (:func:`hemolysis_index`).
    Particles with no value (never fluid, never sampled) are dropped.
    """
    st = residence.as_store(store)
    if source not in ("auto", "particles", "samples"):
        raise ValueError(f"source must be 'auto', 'particles' or 'samples', got {source!r}")
    parts = st.particles()
    if source == "auto":
        source = "particles" if t is None and not parts.empty and "final_sacc" in parts.columns else "samples"
    s = residence.stays(st) if stays_table is None else stays_table
    res = residence.residence_times(st, "all", stays_table=s).set_index("id")
    have_samples = bool(st.part_paths("samples"))
    last = _last_samples(st, t).set_index("id") if have_samples else pd.DataFrame()
    if source == "particles":
        if parts.empty or "final_sacc" not in parts.columns:
            raise ValueError(f"store {st.path} has no particles table with final_* columns; use source='samples'")
        p = parts.drop_duplicates("id", keep="last").set_index("id")
        vals = pd.DataFrame({"t_sample": np.nan, "age": p["final_age"], "sacc": p["final_sacc"],
                             "dose": p["final_dose"]}, index=p.index)
        for c in ("t_above_1", "t_above_2", "tau_max"):
            if c in last.columns:
                vals[c] = last[c].reindex(vals.index)
        vals = vals[np.isfinite(vals["sacc"].to_numpy(np.float64))]
    else:
        if last.empty:
            raise ValueError(f"store {st.path} has no samples at or before t = {t}")
        keep = [c for c in ("t", "age", "sacc", "dose", "t_above_1", "t_above_2", "tau_max") if c in last.columns]
        vals = last[keep].rename(columns={"t": "t_sample"})
    out = res.join(vals, how="inner")
    if "dose" in out.columns:
        out["hi"] = hemolysis_index(out["dose"].to_numpy(np.float64))
    out = out.reset_index()
    for c in out.columns:
        if c not in ("id", "origin", "initial", "observed", "n_stays"):
            out[c] = out[c].astype(np.float64)
    return out


def cohort_mask(summary: pd.DataFrame, *, ids: Iterable[int] | None = None,
                entered: tuple[float, float] | None = None, origin: str | None = None) -> np.ndarray:
    """Boolean mask over the rows of a summary (:func:`exposure` or
    :func:`analysis.residence.residence_times`) selecting a cohort; the criteria given are ANDed.

    ``ids``: particle ids; ``entered = (t_a, t_b)``: first entry ``t_a <= t_in < t_b`` [s] (particles
    present at t = 0 have ``t_in = 0``); ``origin``: ``'initial'`` (fluid at t = 0), ``'entered'`` (entered
    during the run through any opening, including particles that started in a buffer), ``'inflow'`` (entered
    through an inlet: the same meaning as :func:`analysis.residence.residence_times`' cohort; blood coming
    back in through an outlet is not inflow), or a particles-table origin (``'inlet'``, ``'outlet'``) for
    the particles of that origin that entered.
    """
    mask = np.ones(len(summary), bool)
    if ids is not None:
        mask &= summary["id"].isin(np.asarray(list(ids), dtype=np.int64)).to_numpy()
    if entered is not None:
        a, b = float(entered[0]), float(entered[1])
        t_in = summary["t_in"].to_numpy(np.float64)
        mask &= (t_in >= a) & (t_in < b)
    if origin is not None:
        init = summary["initial"].to_numpy(bool)
        if origin == "initial":
            mask &= init
        elif origin == "entered":
            mask &= ~init
        elif origin == "inflow":
            mask &= ~init & (summary["origin"].astype(str).to_numpy() == "inlet")
        else:
            mask &= ~init & (summary["origin"].astype(str).to_numpy() == origin)
    return mask


# ------------------------------------------------------------------------------------- distributions
@dataclass(frozen=True)
class Distribution:
    """Histogram and empirical CDF of one quantity over a cohort.

    ``edges`` (n + 1), ``counts`` (n: number, or summed weights, per bin; values outside the edges are not
    counted), ``density`` (counts / (total x bin width), integrates to the fraction inside the edges),
    ``x`` (sorted values) and ``cdf`` (F(x) = weight of values <= x / total, right-continuous), ``total``
    (number or weight of the cohort), ``quantity`` and ``weighted``.
    """

    quantity: str
    edges: np.ndarray
    counts: np.ndarray
    density: np.ndarray
    x: np.ndarray
    cdf: np.ndarray
    total: float
    weighted: bool

    def cdf_at(self, v) -> np.ndarray:
        """F(v) = weight of values <= v / total."""
        k = np.searchsorted(self.x, np.asarray(v, dtype=np.float64), side="right")
        return np.concatenate([[0.0], self.cdf])[k]

    def quantile(self, q) -> np.ndarray:
        """Smallest value x with F(x) >= q."""
        k = np.searchsorted(self.cdf, np.asarray(q, dtype=np.float64) * (1 - 1e-12), side="left")
        return self.x[np.minimum(k, self.x.size - 1)]


def _edges(values: np.ndarray, bins, log: bool) -> np.ndarray:
    if not np.isscalar(bins):
        return np.asarray(bins, dtype=np.float64)
    v = values[np.isfinite(values)]
    if log:
        v = v[v > 0]
        if v.size == 0:
            return np.geomspace(1.0, 10.0, int(bins) + 1)
        lo, hi = v.min(), v.max()
        if hi <= lo:
            lo, hi = lo / 2, hi * 2
        return np.geomspace(lo, hi, int(bins) + 1)
    if v.size == 0:
        return np.linspace(0.0, 1.0, int(bins) + 1)
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        lo, hi = lo - 0.5 * (abs(lo) or 1.0), hi + 0.5 * (abs(hi) or 1.0)
    return np.linspace(lo, hi, int(bins) + 1)


def distribution(values, *, weights=None, bins=50, log: bool = False, quantity: str = "") -> Distribution:
    """Histogram (``bins``: a count or the edges; ``log``: geometric bins over the positive values) and
    empirical CDF of ``values``, optionally weighted (e.g. by particle mass).  NaN values are left out."""
    v = np.asarray(values, dtype=np.float64).ravel()
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != v.shape:
        raise ValueError("values and weights must have one length")
    ok = np.isfinite(v)
    v, w = v[ok], w[ok]
    edges = _edges(v, bins, log)
    counts, _ = np.histogram(v, bins=edges, weights=w)
    total = float(w.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        density = counts / (total * np.diff(edges)) if total > 0 else np.zeros_like(counts, dtype=np.float64)
    order = np.argsort(v, kind="stable")
    xs, ws = v[order], w[order]
    cum = np.cumsum(ws)
    # one CDF point per distinct value (the last of a run of ties)
    last = np.r_[xs[1:] != xs[:-1], True] if xs.size else np.zeros(0, bool)
    cdf = cum[last] / total if total > 0 else cum[last]
    return Distribution(quantity=quantity, edges=edges, counts=counts.astype(np.float64), density=density,
                        x=xs[last], cdf=cdf, total=total, weighted=weights is not None)


def distributions(summary: pd.DataFrame, quantity: str, cohorts: Mapping[str, np.ndarray] | None = None, *,
                  bins=50, log: bool = False, weight: str | None = None) -> dict[str, Distribution]:
    """:func:`distribution` of ``summary[quantity]`` for each cohort (label -> boolean mask, e.g. from
    :func:`cohort_mask`; default one cohort ``'all'``), on common bin edges; ``weight``: a column (``'m'``
    for mass-weighted distributions)."""
    if quantity not in summary.columns:
        raise KeyError(f"summary has no column {quantity!r}")
    cohorts = {"all": np.ones(len(summary), bool)} if cohorts is None else cohorts
    vals = summary[quantity].to_numpy(np.float64)
    anyc = np.zeros(len(summary), bool)
    for m in cohorts.values():
        anyc |= np.asarray(m, bool)
    edges = _edges(vals[anyc], bins, log)
    w = None if weight is None else summary[weight].to_numpy(np.float64)
    return {label: distribution(vals[np.asarray(m, bool)], weights=None if w is None else w[np.asarray(m, bool)],
                                bins=edges, quantity=quantity)
            for label, m in cohorts.items()}


@dataclass(frozen=True)
class JointDistribution:
    """2-D histogram ``counts[i, j]`` of ``x`` in ``[xedges[i], xedges[i+1])`` and ``y`` in
    ``[yedges[j], yedges[j+1])`` (numbers or summed weights), with ``total`` and the column names."""

    x: str
    y: str
    xedges: np.ndarray
    yedges: np.ndarray
    counts: np.ndarray
    total: float
    weighted: bool


def joint_distribution(summary: pd.DataFrame, x: str = "age", y: str = "sacc", *, mask=None, bins=(40, 40),
                       log: tuple[bool, bool] = (False, False), weight: str | None = None) -> JointDistribution:
    """Joint distribution of two per-particle columns, by default residence time ``age`` [s] and stress
    accumulation ``sacc`` [Pa s]: a 2-D histogram (``np.histogram2d``) over the rows selected by ``mask``,
    optionally weighted by a column (``weight='m'``).  ``bins``: counts or edges per axis; ``log``: geometric
    bins per axis.  Rows with a NaN in either column are left out."""
    sel = np.ones(len(summary), bool) if mask is None else np.asarray(mask, bool)
    xv = summary[x].to_numpy(np.float64)[sel]
    yv = summary[y].to_numpy(np.float64)[sel]
    w = None if weight is None else summary[weight].to_numpy(np.float64)[sel]
    ok = np.isfinite(xv) & np.isfinite(yv)
    xv, yv = xv[ok], yv[ok]
    w = None if w is None else w[ok]
    bx, by = (bins, bins) if np.isscalar(bins) else bins
    xe, ye = _edges(xv, bx, log[0]), _edges(yv, by, log[1])
    H, _, _ = np.histogram2d(xv, yv, bins=(xe, ye), weights=w)
    return JointDistribution(x=x, y=y, xedges=xe, yedges=ye, counts=H.astype(np.float64),
                             total=float(xv.size if w is None else w.sum()), weighted=weight is not None)


# ------------------------------------------------------------------------------------------- figures
def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=plots.DPI, format="png")
    return path


def _label(quantity: str, labels: Mapping[str, str] | None) -> str:
    if labels and quantity in labels:
        return labels[quantity]
    return LABELS.get(quantity, quantity)


def distribution_figure(dists: Mapping[str, Distribution], path, *, label: str | None = None, title: str = "",
                        log: bool = False) -> Path:
    """Two panels per quantity: histogram (fraction per bin [-]) and CDF F [-], one line per cohort.

    ``label``: the x-axis label with its unit (default from :data:`LABELS`); ``log``: logarithmic x axis.
    Saves a PNG and returns its path.
    """
    fig, axes = plots.new_figure(2, 1)
    axh, axc = axes[0]
    quantity = next(iter(dists.values())).quantity if dists else ""
    xlabel = label or LABELS.get(quantity, quantity)
    for name, d in dists.items():
        frac = d.counts / d.total if d.total > 0 else d.counts
        line = axh.stairs(frac, d.edges, label=f"{name} (n = {d.total:.4g})")
        axc.step(np.concatenate([[d.x[0]], d.x]) if d.x.size else d.x,
                 np.concatenate([[0.0], d.cdf]) if d.x.size else d.cdf, where="post", color=line.get_edgecolor(),
                 label=name)
    for ax in (axh, axc):
        if log:
            ax.set_xscale("log")
    wt = "mass fraction" if any(d.weighted for d in dists.values()) else "fraction"
    plots.apply_style(axh, xlabel=xlabel, ylabel=f"{wt} per bin [-]", title=title or "histogram")
    plots.apply_style(axc, xlabel=xlabel, ylabel="cumulative fraction F [-]", title="CDF")
    axc.set_ylim(0, 1.02)
    for ax in (axh, axc):
        ax.legend(loc="best", fontsize=plots.STYLE["legend.fontsize"])
    return _save(fig, path)


def joint_figure(joint: JointDistribution, path, *, labels: Mapping[str, str] | None = None, title: str = "",
                 log: tuple[bool, bool] = (False, False), curve=None) -> Path:
    """The joint distribution as a 2-D histogram (colour: particles per bin [-], or mass per bin [kg/m]
    when weighted), axes labelled with units; ``curve``: optional ``(x, y, label)`` drawn over it (e.g.
    ``sacc = tau t`` for a constant stress).  Saves a PNG and returns its path."""
    fig, axes = plots.new_figure(1, 1, size=(5.5, 4.5))
    ax = axes[0, 0]
    H = np.ma.masked_equal(joint.counts.T, 0.0)
    pm = ax.pcolormesh(joint.xedges, joint.yedges, H, cmap=plots.STYLE["cmap"])
    cb = fig.colorbar(pm, ax=ax)
    cb.set_label("mass per bin [kg/m]" if joint.weighted else "particles per bin [-]",
                 fontsize=plots.STYLE["axes.labelsize"])
    if curve is not None:
        cx, cy, cl = curve
        ax.plot(cx, cy, "--", color="k", label=cl)
        ax.legend(loc="best", fontsize=plots.STYLE["legend.fontsize"])
    if log[0]:
        ax.set_xscale("log")
    if log[1]:
        ax.set_yscale("log")
    plots.apply_style(ax, xlabel=_label(joint.x, labels), ylabel=_label(joint.y, labels), title=title, grid=False)
    return _save(fig, path)
