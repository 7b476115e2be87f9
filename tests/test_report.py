"""analysis.report and ``hemosph report``: the report of a store with openings, on the synthetic duct store.

The synthetic duct (plug flow, hemosph.app.testing.write_synthetic_store) runs to t = 0.195 s with frames every
0.05 s; a cycle period of 0.1 s gives one complete cycle [0, 0.1] s.  Plug flow has no vortex, so the
vortex piece must be reported as skipped, with its reason, while every other piece is written.
"""

import ast
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import hemosph
from analysis import report as R
from hemosph.app import cli
from hemosph.app.testing import write_synthetic_store

PERIOD = 0.1
TIMES = (0.0, 0.05, 0.1)


@pytest.fixture(scope="module")
def duct(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("report") / "duct", "duct")


@pytest.fixture(scope="module")
def full(duct):
    return R.make_report(duct, cycle_period=PERIOD, times=TIMES, progress=False)


def _links(md: str) -> list[str]:
    return re.findall(r"\]\(([^)\s]+)\)", md)


def test_report_writes_summary_and_every_file_it_lists(full, duct):
    assert full.out == duct / "report"
    md = full.summary.read_text()
    links = _links(md)
    assert links, "summary.md links nothing"
    for name in links:
        assert (full.out / name).is_file(), f"summary.md links {name}, which does not exist"
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    for name in ("velocity_maps.png", "pathlines_t.png", "residence_map.png", "residence_km.png", "washout.png",
                 "shear_sacc.png", "shear_hi.png", "shear_joint.png"):
        assert name in images, f"{name} not embedded"
    done = {p.name for p in full.pieces if p.status == "done"}
    assert done == {"velocity", "animation", "pathlines", "residence_map", "residence_distribution", "washout",
                    "components", "shear", "stagnant", "eulerian_residence", "ftle"}
    for f in full.files:
        assert f.is_file() and f.stat().st_size > 0
    # the run's parameters
    for key in ("scene", "dx, h, kernel", "particles", "steps, simulated time", "wall time",
                "mass-ledger error", "inflow volume", "cycle"):
        assert f"| {key}" in md
    assert "T = 0.1 s (--cycle-period)" in md
    assert [f"velocity_t{t:.3f}s.png" for t in TIMES] == [f for f in full.pieces[0].files if f != "velocity_maps.png"]


def test_plug_flow_has_no_vortex_and_says_so(full):
    # one complete cycle: nothing to compare it with, no cycle after the start-up; no regions; the 2 mm duct is
    # narrower than the wall-shear probes (5 h)
    assert set(full.skipped) == {"vortex", "periodicity", "residence_cycles", "residence_phase", "entry_phase",
                                 "region_exposure", "wall_shear", "periodic_state", "uncertainty"}
    assert "periodic.max_cycles = 0" in full.skipped["periodic_state"]
    assert "no vortex core" in full.skipped["vortex"]
    assert "no complete cycle" in full.skipped["residence_cycles"]
    assert "tracking.regions" in full.skipped["region_exposure"]
    md = full.summary.read_text()
    skipped = md.split("## Skipped", 1)[1]
    assert "Vortex-centre track" in skipped and "no vortex core" in skipped
    assert not list(full.out.glob("vortex*"))
    rep = json.loads((full.out / "report.json").read_text())
    by_name = {p["name"]: p for p in rep["pieces"]}
    assert by_name["vortex"]["status"] == "skipped" and by_name["washout"]["status"] == "done"
    assert rep["window"] == [0.0, PERIOD]


def test_tables_hold_the_identities(full):
    c = pd.read_csv(full.out / "components.csv")
    assert len(c) == 1 and c["cycle"].tolist() == [0]
    np.testing.assert_allclose(c["direct"] + c["retained"], c["inflow"], rtol=1e-12)
    np.testing.assert_allclose(c["direct"] + c["delayed"] + c["backflow_ejected"], c["outflow"] + c["reflux"],
                               rtol=1e-12)
    np.testing.assert_allclose(c["delayed"] + c["residual"], c["v_start"], rtol=1e-12)
    np.testing.assert_allclose(c["net_outflow"], c["outflow"] - c["backflow"], rtol=1e-12)
    assert (c["backflow"] == 0).all() and (c["reflux"] == 0).all()  # plug flow: nothing comes back
    np.testing.assert_allclose(c["direct"] + c["delayed"], c["outflow"], rtol=1e-12)
    # plug flow at 0.1 m/s through a 2 mm duct: 2e-5 m^2 per 0.1 s prescribed
    np.testing.assert_allclose(c["prescribed_inflow"], 0.1 * 0.002 * PERIOD, rtol=1e-9)
    np.testing.assert_allclose(c["inflow"], c["prescribed_inflow"], rtol=0.1)
    w = pd.read_csv(full.out / "washout.csv")
    assert w["remaining"].iloc[0] == 1.0 and np.all(np.diff(w["remaining"]) <= 0)
    # EF from the net stroke volume of the components
    np.testing.assert_allclose(w["ef_of_cycle"].iloc[:1], c["net_outflow"] / c["v_start"], rtol=1e-12)
    np.testing.assert_allclose(w["stroke_volume_of_cycle"].iloc[:1], c["net_outflow"], rtol=1e-12)
    p = pd.read_csv(full.out / "pathlines.csv")
    assert p["release"].nunique() >= 5 and (p["t"] >= 0).all()
    assert (full.out / "components.md").read_text().count("\n| 0 |") == 1


def test_report_states_the_definitions_and_the_store_thresholds(full):
    """The residence-time definition, the openings behind the components and the synthetic store's own shear
    thresholds (1 / 2 Pa, not the solver defaults 10 / 150 Pa) are in summary.md."""
    md = full.summary.read_text()
    assert "from its first entry to its final exit" in md
    assert "inflow = opening 0 (inlet), outflow = opening 1 (outlet)" in md
    assert "EF = net stroke volume / volume" in md
    assert "thresholds 1 / 2 Pa" in md and "10 / 150 Pa" not in md
    km = pd.read_csv(full.out / "residence_km.csv")
    assert set(km["cohort"]) == {"inflow (inlet)", "initial (lower bounds)"}


def test_failing_piece_is_skipped_not_raised(duct, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("exposure exploded")

    monkeypatch.setattr(R.shear, "exposure", boom)
    rep = R.make_report(duct, tmp_path / "rep", cycle_period=PERIOD, progress=False,
                        pieces=["residence_distribution", "shear"])
    assert rep.skipped == {"shear": "failed: RuntimeError: exposure exploded"}
    md = rep.summary.read_text()
    assert "**skipped** -- failed: RuntimeError: exposure exploded" in md
    assert (rep.out / "residence_km.png").is_file()
    assert not list(rep.out.glob("shear*"))


def test_without_a_cycle_the_cycle_pieces_are_skipped(duct, tmp_path):
    # the duct's inflow is constant: no inlet.period, no --cycle-period
    rep = R.make_report(duct, tmp_path / "nocycle", progress=False, pieces=["velocity", "washout", "components"])
    assert set(rep.skipped) == {"washout", "components"}
    assert all("no cycle period" in why for why in rep.skipped.values())
    vel = rep.pieces[0]
    assert vel.status == "done" and len(vel.files) == 1 + 4  # the panel + four frames spread over the run
    assert "frames spread over the run" in rep.summary.read_text()
    # a cycle the store does not hold
    rep = R.make_report(duct, tmp_path / "late", cycle_period=PERIOD, cycle=5, progress=False, pieces=["washout"])
    assert rep.skipped == {}
    assert "cycle 5 ([0.5, 0.6] s) is not complete" in rep.summary.read_text()


def test_cli_report(duct, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(R, "_PIECES", [p for p in R._PIECES if p[0] == "washout"])  # the CLI path, one piece
    out = tmp_path / "cli"
    assert cli.main(["report", str(duct), "--out", str(out), "--cycle-period", str(PERIOD), "--cycle", "0"]) == 0
    assert f"report: {out / 'summary.md'}" in capsys.readouterr().out
    assert (out / "summary.md").is_file() and (out / "washout.png").is_file()
    assert cli.main(["report", str(tmp_path / "nothing")]) == 2
    assert "no hemosph store" in capsys.readouterr().err
    assert cli.main(["report", str(duct), "--cycle-period", "0"]) == 2
    with pytest.raises(ValueError, match="unknown pieces"):
        R.make_report(duct, tmp_path / "x", pieces=["nope"], progress=False)


def test_cli_imports_analysis_lazily():
    """hemosph.app.cli imports the analysis package only inside a function (the report command)."""
    tree = ast.parse(Path(cli.__file__).read_text())
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    found = []
    for node in ast.walk(tree):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        if any(n == "analysis" or n.startswith("analysis.") for n in names):
            up = node
            while up in parents and not isinstance(up, ast.FunctionDef):
                up = parents[up]
            found.append(isinstance(up, ast.FunctionDef))
    assert found and all(found)


def test_periodicity_of_a_steady_flow_is_zero(duct, tmp_path):
    """Plug flow is the same at every phase: the cycle-to-cycle difference is round-off."""
    rep = R.make_report(duct, tmp_path / "rep", cycle_period=0.05, cycle=2, pieces=["periodicity"], progress=False)
    (piece,) = rep.pieces
    assert piece.status == "done", piece.reason
    df = pd.read_csv(rep.out / "periodicity.csv")
    assert len(df) >= 2 and np.allclose(df["t"] - df["t_previous"], 0.05)
    assert df["rel_rms"].max() < 1e-9
    assert R.cycle_rel_rms(df) < 1e-9


def test_cycle_rel_rms_weighs_frames_by_their_speed():
    """The space-time figure is sqrt(sum diff^2 / sum speed^2): a slow frame with a small absolute
    difference (ratio 1.0) barely moves it, while the mean of the frames' ratios doubles."""
    df = pd.DataFrame({"rms_diff_m_s": [0.1, 0.1, 0.01], "rms_speed_m_s": [1.0, 1.0, 0.01]})
    assert R.cycle_rel_rms(df) == pytest.approx(np.sqrt(0.0201 / 2.0001))
    assert (df.rms_diff_m_s / df.rms_speed_m_s).mean() == pytest.approx(0.4)


def test_periodicity_needs_a_previous_cycle(duct, tmp_path):
    rep = R.make_report(duct, tmp_path / "rep", cycle_period=0.05, cycle=0, pieces=["periodicity"], progress=False)
    assert rep.pieces[0].status == "skipped" and "cycle index >= 1" in rep.pieces[0].reason


def test_periodicity_pairs_frames_less_than_a_step_off_phase(duct, tmp_path):
    """Regression: the main job at c = 20 u_max has a step that does not divide the frame interval, so the
    frames of two cycles sit up to one step apart in phase and the piece found no pair at all."""
    dt = float(hemosph.open_store(duct).globals()["dt"].max())
    rep = R.make_report(duct, tmp_path / "rep", cycle_period=0.05 + 0.5 * dt, cycle=2, pieces=["periodicity"],
                        progress=False)
    assert rep.pieces[0].status == "done", rep.pieces[0].reason
    far = R.make_report(duct, tmp_path / "far", cycle_period=0.05 + 3.0 * dt, cycle=2, pieces=["periodicity"],
                        progress=False)
    assert far.pieces[0].status == "skipped"


def test_report_has_the_cycle_by_cycle_residence_ftle_and_eulerian_sections(duct, tmp_path):
    """Issue 22: with T = 0.05 s the duct holds three complete cycles, so the per-cycle residence pieces are made
    (cycles 1 and 2 after the start-up); FTLE (plug flow: zero), the Eulerian cross-check (plug flow: the
    particle ages within about a grid cell) and the through-flow washout reference are in summary.md, and the
    pieces the store cannot feed say "Not available" with the reason."""
    rep = R.make_report(duct, tmp_path / "rep", cycle_period=0.05, cycle=1, times=(0.0,), progress=False)
    st = {p.name: p.status for p in rep.pieces}
    for name in ("residence_cycles", "residence_phase", "stagnant", "entry_phase", "eulerian_residence", "ftle",
                 "washout"):
        assert st[name] == "done", (name, rep.skipped.get(name))
    md = rep.summary.read_text()
    for title in ("Residence time per cycle of entry", "Residence-time maps averaged over phase", "Stagnant area",
                  "Residence time by entry phase", "Eulerian residence-time cross-check",
                  "Finite-time Lyapunov exponents", "Wall shear stress along the wall",
                  "Mean exposure time per region"):
        assert f"## {title}" in md, title
    assert "Not available: the store records no region crossings" in md
    assert "exp(-n SV / V)" in md and "(1 - EF)^n" in md
    km = pd.read_csv(rep.out / "residence_km_cycles.csv")
    assert km["included"].tolist()[:3] == [False, True, True]
    ph = pd.read_csv(rep.out / "residence_phase.csv")
    assert len(ph) == 4 and (ph["cycles"] == 2).all()
    ep = pd.read_csv(rep.out / "entry_phase.csv")
    assert set(ep["entry phase"]) == {"first half", "second half"}  # constant inflow: no waves in the law
    eu = pd.read_csv(rep.out / "residence_eulerian.csv")
    assert eu["particles compared"].iloc[0] > 50
    cell = 0.01 / 50 / 0.1  # 2 ms: one 0.2 mm cell at 0.1 m/s, the offset of test_analysis_eulerian_wall
    assert eu["RMS T - age, particles [s]"].iloc[0] < 3 * cell
    fl = pd.read_csv(rep.out / "ftle.csv")
    assert set(fl["map"]) >= {"forward", "backward"} and (fl["max [1/s]"].abs() < 1e-6).all()  # plug flow
    w = pd.read_csv(rep.out / "washout.csv")
    np.testing.assert_allclose(w["through_flow"], np.exp(-w["n"] * w["ef_of_cycle"].mean()), rtol=1e-12)
    for name in ("residence_km_cycles.png", "residence_phase.png", "entry_phase_km.png", "residence_eulerian.png",
                 "ftle.png"):
        assert (rep.out / name).stat().st_size > 0 and f"]({name})" in md
    # the periodic-state criterion is an argument
    rep2 = R.make_report(duct, tmp_path / "rep2", cycle_period=0.05, progress=False, first_cycle=3,
                         pieces=["residence_cycles", "residence_phase"])
    assert set(rep2.skipped) == {"residence_cycles", "residence_phase"}
    assert R.main([str(duct), "--out", str(tmp_path / "cli"), "--cycle-period", "0.05", "--first-cycle", "2"]) == 0


def test_wall_shear_piece_on_plug_flow_is_the_slip_formula(tmp_path):
    """Plug flow at U = 0.1 m/s slips along the duct's walls: the probes at d = 2.5 h and 2 d both read U, so
    tau_w = mu (4 U - U) / (2 d) = 1.5 mu U / d (2.4 Pa for mu = 0.01 Pa s, h = 1.25 dx = 0.25 mm), positive on the
    bottom wall (the outline runs counter-clockwise, +x there) and negative on the top one, OSI = 0; the stations
    at the inlet and outlet lines are blank."""
    run = write_synthetic_store(tmp_path / "duct", "duct", dx=0.0002, n_samples=21)
    rep = R.make_report(run, tmp_path / "rep", progress=False, pieces=["wall_shear"])
    assert rep.pieces[0].status == "done", rep.pieces[0].reason
    st = pd.read_csv(rep.out / "wall_shear_stats.csv")
    d = 2.5 * 1.25 * 0.0002
    expected = 1.5 * 1000.0 * 1e-5 * 0.1 / d
    walls = st[~st["opening"]]
    assert len(walls) > 30 and st["opening"].sum() > 0 and st.loc[st["opening"], "tawss_pa"].isna().all()
    np.testing.assert_allclose(walls["tawss_pa"], expected, rtol=1e-9)
    np.testing.assert_allclose(walls["osi"], 0.0, atol=1e-12)
    ws = pd.read_csv(rep.out / "wall_shear.csv").dropna(subset=["tau_w"])
    assert (ws.loc[ws["y"] < 1e-9, "tau_w"] > 0).all() and (ws.loc[ws["y"] > 0.002 - 1e-9, "tau_w"] < 0).all()


def test_the_material_path_bound_the_reports_print_is_the_committed_measurement():
    table = pd.read_csv(Path(__file__).resolve().parent.parent / "validation" / "material_paths" / "material_paths.csv")
    rows = table[(table.run == "cavity-dx40-fickian-tracers-transport") & (table.turnovers == 10)]
    measured = {p.split(" ")[0]: m for p, m in zip(rows.paths, rows["median"])}
    assert set(measured) == set(R.MATERIAL_PATH_DRIFT)
    for paths, m in measured.items():
        assert R.MATERIAL_PATH_DRIFT[paths] == pytest.approx(m, abs=0.0005), paths
    assert "4.7 % of the vortex's psi_min" in R._material_words({"paths": "tracers"})
    assert "|" not in R._material_words({"paths": "particles"})  # a table cell of the report
