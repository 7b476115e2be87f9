"""The grid-convergence arithmetic of validation/resolution_study.py (Roache's GCI in Celik et al. 2008's
procedure) on values whose order and limit are known."""

import importlib.util
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("resolution_study", ROOT / "validation" / "resolution_study.py")
rs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rs)


@pytest.mark.parametrize("order", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("h", [[1.0, 1.4, 2.0], [0.5, 0.7, 1.0], [1.0, 2.0, 4.0]])
def test_observed_order_and_limit_of_a_power_law(order, h):
    f = [3.0 + 0.2 * x ** order for x in h]
    g = rs.gci(h, f)
    assert g["p"] == pytest.approx(order, rel=1e-8)
    assert g["extrapolated"] == pytest.approx(3.0, rel=1e-10)
    # the GCI of the fine value bounds its true error with Roache's safety factor
    assert g["uncertainty"] == pytest.approx(1.25 * abs(f[0] - 3.0), rel=1e-8) and g["how"] == "GCI (monotone)"


def test_oscillatory_values_are_flagged_and_bounded_by_their_spread():
    g = rs.gci([1.0, 1.4, 2.0], [1.0, 1.1, 0.95])
    assert g["how"].startswith("oscillatory") and math.isnan(g["extrapolated"])
    assert g["uncertainty"] >= 0.1


def test_two_resolutions_give_the_spread_only():
    g = rs.gci([1.0, 2.0], [1.0, 1.3])
    assert math.isnan(g["p"]) and g["uncertainty"] == pytest.approx(0.3)


def test_the_report_prints_the_committed_study_as_value_plus_minus_uncertainty(tmp_path):
    from analysis import uncertainty as U
    from analysis.report import make_report
    from hemosph.app.testing import write_synthetic_store

    study = ROOT / "validation" / "resolution" / "resolution.csv"
    store = write_synthetic_store(tmp_path / "duct", "duct", n_samples=20)
    rep = make_report(store, tmp_path / "rep", pieces=["uncertainty"], progress=False, uncertainty=study)
    assert rep.pieces[0].status == "done", rep.pieces[0].reason
    tab = U.value_table(U.load_study(study))
    got = (tmp_path / "rep" / "uncertainty.csv").read_text()
    assert all(v in got for v in tab.iloc[:, 1]) and " +- " in rep.pieces[0].markdown
    none = make_report(store, tmp_path / "none", pieces=["uncertainty"], progress=False)
    assert "no resolution study given" in none.skipped["uncertainty"]
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="bad.csv: not a resolution-study table"):
        U.load_study(bad)
