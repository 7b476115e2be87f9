"""Assertion helpers and synthetic stores for tests of hemosph stores (no pytest: importable at run time).

``from hemosph import testing`` gives this module; ``mainjob``, the notebooks and the benchmarks call its
helpers, so it imports neither pytest nor the solver at import time (numpy, pandas and the store only).  The
pytest fixtures (``hemosph_scene``, ``hemosph_t_end``, ``hemosph_store``) and ini options live in the plugin
:mod:`hemosph.app.pytest_plugin` (the ``pytest11`` entry point ``hemosph``).

Assertion helpers (each takes a Store and raises AssertionError naming the particle and step)
---------------------------------------------------------------------------------------------
* :func:`assert_no_wall_crossing` -- every fluid sample (and every fluid particle of every frame) lies in
  the fluid region: the outline of the store's geometry record (:meth:`hemosph.io.store.Store.outline`; a
  vessel's outline, the box ``[0, L] x [0, H]`` of a cavity or channel).
* :func:`assert_age_rate` -- between consecutive samples of one particle that is fluid at both, the
  residence time ``age`` grows exactly as fast as ``t``.
* :func:`assert_exits_have_origins` -- every ``exited``/``deleted`` id was ``created`` or present initially.
* :func:`assert_ids_unique` -- ids unique within each frame and in the particles table, (id, step) unique
  in the samples.
* :func:`assert_mass_ledger` -- ``|ledger_error|`` of every globals row within half a particle mass; for a
  closed scene (no openings, no ledger recorded) a constant ``n_fluid`` and frame fluid mass, no boundary events.

Which samples are fluid: where the samples carry a ``kind`` column, ``kind == "fluid"``.  Otherwise a
particle's state starts as its kind in the first frame; for a particle not in it, not fluid if it has a
``created`` event or a particles-table origin other than ``initial``, else fluid.  An ``entered`` event
makes it fluid from that step on, an ``exited`` or ``deleted`` event not fluid from that step on.

:func:`write_synthetic_store` writes a small, self-consistent store (duct with inflow and outflow, or a
rotating cavity) through :class:`~hemosph.io.store.Recorder`, for tests and benchmarks that must not run the
solver: its columns and units are those of the per-particle schema :mod:`hemosph.config.fields`, and it
records its geometry as a run does (``geometry.json``, :mod:`hemosph.io.geometry`).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from hemosph.config import fields as particle_fields
from hemosph.io import geometry
from hemosph.io.store import Recorder, Store

__all__ = [
    "DEFAULT_SCENE",
    "DEFAULT_OVERRIDES",
    "DEFAULT_T_END",
    "assert_no_wall_crossing",
    "assert_age_rate",
    "assert_exits_have_origins",
    "assert_ids_unique",
    "assert_mass_ledger",
    "fluid_region",
    "fluid_sample_mask",
    "write_synthetic_store",
]

# what the hemosph_store fixture of hemosph.app.pytest_plugin runs by default
DEFAULT_SCENE = "duct"
# numerics.dx = 0.0003: the coarsest lattice the duct (2 mm high) accepts -- the scene check needs two kernel
# supports (2 x 2.5 x 1.25 dx) across it, so 0.0004 is refused
DEFAULT_OVERRIDES = {"numerics.dx": 0.0003, "tracking.select": "all", "tracking.interval": 0.005}
DEFAULT_T_END = 0.05
_SHOW = 5  # offenders named in a message

KIND_FLUID, KIND_WALL, KIND_INLET, KIND_OUTLET = 0, 1, 3, 4
DOSE_EXPONENT = 2.416 / 0.785
TAU_THRESHOLDS = (1.0, 2.0)  # Pa: t_above_1 / t_above_2 of the synthetic stores, their tracking.thresholds


# ------------------------------------------------------------------------------------------ helpers
def _scene_dict(store: Store) -> dict:
    try:
        return tomllib.loads(store.scene_text) if store.scene_text else {}
    except tomllib.TOMLDecodeError as e:
        raise AssertionError(f"store {store.path}: scene.toml is not valid TOML: {e}") from None


def fluid_region(store: Store) -> np.ndarray:
    """The fluid polygon ((M, 2) array, m) of the store's geometry record (:meth:`Store.outline`)."""
    _scene_dict(store)  # a clear AssertionError for a scene.toml that is not TOML
    try:
        poly = store.outline()
    except geometry.GeometryMissing as e:
        raise AssertionError(str(e)) from None
    if poly is None:
        raise AssertionError(f"store {store.path}: the scene has no outline (its geometry record holds none: "
                             "not a vessel, cavity or channel)")
    return poly


def _first_frame_kinds(store: Store) -> pd.Series:
    """kind (str) by id of the first frame; empty when the store has no frames."""
    frames = store.frames()
    if frames.empty:
        return pd.Series(dtype=object)
    fr = store.frame(int(frames["step"].iloc[0]), columns=["id", "kind"])
    return pd.Series(fr["kind"].astype(str).to_numpy(), index=fr["id"].to_numpy())


def fluid_sample_mask(store: Store, samples: pd.DataFrame) -> np.ndarray:
    """True where a sample row (needs id and step) is of a fluid particle (see the module docstring)."""
    if "kind" in samples.columns:
        return (samples["kind"].astype(str) == "fluid").to_numpy()
    if samples.empty:
        return np.zeros(0, bool)
    ids = samples["id"].to_numpy(np.int64)
    first = _first_frame_kinds(store)
    start = pd.Series(np.nan, index=pd.Index(np.unique(ids), name="id"))
    parts = store.particles()
    if not parts.empty and "origin" in parts.columns:
        origin = parts.drop_duplicates("id").set_index("id")["origin"].astype(str)
        origin = origin.reindex(start.index)
        start[:] = np.where(origin.to_numpy() == "initial", 1.0, np.where(origin.isna().to_numpy(), np.nan, 0.0))
    ev = store.events()
    has_events = not ev.empty and {"id", "step", "event"} <= set(ev.columns)
    if has_events:  # born during the run: in an inlet/outlet buffer
        born = start.index.intersection(pd.Index(ev.loc[ev["event"] == "created", "id"].unique()))
        start[born] = 0.0
    if not first.empty:
        known = start.index.intersection(first.index)
        start[known] = (first[known] == "fluid").astype(float).to_numpy()
    start = start.fillna(1.0)  # nothing known: treated as fluid from the start
    trans = [pd.DataFrame({"id": start.index.to_numpy(), "step": np.int64(-1), "fluid": start.to_numpy() > 0})]
    if has_events:
        ev = ev[ev["event"].isin(["entered", "exited", "deleted"])]
        trans.append(pd.DataFrame({"id": ev["id"].to_numpy(np.int64), "step": ev["step"].to_numpy(np.int64),
                                   "fluid": (ev["event"] == "entered").to_numpy()}))
    trans = pd.concat(trans, ignore_index=True)
    # on one step, 'exited'/'deleted' win over 'entered' (sorted last)
    trans = trans.sort_values(["step", "fluid"], ascending=[True, False], kind="stable")
    left = pd.DataFrame({"id": ids, "step": samples["step"].to_numpy(np.int64), "row": np.arange(len(ids))})
    merged = pd.merge_asof(left.sort_values("step", kind="stable"), trans, on="step", by="id",
                           direction="backward")
    out = np.ones(len(ids), bool)
    out[merged["row"].to_numpy()] = merged["fluid"].fillna(True).to_numpy(bool)
    return out


def _samples(store: Store, columns) -> pd.DataFrame:
    have = set(store.schema("samples").names)
    missing = [c for c in columns if c not in have]
    if missing and have:
        raise AssertionError(f"store {store.path}: samples have no column(s) {missing}")
    cols = [c for c in (*columns, "kind") if c in have]
    df = store.samples(columns=cols) if have else pd.DataFrame(columns=list(columns))
    return df.sort_values(["id", "step"], kind="stable", ignore_index=True) if not df.empty else df


def _fmt_ids(values, limit=_SHOW) -> str:
    values = list(values)
    head = ", ".join(str(v) for v in values[:limit])
    return head + (f", ... ({len(values)} in all)" if len(values) > limit else "")


# ---------------------------------------------------------------------------------------- assertions
def assert_no_wall_crossing(store: Store, region=None, tol: float | None = None, *, frames: bool = True) -> None:
    """Every fluid sample, and (``frames``) every fluid particle of every frame, lies in ``region``.

    ``region``: an (M, 2) polygon, m (default :func:`fluid_region`); points within ``tol`` (default
    1e-9 x the polygon's size) of its outline count as inside.
    """
    from hemosph.setup.polygons import points_in_polygon

    poly = fluid_region(store) if region is None else np.asarray(region, dtype=np.float64)
    df = _samples(store, ["id", "step", "t", "x", "y"])
    problems = []
    if not df.empty:
        fluid = fluid_sample_mask(store, df)
        sub = df[fluid]
        inside = points_in_polygon(sub["x"].to_numpy(), sub["y"].to_numpy(), poly, tol=tol, boundary=True)
        bad = sub[~inside]
        if len(bad):
            rows = [f"particle {int(r.id)} at step {int(r.step)} (t = {r.t:.6g} s) at ({r.x:.6g}, {r.y:.6g}) m"
                    for r in bad.head(_SHOW).itertuples()]
            problems.append(f"{len(bad)} of {len(sub)} fluid samples lie outside the fluid region: "
                            + "; ".join(rows))
    if frames and store.part_paths("frames"):
        fr = store.dataset("frames").to_table(columns=["id", "step", "t", "kind", "x", "y"]).to_pandas()
        fr = fr[fr["kind"].astype(str) == "fluid"]
        inside = points_in_polygon(fr["x"].to_numpy(), fr["y"].to_numpy(), poly, tol=tol, boundary=True)
        bad = fr[~inside].sort_values(["step", "id"])
        if len(bad):
            rows = [f"particle {int(r.id)} at step {int(r.step)} (t = {r.t:.6g} s) at ({r.x:.6g}, {r.y:.6g}) m"
                    for r in bad.head(_SHOW).itertuples()]
            problems.append(f"{len(bad)} fluid particles of the frames lie outside the fluid region: "
                            + "; ".join(rows))
    if problems:
        raise AssertionError(f"wall crossing in {store.path} (region {poly.tolist()}): " + " | ".join(problems))


def assert_age_rate(store: Store, rtol: float = 1e-9) -> None:
    """d(age)/dt = 1 between consecutive samples of a particle that is fluid at both of them."""
    df = _samples(store, ["id", "step", "t", "age"])
    if len(df) < 2:
        return
    fluid = fluid_sample_mask(store, df)
    ids = df["id"].to_numpy()
    t = df["t"].to_numpy(np.float64)
    age = df["age"].to_numpy(np.float64)
    pair = (ids[1:] == ids[:-1]) & fluid[1:] & fluid[:-1]
    dt = t[1:] - t[:-1]
    dage = age[1:] - age[:-1]
    scale = np.maximum(np.abs(t[1:]), np.abs(age[1:]))
    allowed = rtol * np.abs(dt) + 8 * np.finfo(np.float64).eps * scale
    bad = np.flatnonzero(pair & ~(np.abs(dage - dt) <= allowed))
    if bad.size:
        steps = df["step"].to_numpy()
        rows = [f"particle {int(ids[k + 1])}: age went {age[k]:.12g} -> {age[k + 1]:.12g} s (+{dage[k]:.6g}) "
                f"from step {int(steps[k])} to {int(steps[k + 1])} while t went {t[k]:.12g} -> {t[k + 1]:.12g} s "
                f"(+{dt[k]:.6g})" for k in bad[:_SHOW]]
        raise AssertionError(f"age does not grow at dT/dt = 1 (rtol {rtol:g}) in {bad.size} of "
                             f"{int(pair.sum())} fluid sample pairs of {store.path}: " + "; ".join(rows))


def assert_exits_have_origins(store: Store) -> None:
    """Every id with an ``exited`` or ``deleted`` event has a ``created`` event or was there initially."""
    ev = store.events()
    if ev.empty:
        return
    if not {"id", "event"} <= set(ev.columns):
        raise AssertionError(f"store {store.path}: events have no id/event columns: {list(ev.columns)}")
    known = set(ev.loc[ev["event"] == "created", "id"].astype(np.int64))
    parts = store.particles()
    if not parts.empty and "origin" in parts.columns:
        known |= set(parts.loc[parts["origin"].astype(str) == "initial", "id"].astype(np.int64))
    first = _first_frame_kinds(store)
    known |= set(first.index.astype(np.int64))
    gone = ev[ev["event"].isin(["exited", "deleted"])]
    bad = gone[~gone["id"].astype(np.int64).isin(known)]
    if len(bad):
        sort = [c for c in ("step", "id") if c in bad.columns]
        bad = bad.sort_values(sort) if sort else bad
        rows = []
        for r in bad.head(_SHOW).itertuples():
            where = f" at step {int(r.step)}" if "step" in bad.columns else ""
            when = f" (t = {r.t:.6g} s)" if "t" in bad.columns else ""
            rows.append(f"particle {int(r.id)} {r.event}{where}{when}")
        raise AssertionError(f"{len(bad)} exit/delete events of {store.path} are of particles with no 'created' "
                             "event, not 'initial' in the particles table and not in the first frame: "
                             + "; ".join(rows))


def assert_ids_unique(store: Store) -> None:
    """Ids unique within each frame and in the particles table; (id, step) unique in the samples."""
    problems = []
    if store.part_paths("frames"):
        fr = store.dataset("frames").to_table(columns=["step", "id"]).to_pandas()
        dup = fr[fr.duplicated(["step", "id"], keep=False)]
        if len(dup):
            per = dup.groupby("step")["id"].unique()
            rows = [f"frame step {int(s)}: id(s) {_fmt_ids(sorted(v))}" for s, v in per.head(_SHOW).items()]
            problems.append(f"duplicate ids in {per.size} frame(s): " + "; ".join(rows))
    parts = store.particles()
    if not parts.empty:
        dup = parts.loc[parts["id"].duplicated(keep=False), "id"]
        if len(dup):
            problems.append(f"particles table lists id(s) {_fmt_ids(sorted(set(dup)))} more than once")
    if store.part_paths("samples"):
        sm = store.samples(columns=["id", "step"])
        dup = sm[sm.duplicated(["id", "step"], keep=False)].drop_duplicates().sort_values(["id", "step"])
        if len(dup):
            rows = [f"particle {int(r.id)} at step {int(r.step)}" for r in dup.head(_SHOW).itertuples()]
            problems.append(f"{len(dup)} (id, step) pairs sampled more than once: " + "; ".join(rows))
    if problems:
        raise AssertionError(f"ids not unique in {store.path}: " + " | ".join(problems))


def _particle_mass(store: Store) -> float:
    parts = store.particles()
    if not parts.empty and "m" in parts.columns:
        m = parts["m"].to_numpy(np.float64)
        m = m[np.isfinite(m) & (m > 0)]
        if m.size:
            return float(m.min())
    frames = store.frames()
    if not frames.empty:
        fr = store.frame(int(frames["step"].iloc[0]), columns=["id", "kind", "m"])
        m = fr.loc[fr["kind"].astype(str) == "fluid", "m"].to_numpy(np.float64)
        m = m[np.isfinite(m) & (m > 0)]
        if m.size:
            return float(m.min())
    raise AssertionError(f"store {store.path}: no particle mass found (particles.m or fluid m of the first frame)")


def assert_mass_ledger(store: Store, atol: float | None = None) -> None:
    """The fluid mass is accounted for, within ``atol`` (default half the smallest particle mass), kg/m.

    A scene with openings (the geometry record lists some): ``|ledger_error|`` of every globals row <= ``atol``
    (``ledger_error = M_fluid(t) - M_fluid(0) - (mass_in - mass_out)``, recorded by the run).  A closed scene
    (no openings: a cavity, a periodic channel), whose run records no ledger since nothing can come in or go
    out: the fluid mass must stay what it was -- ``n_fluid`` of every globals row equal to the first row's,
    the fluid mass (sum of ``m``) of every frame within ``atol`` of the first frame's, and no ``created``,
    ``entered``, ``exited`` or ``deleted`` event.  A store with neither globals nor frames fails.
    """
    g = store.globals()
    if g.empty or "ledger_error" not in g.columns:
        openings = store.openings()
        if openings:
            names = ", ".join(f"{op['kind']} {op.get('name') or op['index']}" for op in openings)
            raise AssertionError(f"store {store.path}: globals have no 'ledger_error' column, but the scene has "
                                 f"{len(openings)} opening(s) ({names}), whose runs record the mass ledger")
        _assert_closed_mass(store, g, atol)
        return
    if atol is None:
        m = _particle_mass(store)
        atol, why = 0.5 * m, f"half a particle mass ({m:.6g} kg/m)"
    else:
        why = "atol"
    err = g["ledger_error"].to_numpy(np.float64)
    bad = np.flatnonzero(~(np.abs(err) <= atol))
    if bad.size:
        rows = [f"step {int(g['step'].iloc[k])} (t = {g['t'].iloc[k]:.6g} s): ledger_error {err[k]:.6g} kg/m"
                for k in bad[:_SHOW]]
        raise AssertionError(f"mass ledger of {store.path} off by more than {atol:.6g} kg/m ({why}) in "
                             f"{bad.size} of {err.size} globals rows: " + "; ".join(rows))


def _assert_closed_mass(store: Store, g: pd.DataFrame, atol: float | None) -> None:
    """The closed-scene half of :func:`assert_mass_ledger`: constant n_fluid, frame fluid mass and no
    boundary events."""
    have_frames = bool(store.part_paths("frames"))
    if g.empty and not have_frames:
        raise AssertionError(f"store {store.path}: a closed scene with neither globals rows nor frames: "
                             "no fluid mass to check")
    problems = []
    if not g.empty and "n_fluid" in g.columns:
        n = g["n_fluid"].to_numpy(np.int64)
        bad = np.flatnonzero(n != n[0])
        if bad.size:
            rows = [f"step {int(g['step'].iloc[k])} (t = {g['t'].iloc[k]:.6g} s): n_fluid {int(n[k])}"
                    for k in bad[:_SHOW]]
            problems.append(f"n_fluid changes from {int(n[0])} (step {int(g['step'].iloc[0])}) in {bad.size} of "
                            f"{n.size} globals rows: " + "; ".join(rows))
    if have_frames:
        fr = store.dataset("frames").to_table(columns=["step", "t", "kind", "m"]).to_pandas()
        fr = fr[fr["kind"].astype(str) == "fluid"]
        mass = fr.groupby("step", sort=True).agg(t=("t", "first"), m=("m", "sum"), n=("m", "size"))
        if atol is None:
            m = _particle_mass(store)
            atol, why = 0.5 * m, f"half a particle mass ({m:.6g} kg/m)"
        else:
            why = "atol"
        if len(mass):
            d = mass["m"].to_numpy(np.float64) - float(mass["m"].iloc[0])
            bad = np.flatnonzero(~(np.abs(d) <= atol))
            if bad.size:
                rows = [f"step {int(mass.index[k])} (t = {mass['t'].iloc[k]:.6g} s): {int(mass['n'].iloc[k])} "
                        f"fluid particles, mass {d[k]:+.6g} kg/m" for k in bad[:_SHOW]]
                problems.append(f"the fluid mass of the frames departs from the first frame's "
                                f"({float(mass['m'].iloc[0]):.6g} kg/m, step {int(mass.index[0])}) by more than "
                                f"{atol:.6g} kg/m ({why}) in {bad.size} of {len(mass)} frames: " + "; ".join(rows))
    ev = store.events()
    if not ev.empty and {"id", "step", "event"} <= set(ev.columns):
        ev = ev[ev["event"].isin(["created", "entered", "exited", "deleted"])]
        if len(ev):
            rows = [f"particle {int(r.id)} {r.event} at step {int(r.step)}" for r in ev.head(_SHOW).itertuples()]
            problems.append(f"{len(ev)} boundary event(s) in a scene without openings: " + "; ".join(rows))
    if problems:
        raise AssertionError(f"mass of the closed scene {store.path} (no openings) not conserved: "
                             + " | ".join(problems))


# -------------------------------------------------------------------------------- synthetic stores
_DUCT_SCENE = """# synthetic store written by hemosph.app.testing.write_synthetic_store (not a solver run)
[scene]
name = "duct"
type = "vessel"
description = "synthetic plug flow through a 10 mm x 2 mm duct"

[geometry]
outline = [[0.0, 0.0], [{L}, 0.0], [{L}, {H}], [0.0, {H}]]

[inlet]
segment = [[0.0, {H}], [0.0, 0.0]]
u_peak = {U}

[outlet]
segment = [[{L}, 0.0], [{L}, {H}]]
pressure = 0.0

[fluid]
rho0 = {rho0}
nu = {nu}

[numerics]
dx = {dx}

[tracking]
select = "all"
interval = {interval}
thresholds = [{thr1!r}, {thr2!r}]
"""

_CAVITY_SCENE = """# synthetic store written by hemosph.app.testing.write_synthetic_store (not a solver run)
[scene]
name = "cavity"
type = "cavity"
description = "synthetic differential rotation in a unit cavity"

[geometry]
length = {L}
height = 0.0

[fluid]
rho0 = {rho0}
nu = {nu}

[tracking]
select = "all"
interval = {interval}
thresholds = [{thr1!r}, {thr2!r}]
"""


def _schema_columns(table: str, cols: dict) -> dict:
    """``cols`` in the order of the schema's ``table`` fields (:mod:`hemosph.config.fields`); ValueError for a
    column the schema does not list there."""
    names = [f.name for f in particle_fields.in_table(table)]
    unknown = sorted(set(cols) - set(names))
    if unknown:
        raise ValueError(f"synthetic {table} columns {unknown} are not {table} fields of hemosph.config.fields")
    return {n: cols[n] for n in names if n in cols}


def _recorder(path, text: str, synthetic: str, kw) -> Recorder:
    """A Recorder with the schema's units that has written the store's geometry record (from its scene)."""
    rec = Recorder(path, text, meta={"synthetic": synthetic}, units=dict(particle_fields.UNITS), flush_rows=10**12,
                   **kw)
    rec.write_geometry(geometry.from_scene(tomllib.loads(text), source="synthetic"))
    return rec


def _ceil_steps(t: np.ndarray, dt: float) -> np.ndarray:
    return np.ceil(np.asarray(t) / dt - 1e-9).astype(np.int64)


def write_synthetic_store(path, scene: str = "duct", *, n_samples: int = 40, steps_per_sample: int = 10,
                          dt: float | None = None, frame_every: int = 10, flush_every: int = 15,
                          n_particles: int = 400, dx: float = 0.0004, row_group_rows: int | None = None,
                          seed: int = 0) -> Path:
    """Write a self-consistent synthetic store at ``path`` (must not hold one) and return ``path``.

    ``scene="duct"``: plug flow at 0.1 m/s through the 10 mm x 2 mm duct on a dx lattice, 5 lanes; particles
    are created in a 3 dx inlet buffer, enter, exit into a 3 dx outlet buffer and are deleted, with the
    events, mass ledger, particles table and per-lane shear stress (tau, sacc, dose, t_above_*) this implies.
    ``t_above_1`` / ``t_above_2`` use the thresholds :data:`TAU_THRESHOLDS`, which the scene.toml records as
    ``tracking.thresholds`` (as a solver run's resolved scene does).
    ``scene="cavity"``: ``n_particles`` particles in differential rotation inside the unit cavity (no
    openings, no events).  Samples of every particle every ``steps_per_sample`` solver steps of ``dt``, a
    frame every ``frame_every`` samples, a flush every ``flush_every`` samples.
    """
    if scene not in ("duct", "cavity"):
        raise ValueError(f"scene must be 'duct' or 'cavity', got {scene!r}")
    rng = np.random.default_rng(seed)
    kw = {} if row_group_rows is None else {"row_group_rows": row_group_rows}
    if scene == "duct":
        return _synthetic_duct(Path(path), rng, n_samples, steps_per_sample, 5e-4 if dt is None else dt,
                               frame_every, flush_every, dx, kw)
    return _synthetic_cavity(Path(path), rng, n_samples, steps_per_sample, 1e-3 if dt is None else dt,
                             frame_every, flush_every, n_particles, kw)


def _sample_columns(rng, n, t, x, y, u, v, rho0, c, tau, age, omega):
    rho = rho0 * (1.0 + 1e-3 * rng.standard_normal(n))
    return {"t": np.full(n, t), "x": x, "y": y, "u": u, "v": v, "p": c * c * (rho - rho0), "rho": rho, "tau": tau,
            "age": age, "sacc": tau * age, "dose": tau**DOSE_EXPONENT * age,
            "t_above_1": np.where(tau > TAU_THRESHOLDS[0], age, 0.0),
            "t_above_2": np.where(tau > TAU_THRESHOLDS[1], age, 0.0), "omega": omega}


def _synthetic_duct(path, rng, n_samples, sps, dt, frame_every, flush_every, dx, kw) -> Path:
    L, H, U, rho0, nu, c, buf = 0.01, 0.002, 0.1, 1000.0, 1e-5, 1.5, 3
    nlanes, ncol = round(H / dx), round(L / dx)
    m = rho0 * dx * dx
    mu = rho0 * nu
    interval = sps * dt
    last_step = (n_samples - 1) * sps
    t_end = last_step * dt
    # lattice column i: x_i(t) = (i + 1/2) dx + U t; columns -buf..ncol-1 exist at t = 0, lower ones are created
    i_min = -buf - 1 - math.ceil(U * t_end / dx)
    cols_i = np.arange(ncol - 1, i_min - 1, -1)
    ii = np.repeat(cols_i, nlanes)
    jj = np.tile(np.arange(nlanes), cols_i.size)
    x0 = (ii + 0.5) * dx
    y = (jj + 0.5) * dx
    initial = ii >= -buf
    step_c = np.where(initial, 0, _ceil_steps((-buf * dx - x0) / U, dt))
    keep = step_c <= last_step
    ii, jj, x0, y, initial, step_c = ii[keep], jj[keep], x0[keep], y[keep], initial[keep], step_c[keep]
    # ids: wall particles first, then initial particles by (column, lane), then in order of creation
    wall_x = (np.arange(-buf, ncol + buf + 1)) * dx
    nw = 2 * wall_x.size
    order = np.lexsort((jj, -ii, ~initial))  # initial first (ii descending), then created as they appear
    ii, jj, x0, y, initial, step_c = ii[order], jj[order], x0[order], y[order], initial[order], step_c[order]
    ids = nw + np.arange(ii.size, dtype=np.int64)
    enters = ii < 0
    step_e = np.where(enters, _ceil_steps(-x0 / U, dt), 0)
    step_x = _ceil_steps((L - x0) / U, dt)
    step_d = _ceil_steps((L + buf * dx - x0) / U, dt)
    tau = mu * 6 * U / H * np.abs(1 - 2 * y / H)
    omega = -6 * U / H * (1 - 2 * y / H)
    wall = {"id": np.arange(nw, dtype=np.int64), "kind": np.full(nw, KIND_WALL, np.int8),
            "x": np.concatenate([wall_x, wall_x]),
            "y": np.concatenate([np.zeros(wall_x.size), np.full(wall_x.size, H)])}
    text = _DUCT_SCENE.format(L=L, H=H, U=U, rho0=rho0, nu=nu, dx=dx, interval=interval, thr1=TAU_THRESHOLDS[0],
                              thr2=TAU_THRESHOLDS[1])
    events = []
    for name, steps, sel, opening in (("created", step_c, ~initial, 0), ("entered", step_e, enters, 0),
                                      ("exited", step_x, np.ones_like(enters), 1),
                                      ("deleted", step_d, np.ones_like(enters), 1)):
        k = np.flatnonzero(sel & (steps <= last_step))
        events.append(pd.DataFrame({"id": ids[k], "step": steps[k], "t": steps[k] * dt, "event": name,
                                    "x": x0[k] + U * steps[k] * dt, "y": y[k], "opening": np.int16(opening)}))
    events = pd.concat(events, ignore_index=True).sort_values(["step", "id"], kind="stable")
    n_fluid0 = int(np.count_nonzero(initial & ~enters))
    final = {"age": np.zeros(ids.size), "sacc": np.zeros(ids.size), "dose": np.zeros(ids.size)}
    with _recorder(path, text, "duct", kw) as rec:
        prev = -1
        for k in range(n_samples):
            s = k * sps
            t = s * dt
            alive = (step_c <= s) & (s < step_d)
            fl = alive & (step_e <= s) & (s < step_x)
            a = np.flatnonzero(alive)
            n = a.size
            x = x0[a] + U * t
            age = np.where(fl[a], t - step_e[a] * dt, np.where(s >= step_x[a], (step_x[a] - step_e[a]) * dt, 0.0))
            age = np.maximum(age, 0.0)
            cols = _sample_columns(rng, n, t, x, y[a], np.full(n, U), np.zeros(n), rho0, c,
                                   np.where(s >= step_e[a], tau[a], 0.0), age, omega[a])
            rec.add_rows("samples", _schema_columns("samples", {"id": ids[a], "step": np.full(n, s, np.int64), **cols}))
            final["age"][a], final["sacc"][a], final["dose"][a] = age, cols["sacc"], cols["dose"]
            new_ev = events[(events["step"] > prev) & (events["step"] <= s)]
            if len(new_ev):
                rec.add_rows("events", {c: new_ev[c].to_numpy() for c in new_ev.columns})
            n_in = int(np.count_nonzero(enters & (step_e <= s)))
            n_out = int(np.count_nonzero(step_x <= s))
            n_fluid = int(np.count_nonzero(fl))
            fluid_mass = float(np.sum(np.full(n_fluid, m)))
            mass_in, mass_out = n_in * m, n_out * m
            rec.add_globals({"step": s, "t": t, "dt": dt, "n_fluid": n_fluid, "fluid_mass": fluid_mass,
                             "mass_in": mass_in, "mass_out": mass_out,
                             "ledger_error": fluid_mass - n_fluid0 * m - (mass_in - mass_out)})
            if k % frame_every == 0:
                kind = np.where(fl[a], KIND_FLUID, np.where(s < step_e[a], KIND_INLET, KIND_OUTLET)).astype(np.int8)
                nf = n + nw
                rec.add_frame(s, t, {"id": np.concatenate([wall["id"], ids[a]]),
                                     "kind": np.concatenate([wall["kind"], kind]),
                                     "x": np.concatenate([wall["x"], x]), "y": np.concatenate([wall["y"], y[a]]),
                                     "u": np.concatenate([np.zeros(nw), cols["u"]]),
                                     "v": np.zeros(nf), "rho": np.concatenate([np.full(nw, rho0), cols["rho"]]),
                                     "p": np.concatenate([np.zeros(nw), cols["p"]]), "m": np.full(nf, m)})
            if (k + 1) % flush_every == 0:
                rec.flush()
            prev = s
        gone = step_x <= last_step
        rec.add_rows("particles", _schema_columns("particles", {
            "id": ids, "origin": np.where(initial, "initial", "inlet").astype(object),
            "birth_t": step_c * dt, "birth_x": x0 + U * step_c * dt, "birth_y": y, "m": np.full(ids.size, m),
            "exit_t": np.where(gone, step_x * dt, np.nan), "exit_opening": np.where(gone, 1, -1).astype(np.int16),
            "final_age": final["age"], "final_sacc": final["sacc"], "final_dose": final["dose"]}))
    return path


def _synthetic_cavity(path, rng, n_samples, sps, dt, frame_every, flush_every, n, kw) -> Path:
    L, rho0, nu, c, omega0, R = 1.0, 1.0, 1e-3, 10.0, 2.0, 0.5
    mu = rho0 * nu
    centre = 0.5 * L
    r = np.sqrt(rng.uniform(0.1**2, 0.45**2, n))
    th0 = rng.uniform(0, 2 * np.pi, n)
    w = omega0 * (1 - r / R)
    dw = -omega0 / R
    tau = mu * r * abs(dw)
    vort = 2 * w + r * dw
    ids = np.arange(n, dtype=np.int64) + 1000
    m = rho0 * (L / 80) ** 2
    s_w = np.linspace(0, 4 * L, 160, endpoint=False)
    wx = np.select([s_w < L, s_w < 2 * L, s_w < 3 * L], [s_w, L, 3 * L - s_w], 0.0)
    wy = np.select([s_w < L, s_w < 2 * L, s_w < 3 * L], [0.0, s_w - L, L], 4 * L - s_w)
    nw = s_w.size
    text = _CAVITY_SCENE.format(L=L, rho0=rho0, nu=nu, interval=sps * dt, thr1=TAU_THRESHOLDS[0],
                                thr2=TAU_THRESHOLDS[1])
    with _recorder(path, text, "cavity", kw) as rec:
        for k in range(n_samples):
            s = k * sps
            t = s * dt
            th = th0 + w * t
            x = centre + r * np.cos(th)
            y = centre + r * np.sin(th)
            u = -w * r * np.sin(th)
            v = w * r * np.cos(th)
            cols = _sample_columns(rng, n, t, x, y, u, v, rho0, c, tau, np.full(n, t), vort)
            rec.add_rows("samples", _schema_columns("samples", {"id": ids, "step": np.full(n, s, np.int64), **cols}))
            rec.add_globals({"step": s, "t": t, "dt": dt, "n_fluid": n,
                             "kinetic_energy": float(0.5 * m * np.sum(u * u + v * v))})
            if k % frame_every == 0:
                rec.add_frame(s, t, {"id": np.concatenate([np.arange(nw, dtype=np.int64), ids]),
                                     "kind": np.concatenate([np.full(nw, KIND_WALL, np.int8),
                                                             np.zeros(n, np.int8)]),
                                     "x": np.concatenate([wx, x]), "y": np.concatenate([wy, y]),
                                     "u": np.concatenate([np.zeros(nw), u]), "v": np.concatenate([np.zeros(nw), v]),
                                     "rho": np.concatenate([np.full(nw, rho0), cols["rho"]]),
                                     "p": np.concatenate([np.zeros(nw), cols["p"]]), "m": np.full(n + nw, m)})
            if (k + 1) % flush_every == 0:
                rec.flush()
        final_t = (n_samples - 1) * sps * dt
        rec.add_rows("particles", _schema_columns("particles", {
            "id": ids, "origin": np.full(n, "initial", dtype=object), "birth_t": np.zeros(n),
            "birth_x": centre + r * np.cos(th0), "birth_y": centre + r * np.sin(th0), "m": np.full(n, m),
            "exit_t": np.full(n, np.nan), "exit_opening": np.full(n, -1, np.int16),
            "final_age": np.full(n, final_t), "final_sacc": tau * final_t,
            "final_dose": tau**DOSE_EXPONENT * final_t}))
    return path
