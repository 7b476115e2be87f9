"""analysis.residence: stays from events, Kaplan-Meier with censoring, washout against the well-mixed bound,
the four-component split of every cycle, and the residence-time map, on stores whose every number is designed."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis import residence as R
from hemosph.store import SAMPLE_UNITS, Recorder, open_store
from hemosph.testing import write_synthetic_store

RHO0 = 1000.0
KINDS = {"fluid": 0, "wall": 1, "inlet": 3, "outlet": 4}

_SCENE = """[scene]
name = "designed"
type = "vessel"

[geometry]
outline = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]

[fluid]
rho0 = {rho0}
nu = 1e-6
"""


def write_designed_store(path, parts: pd.DataFrame, events: pd.DataFrame, t_end: float, *, dt: float = 0.05,
                         frame0: bool = True) -> None:
    """A store with the particles table ``parts`` (id, m, origin, kind0: kind at t = 0 or None), the events
    ``events`` (id, t, event, opening), globals every ``dt`` to ``t_end`` and (``frame0``) a frame at t = 0."""
    with Recorder(path, _SCENE.format(rho0=RHO0), units=dict(SAMPLE_UNITS)) as rec:
        if frame0:
            at0 = parts[parts["kind0"].notna()]
            n = len(at0)
            rec.add_frame(0, 0.0, {"id": at0["id"].to_numpy(np.int64),
                                   "kind": np.array([KINDS[k] for k in at0["kind0"]], np.int8),
                                   "x": np.full(n, 0.5), "y": np.full(n, 0.5), "u": np.zeros(n), "v": np.zeros(n),
                                   "rho": np.full(n, RHO0), "p": np.zeros(n), "m": at0["m"].to_numpy(np.float64)})
        nsteps = int(round(t_end / dt))
        for s in range(nsteps + 1):
            rec.add_globals({"step": s * 10, "t": s * dt, "dt": dt / 10})
        ev = events.sort_values(["t", "id"], kind="stable")
        rec.add_rows("events", {"id": ev["id"].to_numpy(np.int64), "t": ev["t"].to_numpy(np.float64),
                                "event": ev["event"].to_numpy(object),
                                "opening": ev["opening"].to_numpy(np.int16),
                                "step": np.round(ev["t"].to_numpy() / (dt / 10)).astype(np.int64)})
        exit_t = {}
        for r in ev.itertuples():
            if r.event == "exited":
                exit_t[r.id] = r.t
            elif r.event == "entered":
                exit_t[r.id] = math.nan
        rec.add_rows("particles", {"id": parts["id"].to_numpy(np.int64), "origin": parts["origin"].to_numpy(object),
                                   "m": parts["m"].to_numpy(np.float64),
                                   "exit_t": np.array([exit_t.get(i, math.nan) for i in parts["id"]])})


# ------------------------------------------------------------------------------- the designed store
# cycle T = 1 s from t0 = 0, two complete cycles, the store ends at 2.5 s; masses are powers of two so every
# component is a sum of distinct powers and a swap of two particles cannot go unnoticed
#   name  origin    kind0    events (t, event, opening)                                 cycle 0    cycle 1
DESIGN = {
    "A": ("initial", "fluid", [(0.5, "exited", 1)]),                                   # delayed    -
    "B": ("initial", "fluid", []),                                                     # residual   residual
    "C": ("inlet", None, [(0.2, "entered", 0), (0.7, "exited", 1)]),                   # direct     -
    "D": ("inlet", None, [(0.3, "entered", 0), (1.4, "exited", 1)]),                   # retained   delayed
    "E": ("inlet", None, [(1.1, "entered", 0), (1.9, "exited", 1)]),                   # -          direct
    "F": ("inlet", None, [(1.5, "entered", 0)]),                                       # -          retained
    "G": ("initial", "fluid", [(1.2, "exited", 1)]),                                   # residual   delayed
    "H": ("inlet", None, [(0.4, "entered", 0), (0.6, "exited", 1),                     # direct +
                          (0.8, "entered", 1), (1.6, "exited", 1)]),                   # retained   delayed
    "I": ("initial", "inlet", [(0.1, "entered", 0), (2.4, "exited", 1)]),              # retained   residual
    "J": ("inlet", None, [(0.3, "created", 0)]),                                       # -          -
    "K": ("inlet", None, [(1.0, "entered", 0), (2.0, "exited", 1)]),                   # retained   delayed
    "L": ("initial", "outlet", [(0.2, "deleted", 1)]),                                 # -          -
    "M": ("initial", "fluid", [(0.5, "exited", 1), (0.6, "deleted", 1)]),              # delayed    -
    "N": ("inlet", None, [(0.2, "entered", 0), (0.3, "exited", 1),                     # direct +
                          (0.9, "entered", 1)]),                                       # retained   residual
}
NAMES = list(DESIGN)
IDS = {n: 100 + k for k, n in enumerate(NAMES)}
MASS = {n: 2.0 ** k * 1e-3 for k, n in enumerate(NAMES)}
EXPECTED = [  # per cycle: direct, retained, delayed, residual (H counts twice in cycle 0: two stays)
    {"direct": "CHN", "retained": "DHIKN", "delayed": "AM", "residual": "BG"},
    {"direct": "E", "retained": "F", "delayed": "DGHK", "residual": "BIN"},
]


def _vol(names: str) -> float:
    return sum(MASS[n] for n in names) / RHO0


def _design_tables():
    parts = pd.DataFrame({"id": [IDS[n] for n in NAMES], "m": [MASS[n] for n in NAMES],
                          "origin": [DESIGN[n][0] for n in NAMES], "kind0": [DESIGN[n][1] for n in NAMES]})
    events = pd.DataFrame([{"id": IDS[n], "t": t, "event": e, "opening": o}
                           for n in NAMES for (t, e, o) in DESIGN[n][2]])
    return parts, events


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    parts, events = _design_tables()
    path = tmp_path_factory.mktemp("designed") / "run"
    write_designed_store(path, parts, events, t_end=2.5)
    return open_store(path)


def test_stays_from_events(designed, tmp_path):
    s = R.stays(designed)
    by = {n: s[s["id"] == IDS[n]] for n in NAMES}
    assert by["H"][["t_in", "t_out"]].to_numpy().tolist() == [[0.4, 0.6], [0.8, 1.6]]
    assert by["I"][["t_in", "t_out"]].to_numpy().tolist() == [[0.1, 2.4]] and not by["I"]["initial"].any()
    assert by["M"][["t_in", "t_out"]].to_numpy().tolist() == [[0.0, 0.5]] and by["M"]["initial"].all()
    assert np.isnan(by["B"]["t_out"].iloc[0]) and np.isnan(by["F"]["t_out"].iloc[0])
    assert by["J"].empty and by["L"].empty  # never fluid
    assert set(s.loc[s["initial"], "id"]) == {IDS[n] for n in "ABGM"}
    assert by["H"]["opening_in"].tolist() == [0, 1] and by["H"]["opening_out"].tolist() == [1, 1]
    assert np.array_equal(by["D"]["m"].to_numpy(), [MASS["D"]])
    # without a frame at t = 0 the fluid-at-start rule falls back on origin and the first event: same stays
    parts, events = _design_tables()
    write_designed_store(tmp_path / "noframe", parts, events, t_end=2.5, frame0=False)
    s2 = R.stays(open_store(tmp_path / "noframe"))
    pd.testing.assert_frame_equal(s.drop(columns="origin"), s2.drop(columns="origin"))
    assert R.store_t_end(designed) == 2.5
    # residence times: first entry to last exit, censored at t_end when the last stay is open
    rt = R.residence_times(designed, "all").set_index("id")
    assert rt.loc[IDS["H"], ["t_in", "t_out", "duration", "n_stays"]].tolist() == [0.4, 1.6, 1.6 - 0.4, 2]
    assert rt.loc[IDS["N"], "duration"] == 2.5 - 0.2 and not rt.loc[IDS["N"], "observed"]
    assert np.isnan(rt.loc[IDS["N"], "t_out"]) and rt.loc[IDS["N"], "n_stays"] == 2
    assert rt.loc[IDS["A"], "duration"] == 0.5 and rt.loc[IDS["A"], "observed"]
    assert set(R.residence_times(designed)["id"]) == {IDS[n] for n in "CDEFHIKN"}  # inflow: entered in the run
    assert set(R.residence_times(designed, "initial")["id"]) == {IDS[n] for n in "ABGM"}


def test_four_components_are_the_designed_volumes(designed):
    fc = R.four_components(designed, 0.0, 1.0)
    assert fc["cycle"].tolist() == [0, 1]  # [2, 3] would need t_end >= 3
    ev = designed.events()
    for k, exp in enumerate(EXPECTED):
        row = fc.iloc[k]
        for comp, names in exp.items():
            assert row[comp] == pytest.approx(_vol(names), rel=1e-14, abs=0), (k, comp)
        a, b = k * 1.0, (k + 1) * 1.0
        # inflow / outflow volumes straight from the raw events, not from the stays
        m = {IDS[n]: MASS[n] for n in NAMES}
        win = ev[(ev["t"] > a) & (ev["t"] <= b)]
        v_in = sum(m[i] for i in win.loc[win["event"] == "entered", "id"]) / RHO0
        v_out = sum(m[i] for i in win.loc[win["event"] == "exited", "id"]) / RHO0
        rel = 1e-14 * v_in
        assert abs(row["direct"] + row["retained"] - v_in) <= rel
        assert abs(row["inflow"] - v_in) <= rel
        assert abs(row["direct"] + row["delayed"] - v_out) <= 1e-14 * v_out
        assert abs(row["outflow"] - v_out) <= 1e-14 * v_out
        assert abs(row["delayed"] + row["residual"] - row["v_start"]) <= 1e-14 * row["v_start"]
        assert abs(row["retained"] + row["residual"] - row["v_end"]) <= 1e-14 * row["v_end"]
        total = row["v_start"] + row["inflow"]
        fr = sum(row[f"{c}_fraction"] for c in ("direct", "retained", "delayed", "residual"))
        assert fr == pytest.approx(1.0, rel=1e-14)
        assert row["direct"] / total == pytest.approx(row["direct_fraction"], rel=1e-15)
    assert fc.iloc[0]["v_start"] == pytest.approx(_vol("ABGM"), rel=1e-14)
    assert fc.iloc[1]["v_end"] == pytest.approx(_vol("BFIN"), rel=1e-14)
    with pytest.raises(ValueError, match="no complete cycle"):
        R.four_components(designed, 2.0, 1.0)


def test_washout_of_the_designed_store(designed):
    w = R.washout(designed, 0.0, 1.0)
    v0 = _vol("ABGM")
    assert w.n.tolist() == [0, 1, 2]
    np.testing.assert_allclose(w.remaining, [1.0, _vol("BG") / v0, _vol("B") / v0], rtol=1e-14)
    np.testing.assert_allclose(w.remaining_number, [1.0, 2 / 4, 1 / 4], rtol=1e-15)
    ef = [_vol("ACHMN") / v0, _vol("DGHEK") / _vol("BDGHIKN")]
    np.testing.assert_allclose(w.ef_per_cycle, ef, rtol=1e-14)
    assert w.ejection_fraction == pytest.approx(np.mean(ef), rel=1e-14)
    np.testing.assert_allclose(w.well_mixed, (1 - np.mean(ef)) ** np.arange(3), rtol=1e-14)
    # after one cycle the washout is the residual volume over the volume at the start
    fc = R.four_components(designed, 0.0, 1.0)
    assert w.remaining[1] * w.volume_start == pytest.approx(fc.iloc[0]["residual"], rel=1e-14)


def _chamber_store(path, n0: int, ej: list[list[int]], n_in: int, period: float = 1.0, mass: float = 1e-3):
    """A chamber of constant content: n0 initial particles (ids 0..n0-1); in cycle k the ids ej[k] leave at
    k T + 0.5 T and n_in new particles (ids n0 + k n_in + ...) enter at k T + 0.25 T."""
    ids = list(range(n0 + n_in * len(ej)))
    parts = pd.DataFrame({"id": ids, "m": mass, "origin": ["initial"] * n0 + ["inlet"] * (n_in * len(ej)),
                          "kind0": ["fluid"] * n0 + [None] * (n_in * len(ej))})
    rows = []
    for k, leave in enumerate(ej):
        rows += [{"id": n0 + k * n_in + j, "t": k * period + 0.25 * period, "event": "entered", "opening": 0}
                 for j in range(n_in)]
        rows += [{"id": i, "t": k * period + 0.5 * period, "event": "exited", "opening": 1} for i in leave]
    write_designed_store(path, parts, pd.DataFrame(rows), t_end=len(ej) * period + 0.5 * period, dt=0.25)
    return open_store(path)


def test_washout_well_mixed_and_plug_flow(tmp_path):
    """A chamber that ejects 20 % of every cohort it holds each cycle washes out as (1 - EF)^n exactly;
    first-in-first-out (plug flow) as 1 - n EF."""
    n0, n_in = 10_000, 2_000
    present = {"orig": list(range(n0))}  # cohort -> ids still inside
    ej = []
    for k in range(4):
        take = present["orig"][: len(present["orig"]) // 5]  # 20 % of the original blood: exact for n <= 4
        present["orig"] = present["orig"][len(take):]
        rest = n_in - len(take)
        newer = [i for c in sorted(k2 for k2 in present if k2 != "orig") for i in present[c]]
        extra = newer[:rest]
        for c in [c for c in present if c != "orig"]:
            present[c] = [i for i in present[c] if i not in set(extra)]
        ej.append(take + extra)
        present[k] = list(range(n0 + k * n_in, n0 + (k + 1) * n_in))
    st = _chamber_store(tmp_path / "mixed", n0, ej, n_in)
    w = R.washout(st, 0.0, 1.0)
    assert w.n.tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(w.remaining, 0.8 ** np.arange(5), rtol=1e-13)
    np.testing.assert_allclose(w.ef_per_cycle, 0.2, rtol=1e-13)
    np.testing.assert_allclose(w.remaining, w.well_mixed, rtol=1e-13)

    fifo = _chamber_store(tmp_path / "fifo", 10, [[0, 1], [2, 3], [4, 5], [6, 7]], 2)
    wf = R.washout(fifo, 0.0, 1.0)
    np.testing.assert_allclose(wf.remaining, [1.0, 0.8, 0.6, 0.4, 0.2], rtol=1e-15)
    assert wf.ejection_fraction == pytest.approx(0.2, rel=1e-14)
    assert np.all(wf.remaining[2:] < wf.well_mixed[2:])  # plug flow washes out faster than mixing
    # a later start: the blood present at t = 1 (8 originals + 2 from cycle 0)
    w1 = R.washout(fifo, 1.0, 1.0)
    np.testing.assert_allclose(w1.remaining, [1.0, 0.8, 0.6, 0.4], rtol=1e-15)


# ------------------------------------------------------------------------------------- Kaplan-Meier
def test_kaplan_meier_by_hand():
    d = [1, 2, 2, 3, 4, 5, 5]
    e = [1, 1, 0, 1, 0, 1, 1]
    km = R.kaplan_meier(d, e)
    assert km.t.tolist() == [1, 2, 3, 5]
    assert km.n_at_risk.tolist() == [7, 6, 4, 2]  # the censoring at 2 is still at risk at 2
    assert km.n_events.tolist() == [1, 1, 1, 2]
    np.testing.assert_allclose(km.survival, [6 / 7, 5 / 7, 15 / 28, 0.0], rtol=1e-15, atol=0)
    np.testing.assert_allclose(km([0.5, 1.0, 1.5, 2.0, 4.9, 5.0, 9.0]), [1, 6 / 7, 6 / 7, 5 / 7, 15 / 28, 0, 0],
                               rtol=1e-15, atol=0)
    # Greenwood: Var S(2) = S(2)^2 (1/(7 6) + 1/(6 5))
    assert km.se[1] == pytest.approx(5 / 7 * math.sqrt(1 / 42 + 1 / 30), rel=1e-14)
    assert km.se[3] == 0.0
    assert km.median() == 5.0  # S(3) = 15/28 > 1/2
    assert km.n_total == 7 and km.n_censored == 2
    # weights: doubling all changes nothing; a weight of 3 on the first particle counts it three times
    kw = R.kaplan_meier(d, e, weights=np.full(7, 2.0))
    np.testing.assert_allclose(kw.survival, km.survival, rtol=1e-15)
    k3 = R.kaplan_meier(d, e, weights=[3, 1, 1, 1, 1, 1, 1])
    k3r = R.kaplan_meier([1, 1, 1, *d[1:]], [1, 1, 1, *e[1:]])
    np.testing.assert_allclose(k3.survival, k3r.survival, rtol=1e-15)
    with pytest.raises(ValueError):
        R.kaplan_meier([1, -1], [1, 1])


def test_kaplan_meier_recovers_an_exponential_under_censoring():
    """X ~ Exp(T), censored by C ~ U(0, 3T): the KM estimate stays within 4 Greenwood se of exp(-t/T) on
    0..2.5 T, while treating the censored particles as exits underestimates S by more than 0.1."""
    rng = np.random.default_rng(1)
    T, N = 1.0, 20_000
    x = rng.exponential(T, N)
    c = rng.uniform(0, 3 * T, N)
    d, obs = np.minimum(x, c), x <= c
    km = R.kaplan_meier(d, obs)
    grid = np.linspace(0.05, 2.5, 50)
    s_true = np.exp(-grid / T)
    k = np.searchsorted(km.t, grid, side="right") - 1
    err = km(grid) - s_true
    assert np.all(np.abs(err) <= 4 * km.se[k]), np.max(np.abs(err) / km.se[k])
    assert np.max(np.abs(err)) < 0.012  # measured 0.0083 (2.5 se), 31 % censored
    naive = R.kaplan_meier(d, np.ones(N, bool))
    assert np.max(s_true - naive(grid)) > 0.1  # measured 0.122


def test_residence_times_from_a_store_are_censored_at_the_end(tmp_path):
    """Particles enter at uniform times over 6 T and stay Exp(T); those still inside at the end are censored.
    KM over the store's residence times approaches exp(-t/T) (within 4 se on 0..2 T)."""
    rng = np.random.default_rng(7)
    T, N, t_end = 0.5, 4000, 3.0
    t_in = np.round(rng.uniform(0.0, t_end, N), 6)
    t_out = np.round(t_in + rng.exponential(T, N), 6)
    t_out = np.where(t_out > t_in, t_out, t_in + 1e-6)
    parts = pd.DataFrame({"id": np.arange(N), "m": rng.uniform(1e-3, 2e-3, N), "origin": "inlet", "kind0": None})
    rows = [pd.DataFrame({"id": np.arange(N), "t": t_in, "event": "entered", "opening": 0})]
    gone = t_out <= t_end
    rows.append(pd.DataFrame({"id": np.arange(N)[gone], "t": t_out[gone], "event": "exited", "opening": 1}))
    write_designed_store(tmp_path / "exp", parts, pd.concat(rows, ignore_index=True), t_end=t_end, dt=0.5)
    st = open_store(tmp_path / "exp")
    rt = R.residence_times(st)
    assert len(rt) == N and rt["observed"].sum() == gone.sum()
    np.testing.assert_allclose(rt["duration"], np.where(gone, t_out, t_end) - t_in, rtol=1e-12, atol=1e-15)
    assert R.residence_times(st, "initial").empty
    km = R.kaplan_meier(rt["duration"], rt["observed"])
    grid = np.linspace(0.02, 2 * T, 40)
    k = np.searchsorted(km.t, grid, side="right") - 1
    err = km(grid) - np.exp(-grid / T)
    assert np.all(np.abs(err) <= 4 * km.se[k]), np.max(np.abs(err) / km.se[k])
    kmw = R.kaplan_meier(rt["duration"], rt["observed"], weights=rt["m"])  # mass-weighted: same law
    assert np.max(np.abs(kmw(grid) - np.exp(-grid / T))) < 0.03  # measured 0.0108 (unweighted 0.0116, 1.6 se)
    out = R.km_figure({"inflow": km, "mass-weighted": kmw}, tmp_path / "km.png",
                      reference=(grid, np.exp(-grid / T), "exp(-t/T)"))
    assert out.stat().st_size > 1000


# ----------------------------------------------------------------------------------------------- maps
def test_residence_map_of_plug_flow(tmp_path):
    """Synthetic duct, plug flow at U = 0.1 m/s: at t = 0.15 s every fluid particle entered through x = 0.  On
    this lattice (U dt = dx / 8) each particle reaches x = 0 exactly on a solver step, so age = x/U exactly and
    the map's error is the interpolation's: measured 4.0e-6 s (of ages up to 0.1 s) on nodes 3 h from the
    openings, 4.7e-6 s up to the walls; within 3 h of the inlet the one-sided kernel sum biases it by up to
    9.9e-4 s.  NaN outside the duct; the buffer particles (sampled too in this store) are not in the snapshot."""
    path = write_synthetic_store(tmp_path / "duct", "duct")
    st = open_store(path)
    X, Y, T, ts = R.residence_map(st, 0.15, nx=81, bounds=(-0.002, 0.012, -0.001, 0.003))
    assert ts == pytest.approx(0.15)
    U, L, H, h = 0.1, 0.01, 0.002, 1.25 * 0.0004
    outside = (X < 0) | (X > L) | (Y < 0) | (Y > H)
    assert np.all(np.isnan(T[outside]))
    core = (X > 3 * h) & (X < L - 3 * h) & (Y > 0.25 * H) & (Y < 0.75 * H)
    assert core.sum() > 100 and np.all(np.isfinite(T[core]))
    err = T[core] - X[core] / U
    assert np.max(np.abs(err)) < 1e-5, np.max(np.abs(err))
    near_wall = (X > 3 * h) & (X < L - 3 * h) & (Y > 0) & (Y < H) & ~np.isnan(T)
    assert near_wall.sum() > 2 * core.sum()
    assert np.max(np.abs(T[near_wall] - X[near_wall] / U)) < 1e-5
    inlet_side = (X > 0) & (X < 3 * h) & (Y > 0.25 * H) & (Y < 0.75 * H) & ~np.isnan(T)
    assert inlet_side.sum() > 10 and np.max(np.abs(T[inlet_side] - X[inlet_side] / U)) < 1.5e-3
    snap = R.age_snapshot(st, 0.15)
    assert (snap["x"] >= -1e-12).all() and (snap["x"] <= L + 1e-12).all()  # buffers masked via the events
    out = R.residence_map_figure(X, Y, T, tmp_path / "map.png", outline=R.store_outline(st), title="duct")
    assert out.stat().st_size > 1000
