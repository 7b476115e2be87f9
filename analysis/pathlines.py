"""Pathlines of chosen particles or cohorts from a tracked-particle store (the paper's Fig. 8).

Contract
--------
* Input is a :class:`hemosph.io.store.Store` whose samples hold the particles' histories (``tracking.select``
  covering them).  Times in s, positions in m; every returned table is a pandas DataFrame.
* Selection: :func:`nearest_ids` (the fluid particles nearest to given release points at a given time,
  from the nearest frame or the nearest sample time), :func:`cohort_ids` (particles whose ``entered``
  event -- or another event kind -- falls in a time window) or explicit ids.
* A particle is *inside* (fluid) from its ``entered`` event on and outside from its ``exited`` or
  ``deleted`` event on (an event at step s applies from step s; at one step exits win); before any
  event a particle starts inside if it was fluid in the first frame, else if the particles table says
  ``origin == 'initial'``, else outside if it has a ``created`` event or another origin, else inside.
  These are the rules of :func:`hemosph.app.testing.fluid_sample_mask`.
* :func:`pathlines` returns, per id, the consecutive samples from the first inside sample at or after
  its start time up to (not including) the first sample outside: the particle is followed until it
  leaves.  With ``include_exit`` the position of the exit event (its ``x, y, t``) is appended.
* :func:`pathline_figure` draws them as line collections coloured by time, age or tau (or any sample
  column), on the geometry outline of :func:`outline` (the store's geometry record).

This module reads stores only and never imports the solver.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from scipy.spatial import cKDTree

from . import plots

__all__ = [
    "COLOUR_LABELS",
    "outline",
    "inside_mask",
    "nearest_ids",
    "cohort_ids",
    "exit_times",
    "pathlines",
    "release_pathlines",
    "pathline_figure",
]

#: Colour-bar labels (with SI units) of the sample columns a pathline is usually coloured by.
COLOUR_LABELS = {
    "t": "time t [s]",
    "age": "residence time (age) [s]",
    "tau": "shear stress tau [Pa]",
    "sacc": "stress accumulation int tau dt [Pa s]",
    "speed": "speed |u| [m/s]",
    "t_since_release": "time since release [s]",
}

_EXIT_EVENTS = ("exited", "deleted")


# ---------------------------------------------------------------------------------------- geometry
def outline(store) -> np.ndarray | None:
    """The fluid-region polygon ((M, 2), m) of the store's geometry record, or None when the scene has none
    (:meth:`hemosph.io.store.Store.outline`, which raises GeometryMissing when the store does not record it)."""
    return store.outline()


# ------------------------------------------------------------------------------------ inside / out
def _initial_state(store, ids: np.ndarray) -> pd.Series:
    """Inside (True) or not before any entered/exited event, by id (see the module docstring)."""
    start = pd.Series(np.nan, index=pd.Index(np.unique(ids), name="id"))
    parts = store.particles()
    if not parts.empty and "origin" in parts.columns:
        origin = parts.drop_duplicates("id").set_index("id")["origin"].astype(str).reindex(start.index)
        start[:] = np.where(origin.to_numpy() == "initial", 1.0, np.where(origin.isna().to_numpy(), np.nan, 0.0))
    ev = store.events()
    if not ev.empty and {"id", "event"} <= set(ev.columns):
        born = start.index.intersection(pd.Index(ev.loc[ev["event"] == "created", "id"].unique()))
        start[born] = 0.0
    frames = store.frames()
    if not frames.empty:
        fr = store.frame(int(frames["step"].iloc[0]), columns=["id", "kind"])
        first = pd.Series((fr["kind"].astype(str) == "fluid").to_numpy(float), index=fr["id"].to_numpy())
        known = start.index.intersection(first.index)
        start[known] = first[known].to_numpy()
    return start.fillna(1.0) > 0


def _transitions(store, ids) -> pd.DataFrame:
    """(id, step, inside) rows: the initial state at step -1 and every entered/exited/deleted event."""
    init = _initial_state(store, np.asarray(ids, dtype=np.int64))
    out = [pd.DataFrame({"id": init.index.to_numpy(np.int64), "step": np.int64(-1), "inside": init.to_numpy()})]
    ev = store.events()
    if not ev.empty and {"id", "step", "event"} <= set(ev.columns):
        ev = ev[ev["event"].isin(["entered", *_EXIT_EVENTS]) & ev["id"].isin(init.index)]
        out.append(pd.DataFrame({"id": ev["id"].to_numpy(np.int64), "step": ev["step"].to_numpy(np.int64),
                                 "inside": (ev["event"] == "entered").to_numpy()}))
    tr = pd.concat(out, ignore_index=True)
    # on one step an exit wins over an entry: sort it last so merge_asof picks it
    return tr.sort_values(["step", "inside"], ascending=[True, False], kind="stable", ignore_index=True)


def inside_mask(store, ids, steps) -> np.ndarray:
    """True where particle ``ids[k]`` is inside the fluid at solver step ``steps[k]`` (module docstring rules)."""
    ids = np.asarray(ids, dtype=np.int64)
    steps = np.asarray(steps, dtype=np.int64)
    if ids.size == 0:
        return np.zeros(0, bool)
    left = pd.DataFrame({"id": ids, "step": steps, "row": np.arange(ids.size)})
    merged = pd.merge_asof(left.sort_values("step", kind="stable"), _transitions(store, ids), on="step",
                           by="id", direction="backward")
    out = np.ones(ids.size, bool)
    out[merged["row"].to_numpy()] = merged["inside"].fillna(True).to_numpy(bool)
    return out


# -------------------------------------------------------------------------------------- selection
def _sample_steps(store) -> pd.DataFrame:
    """Distinct (step, t) of the samples, sorted by step."""
    tbl = store.dataset("samples").to_table(columns=["step", "t"]).to_pandas()
    return tbl.drop_duplicates("step").sort_values("step", ignore_index=True)


def nearest_ids(store, points, t: float, *, source: str = "snapshot", max_distance: float | None = None
                ) -> pd.DataFrame:
    """The fluid particle nearest to each release point at time ``t`` [s].

    ``source="snapshot"``: the fluid particles (``kind == 'fluid'``) of the frame nearest to ``t``;
    ``source="samples"``: the sampled particles that are inside (:func:`inside_mask`) at the sample time
    nearest to ``t``.  ``points`` is an (N, 2) array [m].  Returns one row per point: ``release`` (the
    point's index), ``id``, ``t0`` (the frame or sample time used) [s], ``x0, y0`` (the particle's
    position then) [m] and ``distance`` to the point [m].  ``max_distance`` [m]: ValueError when a point
    has no particle that close (a point outside the fluid).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if source == "snapshot":
        snap = store.snapshot(float(t))
        cand = snap[snap["kind"].astype(str) == "fluid"]
        t0 = float(snap["t"].iloc[0]) if "t" in snap.columns and len(snap) else float(t)
    elif source == "samples":
        steps = _sample_steps(store)
        if steps.empty:
            raise ValueError(f"store {store.path} has no samples")
        k = int(np.argmin(np.abs(steps["t"].to_numpy(np.float64) - float(t))))
        step, t0 = int(steps["step"].iloc[k]), float(steps["t"].iloc[k])
        cand = store.samples(columns=["id", "step", "t", "x", "y"], filters=[("step", "==", step)])
        cand = cand[inside_mask(store, cand["id"].to_numpy(), cand["step"].to_numpy())]
    else:
        raise ValueError(f"source must be 'snapshot' or 'samples', got {source!r}")
    if cand.empty:
        raise ValueError(f"no fluid particle at t = {t0:g} s in store {store.path}")
    xy = np.column_stack([cand["x"].to_numpy(np.float64), cand["y"].to_numpy(np.float64)])
    dist, k = cKDTree(xy).query(pts)
    if max_distance is not None and np.any(dist > max_distance):
        bad = int(np.argmax(dist))
        raise ValueError(f"release point {pts[bad].tolist()} m has no fluid particle within {max_distance:g} m "
                         f"at t = {t0:g} s (nearest {dist[bad]:.3g} m)")
    return pd.DataFrame({"release": np.arange(len(pts)), "id": cand["id"].to_numpy(np.int64)[k], "t0": t0,
                         "x0": xy[k, 0], "y0": xy[k, 1], "distance": dist})


def cohort_ids(store, t0: float, t1: float, *, event: str = "entered") -> np.ndarray:
    """Ids (sorted) of the particles with an ``event`` (default ``entered``) at ``t0 <= t < t1`` [s].

    Without an events table, ``event="entered"`` falls back on the particles table: origin other than
    ``initial`` and ``t0 <= birth_t < t1`` (a birth is the creation in the inlet buffer, a little before
    the entry).
    """
    ev = store.events()
    if not ev.empty and {"id", "t", "event"} <= set(ev.columns):
        sel = ev[(ev["event"] == event) & (ev["t"] >= t0) & (ev["t"] < t1)]
        return np.unique(sel["id"].to_numpy(np.int64))
    parts = store.particles()
    if event == "entered" and not parts.empty and {"origin", "birth_t"} <= set(parts.columns):
        sel = parts[(parts["origin"].astype(str) != "initial") & (parts["birth_t"] >= t0) & (parts["birth_t"] < t1)]
        return np.unique(sel["id"].to_numpy(np.int64))
    return np.zeros(0, np.int64)


def exit_times(store, ids, after=None) -> pd.Series:
    """First ``exited``/``deleted`` event time [s] of each id strictly after ``after`` (scalar or by-id mapping;
    default: any), NaN if none.  Without an events table: the particles table's ``exit_t``."""
    ids = np.unique(np.asarray(ids, dtype=np.int64))
    out = pd.Series(np.nan, index=pd.Index(ids, name="id"), name="t_exit")
    ev = store.events()
    if not ev.empty and {"id", "t", "event"} <= set(ev.columns):
        ex = ev[ev["event"].isin(_EXIT_EVENTS) & ev["id"].isin(ids)][["id", "t"]]
        if after is not None:
            lim = ex["id"].map(after) if isinstance(after, Mapping | pd.Series) else float(after)
            ex = ex[ex["t"] > np.nan_to_num(np.asarray(lim, dtype=np.float64), nan=-np.inf)]
        first = ex.groupby("id")["t"].min()
        out[first.index] = first.to_numpy()
        return out
    parts = store.particles()
    if not parts.empty and "exit_t" in parts.columns:
        ex = parts.drop_duplicates("id").set_index("id")["exit_t"].reindex(ids)
        out[:] = ex.to_numpy(np.float64)
    return out


# -------------------------------------------------------------------------------------- pathlines
def _start_times(ids: np.ndarray, t_start) -> pd.Series:
    if t_start is None:
        return pd.Series(-np.inf, index=ids)
    if isinstance(t_start, Mapping | pd.Series):
        return pd.Series(t_start, dtype=np.float64).reindex(ids).fillna(-np.inf)
    return pd.Series(float(t_start), index=ids)


def _first_inside_run(df: pd.DataFrame) -> pd.DataFrame:
    """Per id (rows sorted by id, t, with boolean ``inside``), keep the first run of consecutive inside rows."""
    gid = df["id"].to_numpy()
    inside = df["inside"].to_numpy(bool)
    seen_in = pd.Series(inside).groupby(gid).cummax().to_numpy(bool)  # at or after the first inside row
    left = seen_in & ~inside  # outside after having been inside
    left_before = pd.Series(left).groupby(gid).cummax().to_numpy(bool)
    return df[seen_in & ~left_before]


def _append_exits(store, paths: pd.DataFrame) -> pd.DataFrame:
    last = paths.groupby("id").tail(1).set_index("id")
    t_exit = exit_times(store, last.index.to_numpy(), after=last["t"])
    ev = store.events()
    if ev.empty or "event" not in ev:  # a store without events (no openings): nothing to append
        return paths.assign(exit=False)
    ev = ev[ev["event"].isin(_EXIT_EVENTS)].sort_values("event", key=lambda e: e != "exited", kind="stable")
    rows = []
    for i, te in t_exit.dropna().items():
        hit = ev[(ev["id"] == i) & (ev["t"] == te)]
        if hit.empty:  # exit time from the particles table: no position to append
            continue
        e = hit.iloc[0]
        row = last.loc[i].copy()
        row["t"], row["x"], row["y"] = float(te), float(e["x"]), float(e["y"])
        if "step" in row.index and "step" in e.index:
            row["step"] = int(e["step"])
        if "age" in row.index:  # the residence time grows with t up to the exit
            row["age"] = row["age"] + (float(te) - float(last.loc[i, "t"]))
        row["id"] = i
        rows.append(row)
    paths = paths.assign(exit=False)
    if rows:
        extra = pd.DataFrame(rows).assign(exit=True)
        paths = pd.concat([paths, extra[paths.columns]], ignore_index=True)
    return paths.sort_values(["id", "t"], kind="stable", ignore_index=True)


def pathlines(store, ids, *, t_start=None, t_end: float | None = None, columns=None,
              include_exit: bool = False) -> pd.DataFrame:
    """Histories of ``ids`` followed from ``t_start`` until they leave the fluid.

    ``t_start``: None (from the first sample), a time [s] for all ids, or a mapping id -> time.  For each id
    the path is the first run of consecutive samples with ``t >= t_start`` (and ``t <= t_end``) that are
    inside (:func:`inside_mask`): it starts at the particle's first inside sample (its entry, for a particle
    created in an inlet buffer) and ends at the last sample before its exit.  ``include_exit``: append the
    exit event's ``t, x, y`` (other columns carried from the last sample, ``age`` advanced to the exit) and
    mark it in an ``exit`` column.  ``columns``: sample columns to read (``id, step, t, x, y`` always).
    Returns a DataFrame sorted by (id, t) with a plain index.
    """
    ids = np.unique(np.asarray(ids, dtype=np.int64))
    cols = None if columns is None else list(dict.fromkeys(["x", "y", *columns]))
    hist = store.history(ids, columns=cols).reset_index()
    if hist.empty:
        return pd.DataFrame(columns=["id", "t", "step", "x", "y", *(["exit"] if include_exit else [])])
    start = _start_times(ids, t_start)
    hist = hist[hist["t"].to_numpy() >= hist["id"].map(start).to_numpy()]
    if t_end is not None:
        hist = hist[hist["t"] <= float(t_end)]
    hist = hist.sort_values(["id", "t"], kind="stable", ignore_index=True)
    hist["inside"] = inside_mask(store, hist["id"].to_numpy(), hist["step"].to_numpy())
    paths = _first_inside_run(hist).drop(columns="inside").reset_index(drop=True)
    front = ["id", "t", "step", "x", "y"]
    paths = paths[front + [c for c in paths.columns if c not in front]]
    if include_exit:
        paths = _append_exits(store, paths) if not paths.empty else paths.assign(exit=np.zeros(0, bool))
    return paths


def release_pathlines(store, points, t: float, *, source: str = "snapshot", max_distance: float | None = None,
                      **kwargs) -> pd.DataFrame:
    """Pathlines of the particles nearest to ``points`` at ``t`` (:func:`nearest_ids`), followed from their
    release time until they leave (:func:`pathlines`; ``kwargs`` go there).  Adds the columns ``release``
    (the point's index), ``t0`` and ``t_since_release = t - t0`` [s]."""
    sel = nearest_ids(store, points, t, source=source, max_distance=max_distance)
    t0 = float(sel["t0"].iloc[0])
    paths = pathlines(store, sel["id"].to_numpy(), t_start=t0, **kwargs)
    first = sel.drop_duplicates("id").set_index("id")
    paths.insert(1, "release", paths["id"].map(first["release"]).to_numpy())
    paths["t0"] = t0
    paths["t_since_release"] = paths["t"] - t0
    return paths


# ------------------------------------------------------------------------------------------- plots
def _segments(paths: pd.DataFrame, colour_by: str) -> tuple[np.ndarray, np.ndarray]:
    """Line segments between consecutive samples of each id and the mean colour value of their ends."""
    p = paths.sort_values(["id", "t"], kind="stable")
    xy = np.column_stack([p["x"].to_numpy(np.float64), p["y"].to_numpy(np.float64)])
    if colour_by == "speed" and "speed" not in p.columns:
        c = np.hypot(p["u"].to_numpy(np.float64), p["v"].to_numpy(np.float64))
    else:
        c = p[colour_by].to_numpy(np.float64)
    same = p["id"].to_numpy()[1:] == p["id"].to_numpy()[:-1]
    segs = np.stack([xy[:-1], xy[1:]], axis=1)[same]
    return segs, 0.5 * (c[:-1] + c[1:])[same]


def pathline_figure(paths: pd.DataFrame, path, *, colour_by: str = "t", label: str | None = None,
                    outline=None, title: str = "", cmap: str | None = None, clim=None,
                    mark_release: bool = True) -> Path:
    """Pathlines coloured by ``colour_by`` (``t``, ``age``, ``tau``, ... or any column of ``paths``).

    Each segment between consecutive samples of a particle gets the mean of its two ends' values
    (matplotlib ``LineCollection``, colour bar labelled from :data:`COLOUR_LABELS` or ``label``, which must
    carry the unit); the first point of each path is marked with a circle, an appended exit (``exit``
    column) with a cross.  ``outline``: (M, 2) polygon [m] drawn closed in black (e.g. :func:`outline` of
    the store).  Axes x, y in m, equal aspect.  Uses :func:`analysis.plots.new_figure`; saves a PNG and
    returns its path.
    """
    if colour_by not in paths.columns and not (colour_by == "speed" and {"u", "v"} <= set(paths.columns)):
        raise KeyError(f"paths have no column {colour_by!r} to colour by")
    if label is None:
        if colour_by not in COLOUR_LABELS:
            raise ValueError(f"give a label (with its unit) for colour_by={colour_by!r}")
        label = COLOUR_LABELS[colour_by]
    fig, axes = plots.new_figure(1, 1, size=(6.0, 5.0))
    ax = axes[0, 0]
    segs, vals = _segments(paths, colour_by)
    lc = LineCollection(segs, cmap=cmap or plots.STYLE["cmap"], linewidths=1.4)
    lc.set_array(vals)
    if clim is not None:
        lc.set_clim(*clim)
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax).set_label(label, fontsize=plots.STYLE["axes.labelsize"])
    if mark_release and len(paths):
        first = paths.sort_values(["id", "t"], kind="stable").groupby("id").head(1)
        ax.plot(first["x"], first["y"], "o", color="k", markerfacecolor="none", markersize=4)
    if "exit" in paths.columns and paths["exit"].any():
        ex = paths[paths["exit"].astype(bool)]
        ax.plot(ex["x"], ex["y"], "x", color="k", markersize=4)
    if outline is not None:
        ol = np.asarray(outline, dtype=np.float64).reshape(-1, 2)
        ax.plot(np.r_[ol[:, 0], ol[0, 0]], np.r_[ol[:, 1], ol[0, 1]], "-", color="k", linewidth=1.0)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    plots.apply_style(ax, xlabel="x [m]", ylabel="y [m]", title=title, grid=False)
    return plots.save(fig, path)
