"""analysis.shear on Couette flow, where every quantity has a closed form: tau = mu U / H everywhere, so a
particle exposed for a time t has sacc = tau t, dose = tau^(alpha/beta) t and HI = C tau^alpha t^beta.

The store is an open Couette channel written through the Recorder with the exact values: particles on five
lanes y_j move at u_j = U y_j / H from x = 0 to x = L, so an inflow particle stays L / u_j; the initial
particles are exposed from t = 0.  A last test runs the solver's channel scene on the Couette solution."""

import numpy as np
import pandas as pd
import pytest

import hemosph
from analysis import residence as R
from analysis import shear as S
from hemosph.io.store import SAMPLE_UNITS, Recorder, open_store
from hemosph.setup.particles import Kind

C, ALPHA, BETA = 3.62e-5, 2.416, 0.785
L, H, U, RHO0, MU = 2e-3, 1e-3, 1.0, 1050.0, 3.5e-3
TAU = MU * U / H  # 3.5 Pa
DX, NLANES, DT_S, T_END = 2e-4, 5, 1e-3, 0.03
THRESHOLDS = (2.0, 10.0)

_SCENE = f"""[scene]
name = "couette_open"
type = "vessel"

[geometry]
outline = [[0.0, 0.0], [{L}, 0.0], [{L}, {H}], [0.0, {H}]]

[fluid]
rho0 = {RHO0}
nu = {MU / RHO0}

[numerics]
dx = {DX}

[tracking]
select = "all"
interval = {DT_S}
thresholds = [{THRESHOLDS[0]}, {THRESHOLDS[1]}]
"""


def couette_design() -> pd.DataFrame:
    """One row per particle: id, lane, y, u, x0 (position at t = 0), t_in, t_out (inf: never leaves by T_END),
    m (lane j carries mass (j + 1) m0, to make mass weights visible), initial."""
    rows = []
    pid = 0
    for j in range(NLANES):
        y = (j + 0.5) * H / NLANES
        u = U * y / H
        x0s = [(i + 0.5) * DX for i in range(round(L / DX))]
        k = 0
        while (k + 0.5) * DX / u <= T_END:
            x0s.append(-(k + 0.5) * DX)
            k += 1
        for x0 in x0s:
            t_in = max(0.0, -x0 / u)
            t_out = (L - x0) / u
            rows.append({"id": pid, "lane": j, "y": y, "u": u, "x0": x0, "t_in": t_in,
                         "t_out": t_out if t_out <= T_END else np.inf, "m": (j + 1) * RHO0 * DX * H / NLANES,
                         "initial": x0 > 0})
            pid += 1
    return pd.DataFrame(rows)


def write_couette_store(path, d: pd.DataFrame) -> None:
    ids = d["id"].to_numpy(np.int64)
    with Recorder(path, _SCENE, units=dict(SAMPLE_UNITS)) as rec:
        ins = d[d["initial"]]
        n0 = len(ins)
        rec.add_frame(0, 0.0, {"id": ins["id"].to_numpy(np.int64), "kind": np.zeros(n0, np.int8),
                               "x": ins["x0"].to_numpy(), "y": ins["y"].to_numpy(), "u": ins["u"].to_numpy(),
                               "v": np.zeros(n0), "rho": np.full(n0, RHO0), "p": np.zeros(n0),
                               "m": ins["m"].to_numpy()})
        nsamp = round(T_END / DT_S)
        for s in range(nsamp + 1):
            t = s * DT_S
            a = d[(d["t_in"] <= t) & (t < d["t_out"])]
            n = len(a)
            age = t - a["t_in"].to_numpy()
            rec.add_rows("samples", {
                "id": a["id"].to_numpy(np.int64), "step": np.full(n, 10 * s, np.int64), "t": np.full(n, t),
                "x": a["x0"].to_numpy() + a["u"].to_numpy() * t, "y": a["y"].to_numpy(), "u": a["u"].to_numpy(),
                "v": np.zeros(n), "p": np.zeros(n), "rho": np.full(n, RHO0), "age": age, "tau": np.full(n, TAU),
                "omega": np.full(n, -U / H), "sacc": TAU * age, "dose": TAU ** (ALPHA / BETA) * age,
                "t_above_1": np.where(TAU > THRESHOLDS[0], age, 0.0),
                "t_above_2": np.where(TAU > THRESHOLDS[1], age, 0.0)})
            rec.add_globals({"step": 10 * s, "t": t, "dt": DT_S / 10})
        inflow = d[~d["initial"]]
        gone = d[np.isfinite(d["t_out"])]
        ev = pd.concat([pd.DataFrame({"id": inflow["id"], "t": inflow["t_in"], "event": "entered", "opening": 0}),
                        pd.DataFrame({"id": gone["id"], "t": gone["t_out"], "event": "exited", "opening": 1})])
        rec.add_rows("events", {"id": ev["id"].to_numpy(np.int64), "t": ev["t"].to_numpy(np.float64),
                                "event": ev["event"].to_numpy(object), "opening": ev["opening"].to_numpy(np.int16),
                                "step": np.ceil(ev["t"].to_numpy() / (DT_S / 10)).astype(np.int64)})
        t_exp = np.minimum(d["t_out"].to_numpy(), T_END) - d["t_in"].to_numpy()
        rec.add_rows("particles", {
            "id": ids, "origin": np.where(d["initial"], "initial", "inlet").astype(object),
            "birth_t": d["t_in"].to_numpy(), "m": d["m"].to_numpy(),
            "exit_t": np.where(np.isfinite(d["t_out"]), d["t_out"], np.nan),
            "final_age": t_exp, "final_sacc": TAU * t_exp, "final_dose": TAU ** (ALPHA / BETA) * t_exp})


@pytest.fixture(scope="module")
def couette(tmp_path_factory):
    d = couette_design()
    path = tmp_path_factory.mktemp("couette") / "run"
    write_couette_store(path, d)
    return open_store(path), d.set_index("id")


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.abs(b)))


def test_constants_and_closed_form():
    assert (S.GIERSIEPEN_C, S.GIERSIEPEN_ALPHA, S.GIERSIEPEN_BETA) == (3.62e-5, 2.416, 0.785)
    t = np.array([0.01, 0.1, 1.0])
    # the Grigioni dose of a constant stress gives back Giersiepen's power law
    assert _rel(S.hemolysis_index(TAU ** (ALPHA / BETA) * t), C * TAU**ALPHA * t**BETA) < 2e-15
    assert _rel(S.hemolysis_index_constant(TAU, t), C * TAU**ALPHA * t**BETA) < 2e-15
    assert S.hemolysis_index_constant(100.0, 1.0) == pytest.approx(3.62e-5 * 100**2.416, rel=1e-15)  # 2.5 %
    assert S.hemolysis_index(0.0) == 0.0


def test_exposure_from_the_particles_table_is_the_closed_form(couette):
    st, d = couette
    ex = S.exposure(st)
    assert len(ex) == len(d) and ex["id"].is_unique
    dd = d.loc[ex["id"]]
    t_exp = np.minimum(dd["t_out"].to_numpy(), T_END) - dd["t_in"].to_numpy()
    assert _rel(ex["sacc"], TAU * t_exp) < 1e-15
    assert _rel(ex["dose"], TAU ** (ALPHA / BETA) * t_exp) < 1e-15
    assert _rel(ex["hi"], C * TAU**ALPHA * t_exp**BETA) < 1e-14  # measured 3.4e-16
    assert _rel(ex["age"], t_exp) < 1e-15
    # residence: exits after L / u_j; the still-inside are censored at T_END
    gone = np.isfinite(dd["t_out"].to_numpy())
    assert np.array_equal(ex["observed"].to_numpy(), gone)
    inflow_gone = gone & ~dd["initial"].to_numpy()
    assert inflow_gone.sum() > 100
    assert _rel(ex["duration"][inflow_gone], L / dd["u"].to_numpy()[inflow_gone]) < 1e-13
    assert _rel(ex["duration"], t_exp) < 1e-13
    np.testing.assert_array_equal(ex["initial"], dd["initial"])
    # times above the thresholds (2 and 10 Pa) and the peak sampled stress, from the samples
    assert S.store_thresholds(st) == THRESHOLDS
    times = np.arange(round(T_END / DT_S) + 1) * DT_S  # the sample times, as the writer makes them
    last_t = times[np.searchsorted(times, dd["t_out"].to_numpy(), side="left") - 1]  # last sample before exit
    sampled = last_t >= dd["t_in"].to_numpy()
    assert np.array_equal(np.isfinite(ex["t_above_1"].to_numpy()), sampled) and sampled.sum() > 0.9 * len(ex)
    np.testing.assert_allclose(ex["t_above_1"][sampled], (last_t - dd["t_in"].to_numpy())[sampled], rtol=1e-12,
                               atol=1e-15)
    assert np.all(ex["t_above_2"][sampled] == 0.0)
    np.testing.assert_array_equal(ex["tau_max"][sampled], TAU)


def test_exposure_at_a_time_from_the_samples(couette):
    st, d = couette
    ex = S.exposure(st, t=0.0155)  # each particle's last sample at or before 0.0155 s
    dd = d.loc[ex["id"]]
    now = (ex["t_sample"] == 0.015).to_numpy()  # sampled at 0.015 s: exactly those inside then
    assert set(ex["id"][now]) == set(d.index[(d["t_in"] <= 0.015) & (0.015 < d["t_out"])])
    assert np.all(dd["t_out"].to_numpy()[~now] <= 0.015) and (~now).sum() > 10  # the others left before
    assert ex["t_sample"].max() == 0.015
    age = ex["t_sample"].to_numpy() - dd["t_in"].to_numpy()
    pos = age > 0
    assert _rel(ex["sacc"][pos], TAU * age[pos]) < 1e-12
    assert _rel(ex["hi"][pos], C * TAU**ALPHA * age[pos] ** BETA) < 1e-12
    assert _rel(ex["t_above_1"][pos], age[pos]) < 1e-12
    last = S.exposure(st, source="samples")
    assert last["t_sample"].max() == T_END


def test_cohorts_and_distributions_per_cohort(couette):
    """HI of the inflow that left: five values C tau^alpha (L/u_j)^beta, one per lane, with the designed counts;
    the CDF steps at them; mass weights multiply lane j's counts by its mass."""
    st, d = couette
    ex = S.exposure(st)
    init = S.cohort_mask(ex, origin="initial")
    inflow = S.cohort_mask(ex, origin="inflow")
    assert init.sum() == 10 * NLANES and init.sum() + inflow.sum() == len(ex)
    assert np.array_equal(S.cohort_mask(ex, origin="inlet"), inflow)
    win = S.cohort_mask(ex, entered=(0.005, 0.01))
    exp_win = set(d.index[(d["t_in"] >= 0.005) & (d["t_in"] < 0.01)])
    assert set(ex["id"][win]) == exp_win and len(exp_win) > 20
    some = S.cohort_mask(ex, ids=[0, 1, 2, 999_999])
    assert ex["id"][some].tolist() == [0, 1, 2]

    left = inflow & ex["observed"].to_numpy()
    dd = d.loc[ex["id"][left]]
    hi_lane = C * TAU**ALPHA * (L / (U * (np.arange(NLANES) + 0.5) / NLANES)) ** BETA  # decreasing with j
    n_lane = np.bincount(dd["lane"], minlength=NLANES)
    assert np.all(n_lane > 0)
    order = np.argsort(hi_lane)
    hs = hi_lane[order]
    edges = np.concatenate([[hs[0] * 0.9], 0.5 * (hs[1:] + hs[:-1]), [hs[-1] * 1.1]])
    dists = S.distributions(ex, "hi", {"inflow, left": left, "initial": init}, bins=edges)
    dl = dists["inflow, left"]
    np.testing.assert_array_equal(dl.counts, n_lane[order])
    assert dl.total == left.sum()
    near = np.min(np.abs(dl.x[:, None] / hs[None, :] - 1), axis=1)  # distinct values: hs up to round-off
    assert np.max(near) < 1e-13
    np.testing.assert_allclose(dl.cdf_at(edges[1:]), np.cumsum(n_lane[order]) / n_lane.sum(), rtol=1e-15)
    np.testing.assert_allclose(dl.cdf_at(hs * (1 - 1e-9)), np.r_[0, np.cumsum(n_lane[order])[:-1]] / n_lane.sum(),
                               rtol=1e-15)
    assert dl.quantile(1.0) == pytest.approx(hs[-1], rel=1e-13)
    assert np.allclose(np.sum(dl.density * np.diff(dl.edges)), 1.0, rtol=1e-14)
    # initial particles are exposed from t = 0; their HI at the exit/end is C tau^alpha t^beta, t their age
    di = dists["initial"]
    assert di.total == init.sum()
    dm = S.distributions(ex, "hi", {"inflow, left": left}, bins=edges, weight="m")["inflow, left"]
    lane_m = (np.arange(NLANES) + 1) * RHO0 * DX * H / NLANES
    np.testing.assert_allclose(dm.counts, (n_lane * lane_m)[order], rtol=1e-14)
    assert dm.weighted and not dl.weighted
    # log bins cover the values
    dlog = S.distribution(ex["sacc"], bins=20, log=True)
    assert dlog.counts.sum() == np.count_nonzero(ex["sacc"] > 0)


def test_joint_distribution_lies_on_sacc_equal_tau_t(couette, tmp_path):
    st, d = couette
    ex = S.exposure(st)
    left = S.cohort_mask(ex, origin="inflow") & ex["observed"].to_numpy()
    j = S.joint_distribution(ex, "duration", "sacc", mask=left, bins=(30, 30))
    assert j.total == left.sum() and j.counts.sum() == left.sum()
    # every particle is on the line sacc = tau t: the occupied bins are those of the five (L/u_j, tau L/u_j)
    dd = d.loc[ex["id"][left]]
    t_res = L / dd["u"].to_numpy()
    ref, _, _ = np.histogram2d(t_res, TAU * t_res, bins=(j.xedges, j.yedges))
    np.testing.assert_array_equal(j.counts, ref)
    assert np.count_nonzero(j.counts) == NLANES
    jm = S.joint_distribution(ex, "age", "sacc", weight="m")
    assert jm.total == pytest.approx(ex["m"].sum(), rel=1e-14)
    assert jm.counts.sum() == pytest.approx(ex["m"].sum(), rel=1e-13)
    # figures
    tt = np.linspace(0, T_END, 10)
    p1 = S.joint_figure(j, tmp_path / "joint.png", curve=(tt, TAU * tt, "tau t"))
    p2 = S.distribution_figure(S.distributions(ex, "hi", {"initial": S.cohort_mask(ex, origin="initial"),
                                                          "inflow": S.cohort_mask(ex, origin="inflow")},
                                               bins=20, log=True),
                               tmp_path / "hi.png", log=True)
    assert p1.stat().st_size > 1000 and p2.stat().st_size > 1000


@pytest.mark.slow  # ~10 s of CPU, nearly all of it numba compiling the shear gradient (cache=False)
def test_solver_couette_hemolysis_index(tmp_path, compiled):
    """The channel scene on the Couette solution (top wall at U, started on u = U y / H), recorded through the
    Recorder as the solver's own sample rows; HI from the store against C tau^alpha t^beta, tau = mu U / H.

    The dose is the solver's step sum of each particle's own tau^(alpha/beta); tau is within 1 % of mu U / H in
    the interior and 3 % everywhere (the bounds tests/test_shear.py asserts), so HI ~ tau^2.416 is within
    1.01^2.416 - 1 = 2.43 % in the interior and 1.03^2.416 - 1 = 7.4 % everywhere.  Measured at t = 0.050 s
    (103 steps, 152 particles): 1.22 % in the interior (mean ratio 0.9932), 6.26 % in the rows at the walls."""
    U_top = 1.25e-5
    scene = hemosph.load_scene("channel", {"fluid.body_force": [0.0, 0.0], "walls.top_u": U_top,
                                           "tracking.select": "all", "tracking.interval": 0.05})
    sim = hemosph.Simulation(scene)
    P = sim.P
    Hc = scene.channel_height
    f = P.kind == Kind.fluid
    P.u[f] = U_top * P.y[f] / Hc
    from hemosph.config.scene import dump_scene

    with Recorder(tmp_path / "run", dump_scene(scene)) as rec:
        rec.add_frame(0, 0.0, sim.snapshot_arrays())
        for t in (0.025, 0.05):  # about 100 steps of the viscous time step
            sim.advance(t)
            rec.add_rows("samples", sim.sample_arrays())
            rec.add_globals({"step": sim.step_count, "t": sim.t, "dt": sim.last_dt})
        rec.add_rows("particles", sim.particles_table())
    st = open_store(tmp_path / "run")
    mu = scene.fluid.rho0 * scene.fluid.nu
    tau = mu * U_top / Hc
    for source in ("particles", "samples"):
        ex = S.exposure(st, source=source)
        assert len(ex) == int(f.sum())
        t = ex["age"].to_numpy()
        assert np.allclose(t, sim.t, rtol=1e-12)
        ratio = ex["hi"].to_numpy() / (C * tau**ALPHA * t**BETA)
        y = st.samples(columns=["id", "y"]).drop_duplicates("id", keep="last").set_index("id").loc[ex["id"], "y"]
        inner = ((y > 0.08 * Hc) & (y < 0.92 * Hc)).to_numpy()
        assert np.max(np.abs(ratio[inner] - 1)) < 0.0243, np.max(np.abs(ratio[inner] - 1))
        assert np.max(np.abs(ratio - 1)) < 0.074, np.max(np.abs(ratio - 1))
    assert R.store_t_end(st) == sim.t
