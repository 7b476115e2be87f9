"""Residence time of blood in a chamber, from a tracked-particle store.

Contract
--------
* Input is a :class:`hemosph.io.store.Store` (or its path).  What is read: the particles table (``id``,
  ``origin``, ``m``), the events (``entered`` / ``exited`` / ``deleted`` with ``id``, ``t``), the first
  frame (which particles are fluid at t = 0), the samples (``age``, positions) for maps, and
  ``fluid.rho0``, ``numerics.dx``, ``numerics.h_factor``, ``numerics.kernel`` from the scene.  This module
  never imports the solver.  SI units; float64; in 2-D masses are per unit depth (kg/m), so "volumes" are
  areas per unit depth, m^2 (= m^3 per m of depth).
* A *stay* is one uninterrupted period of a particle inside the fluid region: ``[t_in, t_out)``, entered at
  ``t_in`` (0 for a particle that is fluid at t = 0), left at ``t_out`` (NaN while still inside at the end of
  the store, ``t_end``).  A particle inside at time t is one with a stay ``t_in <= t < t_out``.  A particle
  that leaves and comes back (reverse flow) has several stays.  :func:`stays` builds them from the events.
* Openings: each ``entered`` / ``exited`` event names its opening.  The *inflow* openings (default: those of
  kind inlet, the mitral orifice of the LV) and the *outflow* openings (default: the outlets, the aortic
  outlet) are told apart by :func:`opening_kinds` (the store's geometry record; for a store without one
  the created events and particle origins over the vessel scenes' numbering); every cycle-based function
  takes ``inflow=`` /
  ``outflow=`` to choose others.  A *visit* (:func:`visits`) joins a particle's stays across an exit and
  re-entry through the same opening (an excursion into that opening's buffer strip, often a few solver
  steps long).  Blood that enters through an outflow opening is *backflow*: with an always-open pressure
  outlet blood flows back into the ventricle, and it is reported apart from the inflow, never as inflow.
* Residence time (:func:`residence_times`): one value per particle, from its first entry to its final
  exit (not per stay: back-and-forth across an opening does not restart it); particles still inside at
  ``t_end`` are *right-censored* at ``t_end - t_in``.  For particles present at t = 0 the entry time is
  unknown and taken as 0, so their residence time is a lower bound (left-truncated); the default cohort is
  therefore the inflow (particles whose first entry was through an inflow opening), ``'backflow'`` the
  blood that came in through an outflow opening.
* :func:`kaplan_meier` estimates the survival function S(t) = P(residence time > t) with right censoring
  (Kaplan & Meier 1958), optionally mass-weighted.
* Cycles ``k = 0, 1, ...`` are ``[t0 + k T, t0 + (k+1) T]``; an event at time t belongs to cycle k when
  ``a < t <= b`` (``a``, ``b`` its start and end), the state "inside at a" uses ``t_in <= a < t_out``.  Only
  cycles with ``b <= t_end`` (up to round-off) are analysed.
* :func:`four_components` splits every cycle's visits into direct flow, retained inflow, delayed ejection
  and residual volume (Eriksson et al. 2010) by the inflow and outflow openings, with the backflow, the
  gross and the net outflow (the stroke volume) beside them (identities in its docstring);
  :func:`washout` gives the mass fraction of the blood present at a cycle's start that has not left after
  n cycles, beside two well-mixed references with EF = net stroke volume / volume: the through-flow one
  ``exp(-n SV / V)`` (:func:`well_mixed_through_flow`: a rigid chamber, inflow and outflow at once, as the
  rigid LV scenes with an always-open outlet) and the batch one ``(1 - EF)^n`` (a chamber that fills, mixes
  and then ejects, as a beating ventricle with valves).
* :func:`residence_map` interpolates the particles' ages onto a grid with :func:`analysis.fields.to_grid`
  (NaN outside the fluid).
* Figure functions save a PNG (style of :mod:`analysis.plots`, SI units on every axis) and return its path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from hemosph.io.store import Store, open_store

from . import fields, plots

__all__ = [
    "as_store",
    "scene_dict",
    "store_rho0",
    "store_t_end",
    "store_outline",
    "stays",
    "VESSEL_OPENINGS",
    "opening_kinds",
    "resolve_openings",
    "visits",
    "residence_times",
    "KaplanMeier",
    "kaplan_meier",
    "Washout",
    "well_mixed_through_flow",
    "well_mixed_batch",
    "washout",
    "four_components",
    "age_snapshot",
    "residence_map",
    "km_figure",
    "washout_figure",
    "residence_map_figure",
]

_ROUND = 1e-9  # relative tolerance on cycle boundaries against t_end


# ------------------------------------------------------------------------------------------ store helpers
def as_store(store) -> Store:
    """A :class:`Store` from a Store or a run-directory path."""
    return store if isinstance(store, Store) else open_store(store)


def scene_dict(store) -> dict:
    """The store's resolved scene (``scene.toml``) as a dict; empty when there is none."""
    return as_store(store).scene()


def store_rho0(store, rho0: float | None = None) -> float:
    """Reference density [kg/m^3]: ``rho0`` if given, else the scene's ``fluid.rho0``."""
    if rho0 is not None:
        return float(rho0)
    val = scene_dict(store).get("fluid", {}).get("rho0")
    if val is None:
        raise ValueError("the store's scene has no fluid.rho0; pass rho0=")
    return float(val)


def store_t_end(store) -> float:
    """Last time the store covers [s]: the largest ``t`` of its globals, frames, samples and events."""
    st = as_store(store)
    ends = [float(f[1]) for f in st.manifest.get("frames", [])[-1:]]
    for table in ("globals", "samples", "events"):
        for path in st.part_paths(table):
            hi = _max_statistic(path, "t")
            if hi is None:  # no statistics: read the column
                col = pq.read_table(path, columns=["t"])["t"].to_numpy() if "t" in pq.read_schema(path).names \
                    else np.zeros(0)
                hi = float(np.nanmax(col)) if col.size else None
            if hi is not None:
                ends.append(hi)
    if not ends:
        raise ValueError(f"store {st.path} holds no times (no globals, frames, samples or events)")
    return max(ends)


def _max_statistic(path, column: str) -> float | None:
    """Largest value of ``column`` in a Parquet file from its row-group statistics (None if any is missing)."""
    md = pq.read_metadata(path)
    names = md.schema.names
    if column not in names:
        return None
    j = names.index(column)
    best = None
    for g in range(md.num_row_groups):
        rg = md.row_group(g)
        if rg.num_rows == 0:
            continue
        stt = rg.column(j).statistics
        if stt is None or not stt.has_min_max:
            return None
        best = float(stt.max) if best is None else max(best, float(stt.max))
    return best


def store_outline(store) -> np.ndarray | None:
    """The fluid region's outline ((M, 2) array [m]) from the store's geometry record, or None where it
    cannot be told (:meth:`hemosph.io.store.Store.outline`: also None for an old store whose scene took its
    outline from a geometry builder; :meth:`~hemosph.io.store.Store.outline` itself says why)."""
    try:
        return as_store(store).outline()
    except (LookupError, ValueError):  # GeometryMissing, an unreadable scene.toml or geometry.json
        return None


def _first_frame(st: Store) -> tuple[pd.DataFrame, float] | None:
    """(id, kind, m of the first frame, its t), or None without frames."""
    frames = st.frames()
    if frames.empty:
        return None
    return st.frame(int(frames["step"].iloc[0]), columns=["id", "kind", "m"]), float(frames["t"].iloc[0])


def _particle_table(st: Store) -> pd.DataFrame:
    """id, origin, m of every particle: the particles table, else the frames (origin: initial if in the
    first frame, else 'unknown')."""
    parts = st.particles()
    if not parts.empty and {"id", "m"} <= set(parts.columns):
        out = parts.drop_duplicates("id", keep="last")
        origin = out["origin"].astype(str) if "origin" in out.columns else pd.Series("unknown", index=out.index)
        return pd.DataFrame({"id": out["id"].to_numpy(np.int64), "origin": origin.to_numpy(object),
                             "m": out["m"].to_numpy(np.float64)})
    if not st.part_paths("frames"):
        raise ValueError(f"store {st.path} has neither a particles table nor frames: no particle masses")
    fr = st.dataset("frames").to_table(columns=["id", "step", "m"]).to_pandas()
    fr = fr.sort_values(["id", "step"], kind="stable").drop_duplicates("id", keep="first")
    step0 = int(st.frames()["step"].iloc[0])
    return pd.DataFrame({"id": fr["id"].to_numpy(np.int64),
                         "origin": np.where(fr["step"].to_numpy() == step0, "initial", "unknown").astype(object),
                         "m": fr["m"].to_numpy(np.float64)})


# ------------------------------------------------------------------------------------------------- stays
def stays(store) -> pd.DataFrame:
    """Every stay of every particle in the fluid region, one row each.

    Columns: ``id``, ``m`` [kg/m], ``origin`` (particles table), ``initial`` (True for a stay that starts
    with the particle fluid at t = 0), ``t_in`` [s], ``t_out`` [s] (NaN: still inside at the end),
    ``opening_in`` / ``opening_out`` (event ``opening``; -1 for an initial stay or an open one).

    Rules: a particle is fluid at t = 0 when the first frame (if it is at t = 0) says ``kind == 'fluid'``;
    without such a frame, when its origin is ``initial`` and its first entered/exited event is an exit or
    it has none.  ``entered`` opens a stay, ``exited`` closes it (``deleted`` of a fluid particle too);
    repeated events of one kind are merged and zero-length stays dropped.  Sorted by (id, t_in).
    """
    st = as_store(store)
    parts = _particle_table(st)
    ev = st.events()
    if not ev.empty and {"id", "t", "event"} <= set(ev.columns):
        ev = ev[ev["event"].astype(str).isin(["entered", "exited", "deleted"])]
        opening = ev["opening"].to_numpy(np.int64) if "opening" in ev.columns else np.full(len(ev), -1)
        ev = pd.DataFrame({"id": ev["id"].to_numpy(np.int64), "t": ev["t"].to_numpy(np.float64),
                           "inside": (ev["event"].astype(str) == "entered").to_numpy(),
                           "deleted": (ev["event"].astype(str) == "deleted").to_numpy(),
                           "opening": opening})
    else:
        ev = pd.DataFrame({"id": np.zeros(0, np.int64), "t": np.zeros(0), "inside": np.zeros(0, bool),
                           "deleted": np.zeros(0, bool), "opening": np.zeros(0, np.int64)})

    # who is fluid at t = 0
    first = _first_frame(st)
    if first is not None and abs(first[1]) <= 0.0:
        fr = first[0]
        fluid0 = set(fr.loc[fr["kind"].astype(str) == "fluid", "id"].astype(np.int64))
        initial = parts["id"].isin(fluid0).to_numpy()
        extra = np.array(sorted(fluid0 - set(parts["id"])), np.int64)  # fluid at 0 but not in the table
        if extra.size:
            m0 = fr.set_index("id").loc[extra, "m"].to_numpy(np.float64)
            parts = pd.concat([parts, pd.DataFrame({"id": extra, "origin": "initial", "m": m0})], ignore_index=True)
            initial = np.concatenate([initial, np.ones(extra.size, bool)])
    else:
        io = ev[~ev["deleted"]].sort_values(["id", "t"], kind="stable").drop_duplicates("id", keep="first")
        first_in = pd.Series(io["inside"].to_numpy(np.float64), index=io["id"].to_numpy())  # 1 entered, 0 exited
        fi = first_in.reindex(parts["id"].to_numpy()).to_numpy(np.float64)  # NaN: no entered/exited event
        deleted = parts["id"].isin(ev.loc[ev["deleted"], "id"]).to_numpy()
        initial = (parts["origin"].astype(str).to_numpy() == "initial") & ((fi == 0.0) | (np.isnan(fi) & ~deleted))
    # transitions: an opening at t = 0 for the initial particles, then the events (a deletion only closes)
    start = pd.DataFrame({"id": parts["id"].to_numpy(np.int64)[initial], "t": 0.0, "inside": True,
                          "deleted": False, "opening": -1, "init": True})
    ev = ev.assign(init=False)
    tr = pd.concat([start, ev], ignore_index=True)
    tr = tr[tr["id"].isin(parts["id"])]
    # on one time: the opening first, then the closing (a stay entered and left on one step has zero length)
    tr = tr.sort_values(["id", "t", "inside"], ascending=[True, True, False], kind="stable", ignore_index=True)
    ids = tr["id"].to_numpy()
    inside = tr["inside"].to_numpy(bool)
    new_id = np.r_[True, ids[1:] != ids[:-1]]
    prev_inside = np.r_[False, inside[:-1]]
    prev_inside[new_id] = False  # every particle starts outside (initial ones get their t = 0 opening)
    keep = inside != prev_inside  # drop repeated events of one kind (e.g. 'deleted' after 'exited')
    tr = tr[keep].reset_index(drop=True)
    ids = tr["id"].to_numpy()
    inside = tr["inside"].to_numpy(bool)
    opens = np.flatnonzero(inside)
    nxt = opens + 1
    has_close = nxt < len(tr)
    has_close[has_close] = (ids[nxt[has_close]] == ids[opens[has_close]]) & ~inside[nxt[has_close]]
    t_in = tr["t"].to_numpy(np.float64)[opens]
    t_out = np.full(opens.size, np.nan)
    op_out = np.full(opens.size, -1, np.int64)
    t_out[has_close] = tr["t"].to_numpy(np.float64)[nxt[has_close]]
    op_out[has_close] = tr["opening"].to_numpy(np.int64)[nxt[has_close]]
    out = pd.DataFrame({"id": ids[opens], "initial": tr["init"].to_numpy(bool)[opens], "t_in": t_in, "t_out": t_out,
                        "opening_in": tr["opening"].to_numpy(np.int64)[opens], "opening_out": op_out})
    out = out[~(out["t_out"] <= out["t_in"])]  # zero-length stays
    info = parts.set_index("id")
    out.insert(1, "m", info.loc[out["id"], "m"].to_numpy(np.float64))
    out.insert(2, "origin", info.loc[out["id"], "origin"].to_numpy(object))
    return out.sort_values(["id", "t_in"], kind="stable", ignore_index=True)


# --------------------------------------------------------------------------------------- openings, visits
#: Opening indices of hemosph's vessel scenes (the ``[inlet]`` is opening 0, the ``[outlet]`` opening 1): what
#: the geometry record derived from the scene.toml of a store without ``geometry.json`` says.
VESSEL_OPENINGS = {0: "inlet", 1: "outlet"}


def opening_kinds(store) -> dict[int, str]:
    """Kind (``'inlet'`` or ``'outlet'``) of each opening index of the store's events.

    From the store's geometry record (:meth:`hemosph.io.store.Store.openings`), which a run writes.  For a
    store without one (written before the record, or by hand) the record derived from scene.toml gives a
    vessel scene the solver's numbering :data:`VESSEL_OPENINGS`, and the store's events override it: the
    opening at which a particle of particles-table origin ``inlet`` or ``outlet`` was ``created`` is an
    opening of that kind (the buffers of an opening create the particles that flow in through it).  Empty
    when neither says (e.g. a cavity, which has no openings).
    """
    st = as_store(store)
    kinds = {int(op["index"]): str(op["kind"]) for op in st.openings()}
    if st.geometry().get("source") == "run":
        return dict(sorted(kinds.items()))
    ev = st.events()
    parts = st.particles()
    if not ev.empty and {"event", "id", "opening"} <= set(ev.columns) and {"id", "origin"} <= set(parts.columns):
        cr = ev.loc[ev["event"].astype(str) == "created", ["id", "opening"]]
        origin = parts.drop_duplicates("id", keep="last").set_index("id")["origin"].astype(str)
        cr = cr.assign(origin=origin.reindex(cr["id"].to_numpy()).to_numpy())
        cr = cr[cr["origin"].isin(["inlet", "outlet"])]
        for op, grp in cr.groupby("opening"):
            kinds[int(op)] = str(grp["origin"].value_counts().idxmax())
    return dict(sorted(kinds.items()))


def _openings_arg(value) -> tuple[int, ...]:
    if isinstance(value, int | np.integer):
        return (int(value),)
    return tuple(sorted({int(v) for v in value}))


def resolve_openings(store, inflow=None, outflow=None) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(inflow, outflow)`` opening indices: the arguments where given (an index or several), else the
    openings of kind ``inlet`` and of kind ``outlet`` (:func:`opening_kinds`).  ValueError when one
    opening is given as both."""
    kinds = opening_kinds(store) if inflow is None or outflow is None else {}
    fin = _openings_arg(inflow) if inflow is not None else tuple(k for k, v in kinds.items() if v == "inlet")
    fout = _openings_arg(outflow) if outflow is not None else tuple(k for k, v in kinds.items() if v == "outlet")
    if set(fin) & set(fout):
        raise ValueError(f"opening(s) {sorted(set(fin) & set(fout))} given as both inflow and outflow")
    return fin, fout


def visits(store=None, *, stays_table: pd.DataFrame | None = None) -> pd.DataFrame:
    """The stays of each particle joined across its excursions through an opening.

    An exit followed by the same particle's next entry through the *same* opening is an excursion into
    that opening's buffer strip, not a departure: the solver deletes a buffer particle once it is carried
    past the strip (a few dx deep), so a particle that comes back in never got further.  Such stays are
    joined into one *visit* ``[t_in, t_out)`` (first entry to last exit); a re-entry through another
    opening starts a new visit.  In the main LV job 1,225 re-entries through the aortic outlet, a median
    0.16 ms (5 solver steps) after the exit, give one particle up to 118 stays; each such particle has one
    visit.  Blood that first enters through an outlet (created in the outlet's buffer) is *backflow*, a
    visit of its own.  At any instant the visits inside are the stays inside plus the particles out on an
    excursion (in the main LV job at most 29 particles, 0.5 % of the volume, at the cycle boundaries).

    Columns: those of :func:`stays` (``opening_in`` of the first stay, ``opening_out`` of the last) and
    ``n_stays``.  Sorted by (id, t_in).
    """
    s = stays(store) if stays_table is None else stays_table
    s = s.sort_values(["id", "t_in"], kind="stable", ignore_index=True)
    n = len(s)
    ids = s["id"].to_numpy(np.int64)
    op_in = s["opening_in"].to_numpy(np.int64)
    op_out = s["opening_out"].to_numpy(np.int64)
    t_out = s["t_out"].to_numpy(np.float64)
    join = np.zeros(n, bool)
    if n > 1:
        join[1:] = (ids[1:] == ids[:-1]) & np.isfinite(t_out[:-1]) & (op_out[:-1] >= 0) & (op_out[:-1] == op_in[1:])
    first = np.flatnonzero(~join)
    last = np.r_[first[1:] - 1, n - 1] if n else first
    out = s.iloc[first].reset_index(drop=True)
    out["t_out"] = t_out[last]
    out["opening_out"] = op_out[last]
    out["n_stays"] = (last - first + 1).astype(np.int64)
    return out


def _entry_class(tab: pd.DataFrame, inflow: tuple[int, ...], outflow: tuple[int, ...]) -> np.ndarray:
    """Per row of a stays/visits table: 0 fluid at t = 0, 1 entered through an inflow opening, 2 through an
    outflow opening (backflow); ValueError for an entry through neither."""
    op = tab["opening_in"].to_numpy(np.int64)
    init = tab["initial"].to_numpy(bool)
    cls = np.where(init, 0, np.where(np.isin(op, inflow), 1, np.where(np.isin(op, outflow), 2, -1)))
    bad = cls < 0
    if bad.any():
        raise ValueError(f"{int(bad.sum())} entries through opening(s) {sorted(set(op[bad].tolist()))}, neither "
                         f"inflow {list(inflow)} nor outflow {list(outflow)}: pass inflow= and outflow= "
                         "(-1: the events have no opening column)")
    return cls


def inflow_waves(inlet: Mapping, T: float) -> list[tuple[str, float, float]]:
    """(label, start, end) phases [s into the cycle] of the inflow: the runs of u > 0 of a waveform table
    (E and A waves when there are two), else the two halves of the cycle."""
    tt, uu = np.asarray(inlet.get("t_table", []), float), np.asarray(inlet.get("u_table", []), float)
    if inlet.get("waveform") != "table" or tt.size < 2:
        return [("first half", 0.0, T / 2), ("second half", T / 2, T)]
    pos = uu > 0
    runs, k = [], 0
    while k < tt.size:
        if pos[k]:
            j = k
            while j + 1 < tt.size and pos[j + 1]:
                j += 1
            runs.append((tt[max(k - 1, 0)], tt[min(j + 1, tt.size - 1)]))
            k = j + 1
        else:
            k += 1
    labels = ["E wave", "A wave"] if len(runs) == 2 else [f"wave {i + 1}" for i in range(len(runs))]
    return [(lab, float(a), float(b)) for lab, (a, b) in zip(labels, runs)]


def residence_times(store, cohort: str = "inflow", *, t_end: float | None = None,
                    stays_table: pd.DataFrame | None = None, inflow=None, outflow=None) -> pd.DataFrame:
    """Residence time of each particle, from its first entry to its final exit, right-censored at ``t_end``.

    Definition (one value per particle, not per stay): ``t_in`` is the particle's first entry (0 for blood
    fluid at t = 0), ``t_out`` its final exit (the end of its last stay), ``duration = t_out - t_in``;
    a particle inside at ``t_end`` (default :func:`store_t_end`) has ``observed = False``, ``t_out = NaN``
    and ``duration = t_end - t_in`` (right-censored).  A particle that crosses an opening back and forth
    (see :func:`visits`: up to 118 stays at the aortic outlet of the main LV job) keeps one residence time
    spanning all of it; ``n_stays`` counts its stays and ``time_inside`` [s] adds up their lengths
    (clipped at ``t_end``).  ``opening_in`` is the opening of the first entry (-1 for blood present at
    t = 0), ``opening_out`` that of the final exit (-1 while inside).

    ``cohort``: ``'inflow'`` (first entry through an inflow opening, default: the blood that came in
    through the inlet), ``'backflow'`` (first entry through an outflow opening: blood that came in from
    downstream), ``'entered'`` (both), ``'initial'`` (fluid at t = 0: entry time unknown, durations are
    lower bounds) or ``'all'``.  ``inflow`` / ``outflow``: opening indices (default
    :func:`resolve_openings`: the inlets and the outlets).

    Columns: ``id, m, origin, initial, t_in, t_out, duration, observed, n_stays, opening_in, opening_out,
    time_inside``.
    """
    cohorts = ("inflow", "backflow", "entered", "initial", "all")
    if cohort not in cohorts:
        raise ValueError(f"cohort must be one of {cohorts}, got {cohort!r}")
    s = stays(store) if stays_table is None else stays_table
    t_end = store_t_end(store) if t_end is None else float(t_end)
    s = s.sort_values(["id", "t_in"], kind="stable")
    first = s.drop_duplicates("id", keep="first")  # (not groupby.first/last: they skip NaN)
    last = s.drop_duplicates("id", keep="last")
    t_in_s = s["t_in"].to_numpy(np.float64)
    t_out_s = s["t_out"].to_numpy(np.float64)
    inside = np.clip(np.where(np.isfinite(t_out_s), t_out_s, t_end), None, t_end) - np.minimum(t_in_s, t_end)
    grp = s.assign(_len=inside).groupby("id", sort=True)
    out = pd.DataFrame({"id": first["id"].to_numpy(np.int64), "m": first["m"].to_numpy(np.float64),
                        "origin": first["origin"].to_numpy(object), "initial": first["initial"].to_numpy(bool),
                        "t_in": first["t_in"].to_numpy(np.float64), "t_out": last["t_out"].to_numpy(np.float64),
                        "n_stays": grp.size().to_numpy(np.int64),
                        "opening_in": np.where(first["initial"].to_numpy(bool), -1,
                                               first["opening_in"].to_numpy(np.int64)),
                        "opening_out": last["opening_out"].to_numpy(np.int64),
                        "time_inside": grp["_len"].sum().to_numpy(np.float64)})
    out["observed"] = np.isfinite(out["t_out"].to_numpy())
    out.loc[~out["observed"], "opening_out"] = -1
    out["duration"] = np.where(out["observed"], out["t_out"], t_end) - out["t_in"]
    if cohort == "initial":
        out = out[out["initial"]]
    elif cohort != "all":
        out = out[~out["initial"]]
        if cohort != "entered":
            cls = _entry_class(out, *resolve_openings(store, inflow, outflow))
            out = out[cls == (1 if cohort == "inflow" else 2)]
    return out[["id", "m", "origin", "initial", "t_in", "t_out", "duration", "observed", "n_stays", "opening_in",
                "opening_out", "time_inside"]].reset_index(drop=True)


# ----------------------------------------------------------------------------------------- Kaplan-Meier
@dataclass(frozen=True)
class KaplanMeier:
    """Kaplan-Meier estimate: at each distinct event time ``t[i]`` the number (or weight) at risk
    ``n_at_risk[i]``, of events ``n_events[i]``, the survival ``survival[i] = S(t[i])`` (right-continuous
    step function, S = 1 before ``t[0]``) and Greenwood's standard error ``se[i]``."""

    t: np.ndarray
    n_at_risk: np.ndarray
    n_events: np.ndarray
    survival: np.ndarray
    se: np.ndarray
    n_total: float
    n_censored: float

    def __call__(self, t) -> np.ndarray:
        """S(t) at arbitrary times (the step function; 1 before the first event)."""
        t = np.asarray(t, dtype=np.float64)
        k = np.searchsorted(self.t, t, side="right")
        s = np.concatenate([[1.0], self.survival])
        return s[k]

    def median(self) -> float:
        """Smallest t with S(t) <= 1/2 (NaN if S stays above 1/2)."""
        k = np.flatnonzero(self.survival <= 0.5)
        return float(self.t[k[0]]) if k.size else math.nan

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"t": self.t, "n_at_risk": self.n_at_risk, "n_events": self.n_events,
                             "survival": self.survival, "se": self.se})


def kaplan_meier(durations, observed, weights=None) -> KaplanMeier:
    """Kaplan-Meier product-limit estimator of the survival function with right censoring.

    Kaplan & Meier (1958), *Nonparametric estimation from incomplete observations*, JASA 53, 457::

        S(t) = prod_{t_i <= t} (1 - d_i / n_i)

    over the distinct times ``t_i`` of observed events, with ``d_i`` the events at ``t_i`` and ``n_i`` the
    number at risk just before ``t_i`` (durations >= t_i; a censoring at ``t_i`` counts as at risk at
    ``t_i``).  ``weights`` (e.g. particle masses) replace the counts by sums of weights.  Greenwood's
    variance ``Var S = S^2 sum_{t_i <= t} d_i / (n_i (n_i - d_i))`` gives ``se`` (its usual meaning holds
    for unit weights; ``se = 0`` once S = 0).
    """
    d = np.asarray(durations, dtype=np.float64).ravel()
    e = np.asarray(observed, dtype=bool).ravel()
    w = np.ones_like(d) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if not (d.shape == e.shape == w.shape):
        raise ValueError("durations, observed and weights must have one length")
    if np.any(~np.isfinite(d)) or np.any(d < 0):
        raise ValueError("durations must be finite and >= 0")
    if np.any(w < 0) or np.any(~np.isfinite(w)):
        raise ValueError("weights must be finite and >= 0")
    order = np.argsort(d, kind="stable")
    d, e, w = d[order], e[order], w[order]
    times = np.unique(d[e])
    # at risk at t_i: weight of durations >= t_i
    wsum_from = np.concatenate([np.cumsum(w[::-1])[::-1], [0.0]])
    n_at = wsum_from[np.searchsorted(d, times, side="left")]
    ev_w = np.bincount(np.searchsorted(times, d[e]), weights=w[e], minlength=times.size) if times.size else \
        np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(n_at > 0, 1.0 - ev_w / n_at, 1.0)
        surv = np.cumprod(frac)
        gw = np.where(n_at > ev_w, ev_w / (n_at * (n_at - ev_w)), np.inf)
        var = surv**2 * np.cumsum(gw)
    se = np.where(surv > 0, np.sqrt(var), 0.0)
    return KaplanMeier(t=times, n_at_risk=n_at, n_events=ev_w, survival=surv, se=se, n_total=float(w.sum()),
                       n_censored=float(w[~e].sum()))


# ------------------------------------------------------------------------------------- cycles, washout
def _cycles(t0: float, period: float, t_end: float, n_cycles: int | None) -> np.ndarray:
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period must be > 0, got {period!r}")
    avail = int(math.floor((t_end - t0) / period * (1 + _ROUND) + _ROUND))
    n = avail if n_cycles is None else min(int(n_cycles), avail)
    if n < 1:
        raise ValueError(f"no complete cycle of {period:g} s from t0 = {t0:g} s before t_end = {t_end:g} s")
    return t0 + period * np.arange(n + 1, dtype=np.float64)


def _inside(t_in, t_out, t) -> np.ndarray:
    return (t_in <= t) & ~(t_out <= t)  # NaN t_out: still inside


@dataclass(frozen=True)
class Washout:
    """Washout from the cycle starting at ``t_start``: ``remaining[n]`` (mass fraction of the blood
    present at ``t_start`` that has not left by ``t[n] = t_start + n T``), the well-mixed references
    ``through_flow[n] = exp(-n EF)`` (:func:`well_mixed_through_flow`, EF = SV / V: the reference of a rigid
    chamber with through-flow) and ``well_mixed[n] = (1 - EF)^n`` (:func:`well_mixed_batch`: a chamber that
    fills and then ejects), the mean ejection fraction ``ejection_fraction`` and its values
    per cycle ``ef_per_cycle`` (net stroke volume of the cycle / volume at its start), the net stroke
    volumes ``stroke_volume`` [m^2] (outflow - backflow through the outflow openings, per cycle), the
    volume present at ``t_start`` ``volume_start`` [m^2] and the ``inflow`` / ``outflow`` openings."""

    n: np.ndarray
    t: np.ndarray
    remaining: np.ndarray
    remaining_number: np.ndarray
    well_mixed: np.ndarray
    ejection_fraction: float
    ef_per_cycle: np.ndarray
    stroke_volume: np.ndarray
    volume_start: float
    t_start: float
    period: float
    inflow: tuple = ()
    outflow: tuple = ()
    through_flow: np.ndarray | None = None

    def to_frame(self) -> pd.DataFrame:
        df = pd.DataFrame({"n": self.n, "t": self.t, "remaining": self.remaining,
                           "remaining_number": self.remaining_number, "well_mixed": self.well_mixed})
        if self.through_flow is not None:
            df["through_flow"] = self.through_flow
        return df


def well_mixed_through_flow(n, stroke_volume, volume) -> np.ndarray:
    """Fraction of a well-mixed chamber's content left after ``n`` cycles of through-flow: ``exp(-n SV / V)``.

    A chamber of constant volume V (a rigid ventricle: what flows in flows out at the same time) whose content
    is perfectly mixed at every instant loses blood of the original cohort, of mass M, at the rate at which
    it flows out times its concentration, ``dM/dt = -Q(t) M / V``, so ``M(t) / M(0) = exp(-int_0^t Q dt / V)``
    and after n cycles of stroke volume ``SV = int_cycle Q dt``::

        R(n) = exp(-n SV / V)

    the washout of the continuous stirred-tank reactor (Danckwerts 1953, *Continuous flow systems:
    distribution of residence times*, Chem. Eng. Sci. 2, 1-13; Levenspiel 1999, *Chemical Reaction
    Engineering*, 3rd ed., ch. 11: the mixed-flow reactor, ``exp(-t / tau)`` with ``tau = V / Q``).  It lies
    above the batch reference ``(1 - EF)^n`` (:func:`well_mixed_batch`, EF = SV / V) because blood that has
    just come in leaves again in the same cycle.  ``stroke_volume`` and ``volume`` in one unit (m^2 per unit
    depth in 2-D; their ratio may be passed with ``volume = 1``); ``n`` may be an array.  Meaningful for
    0 <= SV / V; not checked (a cycle with more backflow than outflow has a net SV < 0).
    """
    ratio = float(stroke_volume) / float(volume)  # (a net SV < 0, more backflow than outflow, gives R > 1)
    return np.exp(-np.asarray(n, dtype=np.float64) * ratio)


def well_mixed_batch(n, ejection_fraction) -> np.ndarray:
    """Fraction left after ``n`` cycles of a chamber that fills, mixes completely and then ejects the fraction
    EF of its content each cycle: ``(1 - EF)^n``.

    After filling, the original cohort is ``1 - EF`` of the end-diastolic volume (ESV / EDV); ejection takes
    every part alike, so each cycle multiplies it by ``1 - EF`` (the indicator-dilution washout of a ventricle
    with valves, e.g. Holt 1956, *Estimation of the residual volume of the ventricle of the dog's heart by two
    indicator dilution technics*, Circ. Res. 4, 187-195).  For a rigid chamber with through-flow use
    :func:`well_mixed_through_flow`.  Meaningful for 0 <= EF <= 1; not checked."""
    return (1.0 - float(ejection_fraction)) ** np.asarray(n, dtype=np.float64)


def _cycle_volumes(v: pd.DataFrame, cls: np.ndarray, bounds: np.ndarray, rho0: float,
                   outflow: tuple[int, ...]) -> pd.DataFrame:
    """The per-cycle table of :func:`four_components` from the visits ``v`` and their entry classes."""
    t_in = v["t_in"].to_numpy(np.float64)
    t_out = v["t_out"].to_numpy(np.float64)
    vol = v["m"].to_numpy(np.float64) / rho0
    via_outflow = np.isin(v["opening_out"].to_numpy(np.int64), outflow)
    rows = []
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        ent = (t_in > a) & (t_in <= b)
        fresh, back = ent & (cls == 1), ent & (cls == 2)
        left = (t_out > a) & (t_out <= b)  # NaN compares False
        start = _inside(t_in, t_out, a)
        after = ~(t_out <= b)
        row = {"cycle": k, "t_start": a, "t_end": b,
               "direct": vol[fresh & left].sum(), "retained": vol[fresh & after].sum(),
               "delayed": vol[start & left].sum(), "residual": vol[start & after].sum(),
               "backflow_ejected": vol[back & left].sum(), "backflow_retained": vol[back & after].sum(),
               "inflow": vol[fresh].sum(), "backflow": vol[back].sum(),
               "outflow": vol[left & via_outflow].sum(), "reflux": vol[left & ~via_outflow].sum(),
               "v_start": vol[start].sum(), "v_end": vol[_inside(t_in, t_out, b)].sum()}
        row["net_outflow"] = row["outflow"] - row["backflow"]
        row["ejection_fraction"] = row["net_outflow"] / row["v_start"] if row["v_start"] > 0 else math.nan
        total = row["v_start"] + row["inflow"]
        for c in ("direct", "retained", "delayed", "residual"):
            row[f"{c}_fraction"] = row[c] / total if total > 0 else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def washout(store, t0: float, period: float, *, n_cycles: int | None = None, rho0: float | None = None,
            t_end: float | None = None, stays_table: pd.DataFrame | None = None, inflow=None,
            outflow=None) -> Washout:
    """Washout curve of the blood present at ``t0``, beside the well-mixed references.

    On the :func:`visits` (a particle out on an excursion through an opening and back has not left).
    Present at ``t0``: visits with ``t_in <= t0 < t_out``.  After n cycles::

        R(n) = sum_{present at t0, t_out > t0 + n T} m  /  sum_{present at t0} m

    (mass-weighted; ``remaining_number`` weighs every particle alike).  A particle that has left counts
    as washed out even if it comes back later through another opening.  ``R(1) = residual / v_start`` of
    :func:`four_components` for the cycle from ``t0``.

    Well-mixed references, with EF = SV / V: a rigid chamber with through-flow, perfectly mixed at every
    instant, keeps ``through_flow = exp(-n SV / V)`` (:func:`well_mixed_through_flow`; the reference for the
    rigid LV scenes, whose outlet is always open and whose inflow leaves at once); a chamber that fills,
    mixes and then ejects the fraction EF of its content each cycle keeps ``well_mixed = (1 - EF)^n``
    (:func:`well_mixed_batch`).  EF is the mean over the analysed cycles of the *net* stroke volume
    over the volume present at the cycle's start, ``net_outflow / v_start`` of :func:`four_components`
    (``net_outflow = outflow - backflow`` through the outflow openings): blood that flows back in through
    an always-open outlet and out again is not ejection (in the main LV job the gross outflow would give
    EF = 0.86 instead of 0.69).  For a rigid chamber the net stroke volume equals the inflow.  The
    reference is exact for a well-mixed chamber that is full at each cycle start, which is the case when
    ``t0`` is end-diastole (the classical ejection fraction, SV / EDV).  Cycles as in the module
    docstring; ``n`` runs to the last complete cycle before ``t_end`` (or ``n_cycles``).  ``inflow`` /
    ``outflow``: opening indices (default :func:`resolve_openings`).
    """
    v, cls, bounds, rho0, inflow, outflow = _cycle_visits(store, t0, period, n_cycles, rho0, t_end, stays_table,
                                                          inflow, outflow)
    t_in = v["t_in"].to_numpy(np.float64)
    t_out = v["t_out"].to_numpy(np.float64)
    m = v["m"].to_numpy(np.float64)
    present = _inside(t_in, t_out, bounds[0])
    m0 = m[present].sum()
    if m0 <= 0:
        raise ValueError(f"no blood inside at t0 = {t0:g} s")
    rem = np.array([m[present & ~(t_out <= b)].sum() / m0 for b in bounds])
    rem_n = np.array([np.count_nonzero(present & ~(t_out <= b)) / np.count_nonzero(present) for b in bounds])
    cyc = _cycle_volumes(v, cls, bounds, rho0, outflow)
    ef = cyc["ejection_fraction"].to_numpy(np.float64)
    EF = float(np.nanmean(ef))
    n = np.arange(bounds.size)
    return Washout(n=n, t=bounds, remaining=rem, remaining_number=rem_n, well_mixed=well_mixed_batch(n, EF),
                   through_flow=well_mixed_through_flow(n, EF, 1.0),
                   ejection_fraction=EF, ef_per_cycle=ef, stroke_volume=cyc["net_outflow"].to_numpy(np.float64),
                   volume_start=m0 / rho0, t_start=float(bounds[0]), period=float(period), inflow=inflow,
                   outflow=outflow)


def four_components(store, t0: float, period: float, *, n_cycles: int | None = None, rho0: float | None = None,
                    t_end: float | None = None, stays_table: pd.DataFrame | None = None, inflow=None,
                    outflow=None) -> pd.DataFrame:
    """Per-cycle four-component volumes (Eriksson et al. 2010), by the inflow and the outflow openings.

    Eriksson, Carhall, Dyverfeldt, Engvall, Bolger & Ebbers (2010), *Semi-automatic quantification of
    4D left ventricular blood flow*, J. Cardiovasc. Magn. Reson. 12:9, split the blood of one beat by the
    mitral inflow and the aortic outflow.  Here ``inflow`` / ``outflow`` are opening indices (default
    :func:`resolve_openings`: the scene's inlets and outlets), and the unit is the :func:`visit
    <visits>` ``[t_in, t_out)`` of volume m / rho0 (a particle out on an excursion through an opening
    and back has not left).  For cycle k, ``[a, b] = [t0 + k T, t0 + (k+1) T]``, a visit that entered
    in the cycle (``a < t_in <= b``) through an inflow opening, or was inside at its start
    (``t_in <= a < t_out``), is one of::

        direct flow        entered through the inflow    and  left during the cycle (a < t_out <= b)
        retained inflow    entered through the inflow    and  inside at its end     (t_out > b)
        delayed ejection   inside at the start           and  left during the cycle
        residual volume    inside at the start           and  inside at its end

    (``t_out = NaN``, inside at the end of the store, counts as > b).  Blood that enters through an
    *outflow* opening (backflow: with an always-open aortic outlet about 0.001 m^2 per cycle in the main LV
    job, mostly blood created in the outlet's buffer) is not inflow; it is reported apart, as
    ``backflow = backflow_ejected + backflow_retained`` (left during the cycle / inside at its end).
    ``outflow`` and ``reflux`` are the volumes that left during the cycle through an outflow opening and
    through any other (back through the inlet; rare with a velocity inlet), and ``net_outflow = outflow -
    backflow`` is the net stroke volume, ``ejection_fraction = net_outflow / v_start``.  Identities (exact,
    per cycle)::

        direct + retained                     = inflow
        delayed + residual                    = v_start   (inside at a)
        backflow_ejected + backflow_retained  = backflow
        direct + delayed + backflow_ejected   = outflow + reflux           (everything that left)
        retained + residual + backflow_retained = v_end   (inside at b)
        direct + retained + delayed + residual  = v_start + inflow         (the four)
        direct + delayed = net_outflow + reflux + backflow_retained

    so for a rigid chamber in a periodic state (v_end = v_start, no reflux, backflow leaving within the
    cycle) the ventricle's own ejected blood, direct + delayed, is the net stroke volume, as in Eriksson.
    Columns (volumes in m^2 per unit depth in 2-D): ``cycle, t_start, t_end, direct, retained, delayed,
    residual, backflow_ejected, backflow_retained, inflow, backflow, outflow, reflux, v_start, v_end,
    net_outflow, ejection_fraction`` and each component's fraction of ``total = v_start + inflow``
    (``direct_fraction`` ...; the four sum to 1).
    """
    v, cls, bounds, rho0, _, outflow = _cycle_visits(store, t0, period, n_cycles, rho0, t_end, stays_table, inflow,
                                                     outflow)
    return _cycle_volumes(v, cls, bounds, rho0, outflow)


def _cycle_visits(store, t0, period, n_cycles, rho0, t_end, stays_table, inflow, outflow):
    """What :func:`washout` and :func:`four_components` start from: the visits, their entry classes, the cycle
    bounds, rho0 and the resolved inflow / outflow openings."""
    st_tab = stays(store) if stays_table is None else stays_table
    t_end = store_t_end(store) if t_end is None else float(t_end)
    rho0 = store_rho0(store, rho0)
    inflow, outflow = resolve_openings(store, inflow, outflow)
    bounds = _cycles(float(t0), float(period), t_end, n_cycles)
    v = visits(stays_table=st_tab)
    return v, _entry_class(v, inflow, outflow), bounds, rho0, inflow, outflow


# ------------------------------------------------------------------------------------------------ maps
def age_snapshot(store, t: float, *, stays_table: pd.DataFrame | None = None) -> pd.DataFrame:
    """Tracked particles inside the fluid at the sample step nearest to ``t``: ``id, t, x, y, rho, m, age``
    (and ``kind = 'fluid'``), from the samples (positions and ages of one instant), masses from the
    particles table (else the frames), inside-ness from :func:`stays`."""
    st = as_store(store)
    if not st.part_paths("samples"):
        raise ValueError(f"store {st.path} has no samples (run with tracking.select = 'all')")
    interval = scene_dict(st).get("tracking", {}).get("interval")
    steps = pd.DataFrame()
    if interval:  # read only the samples near t
        win = [("t", ">=", float(t) - 1.5 * float(interval)), ("t", "<=", float(t) + 1.5 * float(interval))]
        steps = st.samples(columns=["step", "t"], filters=win).drop_duplicates("step")
    if steps.empty:
        steps = st.samples(columns=["step", "t"]).drop_duplicates("step")
    k = int(np.argmin(np.abs(steps["t"].to_numpy(np.float64) - float(t))))
    step, ts = int(steps["step"].iloc[k]), float(steps["t"].iloc[k])
    sm = st.samples(columns=["id", "step", "t", "x", "y", "rho", "age"], filters=[("step", "==", step)])
    s = stays(st) if stays_table is None else stays_table
    ins = s[_inside(s["t_in"].to_numpy(), s["t_out"].to_numpy(), ts)]
    masses = ins.drop_duplicates("id").set_index("id")["m"]
    sm = sm[sm["id"].isin(masses.index)].reset_index(drop=True)
    sm["m"] = masses.loc[sm["id"]].to_numpy(np.float64)
    sm["kind"] = "fluid"
    return sm.sort_values("id", ignore_index=True)


def residence_map(store, t: float, *, nx: int = 100, ny: int | None = None, bounds=None, h: float | None = None,
                  kernel: str | None = None, outline=None, min_shepard: float = 0.5):
    """Eulerian residence-time map: particle ages at the sample step nearest ``t`` interpolated on a grid.

    SPH interpolation with Shepard normalisation (:func:`analysis.fields.to_grid`; Monaghan 1992)::

        T(r) = sum_b (m_b / rho_b) age_b W(|r - r_b|, h) / sum_b (m_b / rho_b) W(|r - r_b|, h)

    over the fluid particles.  ``h`` and ``kernel`` default to the scene's ``numerics.h_factor x
    numerics.dx`` and ``numerics.kernel``; ``bounds`` (first and last nodes, m) default to the centres of
    ``nx x ny`` cells tiling the outline's (or the particles') bounding box, ``ny`` to keep cells square.
    Nodes with Shepard sum < ``min_shepard`` and nodes outside ``outline`` (default :func:`store_outline`;
    pass ``False`` for none) are NaN.  The ages of particles present at
    t = 0 are lower bounds.  Returns ``X, Y, T`` (``(ny, nx)`` arrays, m, m, s) and the time of the samples.
    """
    st = as_store(store)
    snap = age_snapshot(st, t)
    num = scene_dict(st).get("numerics", {})
    if h is None:
        if "dx" not in num:
            raise ValueError("the store's scene has no numerics.dx; pass h=")
        h = float(num.get("h_factor", 1.25)) * float(num["dx"])
    kernel = kernel or num.get("kernel", "quartic")
    if outline is None:
        outline = store_outline(st)
    elif outline is False:
        outline = None
    if bounds is None:  # nodes at the centres of nx x ny square-ish cells tiling the bounding box
        pts = np.asarray(outline, float) if outline is not None else snap[["x", "y"]].to_numpy(float)
        x0, x1, y0, y1 = pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()
        if ny is None:
            ny = max(2, int(round(nx * (y1 - y0) / (x1 - x0)))) if x1 > x0 else nx
        cx, cy = (x1 - x0) / nx, (y1 - y0) / ny
        bounds = (x0 + cx / 2, x1 - cx / 2, y0 + cy / 2, y1 - cy / 2)
    if ny is None:
        w, hh = bounds[1] - bounds[0], bounds[3] - bounds[2]
        ny = max(2, int(round(nx * hh / w))) if w > 0 else nx
    X, Y, g = fields.to_grid(snap, ["age"], h, nx, ny, bounds=bounds, kernel=kernel, kinds=("fluid",),
                             min_shepard=min_shepard)
    T = g["age"]
    if outline is not None:
        from matplotlib.path import Path as MplPath

        inside = MplPath(np.asarray(outline, float)).contains_points(np.column_stack([X.ravel(), Y.ravel()]),
                                                                     radius=1e-12)
        T = np.where(inside.reshape(T.shape), T, np.nan)
    return X, Y, T, float(snap["t"].iloc[0]) if len(snap) else float(t)


# --------------------------------------------------------------------------------------------- figures
def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=plots.DPI, format="png")
    return path


def km_figure(curves: Mapping[str, KaplanMeier] | KaplanMeier, path, *, reference=None, title: str = "",
              band: bool = True) -> Path:
    """Kaplan-Meier survival curves S(t) [-] against residence time t [s], with +-1.96 se bands.

    ``curves``: one estimate or a mapping label -> estimate; ``reference``: optional ``(t, S, label)``
    drawn dashed (e.g. ``exp(-t/T)``).  Saves a PNG and returns its path.
    """
    if isinstance(curves, KaplanMeier):
        curves = {"Kaplan-Meier": curves}
    fig, axes = plots.new_figure(1, 1)
    ax = axes[0, 0]
    for label, km in curves.items():
        tt = np.concatenate([[0.0], km.t])
        ss = np.concatenate([[1.0], km.survival])
        line = ax.step(tt, ss, where="post", label=f"{label} (n = {km.n_total:.4g}, censored {km.n_censored:.4g})")[0]
        if band and km.t.size:
            se = np.concatenate([[0.0], km.se])
            ax.fill_between(tt, np.clip(ss - 1.96 * se, 0, 1), np.clip(ss + 1.96 * se, 0, 1), step="post",
                            alpha=0.2, color=line.get_color(), linewidth=0)
    if reference is not None:
        rt, rs, rl = reference
        ax.plot(rt, rs, "--", color="k", label=rl)
    ax.set_ylim(0, 1.02)
    plots.apply_style(ax, xlabel="residence time t [s]", ylabel="survival S(t) [-]", title=title)
    ax.legend(loc="best", fontsize=plots.STYLE["legend.fontsize"])
    return _save(fig, path)


def washout_figure(curves: Mapping[str, Washout] | Washout, path, *, title: str = "") -> Path:
    """Washout curves: remaining fraction [-] against cycles n [-], each with its well-mixed references drawn
    dashed (through-flow exp(-n SV / V)) and dotted (batch (1 - EF)^n).  Saves a PNG and returns its path."""
    if isinstance(curves, Washout):
        curves = {f"from t = {curves.t_start:.3g} s": curves}
    fig, axes = plots.new_figure(1, 1)
    ax = axes[0, 0]
    for label, w in curves.items():
        line = ax.plot(w.n, w.remaining, "o-", label=f"{label}")[0]
        if w.through_flow is not None:
            ax.plot(w.n, w.through_flow, "--", color=line.get_color(),
                    label=f"well mixed, through-flow exp(-n SV/V), SV/V = {w.ejection_fraction:.3f}")
        ax.plot(w.n, w.well_mixed, ":", color=line.get_color(),
                label=f"well mixed, batch (1 - EF)^n, EF = {w.ejection_fraction:.3f}")
    ax.set_ylim(0, 1.02)
    plots.apply_style(ax, xlabel="cycles n [-]", ylabel="fraction remaining [-]", title=title)
    ax.legend(loc="best", fontsize=plots.STYLE["legend.fontsize"])
    return _save(fig, path)


def residence_map_figure(X, Y, T, path, *, outline=None, title: str = "", vmax: float | None = None) -> Path:
    """Residence-time map T [s] on the grid (axes x, y [m], equal aspect), ``outline`` ((N, 2) [m], e.g.
    :func:`store_outline`) drawn in black.  Saves a PNG and returns its path."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    w, hh = np.ptp(X) or 1.0, np.ptp(Y) or 1.0
    fig, axes = plots.new_figure(1, 1, size=(6.5, float(np.clip(5.0 * hh / w + 1.2, 2.4, 6.0))))
    ax = axes[0, 0]
    pm = ax.pcolormesh(X, Y, np.ma.masked_invalid(T), shading="nearest", cmap=plots.STYLE["cmap"], vmin=0.0,
                       vmax=vmax)
    cb = fig.colorbar(pm, ax=ax)
    cb.set_label("residence time [s]", fontsize=plots.STYLE["axes.labelsize"])
    if outline is not None:
        ol = np.asarray(outline, float).reshape(-1, 2)
        ol = np.vstack([ol, ol[:1]])
        ax.plot(ol[:, 0], ol[:, 1], "-", color="k", linewidth=1.0)
    ax.set_aspect("equal", adjustable="box")
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title, grid=False)
    return _save(fig, path)
