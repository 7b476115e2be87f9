"""Cohorts and regions of tracked particles: which ids the samples table follows, and region events.

Contract
--------
* :class:`Tracker` is made by :class:`hemosph.run.solver.Simulation` when ``tracking.select`` is not ``none``
  (the rules are documented on :class:`hemosph.config.scene.Tracking`).  :meth:`Tracker.start` (at t = 0) draws
  the cohorts fixed at the start (``region`` at start, ``random``) and opens the region memberships;
  :meth:`Tracker.after_step` enrols the particles whose inlet entries of the step (the solver's
  ``entered`` events) satisfy the rule, then records the region crossings of the step;
  :meth:`Tracker.tracked_index` gives the slots of the tracked fluid particles (what is sampled).
* Tracked ids are a sorted int64 array (``None``: every fluid particle).  A particle that leaves the
  fluid stays in it (ids are never reused) and is sampled again if it comes back.  Region membership is
  a sorted id array per region; crossings are appended to the solver's event list as
  ``(id, t, "region_entered" | "region_left", x, y, -1, step, region)`` (x, y NaN for a particle deleted
  in the step it left).
* ``tracking.paths = "tracers"``: the tracked histories are those of massless tracers
  (:class:`hemosph.run.tracers.Tracers`, ``Tracker.tracers``), one born per tracked id when it becomes tracked
  and advected through the interpolated field after every step; :meth:`Tracker.sample_rows` then reports the
  tracers, and the region crossings are the tracers' (a tracer ended at an opening leaves its regions with
  its last position).  With ``"particles"`` (the default) ``Tracker.tracers`` is None and nothing changes.
* :meth:`state` / :meth:`restore`: the arrays a checkpoint needs for an exact continuation.
"""

from __future__ import annotations

import numpy as np

from hemosph.config.fields import sampled
from hemosph.config.scene import SceneError
from hemosph.run.tracers import Tracers
from hemosph.setup.particles import Kind
from hemosph.setup.polygons import points_in_polygon


def inside_shape(shape, x, y) -> np.ndarray:
    """Points inside a box (xmin, xmax, ymin, ymax; closed) or a polygon ((x, y), ...; even-odd test)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if len(shape) == 4 and not isinstance(shape[0], tuple | list):
        x0, x1, y0, y1 = shape
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return points_in_polygon(x, y, np.asarray(shape, np.float64))


class Tracker:
    """The tracked set and region memberships of one run (see the module docstring)."""

    def __init__(self, tracking, openings):
        self.tr = tracking
        self.ids: np.ndarray | None = None if tracking.select == "all" else np.zeros(0, np.int64)
        self.by_entry = tracking.select == "entered" or (tracking.select == "region" and tracking.region_at == "entry")
        self.inlets = {int(op.index) for op in openings if op.kind == Kind.inlet}
        if self.by_entry and not self.inlets:
            what = "entered" if tracking.select == "entered" else "region with tracking.region_at = entry"
            raise SceneError(f"tracking.select = {what} enrols particles entering through an inlet, "
                             "and this scene has no inlet")
        self.regions = [(name, shape) for name, shape in tracking.regions]
        self.inside = [np.zeros(0, np.int64) for _ in self.regions]
        self.tracers: Tracers | None = None  # made by start() with tracking.paths = tracers

    # --- selection ----------------------------------------------------------------------------
    def start(self, sim) -> None:
        """Cohorts fixed at t = 0, and the region memberships at t = 0 (region_entered events)."""
        tr, P = self.tr, sim.P
        fluid = np.flatnonzero(P.kind == Kind.fluid)
        if tr.select in ("region", "random") and not self.by_entry:
            pool = fluid
            if tr.region:
                pool = fluid[inside_shape(tr.region, P.x[fluid], P.y[fluid])]
            ids = np.sort(P.id[pool])
            if tr.select == "random":
                if tr.n > ids.size:
                    where = " inside tracking.region" if tr.region else ""
                    raise SceneError(f"tracking.n = {tr.n} exceeds the {ids.size} fluid particles present at "
                                     f"t = 0{where}")
                ids = np.sort(np.random.default_rng(tr.seed).choice(ids, tr.n, replace=False))
            self.ids = ids.astype(np.int64)
        if self.tr.paths == "tracers":
            self.tracers = Tracers(sim)
            self.tracers.spawn(sim, self.tracked_index(P))
        if self.regions:
            self._regions(sim)

    def after_step(self, sim, new_events: list[tuple]) -> None:
        """Enrol this step's inlet entries that satisfy the rule; with tracers, advance them and give the newly
        tracked (entered) particles theirs; record this step's region crossings."""
        if self.tracers is not None:
            self.tracers.advance(sim)
        if self.by_entry and new_events:
            ent = [e for e in new_events if e[2] == "entered" and e[5] in self.inlets]
            if ent:
                ids = np.array([e[0] for e in ent], np.int64)
                keep = np.ones(ids.size, bool)
                if self.tr.window:
                    t = np.array([e[1] for e in ent])
                    keep &= (t >= self.tr.window[0]) & (t <= self.tr.window[1])
                if self.tr.select == "region":
                    keep &= inside_shape(self.tr.region, [e[3] for e in ent], [e[4] for e in ent])
                if keep.any():
                    self.ids = np.union1d(self.ids, ids[keep])
        if self.tracers is not None and any(e[2] == "entered" for e in new_events):
            self.tracers.spawn(sim, self.tracked_index(sim.P))
        if self.regions:
            self._regions(sim)

    def tracked_index(self, P) -> np.ndarray:
        """Slots of the tracked particles that are fluid now, in slot order."""
        idx = np.flatnonzero(P.kind == Kind.fluid)
        if self.ids is not None:
            idx = idx[np.isin(P.id[idx], self.ids, assume_unique=True)]
        return idx

    def sample_rows(self, sim) -> dict[str, np.ndarray]:
        """The samples rows of the live tracers (tracking.paths = tracers), in id order: every sampled field of
        the schema (hemosph.config.fields), step and t from the solver's clock, the others the tracer's."""
        tr = self.tracers
        idx = tr.live()
        n = idx.size
        clock = {"step": np.full(n, sim.step_count, np.int64), "t": np.full(n, sim.t)}
        return {f.name: clock[f.name] if f.name in clock else tr.column(f.attr, idx) for f in sampled()}

    # --- regions ------------------------------------------------------------------------------
    def _regions(self, sim) -> None:
        P = sim.P
        if self.tracers is not None:
            self._regions_of(sim, *self._tracer_points())
            return
        idx = self.tracked_index(P)
        self._regions_of(sim, P.id[idx], P.x[idx], P.y[idx])

    def _tracer_points(self):
        tr = self.tracers
        idx = tr.live()
        return tr.ids[idx], tr.a["x"][idx], tr.a["y"][idx], (tr.ids, tr.a["x"], tr.a["y"])

    def _regions_of(self, sim, ids, x, y, last=None) -> None:
        """Region crossings of the points (ids, x, y); ``last``: (ids sorted, x, y) where the points that are gone
        were last (default: the particles, NaN for one deleted in the step)."""
        P = sim.P
        t, step = sim.t, sim.step_count
        lookup = None
        for k, (name, shape) in enumerate(self.regions):
            m = np.flatnonzero(inside_shape(shape, x, y))
            m = m[np.argsort(ids[m], kind="stable")]
            now = ids[m]
            prev = self.inside[k]
            came = m[~np.isin(now, prev, assume_unique=True)]
            gone = prev[~np.isin(prev, now, assume_unique=True)]
            sim.events.extend((int(ids[j]), t, "region_entered", float(x[j]), float(y[j]), -1, step, name)
                              for j in came)
            if gone.size:
                if lookup is None:
                    if last is not None:
                        lookup = (np.arange(last[0].size), *last)
                    else:
                        order = np.argsort(P.id)
                        lookup = (order, P.id[order], P.x, P.y)
                order, sid, lx, ly = lookup
                j = np.minimum(np.searchsorted(sid, gone), sid.size - 1)
                there = sid[j] == gone if sid.size else np.zeros(gone.size, bool)
                gx = np.where(there, lx[order[j]], np.nan) if sid.size else np.full(gone.size, np.nan)
                gy = np.where(there, ly[order[j]], np.nan) if sid.size else np.full(gone.size, np.nan)
                sim.events.extend((int(i), t, "region_left", float(a), float(b), -1, step, name)
                                  for i, a, b in zip(gone, gx, gy))
            self.inside[k] = now

    # --- checkpoints --------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        out = {f"inside_{k}": a for k, a in enumerate(self.inside)}
        if self.ids is not None:
            out["ids"] = self.ids
        if self.tracers is not None:
            out.update(self.tracers.state())
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        self.ids = np.asarray(arrays["ids"], np.int64).copy() if "ids" in arrays else None
        self.inside = [np.asarray(arrays[f"inside_{k}"], np.int64).copy() for k in range(len(self.regions))]
        if self.tracers is not None:
            self.tracers.restore(arrays)
