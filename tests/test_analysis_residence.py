"""analysis.residence: stays from events, Kaplan-Meier with censoring, washout against the well-mixed bound,
the four-component split of every cycle, and the residence-time map, on stores whose every number is designed."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis import residence as R
from hemosph.app.testing import write_synthetic_store
from hemosph.io.store import SAMPLE_UNITS, Recorder, open_store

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
# component is a sum of distinct powers and a swap of two particles cannot go unnoticed.  Opening 0 is the
# inlet (inflow), opening 1 the outlet (outflow), as in hemosph's vessel scenes; P, Q flow back in through the
# outlet (backflow), H, N, S leave through the outlet and come back through it (one visit each), R and U leave
# back through the inlet (reflux), U then comes in through the outlet (a second visit, backflow).
#   name  origin    kind0    events (t, event, opening)                                 cycle 0    cycle 1
DESIGN = {
    "A": ("initial", "fluid", [(0.5, "exited", 1)]),                                   # delayed    -
    "B": ("initial", "fluid", []),                                                     # residual   residual
    "C": ("inlet", None, [(0.2, "entered", 0), (0.7, "exited", 1)]),                   # direct     -
    "D": ("inlet", None, [(0.3, "entered", 0), (1.4, "exited", 1)]),                   # retained   delayed
    "E": ("inlet", None, [(1.1, "entered", 0), (1.9, "exited", 1)]),                   # -          direct
    "F": ("inlet", None, [(1.5, "entered", 0)]),                                       # -          retained
    "G": ("initial", "fluid", [(1.2, "exited", 1)]),                                   # residual   delayed
    "H": ("inlet", None, [(0.4, "entered", 0), (0.6, "exited", 1),                     # retained   delayed
                          (0.8, "entered", 1), (1.6, "exited", 1)]),                   # (one visit)
    "I": ("initial", "inlet", [(0.1, "entered", 0), (2.4, "exited", 1)]),              # retained   residual
    "J": ("inlet", None, [(0.3, "created", 0)]),                                       # -          -
    "K": ("inlet", None, [(1.0, "entered", 0), (2.0, "exited", 1)]),                   # retained   delayed
    "L": ("initial", "outlet", [(0.2, "deleted", 1)]),                                 # -          -
    "M": ("initial", "fluid", [(0.5, "exited", 1), (0.6, "deleted", 1)]),              # delayed    -
    "N": ("inlet", None, [(0.2, "entered", 0), (0.3, "exited", 1),                     # retained   residual
                          (0.9, "entered", 1)]),                                       # (one visit)
    "P": ("outlet", None, [(0.3, "created", 1), (0.35, "entered", 1), (0.45, "exited", 1)]),  # backflow out -
    "Q": ("outlet", None, [(0.85, "created", 1), (0.9, "entered", 1), (1.3, "exited", 1)]),   # backflow in delayed
    "R": ("inlet", None, [(1.2, "entered", 0), (1.3, "exited", 0)]),                   # -          direct, reflux
    "S": ("initial", "fluid", [(0.95, "exited", 1), (0.96, "entered", 1)]),            # residual   residual
    "U": ("inlet", None, [(0.1, "entered", 0), (0.2, "exited", 0),                     # direct, reflux,
                          (0.6, "entered", 1), (0.7, "exited", 1)]),                   # backflow out
}
NAMES = list(DESIGN)
IDS = {n: 100 + k for k, n in enumerate(NAMES)}
MASS = {n: 2.0 ** k * 1e-3 for k, n in enumerate(NAMES)}
EXPECTED = [  # per cycle: the visits of each term (U has two visits in cycle 0: inflow and backflow)
    {"direct": "CU", "retained": "DHIKN", "delayed": "AM", "residual": "BGS", "backflow_ejected": "PU",
     "backflow_retained": "Q", "inflow": "CDHIKNU", "backflow": "PQU", "outflow": "ACMPU", "reflux": "U",
     "v_start": "ABGMS", "v_end": "BDGHIKNQS"},
    {"direct": "ER", "retained": "F", "delayed": "DGHKQ", "residual": "BINS", "backflow_ejected": "",
     "backflow_retained": "", "inflow": "EFR", "backflow": "", "outflow": "DEGHKQ", "reflux": "R",
     "v_start": "BDGHIKNQS", "v_end": "BFINS"},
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
    assert set(s.loc[s["initial"], "id"]) == {IDS[n] for n in "ABGMS"}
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
    assert rt.loc[IDS["H"], "time_inside"] == pytest.approx(0.2 + 0.8, rel=1e-14)
    assert rt.loc[IDS["N"], "duration"] == 2.5 - 0.2 and not rt.loc[IDS["N"], "observed"]
    assert np.isnan(rt.loc[IDS["N"], "t_out"]) and rt.loc[IDS["N"], "n_stays"] == 2
    assert rt.loc[IDS["N"], "time_inside"] == pytest.approx(0.1 + 1.6, rel=1e-14)
    assert rt.loc[IDS["A"], "duration"] == 0.5 and rt.loc[IDS["A"], "observed"]
    assert rt.loc[IDS["U"], ["opening_in", "opening_out"]].tolist() == [0, 1]
    assert rt.loc[IDS["B"], ["opening_in", "opening_out"]].tolist() == [-1, -1]
    # cohorts by the opening of the first entry: inflow through the inlet, backflow through the outlet
    assert set(R.residence_times(designed)["id"]) == {IDS[n] for n in "CDEFHIKNRU"}
    assert set(R.residence_times(designed, "backflow")["id"]) == {IDS[n] for n in "PQ"}
    assert set(R.residence_times(designed, "entered")["id"]) == {IDS[n] for n in "CDEFHIKNPQRU"}
    assert set(R.residence_times(designed, "initial")["id"]) == {IDS[n] for n in "ABGMS"}


def test_openings_and_visits_of_the_designed_store(designed):
    assert R.opening_kinds(designed) == {0: "inlet", 1: "outlet"}
    assert R.resolve_openings(designed) == ((0,), (1,))
    assert R.resolve_openings(designed, inflow=1, outflow=[0]) == ((1,), (0,))
    with pytest.raises(ValueError, match="both inflow and outflow"):
        R.resolve_openings(designed, inflow=[0, 1], outflow=1)
    v = R.visits(designed)
    by = {n: v[v["id"] == IDS[n]] for n in NAMES}
    # an exit and a re-entry through the same opening is an excursion: one visit
    assert by["H"][["t_in", "t_out", "n_stays"]].to_numpy().tolist() == [[0.4, 1.6, 2]]
    assert by["S"]["t_in"].tolist() == [0.0] and np.isnan(by["S"]["t_out"].iloc[0]) and by["S"]["initial"].all()
    assert by["N"]["opening_in"].tolist() == [0] and np.isnan(by["N"]["t_out"].iloc[0])
    # a re-entry through another opening starts a new visit
    assert by["U"][["t_in", "t_out", "opening_in", "opening_out"]].to_numpy().tolist() == [[0.1, 0.2, 0, 0],
                                                                                          [0.6, 0.7, 1, 1]]
    assert len(v) == len(R.stays(designed)) - 3


def test_opening_kinds_come_from_the_store_records(designed, tmp_path):
    """The openings' roles are read from the records (the opening a particle of origin inlet / outlet was created
    at) before the vessel numbering: the designed store with openings 0 and 1 swapped gives the same volumes."""
    parts, events = _design_tables()
    events["opening"] = 1 - events["opening"]
    write_designed_store(tmp_path / "swapped", parts, events, t_end=2.5)
    sw = open_store(tmp_path / "swapped")
    assert R.opening_kinds(sw) == {0: "outlet", 1: "inlet"}
    pd.testing.assert_frame_equal(R.four_components(sw, 0.0, 1.0), R.four_components(designed, 0.0, 1.0))
    assert R.washout(sw, 0.0, 1.0).ejection_fraction == R.washout(designed, 0.0, 1.0).ejection_fraction


def test_four_components_are_the_designed_volumes(designed):
    fc = R.four_components(designed, 0.0, 1.0)
    assert fc["cycle"].tolist() == [0, 1]  # [2, 3] would need t_end >= 3
    for k, exp in enumerate(EXPECTED):
        row = fc.iloc[k]
        for comp, names in exp.items():
            assert row[comp] == pytest.approx(_vol(names), rel=1e-14, abs=0), (k, comp)
        tol = 1e-14 * row["v_start"]
        assert abs(row["direct"] + row["retained"] - row["inflow"]) <= tol
        assert abs(row["delayed"] + row["residual"] - row["v_start"]) <= tol
        assert abs(row["backflow_ejected"] + row["backflow_retained"] - row["backflow"]) <= tol
        assert abs(row["direct"] + row["delayed"] + row["backflow_ejected"] - row["outflow"] - row["reflux"]) <= tol
        assert abs(row["retained"] + row["residual"] + row["backflow_retained"] - row["v_end"]) <= tol
        assert abs(row["direct"] + row["delayed"] - row["net_outflow"] - row["reflux"] - row["backflow_retained"]) \
            <= tol
        assert abs(row["v_start"] + row["inflow"] + row["backflow"] - row["outflow"] - row["reflux"] - row["v_end"]) \
            <= tol
        assert row["net_outflow"] == pytest.approx(_vol(exp["outflow"]) - _vol(exp["backflow"]), rel=1e-13)
        assert row["ejection_fraction"] == pytest.approx(row["net_outflow"] / row["v_start"], rel=1e-15)
        total = row["v_start"] + row["inflow"]
        fr = sum(row[f"{c}_fraction"] for c in ("direct", "retained", "delayed", "residual"))
        assert fr == pytest.approx(1.0, rel=1e-14)
        assert row["direct"] / total == pytest.approx(row["direct_fraction"], rel=1e-15)
    assert np.allclose(fc["v_end"].to_numpy()[:-1], fc["v_start"].to_numpy()[1:], rtol=1e-14, atol=0)
    with pytest.raises(ValueError, match="no complete cycle"):
        R.four_components(designed, 2.0, 1.0)


def test_four_components_backflow_through_the_outlet_is_not_inflow(designed):
    """Regression (report: inflow 0.0056 m^2 beside the prescribed 0.0041 m^2): entries through the always-open
    outlet counted as inflow and their exits as direct flow.  The inflow is the volume that entered through the
    inlet, read straight from the raw events; the backflow is reported apart."""
    ev = designed.events()
    fc = R.four_components(designed, 0.0, 1.0)
    m = {IDS[n]: MASS[n] for n in NAMES}
    for k in (0, 1):
        win = ev[(ev["t"] > k) & (ev["t"] <= k + 1) & (ev["event"] == "entered")]
        v_inlet = sum(m[i] for i in win.loc[win["opening"] == 0, "id"]) / RHO0
        row = fc.iloc[k]
        assert row["inflow"] == pytest.approx(v_inlet, rel=1e-14)
        assert row["direct"] + row["retained"] == pytest.approx(v_inlet, rel=1e-14)
    assert fc.iloc[0]["backflow"] == pytest.approx(_vol("PQU"), rel=1e-14) and fc.iloc[0]["backflow"] > 0
    # the roles follow the arguments: the outlet as the inflow turns the backflow into inflow and vice versa
    sw = R.four_components(designed, 0.0, 1.0, inflow=1, outflow=0)
    assert sw.iloc[0]["inflow"] == pytest.approx(_vol("PQU"), rel=1e-14)
    assert sw.iloc[0]["backflow"] == pytest.approx(_vol("CDHIKNU"), rel=1e-14)
    # an entry through an opening that is neither inflow nor outflow is an error, not a silent guess
    with pytest.raises(ValueError, match="neither inflow"):
        R.four_components(designed, 0.0, 1.0, inflow=0, outflow=2)


def test_washout_of_the_designed_store(designed):
    w = R.washout(designed, 0.0, 1.0)
    v0 = _vol("ABGMS")
    assert w.n.tolist() == [0, 1, 2]
    np.testing.assert_allclose(w.remaining, [1.0, _vol("BGS") / v0, _vol("BS") / v0], rtol=1e-14)
    np.testing.assert_allclose(w.remaining_number, [1.0, 3 / 5, 2 / 5], rtol=1e-15)
    # EF from the net stroke volume: outflow through the outlet minus the backflow through it
    sv = [_vol("ACMPU") - _vol("PQU"), _vol("DEGHKQ")]
    ef = [sv[0] / v0, sv[1] / _vol("BDGHIKNQS")]
    np.testing.assert_allclose(w.stroke_volume, sv, rtol=1e-13)
    np.testing.assert_allclose(w.ef_per_cycle, ef, rtol=1e-13)
    assert w.ejection_fraction == pytest.approx(np.mean(ef), rel=1e-13)
    np.testing.assert_allclose(w.well_mixed, (1 - np.mean(ef)) ** np.arange(3), rtol=1e-13)
    assert w.inflow == (0,) and w.outflow == (1,)
    # after one cycle the washout is the residual volume over the volume at the start
    fc = R.four_components(designed, 0.0, 1.0)
    assert w.remaining[1] * w.volume_start == pytest.approx(fc.iloc[0]["residual"], rel=1e-14)
    np.testing.assert_allclose(w.ef_per_cycle, fc["ejection_fraction"], rtol=1e-15)


def _chamber_store(path, n0: int, ej: list[list[int]], n_in: int, period: float = 1.0, mass: float = 1e-3,
                   n_back: int = 0, jitter: list[list[int]] | None = None):
    """A chamber of constant content: n0 initial particles (ids 0..n0-1); in cycle k the ids ej[k] leave at
    k T + 0.5 T and n_in new particles (ids n0 + k n_in + ...) enter at k T + 0.25 T.  With ``n_back``, as many
    new particles of origin outlet come in through the outlet at k T + 0.3 T and leave through it at k T + 0.4 T
    (backflow), and the ids jitter[k] cross the outlet and back at k T + 0.45 T (out) and k T + 0.46 T (in)."""
    n_all = n0 + n_in * len(ej)
    ids = list(range(n_all + n_back * len(ej)))
    parts = pd.DataFrame({"id": ids, "m": mass,
                          "origin": ["initial"] * n0 + ["inlet"] * (n_in * len(ej)) + ["outlet"] * (n_back * len(ej)),
                          "kind0": ["fluid"] * n0 + [None] * (len(ids) - n0)})
    rows = []
    for k, leave in enumerate(ej):
        rows += [{"id": n0 + k * n_in + j, "t": k * period + 0.25 * period, "event": "entered", "opening": 0}
                 for j in range(n_in)]
        rows += [{"id": i, "t": k * period + 0.5 * period, "event": "exited", "opening": 1} for i in leave]
        for j in range(n_back):
            i = n_all + k * n_back + j
            rows += [{"id": i, "t": k * period + 0.29 * period, "event": "created", "opening": 1},
                     {"id": i, "t": k * period + 0.3 * period, "event": "entered", "opening": 1},
                     {"id": i, "t": k * period + 0.4 * period, "event": "exited", "opening": 1}]
        for i in (jitter[k] if jitter else []):
            rows += [{"id": i, "t": k * period + 0.45 * period, "event": "exited", "opening": 1},
                     {"id": i, "t": k * period + 0.46 * period, "event": "entered", "opening": 1}]
    write_designed_store(path, parts, pd.DataFrame(rows), t_end=len(ej) * period + 0.5 * period, dt=0.25)
    return open_store(path)


def _mixed_ejections(n0: int, n_in: int, n_cycles: int = 4) -> list[list[int]]:
    """Ids to eject per cycle so that 20 % of every cohort inside leaves each cycle (exact for n <= 4)."""
    present = {"orig": list(range(n0))}  # cohort -> ids still inside
    ej = []
    for k in range(n_cycles):
        take = present["orig"][: len(present["orig"]) // 5]  # 20 % of the original blood
        present["orig"] = present["orig"][len(take):]
        rest = n_in - len(take)
        newer = [i for c in sorted(k2 for k2 in present if k2 != "orig") for i in present[c]]
        extra = newer[:rest]
        for c in [c for c in present if c != "orig"]:
            present[c] = [i for i in present[c] if i not in set(extra)]
        ej.append(take + extra)
        present[k] = list(range(n0 + k * n_in, n0 + (k + 1) * n_in))
    return ej


def test_washout_well_mixed_and_plug_flow(tmp_path):
    """A chamber that ejects 20 % of every cohort it holds each cycle washes out as (1 - EF)^n exactly;
    first-in-first-out (plug flow) as 1 - n EF."""
    n0, n_in = 10_000, 2_000
    st = _chamber_store(tmp_path / "mixed", n0, _mixed_ejections(n0, n_in), n_in)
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


def test_washout_ef_is_the_net_stroke_volume_despite_outlet_backflow(tmp_path):
    """Regression (report: EF = 0.94 instead of SV / V = 0.70): blood that flows back in through an always-open
    outlet and out again, and blood that crosses the outlet and back (a particle with many stays), counted as
    ejection.  The well-mixed chamber of the test above, with 35 % of its volume flowing back in and out through
    the outlet every cycle and 5 % crossing the outlet line and back, still has EF = 0.2 and washes out as
    0.8^n; the components show the backflow apart and the inflow is the inlet's alone."""
    n0, n_in, n_back = 10_000, 2_000, 3_500
    ej = _mixed_ejections(n0, n_in)
    jitter = [list(range(n0 - 500, n0))] * len(ej)  # originals never ejected in these 4 cycles
    assert not set(jitter[0]) & set(sum(ej, []))
    st = _chamber_store(tmp_path / "mixed-backflow", n0, ej, n_in, n_back=n_back, jitter=jitter)
    w = R.washout(st, 0.0, 1.0)
    np.testing.assert_allclose(w.ef_per_cycle, 0.2, rtol=1e-13)
    np.testing.assert_allclose(w.stroke_volume, n_in * 1e-3 / RHO0, rtol=1e-13)
    np.testing.assert_allclose(w.remaining, 0.8 ** np.arange(5), rtol=1e-13)
    np.testing.assert_allclose(w.remaining, w.well_mixed, rtol=1e-13)
    fc = R.four_components(st, 0.0, 1.0)
    np.testing.assert_allclose(fc["inflow"], n_in * 1e-3 / RHO0, rtol=1e-13)
    np.testing.assert_allclose(fc["backflow"], n_back * 1e-3 / RHO0, rtol=1e-13)
    np.testing.assert_allclose(fc["backflow_ejected"], fc["backflow"], rtol=1e-13)
    np.testing.assert_allclose(fc["outflow"], (n_in + n_back) * 1e-3 / RHO0, rtol=1e-13)  # gross: the jitter is not
    np.testing.assert_allclose(fc["direct"] + fc["delayed"], fc["net_outflow"], rtol=1e-13)
    assert (fc["reflux"] == 0).all() and (fc["backflow_retained"] == 0).all()
    # the jittering particles keep one residence time and are not washed out by their excursions
    rt = R.residence_times(st, "initial").set_index("id")
    assert rt.loc[n0 - 1, "n_stays"] == 5 and not rt.loc[n0 - 1, "observed"]  # four excursions
    assert rt.loc[n0 - 1, "duration"] == 4.5
    assert rt.loc[n0 - 1, "time_inside"] == pytest.approx(4.5 - 4 * 0.01, rel=1e-12)
    assert len(R.residence_times(st, "backflow")) == n_back * len(ej)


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
