"""Residence time cycle by cycle (issue 22): the through-flow well-mixed reference on a store whose washout is
exponential by construction, Kaplan-Meier per cycle of entry, residence by entry phase, phase-averaged maps, the
stagnant area and the mean exposure time per region, each on data whose answer is known."""

import math

import numpy as np
import pandas as pd
import pytest
from test_analysis_residence import _SCENE as DESIGNED_SCENE

from analysis import report as REP
from analysis import residence as R
from analysis import residence_cycles as RC
from hemosph.app.testing import write_synthetic_store
from hemosph.io.store import SAMPLE_UNITS, Recorder, open_store

RHO0 = 1000.0
MASS = 1e-3

_SCENE = DESIGNED_SCENE.format(rho0=RHO0)  # the designed square of tests/test_analysis_residence.py


def _write_store(path, n0: int, events: pd.DataFrame, n_all: int, t_end: float, *, origins=None):
    """A store of ``n_all`` particles of mass MASS, ids 0..n0-1 fluid at t = 0 (the rest created in the inlet),
    with the events ``events`` (id, t, event, opening[, region]) and globals every 0.25 s to ``t_end``."""
    with Recorder(path, _SCENE, units=dict(SAMPLE_UNITS)) as rec:
        rec.add_frame(0, 0.0, {"id": np.arange(n0, dtype=np.int64), "kind": np.zeros(n0, np.int8),
                               "x": np.full(n0, 0.5), "y": np.full(n0, 0.5), "u": np.zeros(n0), "v": np.zeros(n0),
                               "rho": np.full(n0, RHO0), "p": np.zeros(n0), "m": np.full(n0, MASS)})
        for s in range(int(round(t_end / 0.25)) + 1):
            rec.add_globals({"step": s * 10, "t": s * 0.25, "dt": 0.025})
        ev = events.sort_values(["t", "id"], kind="stable")
        cols = {"id": ev["id"].to_numpy(np.int64), "t": ev["t"].to_numpy(np.float64),
                "event": ev["event"].to_numpy(object), "opening": ev["opening"].to_numpy(np.int16),
                "step": np.round(ev["t"].to_numpy() / 0.025).astype(np.int64)}
        if "region" in ev.columns:
            cols["region"] = ev["region"].to_numpy(object)
        rec.add_rows("events", cols)
        origin = origins if origins is not None else ["initial"] * n0 + ["inlet"] * (n_all - n0)
        rec.add_rows("particles", {"id": np.arange(n_all, dtype=np.int64), "origin": np.array(origin, object),
                                   "m": np.full(n_all, MASS)})
    return open_store(path)


# --------------------------------------------------------------------------------- through-flow washout
def test_well_mixed_through_flow_is_exp_of_minus_n_sv_over_v():
    n = np.arange(4)
    np.testing.assert_allclose(R.well_mixed_through_flow(n, 0.004077, 0.005886), np.exp(-n * 0.004077 / 0.005886),
                               rtol=1e-15)
    assert R.well_mixed_through_flow(3, 0.6927, 1.0) == pytest.approx(0.1252, abs=1e-4)  # the issue's 13 %
    assert R.well_mixed_batch(3, 0.6927) == pytest.approx(0.3073**3, rel=1e-12)  # (1 - EF)^3: 3 %
    # the through-flow chamber keeps more than the batch one: exp(-x) > 1 - x
    assert np.all(R.well_mixed_through_flow(n[1:], 0.3, 1.0) > R.well_mixed_batch(n[1:], 0.3))


def _exponential_chamber(path, n0=20_000, q=4_000, n_cycles=4):
    """A rigid chamber of n0 particles, q in and q out every cycle (T = 1 s): the blood present at t = 0 leaves
    as a well-mixed chamber's would, particle j at t_j = -ln(1 - (j + 1/2) / n0) / r with r = q / n0 per cycle
    (so #(t_j > n) / n0 = exp(-r n) to half a particle), the rest of each cycle's outflow is the oldest newcomers,
    at 0.95 s into the cycle; newcomers enter at 0 - 0.9 s into the cycle."""
    r = q / n0
    t_end = n_cycles + 0.5
    t_old = -np.log(1.0 - (np.arange(n0) + 0.5) / n0) / r
    rows = []
    newcomers: list[int] = []  # inside, oldest first
    next_id = n0
    for k in range(n_cycles + 1):
        t_in = k + 0.9 * (np.arange(q) + 0.5) / q
        ids = np.arange(next_id, next_id + q)
        next_id += q
        rows.append(pd.DataFrame({"id": ids, "t": t_in, "event": "entered", "opening": 0}))
        newcomers += ids.tolist()
        if k == n_cycles:  # the half cycle at the end: entries only
            break
        old = np.flatnonzero((t_old > k) & (t_old <= k + 1))
        rows.append(pd.DataFrame({"id": old, "t": t_old[old], "event": "exited", "opening": 1}))
        m = q - old.size
        assert 0 <= m <= len(newcomers)  # every newcomer inside entered before 0.95 s into this cycle
        gone, newcomers = newcomers[:m], newcomers[m:]
        rows.append(pd.DataFrame({"id": gone, "t": k + 0.95 + 1e-6 * np.arange(m), "event": "exited",
                                  "opening": 1}))
    ev = pd.concat(rows, ignore_index=True)
    return _write_store(path, n0, ev, next_id, t_end), r


def test_washout_of_a_well_mixed_through_flow_chamber_is_exponential(tmp_path):
    n0 = 20_000
    st, r = _exponential_chamber(tmp_path / "expo", n0=n0)
    w = R.washout(st, 0.0, 1.0)
    n = np.arange(5)
    assert w.n.tolist() == n.tolist()
    np.testing.assert_allclose(w.ef_per_cycle, r, rtol=1e-12)  # SV / V = q / n0 every cycle
    np.testing.assert_allclose(w.through_flow, np.exp(-r * n), rtol=1e-12)
    assert np.max(np.abs(w.remaining - np.exp(-r * n))) <= 0.5 / n0 + 1e-12  # exponential to half a particle
    # the batch formula (1 - EF)^n is not the reference of a through-flow chamber: 0.41 against 0.45 at n = 4
    assert w.remaining[4] - w.well_mixed[4] > 0.03
    fc = R.four_components(st, 0.0, 1.0)
    np.testing.assert_allclose(fc["v_start"], n0 * MASS / RHO0, rtol=1e-12)  # rigid: in = out every cycle
    df = w.to_frame()
    assert "through_flow" in df.columns and "well_mixed" in df.columns


# ------------------------------------------------------------------------------ Kaplan-Meier per cycle
def _times(rows):
    """A residence-times table from (t_in, duration, observed) rows, unit masses."""
    d = pd.DataFrame(rows, columns=["t_in", "duration", "observed"])
    return d.assign(m=1.0)


def test_entry_cycle_follows_the_cycle_rule():
    np.testing.assert_array_equal(RC.entry_cycle([0.0, 0.1, 1.0, 1.0000001, 2.5, 3.0], 1.0),
                                  [-1, 0, 0, 1, 2, 2])
    assert RC.complete_cycles(0.8, 2.4) == 3 and RC.complete_cycles(0.8, 2.39) == 2


def test_kaplan_meier_per_cycle_leaves_the_start_up_out():
    """Cycle 0 (start-up): everything leaves after 0.3 s; cycles 1 and 2: half after 0.5 s and half after
    1.5 s, cycle 2's long ones censored at t_end = 3.2 (inside); cycle 3 is incomplete and not used."""
    T = 1.0
    rows = [(0.2 + 0.1 * i, 0.3, True) for i in range(5)]
    rows += [(1.2, 0.5, True), (1.4, 0.5, True), (1.3, 1.5, True), (1.6, 1.5, True)]
    rows += [(2.2, 0.5, True), (2.4, 0.5, True), (2.3, 0.9, False), (2.6, 0.6, False)]  # censored at 3.2
    rows += [(3.1, 0.1, False)]
    ck = RC.km_by_entry_cycle(_times(rows), T, t_end=3.2)
    assert sorted(ck.curves) == [0, 1, 2] and ck.excluded == (0,)
    s = ck.summary.set_index("cycle")
    assert s.loc[0, "median_s"] == pytest.approx(0.3) and not s.loc[0, "included"]
    assert s.loc[1, "median_s"] == pytest.approx(0.5)
    assert s.loc[1, "S_T"] == pytest.approx(0.5) and s.loc[1, "rmst_T_s"] == pytest.approx(0.75)
    assert s.loc[2, "censored"] == 2
    # pooled over cycles 1-2 only: nobody leaves at 0.3 s, half leave at 0.5 s
    assert ck.pooled(0.4) == 1.0 and ck.pooled(0.55) == pytest.approx(0.5)
    assert ck.pooled.n_total == 8
    # the criterion is a parameter: with the start-up pooled, 5 of 13 leave at 0.3 s
    ck0 = RC.km_by_entry_cycle(_times(rows), T, t_end=3.2, first_cycle=0)
    assert ck0.pooled(0.35) == pytest.approx(8 / 13) and ck0.excluded == ()
    with pytest.raises(ValueError):
        RC.km_by_entry_cycle(_times(rows), T, first_cycle=-1)


def test_restricted_mean_of_a_step():
    km = R.kaplan_meier([0.5, 0.5, 1.5, 1.5], [True] * 4)
    assert RC.restricted_mean(km, 1.0) == pytest.approx(0.75)
    assert RC.restricted_mean(km, 2.0) == pytest.approx(1.0)  # the mean of 0.5 and 1.5


# ---------------------------------------------------------------------------------------- entry phase
def test_entry_phase_split_of_e_and_a_wave_blood():
    """E-wave blood (entered 0.05-0.25 s into the cycle) leaves after 0.2 s, A-wave blood (0.46-0.56 s) after
    0.6 s; the waves are the runs of u > 0 of the realistic LV's inlet table."""
    import hemosph

    inlet = hemosph.load_scene("lv_realistic").inlet
    T = inlet.period
    law = {"waveform": inlet.waveform, "t_table": list(inlet.t_table), "u_table": list(inlet.u_table)}
    waves = RC.waves_of(law, T)
    assert [w[0] for w in waves] == ["E wave", "A wave"]
    assert waves[0][1:] == pytest.approx((0.0, 0.30)) and waves[1][1:] == pytest.approx((0.44, 0.58))
    rows = []
    for k in range(3):
        rows += [(k * T + p, 0.2, True) for p in (0.05, 0.15, 0.25)]
        rows += [(k * T + p, 0.6, True) for p in (0.46, 0.56)]
        rows += [(k * T + 0.40, 0.1, True)]  # diastasis: neither wave
    tab, curves = RC.entry_phase_split(_times(rows), T, waves, t_end=3 * T + 0.7)
    t = tab.set_index("entry phase")
    assert t.loc["E wave", "particles"] == 6 and t.loc["A wave", "particles"] == 4  # cycles 1 and 2
    assert t.loc["other", "particles"] == 2
    assert t.loc["E wave", "median_s"] == pytest.approx(0.2) and t.loc["A wave", "median_s"] == pytest.approx(0.6)
    assert t.loc["E wave", "S_T"] == 0.0 and t.loc["A wave", "rmst_T_s"] == pytest.approx(0.6)
    tab0, _ = RC.entry_phase_split(_times(rows), T, waves, t_end=3 * T + 0.7, first_cycle=0)
    assert tab0.set_index("entry phase").loc["E wave", "particles"] == 9


# --------------------------------------------------------------------------------- maps and stagnation
def test_stagnant_area_of_a_linear_field():
    """T = 10 x [s] on 100 x 50 nodes at the cell centres of [0, 1] x [0, 0.5] m: T > 7 s holds 30 of the 100
    columns, 0.15 m^2 of 0.5 m^2; a masked (NaN) strip leaves the fluid area."""
    x = (np.arange(100) + 0.5) / 100
    y = (np.arange(50) + 0.5) / 100
    X, Y = np.meshgrid(x, y)
    T = 10.0 * X
    a = RC.stagnant_area(X, Y, T, 7.0)
    assert a["area"] == pytest.approx(0.15, rel=1e-12) and a["fluid_area"] == pytest.approx(0.5, rel=1e-12)
    assert a["fraction"] == pytest.approx(0.3, rel=1e-12)
    T[Y > 0.25] = np.nan
    b = RC.stagnant_area(X, Y, T, 7.0)
    assert b["area"] == pytest.approx(0.075, rel=1e-12) and b["fraction"] == pytest.approx(0.3, rel=1e-12)
    snap = pd.DataFrame({"m": [1.0, 1.0, 2.0, 4.0], "age": [0.5, 2.5, 3.0, 1.0]})
    v = RC.stagnant_volume(snap, 2.0, 2.0)
    assert v["area"] == pytest.approx(1.5) and v["fraction"] == pytest.approx(3 / 8)


def test_phase_average_is_the_mean_and_sample_std_over_cycles():
    a = np.array([[[1.0, 2.0]], [[3.0, np.nan]], [[5.0, 4.0]]])
    mean, std, n = RC.phase_average(a)
    assert mean[0, 0] == pytest.approx(3.0) and std[0, 0] == pytest.approx(2.0)  # sample std of 1, 3, 5
    assert math.isnan(mean[0, 1]) and n[0, 1] == 0 and n[0, 0] == 3
    m1, s1, _ = RC.phase_average(a[:1])
    assert m1[0, 0] == 1.0 and math.isnan(s1[0, 0])


def test_phase_maps_of_plug_flow_repeat_every_cycle(tmp_path):
    """Plug flow at 0.1 m/s: once the duct has been flushed (0.1 s) the age field at a phase is the same in every
    cycle, age = x / U: the spread over cycles is small and the mean is x / U, within a grid cell."""
    run = write_synthetic_store(tmp_path / "duct", "duct", n_samples=80)  # t_end = 0.395 s
    pm = RC.phase_maps(run, 0.05, [0.0, 0.02], first_cycle=3, nx=25)
    assert pm.cycles == (3, 4, 5, 6) and not pm.skipped
    inner = (pm.X > 0.002) & (pm.X < 0.008) & np.isfinite(pm.mean[0])
    assert inner.sum() > 20
    cell = float(pm.X[0, 1] - pm.X[0, 0]) / 0.1
    for p in range(2):
        assert np.nanmax(np.abs(pm.mean[p][inner] - pm.X[inner] / 0.1)) < cell
        assert np.nanmax(pm.std[p][inner]) < 0.5 * cell
    with pytest.raises(ValueError, match="no complete cycle"):
        RC.phase_maps(run, 0.05, [0.0], first_cycle=7)


# ------------------------------------------------------------------------------------------- regions
def _region_events():
    return pd.DataFrame([
        (1, 0.0, "region_entered", "apex"), (1, 0.5, "region_left", "apex"), (1, 0.5, "region_entered", "base"),
        (1, 1.0, "region_left", "base"), (1, 1.0, "region_entered", "apex"), (1, 1.2, "region_left", "apex"),
        (2, 0.3, "region_entered", "apex"), (3, 0.1, "entered", ""),
    ], columns=["id", "t", "event", "region"]).assign(opening=-1)


def test_region_exposure_from_crossing_events():
    ev = _region_events()
    v = RC.region_visits(ev, t_end=2.0)
    assert len(v) == 4 and (~v["observed"]).sum() == 1  # particle 2 is still in the apex
    tab = RC.region_exposure(ev, t_end=2.0).set_index("region")
    apex = tab.loc["apex"]
    assert apex["particles"] == 2 and apex["visits"] == 3 and apex["censored"] == 1
    assert apex["mean_exposure_s"] == pytest.approx((0.7 + 1.7) / 2)
    assert apex["mean_visit_s"] == pytest.approx(2.4 / 3) and apex["mean_inside"] == pytest.approx(2.4 / 2.0)
    assert tab.loc["base", "mean_exposure_s"] == pytest.approx(0.5)
    w = RC.region_exposure(ev, t_end=2.0, window=(0.0, 1.0)).set_index("region")
    assert w.loc["apex", "mean_exposure_s"] == pytest.approx((0.5 + 0.7) / 2) and w.loc["apex", "visits"] == 2
    assert RC.region_exposure(ev[ev["event"] == "entered"], t_end=2.0).empty


def test_report_region_piece_from_a_store_with_region_events(tmp_path):
    ev = _region_events()
    st = _write_store(tmp_path / "regions", 4, ev, 4, 2.0)
    rep = REP.make_report(st, tmp_path / "rep", pieces=["region_exposure"], progress=False)
    assert rep.pieces[0].status == "done", rep.pieces[0].reason
    tab = pd.read_csv(rep.out / "region_exposure.csv").set_index("region")
    assert tab.loc["apex", "mean_exposure_s"] == pytest.approx(1.2)
    assert "Mean exposure time per region" in rep.summary.read_text()


NEW_PIECES = ["residence_cycles", "residence_phase", "stagnant", "entry_phase", "region_exposure",
              "eulerian_residence", "ftle", "wall_shear"]


@pytest.mark.parametrize("period", [None, 0.02])
def test_issue22_pieces_degrade_with_a_reason_on_stores_that_lack_what_they_need(tmp_path, period):
    """The committed old stores (no samples, a few steps, no outline in one) and a store with one frame, no samples
    and no regions: every new piece is made or says why not ("Not available: ..."), none fails with an error."""
    from pathlib import Path

    data = Path(__file__).resolve().parent / "data" / "stores"
    st, _ = _exponential_chamber(tmp_path / "chamber", n0=200, q=40, n_cycles=2)
    for k, store in enumerate([open_store(data / "lv_simplified_a09b717"), open_store(data / "lv_realistic_a09b717"),
                               st]):
        rep = REP.make_report(store, tmp_path / f"rep{k}", cycle_period=period, progress=False, pieces=NEW_PIECES)
        md = rep.summary.read_text()
        for p in rep.pieces:
            assert p.status == "done" or (p.reason and not p.reason.startswith("failed")), (k, p.name, p.reason)
            if p.status != "done":
                assert f"Not available: {p.reason}" in md
