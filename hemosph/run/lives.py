"""Particle life records: the events list and one record per particle ever seen (the particles table).

Contract
--------
* :class:`Lives` holds, for one run, one record per particle that was ever fluid or buffer (kinds 0, 3, 4)
  ``[origin, birth t, birth x, birth y, m, exit t, exit opening]`` (exit NaN / -1 while inside), the
  final ``(age, sacc, dose)`` of the particles that left the fluid, and the events collected since the
  last :meth:`Lives.pop_events`: tuples ``(id, t, event, x, y, opening, step)`` (tracking adds the region
  as an eighth field, :mod:`hemosph.run.tracking`).
* The boundaries write it when particles change kind (:meth:`entered`, :meth:`left`), are created
  (:meth:`born`) or deleted (:meth:`record`); :meth:`table` gives the particles table, :meth:`pop_events` the
  events table's columns.
* :meth:`state` / :meth:`restore`: the checkpoint arrays ``sim_lives_*`` and ``sim_finals_*`` and the list of
  origins (the checkpoint's JSON state), the layout every store written since checkpoints exist holds.
"""

from __future__ import annotations

import math

import numpy as np

from hemosph.config.kinds import Kind


class Lives:
    """The life records and pending events of one run (see the module docstring)."""

    def __init__(self, P):
        self.events: list[tuple] = []  # (id, t, event, x, y, opening, step[, region])
        self.records = {int(i): ["initial", 0.0, float(a), float(b), float(mm), math.nan, -1]
                        for i, a, b, mm, k in zip(P.id, P.x, P.y, P.m, P.kind) if k in (0, 3, 4)}
        self.finals: dict[int, tuple] = {}  # id -> (age, sacc, dose) when it left the fluid

    # --- writing ------------------------------------------------------------------------------
    def record(self, ids, x, y, what: str, opening: int, t: float, step: int) -> None:
        """One event ``what`` per particle at (x, y)."""
        self.events.extend((int(i), t, what, float(a), float(b), int(opening), step) for i, a, b in zip(ids, x, y))

    def born(self, ids, x, y, m, origin: str, t: float) -> None:
        """Records of particles created at time t (``origin``: the kind of opening that made them)."""
        for i, a, b, mm in zip(ids, x, y, m):
            self.records[int(i)] = [origin, t, float(a), float(b), float(mm), math.nan, -1]

    def entered(self, ids) -> None:
        """Particles that became fluid: not exited (any more; reverse flow brings some back)."""
        for i in ids:
            self.records[int(i)][5:7] = [math.nan, -1]
            self.finals.pop(int(i), None)

    def left(self, ids, age, sacc, dose, t: float, opening: int) -> None:
        """Particles that left the fluid at time t through ``opening``, with their final age and integrals."""
        for i, a, s, d in zip(ids, age, sacc, dose):
            self.records[int(i)][5:7] = [t, opening]
            self.finals[int(i)] = (float(a), float(s), float(d))

    # --- reading ------------------------------------------------------------------------------
    def table(self, P) -> dict[str, np.ndarray]:
        """One row per particle ever seen (fluid and buffers): origin, birth, mass, exit time and opening
        (NaN / -1 while inside), and the final age and integrals (at exit, or now from ``P``)."""
        now = {int(i): (float(a), float(s), float(d))
               for i, a, s, d, k in zip(P.id, P.age, P.sacc, P.dose, P.kind) if k == Kind.fluid}
        ids = np.array(sorted(self.records), np.int64)
        rows = [self.records[int(i)] for i in ids]
        fin = [self.finals.get(int(i), now.get(int(i), (math.nan, math.nan, math.nan))) for i in ids]
        col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
        return {"id": ids, "origin": np.array([r[0] for r in rows]), "birth_t": col(1), "birth_x": col(2),
                "birth_y": col(3), "m": col(4), "exit_t": col(5), "exit_opening": col(6).astype(np.int16),
                "final_age": np.array([f[0] for f in fin]), "final_sacc": np.array([f[1] for f in fin]),
                "final_dose": np.array([f[2] for f in fin])}

    def pop_events(self, regions: bool) -> dict[str, np.ndarray] | None:
        """The events collected since the last call as the events table's columns (None when there are
        none); ``regions``: with the ``region`` column (the region's name, else "")."""
        if not self.events:
            return None
        ev = self.events
        self.events = []
        cols = {"id": np.array([e[0] for e in ev], np.int64), "t": np.array([e[1] for e in ev]),
                "event": np.array([e[2] for e in ev]), "x": np.array([e[3] for e in ev]),
                "y": np.array([e[4] for e in ev]), "opening": np.array([e[5] for e in ev], np.int16),
                "step": np.array([e[6] for e in ev], np.int64)}
        if regions:
            cols["region"] = np.array([e[7] if len(e) > 7 else "" for e in ev], dtype=str)
        return cols

    # --- checkpoints --------------------------------------------------------------------------
    def state(self) -> tuple[dict[str, np.ndarray], list[str]]:
        """(arrays, origins): the records and finals as arrays, origins as indices into ``origins``."""
        origins = sorted({r[0] for r in self.records.values()})
        lid = np.array(sorted(self.records), np.int64)
        rows = [self.records[int(i)] for i in lid]
        fid = np.array(sorted(self.finals), np.int64)
        arrays = {"sim_lives_id": lid,
                  "sim_lives_origin": np.array([origins.index(r[0]) for r in rows], np.int8),
                  "sim_lives_f": np.array([r[1:6] for r in rows], np.float64).reshape(-1, 5),
                  "sim_lives_opening": np.array([r[6] for r in rows], np.int64),
                  "sim_finals_id": fid,
                  "sim_finals_f": np.array([self.finals[int(i)] for i in fid], np.float64).reshape(-1, 3)}
        return arrays, origins

    def restore(self, arrays: dict[str, np.ndarray], origins: list[str]) -> None:
        """Records and finals from :meth:`state`'s output; no pending events."""
        self.records = {int(i): [origins[o], *map(float, f), int(k)] for i, o, f, k in
                        zip(arrays["sim_lives_id"], arrays["sim_lives_origin"], arrays["sim_lives_f"],
                            arrays["sim_lives_opening"])}
        self.finals = {int(i): tuple(map(float, f)) for i, f in zip(arrays["sim_finals_id"], arrays["sim_finals_f"])}
        self.events = []
